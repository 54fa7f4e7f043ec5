//! What one launcher owns while it runs: its graph name, its state folder, its recording and
//! its `--out` folder. Two launchers sharing any of them would merge graphs or interleave
//! files, so each is claimed by an exclusive `flock` on a lock file; the kernel drops it when
//! the launcher dies (even by `kill -9`), so a claim never outlives its owner.
//!
//! The graph-name locks share one folder among every user of the machine (their graphs share
//! iceoryx2's root, so a name is claimed once for all), and a folder given with `--out` may be
//! shared too: another user can plant things there. A lock is therefore never opened through
//! a symlink (`O_NOFOLLOW`: a planted link to a root-only file would have it overwritten), the
//! shared folder must be a real, sticky directory, and a lock held by another user's process,
//! or one naming a pid that is no `somnav` launcher, is reported as what it is rather than as
//! a launcher to stop.

use somnav_node::shared_dir;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::os::unix::ffi::OsStrExt;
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
    /// The lock's place is not safe to use: a symlink, or a shared folder another user
    /// could swap the lock in.
    Unsafe {
        /// The lock file or folder.
        path: PathBuf,
        /// What is wrong, and the fix.
        why: String,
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
        if std::fs::symlink_metadata(&dir).is_err() {
            std::fs::create_dir_all(&dir).map_err(io)?;
            // Every user's launchers share the names (as they share iceoryx2's root); sticky,
            // so no user can remove or replace another's lock.
            let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o1777));
        }
        shared_folder_is_safe(&dir)?;
        Claim::lock(
            &dir.join(format!("{graph}.lock")),
            &format!("graph '{graph}'"),
        )
    }

    /// Claims the file or folder `path` by a hidden lock file beside it (`.<name>.lock`).
    pub fn path(path: &Path, what: &str) -> Result<Claim, ClaimError> {
        // One thing, one lock, however it is reached: through a symlink, `..` or a relative
        // path, the lock is the one beside what it resolves to.
        let resolved = std::fs::canonicalize(path)
            .ok()
            .or_else(|| {
                let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
                let parent = std::fs::canonicalize(parent.unwrap_or(Path::new("."))).ok()?;
                Some(parent.join(path.file_name()?))
            })
            .unwrap_or_else(|| path.to_path_buf());
        let path = resolved.as_path();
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
                .mode(0o644)
                .custom_flags(libc::O_NOFOLLOW)
                .open(path)
                .map_err(|e| refused_open(path, what, e))?;
            let meta = file.metadata().map_err(io)?;
            if !meta.is_file() {
                return Err(ClaimError::Unsafe {
                    path: path.to_path_buf(),
                    why: "it is not a regular file (remove it)".into(),
                });
            }
            // SAFETY: flock on a descriptor this function owns.
            if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
                let e = std::io::Error::last_os_error();
                if e.raw_os_error() != Some(libc::EWOULDBLOCK) {
                    return Err(io(e));
                }
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                return Err(held(what, path, meta.uid(), holder.trim()));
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

/// Why a lock file could not be opened: a planted symlink (`O_NOFOLLOW` refuses it), another
/// user's lock file (theirs to write: held by their launcher, or left), or an I/O error.
fn refused_open(path: &Path, what: &str, e: std::io::Error) -> ClaimError {
    let unsafe_lock = |why: String| ClaimError::Unsafe {
        path: path.to_path_buf(),
        why,
    };
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => unsafe_lock(
            "it is a symlink, which a lock is never opened through (someone planted it: \
             remove it)"
                .into(),
        ),
        Ok(m) if m.uid() != shared_dir::my_uid() => unsafe_lock(format!(
            "{what} is claimed by user {}'s lock file: choose another name or path, or ask \
             that user",
            m.uid()
        )),
        _ => ClaimError::Io {
            path: path.to_path_buf(),
            error: e,
        },
    }
}

/// A shared lock folder is used only if it is a real directory (not a symlink) that no other
/// user can swap a lock in: owned by root or this user, and sticky wherever others may write.
fn shared_folder_is_safe(dir: &Path) -> Result<(), ClaimError> {
    let io = |error| ClaimError::Io {
        path: dir.to_path_buf(),
        error,
    };
    // Made by now: a folder that is missing was not made by us, and is refused as one.
    std::fs::symlink_metadata(dir).map_err(io)?;
    match shared_dir::refusal(dir).map_err(io)? {
        None => Ok(()),
        Some(why) => Err(ClaimError::Unsafe {
            path: dir.to_path_buf(),
            why: format!("{why} (remove it, or set TMPDIR to a folder of your own)"),
        }),
    }
}

/// The refusal of a lock that is held: the holder it names, unless that is no `somnav`
/// launcher of the lock file's owner (a lock planted by another user names any pid it likes).
fn held(what: &str, path: &Path, owner: u32, holder: &str) -> ClaimError {
    let pid = holder
        .strip_prefix("pid ")
        .and_then(|s| s.split(':').next())
        .and_then(|p| p.parse::<u32>().ok());
    let genuine = pid.is_some_and(|pid| {
        let uid = std::fs::metadata(format!("/proc/{pid}")).map(|m| m.uid());
        let exe = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
        let argv0 = exe.split(|&b| b == 0).next().unwrap_or_default();
        let argv0 = Path::new(std::ffi::OsStr::from_bytes(argv0));
        let ours = argv0
            .file_name()
            .is_some_and(|n| n.as_bytes().starts_with(b"somnav"));
        uid.is_ok_and(|u| u == owner) && ours
    });
    if genuine {
        ClaimError::Held {
            what: what.to_string(),
            holder: holder.to_string(),
        }
    } else {
        ClaimError::Unsafe {
            path: path.to_path_buf(),
            why: format!(
                "{what} is locked by a process of user {owner} that is no somnav launcher (the \
                 lock names {holder:?}): choose another name or path, or ask that user"
            ),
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
            ClaimError::Unsafe { path, why } => {
                write!(f, "refusing the lock {}: {why}", path.display())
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

    #[test]
    fn a_lock_is_never_opened_through_a_planted_symlink() {
        let d = scratch("symlink");
        let victim = d.join("root-only");
        std::fs::write(&victim, "precious\n").unwrap();
        std::os::unix::fs::symlink(&victim, d.join(".run.rrd.lock")).unwrap();
        let e = Claim::path(&d.join("run.rrd"), "the recording").unwrap_err();
        assert!(matches!(e, ClaimError::Unsafe { .. }), "{e}");
        let e = e.to_string();
        assert!(e.contains(".run.rrd.lock") && e.contains("symlink"), "{e}");
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious\n");
    }

    #[test]
    fn a_planted_lock_naming_another_pid_is_not_passed_off_as_a_launcher() {
        let d = scratch("planted");
        let lock = d.join(".run.rrd.lock");
        std::fs::write(&lock, "pid 1: somnav run config/sim.toml\n").unwrap();
        // Held by a process (this one) that is no launcher of pid 1.
        let f = File::open(&lock).unwrap();
        assert_eq!(
            unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) },
            0
        );
        let e = Claim::path(&d.join("run.rrd"), "the recording")
            .unwrap_err()
            .to_string();
        assert!(e.contains("no somnav launcher"), "{e}");
        assert!(!e.contains("kill -INT 1"), "{e}");
    }

    #[test]
    fn a_shared_lock_folder_must_be_a_sticky_directory() {
        let d = scratch("folders");
        let set = |mode| std::fs::set_permissions(&d, std::fs::Permissions::from_mode(mode));
        set(0o1777).unwrap();
        assert!(shared_folder_is_safe(&d).is_ok());
        set(0o755).unwrap();
        assert!(shared_folder_is_safe(&d).is_ok());
        set(0o777).unwrap();
        let e = shared_folder_is_safe(&d).unwrap_err().to_string();
        assert!(e.contains("not sticky"), "{e}");
        let link = d.with_extension("link");
        let _ = std::fs::remove_file(&link);
        std::os::unix::fs::symlink(&d, &link).unwrap();
        let e = shared_folder_is_safe(&link).unwrap_err().to_string();
        assert!(e.contains("not a directory"), "{e}");
        std::fs::remove_file(&link).unwrap();
    }

    #[test]
    fn a_path_reached_through_a_symlink_is_the_same_claim() {
        let d = scratch("through-a-link");
        std::fs::create_dir_all(d.join("out")).unwrap();
        std::os::unix::fs::symlink(d.join("out"), d.join("link")).unwrap();
        let first = Claim::path(&d.join("out"), "the --out folder").unwrap();
        let e = Claim::path(&d.join("link"), "the --out folder").unwrap_err();
        assert!(matches!(e, ClaimError::Held { .. }), "{e}");
        let e = Claim::path(&d.join("link/../out"), "the --out folder").unwrap_err();
        assert!(matches!(e, ClaimError::Held { .. }), "{e}");
        drop(first);
        // Not there yet: claimed beside where it will be.
        let a = Claim::path(&d.join("link/new.rrd"), "the recording").unwrap();
        assert!(Claim::path(&d.join("out/new.rrd"), "the recording").is_err());
        drop(a);
    }
}
