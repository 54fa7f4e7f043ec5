//! The timers a body keeps, on an injected clock: realtime pacing (a step takes one period,
//! however fast the decision came) and the re-send of a frame nobody answered (a restarted
//! peer lost it).

use crate::config::Mode;
use std::time::{Duration, Instant};

/// With no command for this long, a body sends the frame of its current step again.
pub const RESEND_AFTER: Duration = Duration::from_millis(250);

/// Realtime pacing: the next step starts no earlier than one period after the last, and a
/// late step makes up at most one period. Lockstep: no waiting at all.
#[derive(Debug, Clone)]
pub struct Pacer {
    period: Option<Duration>,
    /// When the current step started.
    started: Option<Instant>,
}

impl Pacer {
    /// The mode it paces in: lockstep has no period.
    pub fn mode(&self) -> Mode {
        if self.period.is_some() {
            Mode::Realtime
        } else {
            Mode::Lockstep
        }
    }

    /// A pacer for `mode`: `rate_hz` steps per second in realtime, none in lockstep.
    pub fn new(mode: Mode, rate_hz: f64) -> Result<Pacer, String> {
        // A node's rate is checked as the config's is (a node written by hand may hold any).
        let rate_hz = somnav_interfaces::limits::rate_hz(rate_hz)?;
        Ok(Pacer {
            period: (mode == Mode::Realtime).then(|| Duration::from_secs_f64(1.0 / rate_hz)),
            started: None,
        })
    }

    /// Paces at `rate_hz` from the next step on (`rate_hz` changed live); nothing in
    /// lockstep, which nothing paces.
    pub fn set_rate(&mut self, rate_hz: f64) {
        if self.period.is_some() {
            self.period = Some(Duration::from_secs_f64(1.0 / rate_hz));
        }
    }

    /// The current step started at `now` (its frame went out).
    pub fn begin(&mut self, now: Instant) {
        self.started = Some(now);
    }

    /// How long to wait at `now` before the next step starts; the step is taken to start
    /// at `now` + that wait.
    pub fn delay(&mut self, now: Instant) -> Duration {
        let Some(p) = self.period else {
            return Duration::ZERO;
        };
        let next = *self.started.get_or_insert(now) + p;
        let wait = next.saturating_duration_since(now);
        let begins = now + wait;
        // A late step counts as started one period before it began: it makes up at most
        // one period, and a long delay slips the schedule rather than bursting to catch up.
        self.started = Some(next.max(begins.checked_sub(p).unwrap_or(begins)));
        wait
    }
}

/// A body's pause (`somnav run --pause-at STEP --pause-until FILE`): once step `at` is
/// complete (its command executed), the next command waits until the file exists. A lockstep graph runs tens of thousands
/// of steps a second, so a script that acts on it at a known step needs it held there; the
/// file, not a message, releases it, so a body restarted during the pause holds again and
/// one started after it does not.
#[derive(Debug, Clone, PartialEq)]
pub struct Pause {
    at: u64,
    until: std::path::PathBuf,
    released: bool,
}

/// How often a paused body looks for the file that releases it.
pub const PAUSE_POLL: Duration = Duration::from_millis(5);

impl Pause {
    /// Holds at step `at` until `until` exists.
    pub fn new(at: u64, until: std::path::PathBuf) -> Pause {
        Pause {
            at,
            until,
            released: false,
        }
    }

    /// The pauses `given` (each a step and the file that releases it), in step order.
    pub fn list(given: &[(u64, std::path::PathBuf)]) -> Vec<Pause> {
        let mut p: Vec<Pause> = given
            .iter()
            .map(|(at, f)| Pause::new(*at, f.clone()))
            .collect();
        p.sort_by_key(Pause::at);
        p
    }

    /// The last step it lets complete.
    pub fn at(&self) -> u64 {
        self.at
    }

    /// The file that releases it.
    pub fn until(&self) -> &std::path::Path {
        &self.until
    }

    /// Whether the command of step `step` must wait; once the file is seen the pause is over
    /// for good (its file is not looked for again).
    pub fn holds(&mut self, step: u64) -> bool {
        if self.released || step <= self.at {
            return false;
        }
        self.released = self.until.exists();
        !self.released
    }
}

/// The message of the current step and when it last went out.
#[derive(Debug, Clone, Copy)]
pub struct Shown<T> {
    /// The message.
    pub msg: T,
    at: Instant,
    answered: bool,
}

impl<T: Copy> Shown<T> {
    /// `msg` went out at `now`.
    pub fn new(msg: T, now: Instant) -> Self {
        Shown {
            msg,
            at: now,
            answered: false,
        }
    }

    /// Its answer came though nothing follows it (the run's last frame, whose decision is past
    /// the run): it is not sent again.
    pub fn answer(&mut self) {
        self.answered = true;
    }

    /// Whether nothing answered it for [`RESEND_AFTER`].
    pub fn stale(&self, now: Instant) -> bool {
        !self.answered && now.saturating_duration_since(self.at) >= RESEND_AFTER
    }

    /// The message to send again, if it is stale (it then counts as sent at `now`).
    pub fn resend(&mut self, now: Instant) -> Option<T> {
        if !self.stale(now) {
            return None;
        }
        self.at = now;
        Some(self.msg)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    #[test]
    fn a_pause_holds_the_steps_after_its_own_until_its_file_exists_and_then_never_again() {
        let dir = std::env::temp_dir().join(format!("somnav-pause-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("go");
        let _ = std::fs::remove_file(&file);
        let mut p = Pause::new(10, file.clone());
        assert!(!p.holds(9) && !p.holds(10), "up to its step");
        assert!(p.holds(11) && p.holds(12), "after it");
        std::fs::write(&file, "").unwrap();
        assert!(!p.holds(11));
        // Released for good: the file taken away again holds nothing.
        std::fs::remove_file(&file).unwrap();
        assert!(!p.holds(12));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn realtime_steps_take_one_period_and_a_late_one_makes_up_one() {
        let t0 = Instant::now();
        let mut p = Pacer::new(Mode::Realtime, 20.0).unwrap();
        p.begin(t0);
        // The decision came after 10 ms: wait the other 40.
        assert_eq!(p.delay(t0 + ms(10)), ms(40));
        // Step 2 began at 50; its decision at 60 waits until 100.
        assert_eq!(p.delay(t0 + ms(60)), ms(40));
        // Step 3 began at 100; a decision at 170 is 20 ms late: no wait, and the next step is
        // due one period after 150 (it makes up the 20 ms, no more).
        assert_eq!(p.delay(t0 + ms(170)), Duration::ZERO);
        assert_eq!(p.delay(t0 + ms(180)), ms(20));
        // 500 ms late: one period is made up (the next step follows at once), then the
        // schedule has slipped: no burst of ten steps to catch up.
        assert_eq!(p.delay(t0 + ms(700)), Duration::ZERO);
        assert_eq!(p.delay(t0 + ms(700)), Duration::ZERO);
        assert_eq!(p.delay(t0 + ms(700)), ms(50));
    }

    #[test]
    fn lockstep_never_waits() {
        let t0 = Instant::now();
        let mut p = Pacer::new(Mode::Lockstep, 20.0).unwrap();
        p.begin(t0);
        assert_eq!(p.delay(t0), Duration::ZERO);
        assert_eq!(p.delay(t0 + ms(1)), Duration::ZERO);
    }

    #[test]
    fn a_frame_is_sent_again_once_per_silence_of_250_ms() {
        let t0 = Instant::now();
        let mut s = Shown::new(7u64, t0);
        assert_eq!(s.resend(t0 + ms(249)), None);
        assert_eq!(s.resend(t0 + ms(250)), Some(7));
        assert_eq!(s.resend(t0 + ms(499)), None, "counted as sent at 250");
        assert!(s.stale(t0 + ms(500)));
        assert_eq!(s.resend(t0 + ms(500)), Some(7));
    }
}
