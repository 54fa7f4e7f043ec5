//! Starting the graph's processes and stopping them in order: a polite SIGTERM, a deadline,
//! then SIGKILL. Children die with the launcher (PR_SET_PDEATHSIG), so a killed launcher
//! leaves no orphans behind.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The processes of the simulator graph, in start order (downstream first, so each one's
/// reader exists before its writer starts).
pub const SIM_GRAPH: [&str; 4] = ["motor", "q-learner", "sensory-map", "sim"];

/// Where the process binaries are: `$SOMNAV_BIN_DIR`, else beside the launcher.
pub fn bin_dir() -> std::io::Result<PathBuf> {
    if let Some(d) = std::env::var_os("SOMNAV_BIN_DIR") {
        return Ok(PathBuf::from(d));
    }
    let exe = std::env::current_exe()?;
    Ok(exe
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".")))
}

/// One running process of the graph.
pub struct Proc {
    /// Its role (`sim`, `motor`, ...).
    pub name: &'static str,
    /// The OS process.
    pub child: Child,
}

/// Starts `somnav-<name>` with the graph's common arguments.
pub fn spawn(name: &'static str, config: &Path, graph: &str, seed: u64) -> std::io::Result<Proc> {
    let exe = bin_dir()?.join(format!("somnav-{name}"));
    let mut cmd = Command::new(&exe);
    cmd.arg("--config")
        .arg(config)
        .arg("--graph")
        .arg(graph)
        .arg("--seed")
        .arg(seed.to_string())
        .stdin(Stdio::null());
    // SAFETY: prctl is async-signal-safe and touches only the calling (child) process.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let child = cmd.spawn().map_err(|e| {
        std::io::Error::new(
            e.kind(),
            format!(
                "cannot start {} ({e}); build the workspace first (cargo build --workspace)",
                exe.display()
            ),
        )
    })?;
    Ok(Proc { name, child })
}

/// Sends SIGTERM to each process in `order`, waits for all of them up to `grace`, then kills
/// what is left. Returns each process's exit status (`None` if it had to be killed).
pub fn stop_all(procs: &mut [Proc], grace: Duration) -> Vec<(&'static str, Option<ExitStatus>)> {
    for p in procs.iter_mut() {
        if let Ok(None) = p.child.try_wait() {
            // SAFETY: kill(2) on our own child's pid; at worst it is already gone (ESRCH).
            unsafe {
                libc::kill(p.child.id() as libc::pid_t, libc::SIGTERM);
            }
        }
    }
    let deadline = Instant::now() + grace;
    let mut out = Vec::new();
    for p in procs.iter_mut() {
        let status = loop {
            match p.child.try_wait() {
                Ok(Some(s)) => break Some(s),
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(5))
                }
                _ => {
                    let _ = p.child.kill();
                    let _ = p.child.wait();
                    break None;
                }
            }
        };
        out.push((p.name, status));
    }
    out
}
