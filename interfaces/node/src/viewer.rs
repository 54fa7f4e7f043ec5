//! The Rerun viewer a logger spawned (`somnav run --spawn`): its process group, where it
//! listens, and whether it stays open after the run. The logger writes it into the state
//! folder; the launcher closes the viewer when the run ends (even after a `kill -9` of the
//! logger), and a restarted logger streams to it again instead of starting a second one.

use serde::{Deserialize, Serialize};
use somnav_interfaces::FileError;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A viewer started for a run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SpawnedViewer {
    /// Its process group (the `rerun` wrapper and the viewer it starts).
    pub pgid: u32,
    /// The gRPC URL it serves.
    pub url: String,
    /// Left open when the run ends (`[logger] keep_viewer`).
    pub keep: bool,
}

impl SpawnedViewer {
    /// Its record in the state folder `dir`.
    pub fn path(dir: &Path) -> PathBuf {
        dir.join("viewer.json")
    }

    /// Writes the record into `dir`.
    pub fn save(&self, dir: &Path) -> Result<(), FileError> {
        let text = serde_json::to_string(self).unwrap_or_default();
        somnav_metrics::atomic_write(&SpawnedViewer::path(dir), |f| {
            std::io::Write::write_all(f, text.as_bytes())
        })
    }

    /// The record in `dir`, if there is a readable one.
    pub fn load(dir: &Path) -> Option<SpawnedViewer> {
        let text = std::fs::read_to_string(SpawnedViewer::path(dir)).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Whether any process of its group still runs.
    pub fn alive(&self) -> bool {
        // SAFETY: kill(2) with signal 0 only checks; a wrong group is an error return.
        self.pgid > 1 && unsafe { libc::kill(-(self.pgid as i32), 0) } == 0
    }

    /// Ends the viewer's process group (TERM, then KILL after `grace`) and removes the record
    /// from `dir`; whether it is gone.
    pub fn close(&self, dir: &Path, grace: Duration) -> bool {
        let group = -(self.pgid as i32);
        if self.pgid > 1 {
            // SAFETY: as above; the group is the viewer's own (setpgid at its spawn).
            unsafe { libc::kill(group, libc::SIGTERM) };
            let deadline = Instant::now() + grace;
            while self.alive() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(20));
            }
            if self.alive() {
                // SAFETY: as above.
                unsafe { libc::kill(group, libc::SIGKILL) };
                // A killed viewer's teardown (its threads, its GPU memory) takes a while on a
                // loaded machine: the run ends once the group is gone, not 50 ms after.
                let deadline = Instant::now() + grace;
                while self.alive() && Instant::now() < deadline {
                    std::thread::sleep(Duration::from_millis(20));
                }
            }
        }
        let _ = std::fs::remove_file(SpawnedViewer::path(dir));
        !self.alive()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::process::CommandExt;

    #[test]
    fn a_viewer_group_is_closed_with_its_children_and_its_record_removed() {
        let dir = std::env::temp_dir().join(format!("somnav-viewer-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A stand-in for the `rerun` wrapper: a shell that starts a child of its own.
        let mut child = std::process::Command::new("sh")
            .args(["-c", "sleep 60 & sleep 60; wait"])
            .process_group(0)
            .spawn()
            .unwrap();
        let v = SpawnedViewer {
            pgid: child.id(),
            url: "rerun+http://127.0.0.1:1/proxy".into(),
            keep: false,
        };
        v.save(&dir).unwrap();
        assert_eq!(SpawnedViewer::load(&dir), Some(v.clone()));
        assert!(v.alive());
        // Reaped as it ends (the launcher's viewer is the logger's child, reaped by init).
        let reaper = std::thread::spawn(move || child.wait());
        assert!(v.close(&dir, Duration::from_secs(2)));
        let _ = reaper.join();
        assert!(!v.alive(), "the grandchild is gone too");
        assert_eq!(SpawnedViewer::load(&dir), None);
    }
}
