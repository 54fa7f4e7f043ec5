//! Waiting on a running graph: the figures of `somnav status`, a bounded poll, and the pause
//! that holds a graph at a known step while a test acts on it.

use crate::somnav;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The number after `key` in `somnav status --graph graph` (0 before the graph answers).
pub fn status_number(graph: &str, key: &str) -> u64 {
    status_numbers(graph, &[key])[0]
}

/// The number after each of `keys` in one `somnav status --graph graph` (each status
/// listens 1.2 s; 0 before the graph answers).
pub fn status_numbers(graph: &str, keys: &[&str]) -> Vec<u64> {
    let out = somnav()
        .args(["status", "--graph", graph])
        .output()
        .expect("run somnav status");
    let text = String::from_utf8_lossy(&out.stdout);
    keys.iter()
        .map(|key| {
            text.split(key)
                .nth(1)
                .and_then(|r| r.split_whitespace().next())
                .and_then(|n| n.parse().ok())
                .unwrap_or(0)
        })
        .collect()
}

/// Polls `ready` every `every` until it holds; panics with `what` after `limit`.
pub fn wait_until(what: &str, limit: Duration, every: Duration, mut ready: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !ready() {
        assert!(t0.elapsed() < limit, "{what} (waited {limit:?})");
        std::thread::sleep(every);
    }
}

/// Polls `somnav status` until `graph` is at step `n` or more (at most 120 s).
pub fn wait_for_step(graph: &str, n: u64) {
    wait_until(
        &format!("graph {graph} never reached step {n}"),
        Duration::from_secs(120),
        Duration::from_millis(50),
        || status_number(graph, "  step ") >= n,
    );
}

/// A lockstep run held at a known step (`somnav run --pause-at STEP --pause-until FILE`): a
/// test that acts on a running graph acts while it stands there, so no machine's speed
/// decides whether the run is still going when the action comes.
pub struct Pause {
    /// The step the graph stands at.
    pub at: u64,
    file: PathBuf,
}

impl Pause {
    /// A pause at step `at`, released by a file in `dir`.
    pub fn new(dir: &Path, at: u64) -> Pause {
        let file = dir.join(format!("release-{at}"));
        let _ = std::fs::remove_file(&file);
        Pause { at, file }
    }

    /// The launcher's arguments for it.
    pub fn args(&self) -> Vec<std::ffi::OsString> {
        vec![
            "--pause-at".into(),
            self.at.to_string().into(),
            "--pause-until".into(),
            self.file.clone().into(),
        ]
    }

    /// Waits until the graph `graph` stands at the pause.
    pub fn reached(&self, graph: &str) {
        wait_for_step(graph, self.at);
    }

    /// Lets the graph go on.
    pub fn release(&self) {
        std::fs::write(&self.file, "").expect("write the pause's file");
    }
}
