//! How a process stops: the stop flag that SIGINT / SIGTERM / SIGHUP set (every loop finishes
//! its step and returns), and the deadline of a process whose launcher is gone.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The environment variable that sets [`close_grace`], in whole seconds (1..=3600): a robot
/// board whose SD card takes minutes to close a long recording needs more than the default.
pub const CLOSE_GRACE_ENV: &str = "SOMNAV_CLOSE_GRACE_S";

/// The default of [`close_grace`]: seconds for a recording of a million steps.
pub const DEFAULT_CLOSE_GRACE: Duration = Duration::from_secs(120);

/// How long the logger has to close its recording at a stop, and how long a process whose
/// launcher is gone has, after the stop its death sent (PR_SET_PDEATHSIG), to finish: one
/// figure, so the two agree. Past it an orphan exits whatever it is blocked in (a write to a
/// full disk or a full pipe, a flush that never returns), so no process outlives its
/// launcher. A process of the graph has it from its node ([`super::set_site`]); the
/// launcher from `$SOMNAV_CLOSE_GRACE_S`, else [`DEFAULT_CLOSE_GRACE`]; a value that is not
/// whole seconds in 1..=3600 is refused, with the fix.
pub fn close_grace() -> Result<Duration, String> {
    if let Some(c) = super::site() {
        return Ok(c.close_grace);
    }
    parse_close_grace(std::env::var(CLOSE_GRACE_ENV).ok().as_deref())
}

/// [`close_grace`] of the variable's value (`None`: unset).
pub fn parse_close_grace(value: Option<&str>) -> Result<Duration, String> {
    let Some(v) = value else {
        return Ok(DEFAULT_CLOSE_GRACE);
    };
    match v.trim().parse::<u64>() {
        Ok(s @ 1..=3600) => Ok(Duration::from_secs(s)),
        _ => Err(format!(
            "${CLOSE_GRACE_ENV} = {v:?}: not whole seconds in 1..=3600 (how long the logger \
             has to close its recording); unset it for the default {} s",
            DEFAULT_CLOSE_GRACE.as_secs()
        )),
    }
}

/// The exit code of a process that did not stop in time by itself (128 + SIGKILL's number,
/// as if the launcher had killed it).
pub const EXIT_FORCED: i32 = 137;

/// Set by SIGINT / SIGTERM / SIGHUP: every loop finishes its step and returns. In a process
/// whose launcher is gone the stop also starts [`close_grace`].
pub(super) fn stop_flag() -> &'static Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        let parent = launcher();
        // The launcher refused a bad value before starting anything.
        let grace = close_grace().unwrap_or(DEFAULT_CLOSE_GRACE);
        // A second handler cannot be installed; the flag still works for the first.
        let orphan_deadline = std::sync::Once::new();
        let _ = ctrlc::set_handler(move || {
            f.store(true, Ordering::SeqCst);
            if launcher_gone(parent) {
                orphan_deadline.call_once(|| {
                    std::thread::spawn(move || orphan_deadline_passes(grace));
                });
            }
        });
        flag
    })
}

/// Whether this process was asked to stop (a signal, or [`request_stop`]): what every
/// [`Node::stopping`] of it says.
pub fn stop_requested() -> bool {
    stop_flag().load(Ordering::SeqCst)
}

/// Asks every loop of this process to finish, as Ctrl-C does: for a thread that is not a
/// node's (the launcher's watch of another host's part, of its stdin).
pub fn request_stop() {
    stop_flag().store(true, Ordering::SeqCst);
}

/// The pid of the process that started this one (its launcher), as it was at the start.
pub(super) fn launcher() -> i32 {
    static PARENT: std::sync::OnceLock<i32> = std::sync::OnceLock::new();
    // SAFETY: getppid has no preconditions and cannot fail.
    *PARENT.get_or_init(|| unsafe { libc::getppid() })
}

/// Whether the launcher `parent` died (this process was handed to another parent).
pub(super) fn launcher_gone(parent: i32) -> bool {
    // SAFETY: as in `launcher`.
    unsafe { libc::getppid() != parent }
}

/// Ends the process `grace` after its launcher's death: says why if its stderr takes it
/// (the full pipe it may be blocked on would block the message too), then `_exit`s, which
/// flushes nothing that could block.
fn orphan_deadline_passes(grace: Duration) {
    std::thread::sleep(grace);
    std::thread::spawn(move || {
        eprintln!(
            "somnav: the launcher is gone and this process did not stop within {} s of its \
             stop; it exits now",
            grace.as_secs()
        );
    });
    std::thread::sleep(Duration::from_millis(200));
    // SAFETY: _exit ends the process at once; nothing of ours runs after it.
    unsafe { libc::_exit(EXIT_FORCED) }
}
