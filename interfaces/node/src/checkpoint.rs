//! Learned state on disk: a versioned JSON envelope written atomically (write a temporary
//! file, fsync, rename, fsync the folder), so a crash leaves the last checkpoint or the new
//! one, never half of either.

use crate::port::Events;
use serde::Serialize;
use serde::de::DeserializeOwned;
use somnav_interfaces::FileError;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Set by SIGUSR1: a checkpoint is asked now (the launcher passes on `somnav top`'s `c`).
static ASKED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

extern "C" fn on_ask(_: libc::c_int) {
    ASKED.store(true, std::sync::atomic::Ordering::SeqCst);
}

/// Takes SIGUSR1 as an ask for a checkpoint now ([`asked_now`]). A process that checkpoints
/// listens; the launcher signals only a process that catches the signal (its
/// `/proc/<pid>/status` says so), so one that does not is never killed by it.
pub fn listen_for_asks() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe {
            libc::signal(libc::SIGUSR1, on_ask as *const () as libc::sighandler_t);
        }
    });
}

/// Whether a checkpoint was asked since the last look.
pub fn asked_now() -> bool {
    ASKED.swap(false, std::sync::atomic::Ordering::SeqCst)
}

/// Bump when the state a checkpoint holds changes shape.
pub const FORMAT_VERSION: u32 = 2;

#[derive(Serialize, serde::Deserialize)]
struct Envelope<T> {
    format: String,
    version: u32,
    kind: String,
    /// The step the state is at (the last step learnt).
    step: u64,
    state: T,
}

/// The checkpoint file of component `kind` in `dir`.
pub fn path(dir: &Path, kind: &str) -> PathBuf {
    dir.join(format!("{kind}.json"))
}

/// The run's plan in its state folder (`somnav run` writes it, `somnav graph --json` prints
/// it): beside the checkpoints, and none of them.
pub const PLAN_FILE: &str = "plan.json";

/// Whether the file named `name` in a state folder is a checkpoint (a `.json` file other
/// than the plan).
pub fn is_checkpoint(name: &std::ffi::OsStr) -> bool {
    let p = Path::new(name);
    p.extension().is_some_and(|x| x == "json") && name != PLAN_FILE
}

fn io_err(path: &Path, what: &str, e: std::io::Error) -> FileError {
    FileError {
        path: path.to_path_buf(),
        line: None,
        message: format!("cannot {what} the checkpoint ({e}); check the state folder is writable"),
    }
}

/// Saves `state` of component `kind` at `step` into `dir`, atomically.
pub fn save<T: Serialize>(dir: &Path, kind: &str, step: u64, state: &T) -> Result<(), FileError> {
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, "create the folder of", e))?;
    let target = path(dir, kind);
    let env = Envelope {
        format: "somnav-checkpoint".into(),
        version: FORMAT_VERSION,
        kind: kind.into(),
        step,
        state,
    };
    let bytes = serde_json::to_vec(&env).map_err(|e| FileError {
        path: target.clone(),
        line: None,
        message: format!("cannot encode the checkpoint: {e}"),
    })?;
    somnav_metrics::atomic_write(&target, |f| f.write_all(&bytes))
}

/// Loads the checkpoint of `kind` from `dir`: `Ok(None)` if there is none, an error naming
/// the file and the fix if it is unreadable, of another version or another component.
pub fn load<T: DeserializeOwned>(dir: &Path, kind: &str) -> Result<Option<(u64, T)>, FileError> {
    let p = path(dir, kind);
    let bytes = match std::fs::read(&p) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(io_err(&p, "read", e)),
    };
    let bad = |message: String| FileError {
        path: p.clone(),
        line: None,
        message,
    };
    let env: Envelope<T> = serde_json::from_slice(&bytes).map_err(|e| {
        bad(format!(
            "the checkpoint is damaged or of another layout ({e}); delete it to start learning afresh"
        ))
    })?;
    if env.format != "somnav-checkpoint" || env.kind != kind {
        return Err(bad(format!(
            "not a {kind} checkpoint (format '{}', kind '{}')",
            env.format, env.kind
        )));
    }
    if env.version != FORMAT_VERSION {
        return Err(bad(format!(
            "checkpoint version {} but this build reads version {FORMAT_VERSION}; delete it or use the build that wrote it",
            env.version
        )));
    }
    Ok(Some((env.step, env.state)))
}

/// One process's checkpointing: where, how often, and where it reports. Each save is an event
/// of the graph's log; a failure is reported once (learning goes on without checkpoints rather
/// than stopping the robot).
pub struct Checkpointer {
    dir: Option<PathBuf>,
    kind: String,
    every: u64,
    events: Option<Events>,
    failed: bool,
    /// The step of the last checkpoint written (or resumed from) by this process.
    last_good: Option<u64>,
    /// Whether the state changed since the last checkpoint (a step learnt, a live change).
    dirty: bool,
}

impl Checkpointer {
    /// Checkpoints of component `kind` into `dir` (none: checkpointing off) every `every` steps,
    /// reported to `events`.
    pub fn new(dir: Option<PathBuf>, kind: &str, every: u64, events: Option<Events>) -> Self {
        Checkpointer {
            dir,
            kind: kind.to_string(),
            every,
            events,
            failed: false,
            last_good: None,
            dirty: false,
        }
    }

    /// Why the learning of `step` is lost if the last save failed: what failed and where the
    /// last good checkpoint is (a run whose learning could not be saved must say so, not exit
    /// as if it had been).
    pub fn unsaved(&self, step: u64, error: &FileError) -> String {
        let kept = match self.last_good {
            Some(g) => format!(
                "the last good checkpoint, of step {g}, is {}",
                self.file().display()
            ),
            None => format!(
                "no checkpoint of this run was written to {}",
                self.file().display()
            ),
        };
        format!("the learning up to step {step} is not saved ({error}); {kept}")
    }

    /// The saved state to resume from, if asked to and there is one.
    pub fn resume<T: DeserializeOwned>(
        &mut self,
        resume: bool,
    ) -> Result<Option<(u64, T)>, FileError> {
        let found = match (&self.dir, resume) {
            (Some(d), true) => load(d, &self.kind)?,
            _ => None,
        };
        if let Some((step, _)) = &found {
            self.last_good.get_or_insert(*step);
        }
        if let (Some((step, _)), Some(ev)) = (&found, &self.events) {
            ev.info(
                *step,
                &format!(
                    "resumed from the checkpoint of step {step} ({})",
                    self.file().display()
                ),
            );
        }
        Ok(found)
    }

    /// The checkpoint file (for error messages).
    pub fn file(&self) -> PathBuf {
        path(self.dir.as_deref().unwrap_or(Path::new(".")), &self.kind)
    }

    /// Saves `state` of step `step` now; `Ok(false)` if checkpointing is off.
    pub fn save<T: Serialize>(&mut self, step: u64, state: &T) -> Result<bool, FileError> {
        let Some(dir) = &self.dir else {
            return Ok(false);
        };
        let result = save(dir, &self.kind, step, state);
        if result.is_ok() {
            self.last_good = Some(step);
        }
        match (&result, &self.events) {
            (Ok(()), Some(ev)) => ev.info(step, &format!("checkpoint of step {step} written")),
            (Err(e), ev) if !self.failed => {
                self.failed = true;
                let text = format!("checkpoint not written, learning goes on: {e}");
                match ev {
                    Some(ev) => ev.error(step, &text),
                    None => eprintln!("somnav: {text}"),
                }
            }
            _ => {}
        }
        result.map(|()| true)
    }

    /// After step `step`, which `changed` the state or not: saves if it is a checkpoint step
    /// and the state changed since the last checkpoint (a map frozen at step 200 still has
    /// steps 1-199 saved at step 500); `state` is only built then. `Ok(true)` if it wrote.
    pub fn save_due<T: Serialize>(
        &mut self,
        step: u64,
        changed: bool,
        state: impl FnOnce() -> T,
    ) -> Result<bool, FileError> {
        self.dirty |= changed;
        if self.dirty && self.every > 0 && step.is_multiple_of(self.every) {
            let saved = self.save(step, &state());
            if saved.is_ok() {
                self.dirty = false;
            }
            saved
        } else {
            Ok(false)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("somnav-ckpt-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_lost_learning_says_where_the_last_good_checkpoint_is() {
        let d = dir("unsaved");
        std::fs::create_dir_all(&d).unwrap();
        let mut c = Checkpointer::new(Some(d.clone()), "q", 500, None);
        let e = FileError {
            path: d.join(".q.json.tmp"),
            line: None,
            message: "cannot write (No space left on device)".into(),
        };
        let file = d.join("q.json").display().to_string();
        assert_eq!(
            c.unsaved(700, &e),
            format!(
                "the learning up to step 700 is not saved ({e}); no checkpoint of this run was \
                 written to {file}"
            )
        );
        c.save(500, &1u32).unwrap();
        assert!(
            c.unsaved(700, &e)
                .ends_with(&format!("the last good checkpoint, of step 500, is {file}"))
        );
    }

    #[test]
    fn round_trip_keeps_floats_exactly() {
        let d = dir("rt");
        let state = vec![[0.1f32, 1.0 / 3.0, 7e-9], [f32::MIN_POSITIVE, 0.0, -2.5]];
        save(&d, "q", 42, &state).unwrap();
        let (step, back): (u64, Vec<[f32; 3]>) = load(&d, "q").unwrap().unwrap();
        assert_eq!(step, 42);
        assert_eq!(back, state);
        assert!(!d.join(".q.json.tmp").exists());
        assert!(load::<Vec<[f32; 3]>>(&d, "other").unwrap().is_none());
    }

    #[test]
    fn checkpointer_saves_on_due_steps_and_resumes() {
        let d = dir("cp");
        let mut c = Checkpointer::new(Some(d.clone()), "m", 10, None);
        assert!(!c.save_due(5, true, || 5u32).unwrap());
        assert!(load::<u32>(&d, "m").unwrap().is_none());
        assert!(c.save_due(10, true, || 10u32).unwrap());
        // Nothing changed since: step 20 is not written again.
        assert!(!c.save_due(20, false, || 20u32).unwrap());
        // Changed at 25 (learnt, or a live change), unchanged at 30: 30 is written.
        assert!(!c.save_due(25, true, || 25u32).unwrap());
        assert!(c.save_due(30, false, || 30u32).unwrap());
        assert_eq!(c.resume::<u32>(true).unwrap(), Some((30, 30)));
        assert_eq!(c.resume::<u32>(false).unwrap(), None);
        let mut off = Checkpointer::new(None, "m", 10, None);
        assert!(!off.save(20, &20u32).unwrap());
        assert_eq!(off.resume::<u32>(true).unwrap(), None);
    }

    #[test]
    fn damaged_wrong_kind_and_wrong_version_are_named() {
        let d = dir("bad");
        save(&d, "q", 1, &5u32).unwrap();
        std::fs::copy(path(&d, "q"), path(&d, "m")).unwrap();
        let e = load::<u32>(&d, "m").unwrap_err();
        assert!(e.message.contains("not a m checkpoint"), "{e}");
        let text = std::fs::read_to_string(path(&d, "q")).unwrap();
        std::fs::write(
            path(&d, "q"),
            text.replace(&format!("\"version\":{FORMAT_VERSION}"), "\"version\":99"),
        )
        .unwrap();
        assert!(
            load::<u32>(&d, "q")
                .unwrap_err()
                .message
                .contains("version 99")
        );
        std::fs::write(path(&d, "q"), "{ garbage").unwrap();
        let e = load::<u32>(&d, "q").unwrap_err();
        assert!(e.message.contains("delete it"), "{e}");
        assert!(
            e.to_string()
                .starts_with(&path(&d, "q").display().to_string())
        );
    }
}
