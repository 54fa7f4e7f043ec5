//! Processes a test starts, with bounded waits: a hang fails its test with what the process
//! printed instead of holding the whole test run, and nothing outlives the test.

use crate::signal;
use std::ffi::OsString;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The longest one run of an end-to-end test may take (each takes well under a minute here):
/// a graph that hangs fails its test with its stderr instead of holding the whole test run.
pub const RUN_LIMIT: Duration = Duration::from_secs(300);

/// A process a test started, its stderr read as it comes (a process that prints while
/// stalled would otherwise fill the pipe and block). Waits are bounded: a process that
/// outlives its limit is stopped and the test fails with what it printed, instead of hanging
/// the test run; one the test drops without waiting for is stopped too, so a test that fails
/// halfway leaves no graph running behind it.
pub struct Launched {
    child: std::process::Child,
    err: Arc<Mutex<String>>,
    reader: Option<std::thread::JoinHandle<()>>,
}

impl Launched {
    /// Starts `cmd` with its stderr piped to the collector.
    pub fn start(cmd: &mut Command) -> Launched {
        let mut child = cmd
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("start {cmd:?}: {e}"));
        let pipe = child.stderr.take().expect("stderr piped");
        let err = Arc::new(Mutex::new(String::new()));
        let e = err.clone();
        let reader = std::thread::spawn(move || {
            let mut pipe = BufReader::new(pipe);
            let mut chunk = Vec::new();
            while pipe.read_until(b'\n', &mut chunk).is_ok_and(|n| n > 0) {
                e.lock().unwrap().push_str(&String::from_utf8_lossy(&chunk));
                chunk.clear();
            }
        });
        Launched {
            child,
            err,
            reader: Some(reader),
        }
    }

    /// Its pid.
    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// What it printed on stderr so far (carriage returns as line ends).
    pub fn stderr_so_far(&self) -> String {
        self.err.lock().unwrap().replace('\r', "\n")
    }

    /// Waits at most `limit` more for it to end: its exit status and all of its stderr
    /// (carriage returns as line ends). Past the limit it is stopped (SIGTERM, then SIGKILL)
    /// and the test fails with its stderr.
    pub fn wait_within(mut self, limit: Duration) -> (std::process::ExitStatus, String) {
        let status = self.exited_within(limit);
        // The pipe closes once every process that inherited it has ended; a child of it
        // still holding stderr must not hold the test.
        let t0 = Instant::now();
        while self.reader.as_ref().is_some_and(|r| !r.is_finished())
            && t0.elapsed() < Duration::from_secs(10)
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        (status, self.stderr_so_far())
    }

    /// Waits at most `limit` more for the process itself to end (not for what it started
    /// and may still hold its stderr): its exit status. Past the limit it is stopped and
    /// the test fails with its stderr.
    pub fn exited_within(&mut self, limit: Duration) -> std::process::ExitStatus {
        let start = Instant::now();
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) => return status,
                Ok(None) if start.elapsed() < limit => {
                    std::thread::sleep(Duration::from_millis(10))
                }
                Ok(None) => {
                    self.stop();
                    panic!(
                        "pid {} still running after {limit:?}: stopped; its stderr:\n{}",
                        self.id(),
                        self.stderr_so_far()
                    );
                }
                Err(e) => panic!("wait for pid {}: {e}", self.id()),
            }
        }
    }

    /// SIGTERM (a launcher's clean stop), then SIGKILL after 5 s; reaps it.
    fn stop(&mut self) {
        signal(self.id() as i32, libc::SIGTERM);
        let t0 = Instant::now();
        while matches!(self.child.try_wait(), Ok(None)) {
            if t0.elapsed() > Duration::from_secs(5) {
                let _ = self.child.kill();
                let _ = self.child.wait();
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Launched {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            self.stop();
        }
    }
}

/// Waits at most `limit` for every named process of `runs` to end, and asserts each
/// succeeded: their stderrs, in order. Once one has failed the others get 30 s more; whatever
/// still runs at the end is stopped, and the test fails with every stderr (a host that ended
/// early is usually why its peer waits).
pub fn finish_all(runs: Vec<(&str, Launched)>, limit: Duration) -> Vec<String> {
    let start = Instant::now();
    let mut deadline = limit;
    let mut runs: Vec<_> = runs.into_iter().map(|(n, l)| (n, l, None)).collect();
    while runs.iter().any(|(_, _, s)| s.is_none()) && start.elapsed() < deadline {
        for (_, l, s) in runs.iter_mut().filter(|(_, _, s)| s.is_none()) {
            *s = l.child.try_wait().ok().flatten();
            if s.is_some_and(|s| !s.success()) {
                deadline = deadline.min(start.elapsed() + Duration::from_secs(30));
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut report = String::new();
    let mut ok = true;
    let mut errs = Vec::new();
    for (name, mut l, status) in runs {
        let status = match status {
            Some(s) => format!("{s}"),
            None => {
                l.stop();
                format!("still running after {:?}: stopped", start.elapsed())
            }
        };
        let (st, err) = l.wait_within(Duration::from_secs(10));
        ok &= st.success() && !status.contains("stopped");
        report.push_str(&format!("--- {name}: {status}\n{err}\n"));
        errs.push(err);
    }
    assert!(ok, "not every process succeeded:\n{report}");
    errs
}

/// `somnav run cfg` as `graph`, its metrics and state in `dir`, with `args` (steps, seed,
/// recordings, pauses): the launcher, running.
pub fn launch(cfg: &Path, graph: &str, dir: &Path, args: &[OsString]) -> Launched {
    let mut c = crate::somnav();
    c.arg("run")
        .arg(cfg)
        .args(["--graph", graph])
        .arg("--out")
        .arg(dir);
    c.arg("--state-dir").arg(dir.join("state")).args(args);
    Launched::start(&mut c)
}
