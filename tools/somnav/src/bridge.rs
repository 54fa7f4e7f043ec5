//! The bridge of one host of a graph on several: iceoryx2's stock Zenoh tunnel
//! (`iox2-link-tunnel-zenoh`), started and supervised by the host's launcher, carrying the
//! graph's own services (`somnav/<graph>/*`) and nothing else between this host's iceoryx2
//! domain and the others'.
//!
//! The tunnel reads the iceoryx2 config the way iceoryx2 looks it up — `config/iceoryx2.toml`
//! in its working folder first — so it runs in a folder of its own under the state folder,
//! with the host's `iceoryx2_config` copied there; its Zenoh config is written beside it from
//! the host's `listen` / `connect` (multicast scouting off: a peer is reached only where the
//! config says), or is the user's `zenoh_config` as it is.

use crate::graph_config::ProcessSpec;
use crate::hosts::{HostPart, ZenohSpec};
use crate::launch;
use crate::supervise::{State, Supervisor, Verdict};
use somnav_node::Events;
use somnav_node::topology::{self, Role};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The bridge's process name, in events, status and `[processes.bridge]`.
pub const NAME: &str = "bridge";

/// The Zenoh config (json5) of a host's bridge: peer mode, its endpoints, no scouting beyond
/// them.
pub fn zenoh_json5(part: &HostPart) -> String {
    let list = |v: &[toml::Spanned<String>]| {
        v.iter()
            .map(|e| format!("{:?}", e.get_ref()))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        "{{\n  mode: \"peer\",\n  listen: {{ endpoints: [{}] }},\n  connect: {{ endpoints: [{}] }},\n  \
         scouting: {{ multicast: {{ enabled: false }}, gossip: {{ enabled: false }} }},\n}}\n",
        list(&part.spec.listen),
        list(&part.spec.connect)
    )
}

/// The per-step topics this host writes and another host reads: those whose every message
/// crosses the bridge from here.
pub fn crossing(part: &HostPart) -> Vec<&'static str> {
    topology::TOPOLOGY
        .iter()
        .filter(|l| l.per_step)
        .filter(|l| {
            l.writers
                .iter()
                .any(|w| part.runs(*w) && *w != Role::Launcher)
        })
        .filter(|l| l.readers.iter().any(|r| part.others_run(*r)))
        .map(|l| l.topic)
        .collect()
}

/// The folder the bridge runs in: `<state>/bridge-<host>`.
pub fn folder(state_dir: &Path, part: &HostPart) -> PathBuf {
    state_dir.join(format!("bridge-{}", part.name))
}

/// Prepares the bridge's folder (its iceoryx2 and Zenoh configs) and starts the tunnel for
/// graph `graph`; it dies with the launcher.
pub fn spawn(
    graph: &str,
    state_dir: &Path,
    part: &HostPart,
    zenoh: &ZenohSpec,
) -> std::io::Result<Child> {
    let dir = folder(state_dir, part);
    std::fs::create_dir_all(dir.join("config"))?;
    let iox = dir.join("config/iceoryx2.toml");
    match &part.spec.iceoryx2_config {
        Some(c) => {
            std::fs::copy(c, &iox).map_err(|e| {
                std::io::Error::new(
                    e.kind(),
                    format!("cannot copy the iceoryx2 config {}: {e}", c.display()),
                )
            })?;
        }
        None => {
            // iceoryx2's own lookup then goes on to the user's and the system's config.
            let _ = std::fs::remove_file(&iox);
        }
    }
    let zenoh_cfg = match &part.spec.zenoh_config {
        Some(c) => c.clone(),
        None => {
            let f = dir.join("zenoh.json5");
            std::fs::write(&f, zenoh_json5(part))?;
            f
        }
    };
    let mut cmd = Command::new(&zenoh.tunnel);
    cmd.current_dir(&dir)
        .arg("--zenoh-config")
        .arg(&zenoh_cfg)
        .args(["--allow", &format!("somnav/{graph}/*")])
        .arg("--reactive")
        .args(["--poll", &zenoh.poll_ms.to_string()]);
    // Woken at once by the wake-up of each per-step topic written here and read elsewhere,
    // not at its next poll: a step crosses without waiting for it.
    for topic in crossing(part) {
        cmd.args(["--listener", &format!("somnav/{graph}/{topic}/wake")]);
    }
    // Its warnings and errors, not its start-up chatter.
    cmd.env("IOX2_LOG_LEVEL", "Warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null());
    // SAFETY: prctl touches only the calling (child) process and is async-signal-safe.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    cmd.spawn().map_err(|e| {
        std::io::Error::new(
            e.kind(),
            format!(
                "cannot start the bridge '{}' ({e}): install iceoryx2's Zenoh tunnel with \
                 `cargo install --locked iceoryx2-integrations-zenoh-link-tunnel-cli --version \
                 0.10.0`, or name it in [zenoh] tunnel",
                zenoh.tunnel
            ),
        )
    })
}

/// The bridge as its launcher keeps it: up or waiting to restart, and its restart policy
/// (`[processes.bridge]`, the defaults unless configured).
pub struct Bridge {
    graph: String,
    state_dir: PathBuf,
    part: HostPart,
    zenoh: ZenohSpec,
    state: State,
    supervisor: Supervisor,
}

impl Bridge {
    /// Starts the bridge of `part` for graph `graph`.
    pub fn start(
        graph: &str,
        state_dir: &Path,
        part: &HostPart,
        zenoh: &ZenohSpec,
        spec: ProcessSpec,
    ) -> std::io::Result<Bridge> {
        let child = spawn(graph, state_dir, part, zenoh)?;
        Ok(Bridge {
            graph: graph.to_string(),
            state_dir: state_dir.to_path_buf(),
            part: part.clone(),
            zenoh: zenoh.clone(),
            state: State::Up(child),
            supervisor: Supervisor::new(spec),
        })
    }

    /// Its pid while it runs, else 0.
    pub fn pid(&self) -> u32 {
        match &self.state {
            State::Up(c) => c.id(),
            _ => 0,
        }
    }

    /// Its restarts so far.
    pub fn restarts(&self) -> u32 {
        self.supervisor.total
    }

    /// Looks at the bridge at `now` (the graph at step `done`): an exit is an event and a
    /// restart by its policy — the link is a fault the graph survives, its processes wait —
    /// a due restart is started; `Err` when the policy gives up on it.
    pub fn supervise(&mut self, now: Instant, done: u64, events: &Events) -> Result<(), String> {
        match &mut self.state {
            State::Up(c) => {
                let Some(status) = c.try_wait().ok().flatten() else {
                    return Ok(());
                };
                // A bridge that ends, even cleanly, cuts the graph: it is always restarted.
                match self.supervisor.on_exit(false, now) {
                    Verdict::Restart(wait) => {
                        events.warn(
                            done,
                            &format!(
                                "{NAME} exited ({status}) at step {done}: the link to the other \
                                 hosts is down; restart {} in {} ms",
                                self.supervisor.total,
                                wait.as_millis()
                            ),
                        );
                        self.state = State::RestartAt(now + wait);
                        Ok(())
                    }
                    Verdict::Done | Verdict::GiveUp(_) => {
                        let f = format!("{NAME} exited ({status}) and is not restarted again");
                        events.error(done, &f);
                        Err(f)
                    }
                }
            }
            State::RestartAt(t) if *t <= now => {
                match spawn(&self.graph, &self.state_dir, &self.part, &self.zenoh) {
                    Ok(c) => {
                        events.info(done, &format!("restarted {NAME} (pid {})", c.id()));
                        self.state = State::Up(c);
                        Ok(())
                    }
                    Err(e) => {
                        let f = format!("cannot restart {NAME}: {e}");
                        events.error(done, &f);
                        Err(f)
                    }
                }
            }
            _ => Ok(()),
        }
    }

    /// Stops it: SIGTERM, then SIGKILL after `grace`.
    pub fn stop(&mut self, grace: Duration) {
        if let State::Up(c) = &mut self.state {
            launch::stop(c, Instant::now() + grace);
        }
        self.state = State::Gone;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parts() -> (HostPart, HostPart) {
        let hosts = crate::hosts::two_hosts();
        (
            HostPart::of(&hosts, "robot").unwrap(),
            HostPart::of(&hosts, "learner").unwrap(),
        )
    }

    #[test]
    fn each_host_wakes_its_bridge_on_the_step_topics_that_leave_it() {
        let (robot, learner) = parts();
        // The frames go to the maps, the actions to the motor; the percepts and the wheel
        // commands stay on their host.
        assert_eq!(crossing(&robot), ["sensor_frame"]);
        assert_eq!(crossing(&learner), ["action"]);
    }

    #[test]
    fn the_zenoh_config_names_the_hosts_endpoints_and_scouts_nothing_else() {
        let (robot, learner) = parts();
        let r = zenoh_json5(&robot);
        assert!(
            r.contains(r#"listen: { endpoints: ["tcp/127.0.0.1:7447"] }"#),
            "{r}"
        );
        assert!(r.contains("connect: { endpoints: [] }"), "{r}");
        let l = zenoh_json5(&learner);
        assert!(l.contains("listen: { endpoints: [] }"), "{l}");
        assert!(
            l.contains(r#"connect: { endpoints: ["tcp/127.0.0.1:7447"] }"#),
            "{l}"
        );
        for c in [r, l] {
            assert!(c.contains("multicast: { enabled: false }") && c.contains("mode: \"peer\""));
        }
    }
}
