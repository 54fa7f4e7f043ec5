//! Starting the graph's processes and stopping them in order: a polite SIGTERM, a deadline,
//! then SIGKILL. Children die with the launcher (PR_SET_PDEATHSIG), so a killed launcher
//! leaves no orphans behind.

use crate::graph_config::{ProcessSpec, Restart};
use somnav_interfaces::ipc::{Events, Node};
use std::collections::VecDeque;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// The processes of the simulator graph, in start order (downstream first, so each one's
/// reader exists before its writer starts).
pub const SIM_GRAPH: [&str; 4] = graph("sim");

/// The processes of a graph whose body (the sensor source and wheel sink) is `body`: the
/// simulator `sim` or the real robot's driver `khepera`; in start order.
pub const fn graph(body: &'static str) -> [&'static str; 4] {
    ["motor", "q-learner", "sensory-map", body]
}

/// The logger's process name: started first and stopped last, so it sees every step.
pub const LOGGER: &str = "logger";

/// The logger's nice value: it yields the CPU to the control loop when both want it.
pub const LOGGER_NICE: i32 = 10;

/// How many subscribers read the output of process `name` in a graph run by a launcher (which
/// reads the actions) with or without a logger (which reads frames and actions).
pub fn readers(name: &str, logger: bool) -> usize {
    let l = logger as usize;
    match name {
        "sim" | "khepera" => 1 + l,
        "q-learner" => 2 + l,
        _ => 1,
    }
}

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

/// What every process of one graph is started with.
#[derive(Debug, Clone)]
pub struct LaunchArgs {
    /// The graph config.
    pub config: PathBuf,
    /// The graph's name.
    pub graph: String,
    /// The run's seed.
    pub seed: u64,
    /// Where the learning processes keep their checkpoints.
    pub state_dir: PathBuf,
    /// Whether a logger reads the graph too.
    pub logger: bool,
    /// The logger's sinks (`--record FILE`, `--connect URL`), passed to it alone.
    pub logger_sinks: Vec<String>,
}

/// Starts `somnav-<name>` with the graph's arguments; `resume` makes it start from its
/// checkpoint (a restart, or `somnav run --resume`).
pub fn spawn(name: &'static str, args: &LaunchArgs, resume: bool) -> std::io::Result<Proc> {
    spawn_at(name, args, resume, 1)
}

/// [`spawn`] for a body that starts at step `start_seq` (one swapped in while the graph runs).
pub fn spawn_at(
    name: &'static str,
    args: &LaunchArgs,
    resume: bool,
    start_seq: u64,
) -> std::io::Result<Proc> {
    let exe = bin_dir()?.join(format!("somnav-{name}"));
    let mut cmd = Command::new(&exe);
    cmd.arg("--config")
        .arg(&args.config)
        .arg("--graph")
        .arg(&args.graph)
        .arg("--seed")
        .arg(args.seed.to_string())
        .arg("--state-dir")
        .arg(&args.state_dir)
        .arg("--readers")
        .arg(readers(name, args.logger).to_string())
        .stdin(Stdio::null());
    if resume {
        cmd.arg("--resume");
    }
    if start_seq > 1 {
        cmd.arg("--start-seq").arg(start_seq.to_string());
    }
    if name == LOGGER {
        cmd.args(&args.logger_sinks);
    }
    // The logger is best effort: on a busy machine the control loop gets the CPU first.
    let nice = if name == LOGGER { LOGGER_NICE } else { 0 };
    // SAFETY: prctl and setpriority are async-signal-safe and touch only the calling (child)
    // process.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if nice != 0 {
                libc::setpriority(libc::PRIO_PROCESS, 0, nice);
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

/// Waits until the just-started logger reads the graph's event log (so it records every
/// start after it); `false` if it exited, or did not subscribe within 30 s, or a stop came.
pub fn wait_for_logger(logger: &mut Proc, events: &Events, node: &Node) -> bool {
    let deadline = Instant::now() + Duration::from_secs(30);
    while events.readers() == 0 {
        let exited = !matches!(logger.child.try_wait(), Ok(None));
        if exited || node.stopping() || Instant::now() > deadline {
            return false;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    true
}

/// Stops the processes in the reverse of their start order (the body first, so no new step
/// begins; the motor last, so its final stop command goes out): SIGTERM to one, wait for it,
/// then the next, all within `grace`; what is left then is killed. Returns each process's
/// exit status (`None` if it had to be killed), in stop order.
pub fn stop_all(procs: &mut [Proc], grace: Duration) -> Vec<(&'static str, Option<ExitStatus>)> {
    let deadline = Instant::now() + grace;
    let mut out = Vec::new();
    for p in procs.iter_mut().rev() {
        if let Ok(None) = p.child.try_wait() {
            // SAFETY: kill(2) on our own child's pid; at worst it is already gone (ESRCH).
            unsafe {
                libc::kill(p.child.id() as libc::pid_t, libc::SIGTERM);
            }
        }
        let status = loop {
            match p.child.try_wait() {
                Ok(Some(s)) => break Some(s),
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(2))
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

/// What to do about a process that exited.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Start it again after this wait.
    Restart(Duration),
    /// It ended as its policy allows: stop the graph, without failure.
    Done,
    /// Stop the graph and report this failure.
    GiveUp(String),
}

/// The restart policy of one process, with its recent restarts.
#[derive(Debug, Clone)]
pub struct Supervisor {
    spec: ProcessSpec,
    restarts: VecDeque<Instant>,
    /// Restarts so far, in all.
    pub total: u32,
}

impl Supervisor {
    /// A supervisor for a process with `spec`.
    pub fn new(spec: ProcessSpec) -> Self {
        Supervisor {
            spec,
            restarts: VecDeque::new(),
            total: 0,
        }
    }

    /// Decides about an exit at `now`; `success` is a zero exit status.
    pub fn on_exit(&mut self, success: bool, now: Instant) -> Verdict {
        let wanted = match self.spec.restart {
            Restart::Never => false,
            Restart::OnFailure => !success,
            Restart::Always => true,
        };
        if !wanted {
            return if success {
                Verdict::Done
            } else {
                Verdict::GiveUp("it failed and its restart policy does not restart it".into())
            };
        }
        let window = Duration::from_secs_f64(self.spec.window_s);
        while self
            .restarts
            .front()
            .is_some_and(|t| now.duration_since(*t) > window)
        {
            self.restarts.pop_front();
        }
        let n = self.restarts.len() as u32;
        if n >= self.spec.max_restarts {
            return Verdict::GiveUp(format!(
                "{n} restarts within {} s already (max_restarts)",
                self.spec.window_s
            ));
        }
        self.restarts.push_back(now);
        self.total += 1;
        let wait = self.spec.backoff_ms.saturating_mul(1 << n.min(16));
        Verdict::Restart(Duration::from_millis(wait.min(2000)))
    }
}

/// Watches the graph's progress: a graph whose processes all run but whose steps stopped (a
/// process stopped or hung, one waiting for readers that never came, a body that cannot move)
/// is reported once, and again when it moves on.
#[derive(Debug, Clone)]
pub struct StallWatch {
    after: Duration,
    last: Instant,
    warned: bool,
}

impl StallWatch {
    /// Reports a stall once no step has completed for `after`, counting from `now`.
    pub fn new(after: Duration, now: Instant) -> Self {
        StallWatch {
            after,
            last: now,
            warned: false,
        }
    }

    /// A step completed at `now`; if a stall had been reported, how long it lasted.
    pub fn progress(&mut self, now: Instant) -> Option<Duration> {
        let stalled = self.warned.then(|| now.duration_since(self.last));
        self.last = now;
        self.warned = false;
        stalled
    }

    /// Whether the stall is to be reported now (once per stall).
    pub fn check(&mut self, now: Instant) -> bool {
        let due = !self.warned && now.duration_since(self.last) >= self.after;
        self.warned |= due;
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stall_is_reported_once_and_its_end_with_its_length() {
        let t = Instant::now();
        let s = Duration::from_secs;
        let mut w = StallWatch::new(s(10), t);
        assert!(!w.check(t + s(9)));
        assert_eq!(w.progress(t + s(9)), None, "no stall: nothing to report");
        assert!(!w.check(t + s(18)));
        assert!(w.check(t + s(19)), "10 s without a step");
        assert!(!w.check(t + s(30)), "once per stall");
        assert_eq!(w.progress(t + s(31)), Some(s(22)));
        assert!(!w.check(t + s(40)));
        assert!(w.check(t + s(41)), "a new stall is reported again");
    }

    fn spec(restart: Restart) -> ProcessSpec {
        ProcessSpec {
            restart,
            max_restarts: 3,
            window_s: 10.0,
            backoff_ms: 100,
        }
    }

    #[test]
    fn on_failure_backs_off_and_gives_up_past_the_maximum() {
        let mut s = Supervisor::new(spec(Restart::OnFailure));
        let t = Instant::now();
        assert_eq!(
            s.on_exit(false, t),
            Verdict::Restart(Duration::from_millis(100))
        );
        assert_eq!(
            s.on_exit(false, t),
            Verdict::Restart(Duration::from_millis(200))
        );
        assert_eq!(
            s.on_exit(false, t),
            Verdict::Restart(Duration::from_millis(400))
        );
        assert!(matches!(s.on_exit(false, t), Verdict::GiveUp(_)));
        // Outside the window the count starts over.
        let later = t + Duration::from_secs(11);
        assert_eq!(
            s.on_exit(false, later),
            Verdict::Restart(Duration::from_millis(100))
        );
        assert_eq!(s.total, 4);
        // A clean exit is the end, not a failure.
        assert_eq!(s.on_exit(true, later), Verdict::Done);
    }

    #[test]
    fn never_and_always() {
        let t = Instant::now();
        let mut never = Supervisor::new(spec(Restart::Never));
        assert!(matches!(never.on_exit(false, t), Verdict::GiveUp(_)));
        assert_eq!(never.on_exit(true, t), Verdict::Done);
        let mut always = Supervisor::new(spec(Restart::Always));
        assert!(matches!(always.on_exit(true, t), Verdict::Restart(_)));
    }

    #[test]
    fn backoff_is_capped_at_2_s() {
        let mut s = Supervisor::new(ProcessSpec {
            max_restarts: 100,
            ..spec(Restart::OnFailure)
        });
        let t = Instant::now();
        let mut last = Duration::ZERO;
        for _ in 0..10 {
            if let Verdict::Restart(d) = s.on_exit(false, t) {
                last = d;
            }
        }
        assert_eq!(last, Duration::from_secs(2));
    }
}
