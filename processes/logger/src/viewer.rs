//! `--spawn`: start the stock Rerun viewer for this run and make sure what the logger streams
//! to is that viewer. A port another program already holds is never taken for ours (the
//! recording would go to whoever listens): the viewer then gets a free port, and before any
//! byte is streamed the listening socket is checked to belong to the viewer's own process
//! group (from `/proc`). The viewer is recorded in the state folder, so the launcher closes
//! it with the run and a restarted logger streams to it again.

use crate::rerun;
use somnav_node::args::ProcessError;
use somnav_node::config::LoggerSpec;
use somnav_node::viewer::SpawnedViewer;
use std::path::Path;
use std::time::{Duration, Instant};

/// How long a spawned viewer has to listen.
const BIND_WAIT: Duration = Duration::from_secs(20);

/// The inodes of the sockets listening on TCP `port` (IPv4 or IPv6), from `/proc/net`.
fn listening_inodes(port: u16) -> Vec<String> {
    ["/proc/net/tcp", "/proc/net/tcp6"]
        .iter()
        .filter_map(|p| std::fs::read_to_string(p).ok())
        .flat_map(|t| {
            t.lines()
                .skip(1)
                .filter_map(|l| {
                    let f: Vec<&str> = l.split_whitespace().collect();
                    let (_, p) = f.get(1)?.split_once(':')?;
                    let listening = f.get(3) == Some(&"0A");
                    (listening && u16::from_str_radix(p, 16).ok()? == port)
                        .then(|| f.get(9).map(|s| s.to_string()))?
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// The process group of `pid` (`/proc/<pid>/stat`, the field after the state and ppid).
fn group_of(pid: u32) -> Option<u32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest = &stat[stat.rfind(')')? + 1..];
    rest.split_whitespace().nth(2)?.parse().ok()
}

/// Whether a process of group `pgid` holds a socket listening on `port`.
pub fn listens_in_group(port: u16, pgid: u32) -> bool {
    let inodes = listening_inodes(port);
    if inodes.is_empty() {
        return false;
    }
    let wanted: Vec<String> = inodes.iter().map(|i| format!("socket:[{i}]")).collect();
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return false;
    };
    procs.flatten().any(|e| {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            return false;
        };
        group_of(pid) == Some(pgid)
            && std::fs::read_dir(e.path().join("fd")).is_ok_and(|fds| {
                fds.flatten().any(|fd| {
                    std::fs::read_link(fd.path())
                        .is_ok_and(|l| wanted.iter().any(|w| l.as_os_str() == w.as_str()))
                })
            })
    })
}

/// A free TCP port on `bind`, for a config that leaves the port to the OS (0).
fn free_port(bind: std::net::IpAddr) -> Result<u16, ProcessError> {
    std::net::TcpListener::bind((bind, 0))
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| ProcessError::Runtime(format!("no free port on {bind} for the viewer: {e}")))
}

/// The port of a `rerun+http://host:port/proxy` URL.
fn port_of(url: &str) -> Option<u16> {
    url.rsplit(':').next()?.split('/').next()?.parse().ok()
}

/// The viewer of this run: the one recorded in `state` if it still runs and listens (a
/// restarted logger), else a new one as `spec` says; its gRPC URL.
pub fn spawn(spec: &LoggerSpec, state: Option<&Path>) -> Result<String, ProcessError> {
    if let Some(v) = state.and_then(SpawnedViewer::load)
        && v.alive()
        && port_of(&v.url).is_some_and(|p| listens_in_group(p, v.pgid))
    {
        eprintln!(
            "somnav-logger: streaming to the run's viewer again at {} (pid {})",
            v.url, v.pgid
        );
        return Ok(v.url);
    }
    let port = match spec.viewer_port {
        0 => free_port(spec.viewer_bind)?,
        p => p,
    };
    let opts = rerun::SpawnOptions {
        port,
        // Never "a viewer is already listening there": a held port makes it take a free one.
        new: true,
        wait_for_bind: true,
        extra_args: vec!["--bind".into(), spec.viewer_bind.to_string()],
        hide_welcome_screen: true,
        headless: spec.viewer_headless,
        // Its own process group (not a session): the launcher ends it with the run.
        detach_process: false,
        ..Default::default()
    };
    let info = rerun::spawn(&opts).map_err(|e| {
        ProcessError::Runtime(format!(
            "cannot start the Rerun viewer ({e}); install it with `pip install rerun-sdk==0.36.3` \
             so `rerun` is on PATH, or record to a file and open it later"
        ))
    })?;
    let pgid = info
        .child_pid
        .ok_or_else(|| ProcessError::Runtime("the Rerun viewer was not started (no pid)".into()))?;
    let host = if spec.viewer_bind.is_unspecified() {
        "127.0.0.1".to_string()
    } else {
        spec.viewer_bind.to_string()
    };
    let url = format!("rerun+http://{host}:{}/proxy", info.port);
    let viewer = SpawnedViewer {
        pgid,
        url: url.clone(),
        keep: spec.keep_viewer,
    };
    if let Some(dir) = state {
        // Recorded first: should the check fail, the launcher still closes it.
        viewer.save(dir)?;
    }
    let deadline = Instant::now() + BIND_WAIT;
    while !listens_in_group(info.port, pgid) {
        if Instant::now() >= deadline || !viewer.alive() {
            viewer.close(
                state.unwrap_or(Path::new("/nonexistent")),
                Duration::from_secs(2),
            );
            return Err(ProcessError::Runtime(format!(
                "the viewer started (pid {pgid}) does not listen on port {} within {} s: another \
                 program holds it; nothing was streamed there. Choose a free `[logger] \
                 viewer_port` (0: one the OS gives), or `--connect URL` to stream to a viewer \
                 you started",
                info.port,
                BIND_WAIT.as_secs()
            )));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    if info.port != spec.viewer_port && spec.viewer_port != 0 {
        eprintln!(
            "somnav-logger: port {} is held by another program: the viewer listens on {} instead",
            spec.viewer_port, info.port
        );
    }
    eprintln!("somnav-logger: the viewer (pid {pgid}) listens at {url}");
    Ok(url)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_url_gives_its_port_and_a_listener_is_found_in_its_own_group_only() {
        assert_eq!(port_of("rerun+http://127.0.0.1:9876/proxy"), Some(9876));
        assert_eq!(port_of("rerun+http://[::1]:40001/proxy"), Some(40001));
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = l.local_addr().unwrap().port();
        let mine = group_of(std::process::id()).unwrap();
        assert!(listens_in_group(port, mine));
        assert!(
            !listens_in_group(port, mine + 100_000),
            "another group's listener"
        );
        drop(l);
        assert!(!listens_in_group(port, mine), "nothing listens any more");
    }
}
