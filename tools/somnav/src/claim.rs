//! What one launcher owns while it runs: its graph name, its state folder, its recording and
//! its `--out` folder. Two launchers sharing any of them would merge graphs or interleave
//! files, so each is claimed by an exclusive `flock` on a lock file; the kernel drops it when
//! the launcher dies (even by `kill -9`), so a claim never outlives its owner.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// One thing claimed; released (and its lock file removed) when dropped.
#[derive(Debug)]
pub struct Claim {
    file: File,
    path: PathBuf,
}

/// Why a claim could not be had.
#[derive(Debug)]
pub enum ClaimError {
    /// Another launcher holds it.
    Held {
        /// What was claimed ("graph 'x'", "the recording run.rrd").
        what: String,
        /// Who holds it, as the holder wrote it (pid and command).
        holder: String,
    },
    /// The lock file cannot be made.
    Io {
        /// Its path.
        path: PathBuf,
        /// What failed.
        error: std::io::Error,
    },
}

/// The folder the graph-name locks live in: shared by every launcher of this machine.
pub fn graph_lock_dir() -> PathBuf {
    std::env::temp_dir().join("somnav-graphs")
}

impl Claim {
    /// Claims the graph name `graph` (in [`graph_lock_dir`]).
    pub fn graph(graph: &str) -> Result<Claim, ClaimError> {
        let dir = graph_lock_dir();
        let io = |error| ClaimError::Io {
            path: dir.clone(),
            error,
        };
        if !dir.is_dir() {
            std::fs::create_dir_all(&dir).map_err(io)?;
            // Every user's launchers share the names (as they share iceoryx2's root).
            let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o1777));
        }
        Claim::lock(
            &dir.join(format!("{graph}.lock")),
            &format!("graph '{graph}'"),
        )
    }

    /// Claims the file or folder `path` by a hidden lock file beside it (`.<name>.lock`).
    pub fn path(path: &Path, what: &str) -> Result<Claim, ClaimError> {
        let name = path
            .file_name()
            .map_or("somnav".into(), |n| n.to_string_lossy().into_owned());
        let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
        let lock = parent
            .unwrap_or(Path::new("."))
            .join(format!(".{name}.lock"));
        Claim::lock(&lock, &format!("{what} {}", path.display()))
    }

    /// Takes the lock on `path`, or says who has it. The inode check closes the race with a
    /// holder that removes the file as it releases it.
    fn lock(path: &Path, what: &str) -> Result<Claim, ClaimError> {
        let io = |error| ClaimError::Io {
            path: path.to_path_buf(),
            error,
        };
        loop {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .mode(0o666)
                .open(path)
                .map_err(io)?;
            // SAFETY: flock on a descriptor this function owns.
            if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
                let e = std::io::Error::last_os_error();
                if e.raw_os_error() != Some(libc::EWOULDBLOCK) {
                    return Err(io(e));
                }
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                return Err(ClaimError::Held {
                    what: what.to_string(),
                    holder: holder.trim().to_string(),
                });
            }
            let same = match (file.metadata(), std::fs::metadata(path)) {
                (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
                _ => false,
            };
            if !same {
                continue;
            }
            file.set_len(0).map_err(io)?;
            file.rewind().map_err(io)?;
            let cmd: Vec<String> = std::env::args().collect();
            writeln!(file, "pid {}: {}", std::process::id(), cmd.join(" ")).map_err(io)?;
            return Ok(Claim {
                file,
                path: path.to_path_buf(),
            });
        }
    }
}

impl Drop for Claim {
    fn drop(&mut self) {
        // Removed while still locked: a launcher that opened it meanwhile sees another inode.
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.flush();
    }
}

impl std::fmt::Display for ClaimError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ClaimError::Held { what, holder } => {
                let pid = holder
                    .strip_prefix("pid ")
                    .and_then(|s| s.split(':').next())
                    .unwrap_or("?");
                write!(
                    f,
                    "{what} belongs to a running launcher ({holder}); stop it first \
                     (`kill -INT {pid}`, or Ctrl-C in its terminal), or choose another \
                     (--graph, --record, --out, --state-dir)"
                )
            }
            ClaimError::Io { path, error } => {
                write!(f, "cannot make the lock file {}: {error}", path.display())
            }
        }
    }
}

impl std::error::Error for ClaimError {}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("somnav-claim-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_second_claim_is_refused_with_the_holder_and_freed_by_a_drop() {
        let d = scratch("twice");
        let rrd = d.join("run.rrd");
        let first = Claim::path(&rrd, "the recording").unwrap();
        assert!(d.join(".run.rrd.lock").exists());
        let e = Claim::path(&rrd, "the recording").unwrap_err().to_string();
        assert!(e.contains("the recording"), "{e}");
        assert!(e.contains(&format!("pid {}", std::process::id())), "{e}");
        assert!(
            e.contains(&format!("kill -INT {}", std::process::id())),
            "{e}"
        );
        drop(first);
        assert!(!d.join(".run.rrd.lock").exists(), "removed at release");
        let again = Claim::path(&rrd, "the recording");
        assert!(again.is_ok());
    }

    #[test]
    fn a_graph_name_is_claimed_once() {
        let name = format!("claim-test-{}", std::process::id());
        let a = Claim::graph(&name).unwrap();
        let e = Claim::graph(&name).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("graph '{name}' belongs to a running launcher")),
            "{e}"
        );
        drop(a);
        assert!(Claim::graph(&name).is_ok());
    }
}
