//! The driver's hold on the robot: its config, the link (reconnected with backoff when it is
//! lost), every exchange asked again on a fault (a noisy cable is the normal case: only a link
//! that stays silent is lost), a move executed against the odometry counters — arrived within
//! a tolerance once the wheels stopped, or when the controller's status says so — with stalled
//! wheels detected. Faults are collected as text for the process to report as events; nothing
//! here panics, and the driver gives up only on a robot that never answered since the start.

use crate::calibration::Calibration;
use crate::link::{Link, LinkError, check_port};
use crate::motion::{Move, Odometry, Progress};
use crate::protocol::{Command, N_PROXIMITY, PROXIMITY_MAX, ProtocolError, Reply};
use serde::Deserialize;
use std::time::{Duration, Instant};

/// Baud rates a Khepera is set to with its mode switch.
pub const BAUDS: [u32; 5] = [9600, 19_200, 38_400, 57_600, 115_200];

/// The `[khepera]` table of a graph config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KheperaSpec {
    /// The serial port.
    pub port: String,
    /// Its baud rate (the robot's mode switch): 9600 … 115200.
    pub baud: u32,
    /// Deadline of one reply, ms, beyond the time the line takes to carry a command and
    /// its longest reply at `baud` (17 ms at 38 400, 67 ms at 9600): a robot answers within
    /// a few ms, and every dropped reply costs this long.
    pub timeout_ms: u64,
    /// Attempts after the first for an exchange that failed.
    pub retries: u32,
    /// Longest wait between two reconnection attempts, ms (the wait doubles from 100 ms).
    pub reconnect_max_ms: u64,
    /// A reading this high (0-1023) of a sensor facing the way the robot moved means it ran
    /// into something: a collision.
    pub contact_reading: u16,
    /// Wheels commanded but not turning for this long, ms, further than `tolerance_pulses`
    /// from their target: blocked, a collision.
    pub stall_ms: u64,
    /// A wheel this close to its target, pulses, has arrived once it stopped: a real position
    /// controller settles short of it (its deadband, integer rounding).
    pub tolerance_pulses: u32,
    /// Counters that stood still this long, ms, mean the wheels stopped (for a robot that
    /// does not answer `K`, the controller's status).
    pub settle_ms: u64,
    /// A robot that has not answered once this long after the driver started, s, is given
    /// up on: the run ends with the reason (a robot lost later is waited for, always).
    pub connect_timeout_s: f64,
    /// Distance between the wheels, cm (odometry).
    pub wheel_base_cm: f64,
    /// Proximity reading → distance.
    pub calibration: Calibration,
}

impl Default for KheperaSpec {
    fn default() -> Self {
        KheperaSpec {
            port: "/dev/ttyUSB0".into(),
            baud: 38_400,
            timeout_ms: 40,
            retries: 5,
            reconnect_max_ms: 2000,
            contact_reading: 1000,
            stall_ms: 150,
            tolerance_pulses: 4,
            settle_ms: 20,
            connect_timeout_s: 30.0,
            wheel_base_cm: 5.3,
            calibration: Calibration::default(),
        }
    }
}

impl KheperaSpec {
    /// Checks the values; the message names the key and the fix.
    pub fn validate(&self) -> Result<(), String> {
        if self.port.is_empty() {
            return Err(
                "khepera.port is empty: name the serial port, e.g. \"/dev/ttyUSB0\"".into(),
            );
        }
        if !BAUDS.contains(&self.baud) {
            return Err(format!(
                "khepera.baud = {}: the Khepera runs at one of {BAUDS:?} (its mode switch)",
                self.baud
            ));
        }
        if self.timeout_ms == 0 || self.stall_ms == 0 || self.reconnect_max_ms < 100 {
            return Err(
                "khepera.timeout_ms and stall_ms must be > 0, reconnect_max_ms ≥ 100".into(),
            );
        }
        if self.tolerance_pulses > 100 {
            return Err(format!(
                "khepera.tolerance_pulses = {}: at most 100 pulses (8 mm); a few absorb a \
                 controller's deadband",
                self.tolerance_pulses
            ));
        }
        if self.settle_ms == 0 || self.settle_ms >= self.stall_ms {
            return Err(format!(
                "khepera.settle_ms = {}: more than 0 and less than stall_ms ({}): the wheels \
                 stand this long at their target before a move is done",
                self.settle_ms, self.stall_ms
            ));
        }
        if !(self.connect_timeout_s.is_finite()
            && (1.0..=86_400.0).contains(&self.connect_timeout_s))
        {
            return Err(format!(
                "khepera.connect_timeout_s = {}: 1 s to a day",
                self.connect_timeout_s
            ));
        }
        if self.contact_reading == 0 || self.contact_reading > PROXIMITY_MAX {
            return Err(format!(
                "khepera.contact_reading = {}: a reading 1-{PROXIMITY_MAX}",
                self.contact_reading
            ));
        }
        if !(self.wheel_base_cm.is_finite() && self.wheel_base_cm > 0.0) {
            return Err("khepera.wheel_base_cm must be positive".into());
        }
        self.calibration.validate()?;
        check_port(&self.port).map_err(|why| format!("khepera.port = {:?}: {why}", self.port))
    }
}

/// Attempts at one exchange in all, as a multiple of `retries + 1`, while the robot answers
/// but garbled: a noisy cable is retried through, a robot that only talks garbage (a wrong
/// baud rate) is reconnected.
const NOISY_ATTEMPTS: u32 = 4;

/// How a connection came up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Connected {
    /// The firmware's version (`B`).
    pub version: String,
    /// Whether it answers `K`, the motion controller's status.
    pub status: bool,
}

/// What a move came to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Moved {
    /// Both wheels went their way.
    Done,
    /// The wheels stopped turning before that: something blocks the robot.
    Stalled,
}

/// The robot, as the driver holds it.
pub struct Robot {
    spec: KheperaSpec,
    link: Option<Link>,
    /// The next wait before a reconnection attempt.
    backoff: Duration,
    /// When the next attempt may be made.
    next_attempt: Instant,
    odometry: Odometry,
    faults: Vec<String>,
    /// Whether the robot answers `K` (asked on each connection).
    status: bool,
    /// When the driver started, and whether a connection has come up since.
    started: Instant,
    connected_once: bool,
    /// Why the last connection attempt failed.
    last_failure: String,
}

impl Robot {
    /// Not connected yet.
    pub fn new(spec: KheperaSpec) -> Robot {
        Robot {
            odometry: Odometry::new(spec.wheel_base_cm),
            spec,
            link: None,
            backoff: Duration::from_millis(100),
            next_attempt: Instant::now(),
            faults: Vec::new(),
            status: false,
            started: Instant::now(),
            connected_once: false,
            last_failure: String::new(),
        }
    }

    /// Why the driver should stop trying: no connection has come up in `connect_timeout_s`
    /// since it started (a port that is not there, a robot switched off). A robot that was
    /// there once is waited for, always (unplugged, it is plugged in again).
    pub fn gave_up(&self) -> Option<String> {
        let limit = Duration::from_secs_f64(self.spec.connect_timeout_s);
        if self.connected_once || self.started.elapsed() < limit {
            return None;
        }
        Some(format!(
            "no Khepera answered on {} in {} s since the start (last: {}); check the cable, \
             the robot's power and [khepera] port, or give it longer with [khepera] \
             connect_timeout_s",
            self.spec.port, self.spec.connect_timeout_s, self.last_failure
        ))
    }

    /// The config.
    pub fn spec(&self) -> &KheperaSpec {
        &self.spec
    }

    /// The faults since the last call, as text (for the event log).
    pub fn take_faults(&mut self) -> Vec<String> {
        std::mem::take(&mut self.faults)
    }

    /// Whether the link is up.
    pub fn connected(&self) -> bool {
        self.link.is_some()
    }

    /// The dead-reckoned pose: x, y cm, heading rad.
    pub fn pose(&self) -> [f64; 3] {
        self.odometry.pose
    }

    /// The deadline of one reply: `timeout_ms` and the time 64 characters (a command and the
    /// longest reply, 10 bits each with start and stop bits) take on the line.
    fn timeout(&self) -> Duration {
        let line = Duration::from_secs_f64(64.0 * 10.0 / self.spec.baud as f64);
        Duration::from_millis(self.spec.timeout_ms) + line
    }

    /// One attempt to connect, if the backoff allows it now: open, drain the banner, ask the
    /// version, zero the counters, stop the wheels, ask whether it answers `K` — each
    /// exchange asked again on a fault, as every other. `Some` on success.
    pub fn try_connect(&mut self) -> Option<Connected> {
        if self.link.is_some() || Instant::now() < self.next_attempt {
            return None;
        }
        let opened = Link::open(&self.spec.port, self.spec.baud).and_then(|mut link| {
            link.drain(Duration::from_millis(50), Duration::from_secs(1))?;
            Ok(link)
        });
        match opened {
            Ok(link) => self.link = Some(link),
            Err(e) => return self.connect_failed(e.to_string()),
        }
        let version = match self.ask(&Command::Version) {
            Some(Reply::Version(v)) => v,
            Some(_) => String::new(),
            None => return self.connect_failed("no sensible answer to 'B'".into()),
        };
        for cmd in [
            Command::SetPosition { left: 0, right: 0 },
            Command::SetSpeed { left: 0, right: 0 },
        ] {
            if self.ask(&cmd).is_none() {
                return self.connect_failed(format!("no sensible answer to '{}'", cmd.letter()));
            }
        }
        self.status = self.answers_status();
        if self.link.is_none() {
            return self.connect_failed("the link was lost asking 'K'".into());
        }
        self.backoff = Duration::from_millis(100);
        self.connected_once = true;
        self.odometry.rebase();
        Some(Connected {
            version,
            status: self.status,
        })
    }

    /// A connection attempt failed: reported, the next one after the backoff, which doubles.
    fn connect_failed(&mut self, why: String) -> Option<Connected> {
        self.link = None;
        self.faults.push(format!(
            "connect failed ({why}); next attempt in {} ms",
            self.backoff.as_millis()
        ));
        self.last_failure = why;
        self.next_attempt = Instant::now() + self.backoff;
        self.backoff = (self.backoff * 2).min(Duration::from_millis(self.spec.reconnect_max_ms));
        None
    }

    /// Whether the robot answers `K`: a refusal says it does not (an older firmware, another
    /// robot); garbage is asked again; silence counts as "no".
    fn answers_status(&mut self) -> bool {
        let t = self.timeout();
        for _ in 0..=self.spec.retries {
            let Some(link) = self.link.as_mut() else {
                return false;
            };
            match link.request(&Command::ReadStatus, t) {
                Ok(Reply::Status(_)) => return true,
                Err(LinkError::Protocol(ProtocolError::Refused(_))) => return false,
                Err(e) if e.is_lost() => {
                    self.lose(format!("{e}; reconnecting"));
                    return false;
                }
                _ => link.resync(),
            }
        }
        false
    }

    /// The link is gone: reported, and reconnected at once.
    fn lose(&mut self, why: String) {
        self.faults.push(why);
        self.link = None;
        self.next_attempt = Instant::now();
    }

    /// One exchange, asked again on a garbled, stale or missing reply (every command the
    /// driver sends can be: `B`, `H`, `N`, `E`, `K` have no side effect, `D`, `G`, `C` set
    /// absolute values). The link is lost only when `retries + 1` attempts in a row got no
    /// reply at all, or the robot answered nothing sensible `NOISY_ATTEMPTS` times as often;
    /// `None` then, or if the link is not up.
    pub fn ask(&mut self, cmd: &Command) -> Option<Reply> {
        let t = self.timeout();
        let tries = self.spec.retries + 1;
        let mut silent = 0;
        for attempt in 1..=tries * NOISY_ATTEMPTS {
            let e = match self.link.as_mut()?.request(cmd, t) {
                Ok(r) => return Some(r),
                Err(e) => e,
            };
            if e.is_lost() {
                self.lose(format!("{e}; reconnecting"));
                return None;
            }
            silent = if matches!(e, LinkError::Timeout { .. }) {
                silent + 1
            } else {
                0
            };
            self.faults
                .push(format!("'{}' attempt {attempt}: {e}", cmd.letter()));
            if silent == tries {
                self.lose(format!(
                    "'{}' unanswered {tries} times in a row: the link is lost; reconnecting",
                    cmd.letter()
                ));
                return None;
            }
            // Drop what is left of the bad reply, so the next attempt starts clean.
            if let Some(link) = self.link.as_mut() {
                link.resync();
            }
        }
        self.lose(format!(
            "'{}' failed {} times: the robot answers, but nothing sensible (the baud rate?); \
             reconnecting",
            cmd.letter(),
            tries * NOISY_ATTEMPTS
        ));
        None
    }

    /// The eight proximity readings.
    pub fn sense(&mut self) -> Option<[u16; N_PROXIMITY]> {
        match self.ask(&Command::ReadProximity)? {
            Reply::Proximity(v) => Some(v),
            _ => None,
        }
    }

    fn counters(&mut self) -> Option<[i32; 2]> {
        match self.ask(&Command::ReadPosition)? {
            Reply::Position(p) => {
                self.odometry.update(p);
                Some(p)
            }
            _ => None,
        }
    }

    /// Whether the motion controller says both wheels are on target (`K`).
    fn on_target(&mut self) -> Option<bool> {
        match self.ask(&Command::ReadStatus)? {
            Reply::Status(w) => Some(w.iter().all(|w| w.on_target)),
            _ => Some(false),
        }
    }

    /// Executes `m` with the robot's own position control (`C`: it stops at the target by
    /// itself, so a move cut by a lost link ends there too), watching the counters until it
    /// is done — both wheels at or past their targets; or stopped (the controller's `K`
    /// says on target, or, without `K`, every wheel within `tolerance_pulses` and the
    /// counters still for `settle_ms`) — or a wheel further than the tolerance stood still
    /// for `stall_ms` (blocked); then stops the wheels. `None` if the link went down.
    pub fn execute(&mut self, m: Move) -> Option<Moved> {
        let start = self.counters()?;
        let [left, right] = [0, 1].map(|i| start[i].saturating_add(m.pulses[i]));
        self.ask(&Command::SetTarget { left, right })?;
        let stall = Duration::from_millis(self.spec.stall_ms);
        let settle = Duration::from_millis(self.spec.settle_ms);
        let (mut last, mut since) = (start, Instant::now());
        let moved = loop {
            std::thread::sleep(Duration::from_millis(2));
            let now = self.counters()?;
            let progress = m.progress(start, now, self.spec.tolerance_pulses);
            if progress == Progress::Arrived {
                break Moved::Done;
            }
            let still = if now == last {
                since.elapsed()
            } else {
                (last, since) = (now, Instant::now());
                Duration::ZERO
            };
            // Standing: the controller knows whether it is there; without `K`, the counters
            // tell once they stood `settle_ms` within the tolerance.
            if !still.is_zero() && self.status && self.on_target()? {
                break Moved::Done;
            }
            match progress {
                Progress::Near if !self.status && still >= settle => break Moved::Done,
                Progress::Near if still >= stall => break Moved::Done,
                Progress::Short if still >= stall => break Moved::Stalled,
                _ => {}
            }
        };
        self.ask(&Command::SetSpeed { left: 0, right: 0 })?;
        Some(moved)
    }

    /// Stops the wheels, if the link is up (best effort: on a stop, a watchdog, a fault).
    pub fn stop(&mut self) {
        if self.link.is_some() {
            self.ask(&Command::SetSpeed { left: 0, right: 0 });
        }
    }

    /// Whether readings `raw` after move `m` mean it ran into something: a sensor facing the
    /// way it moved (1-4 ahead, 6-7 behind) at the contact reading or above. A turn on the
    /// spot runs into nothing (as in the simulator); a blocked one stalls its wheels.
    pub fn bumped(&self, raw: &[u16; N_PROXIMITY], m: &Move) -> bool {
        let facing: &[usize] = match m.pulses {
            [l, r] if l > 0 && r > 0 => &[1, 2, 3, 4],
            [l, r] if l < 0 && r < 0 => &[6, 7],
            _ => &[],
        };
        facing.iter().any(|&i| raw[i] >= self.spec.contact_reading)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_spec_is_valid_and_bad_values_are_named() {
        KheperaSpec::default().validate().unwrap();
        let bad = KheperaSpec {
            baud: 4800,
            ..KheperaSpec::default()
        };
        assert!(bad.validate().unwrap_err().contains("khepera.baud = 4800"));
        let bad = KheperaSpec {
            port: String::new(),
            ..KheperaSpec::default()
        };
        assert!(bad.validate().unwrap_err().contains("khepera.port"));
        let bad = KheperaSpec {
            contact_reading: 2000,
            ..KheperaSpec::default()
        };
        assert!(bad.validate().unwrap_err().contains("contact_reading"));
    }

    #[test]
    fn a_bump_is_a_contact_reading_on_a_sensor_facing_the_move() {
        let r = Robot::new(KheperaSpec::default());
        let ahead = [0, 0, 1000, 0, 0, 0, 0, 0];
        let behind = [0, 0, 0, 0, 0, 0, 0, 1023];
        let forward = Move::of(4.0, 4.0, 250);
        let backward = Move::of(-4.0, -4.0, 250);
        let turn = Move::of(-4.0, 4.0, 231);
        assert!(r.bumped(&ahead, &forward) && !r.bumped(&ahead, &backward));
        assert!(r.bumped(&behind, &backward) && !r.bumped(&behind, &forward));
        assert!(!r.bumped(&ahead, &turn) && !r.bumped(&behind, &turn));
        assert!(!r.bumped(&[999, 999, 999, 999, 999, 999, 999, 999], &forward));
    }

    #[test]
    fn a_missing_port_is_retried_with_a_doubling_backoff() {
        let mut r = Robot::new(KheperaSpec {
            port: "/dev/nonexistent-khepera".into(),
            ..KheperaSpec::default()
        });
        assert_eq!(r.try_connect(), None);
        // Too early for the next attempt: nothing is tried, nothing reported.
        assert_eq!(r.try_connect(), None);
        let f = r.take_faults();
        assert_eq!(f.len(), 1, "{f:?}");
        assert!(f[0].contains("next attempt in 100 ms"), "{f:?}");
        std::thread::sleep(Duration::from_millis(110));
        assert_eq!(r.try_connect(), None);
        assert!(r.take_faults()[0].contains("next attempt in 200 ms"));
        assert!(!r.connected() && r.ask(&Command::ReadProximity).is_none());
    }
}
