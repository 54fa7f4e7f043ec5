//! The driver's hold on the robot: its config, the link (reconnected with backoff when it is
//! lost), every exchange retried on a fault, a move executed against the odometry counters
//! with stalled wheels detected. Faults are collected as text for the process to report as
//! events; nothing here panics or gives up while the process runs.

use crate::calibration::Calibration;
use crate::link::{Link, LinkError};
use crate::motion::{Move, Odometry};
use crate::protocol::{Command, N_PROXIMITY, PROXIMITY_MAX, Reply};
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
    /// Deadline of one reply, ms.
    pub timeout_ms: u64,
    /// Attempts after the first for an exchange that failed.
    pub retries: u32,
    /// Longest wait between two reconnection attempts, ms (the wait doubles from 100 ms).
    pub reconnect_max_ms: u64,
    /// A reading this high (0-1023) of a sensor facing the way the robot moved means it ran
    /// into something: a collision.
    pub contact_reading: u16,
    /// Wheels commanded but not turning for this long, ms: blocked, a collision.
    pub stall_ms: u64,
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
            timeout_ms: 200,
            retries: 3,
            reconnect_max_ms: 2000,
            contact_reading: 1000,
            stall_ms: 150,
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
        if self.contact_reading == 0 || self.contact_reading > PROXIMITY_MAX {
            return Err(format!(
                "khepera.contact_reading = {}: a reading 1-{PROXIMITY_MAX}",
                self.contact_reading
            ));
        }
        if !(self.wheel_base_cm.is_finite() && self.wheel_base_cm > 0.0) {
            return Err("khepera.wheel_base_cm must be positive".into());
        }
        self.calibration.validate()
    }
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
        }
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

    fn timeout(&self) -> Duration {
        Duration::from_millis(self.spec.timeout_ms)
    }

    /// One attempt to connect, if the backoff allows it now: open, drain the banner, ask the
    /// version, zero the counters, stop the wheels. `Some(version)` on success.
    pub fn try_connect(&mut self) -> Option<String> {
        if self.link.is_some() || Instant::now() < self.next_attempt {
            return None;
        }
        let attempt = (|| -> Result<String, LinkError> {
            let mut link = Link::open(&self.spec.port, self.spec.baud)?;
            link.drain(Duration::from_millis(50), Duration::from_secs(1))?;
            let t = self.timeout();
            let version = match link.request(&Command::Version, t)? {
                Reply::Version(v) => v,
                _ => String::new(),
            };
            link.request(&Command::SetPosition { left: 0, right: 0 }, t)?;
            link.request(&Command::SetSpeed { left: 0, right: 0 }, t)?;
            self.link = Some(link);
            Ok(version)
        })();
        match attempt {
            Ok(v) => {
                self.backoff = Duration::from_millis(100);
                self.odometry.rebase();
                Some(v)
            }
            Err(e) => {
                self.faults.push(format!(
                    "connect failed ({e}); next attempt in {} ms",
                    self.backoff.as_millis()
                ));
                self.next_attempt = Instant::now() + self.backoff;
                self.backoff =
                    (self.backoff * 2).min(Duration::from_millis(self.spec.reconnect_max_ms));
                None
            }
        }
    }

    /// One exchange, retried on a garbled, stale or missing reply; `None` if the link is down
    /// (it was lost now, or is not up).
    pub fn ask(&mut self, cmd: &Command) -> Option<Reply> {
        let t = self.timeout();
        for attempt in 0..=self.spec.retries {
            let link = self.link.as_mut()?;
            match link.request(cmd, t) {
                Ok(r) => return Some(r),
                Err(e) if e.is_lost() => {
                    self.faults.push(format!("{e}; reconnecting"));
                    self.link = None;
                    self.next_attempt = Instant::now();
                    return None;
                }
                Err(e) => {
                    self.faults.push(format!(
                        "'{}' attempt {} of {}: {e}",
                        cmd.letter(),
                        attempt + 1,
                        self.spec.retries + 1
                    ));
                    link.resync();
                }
            }
        }
        // The robot is there but answers nothing sensible: start over.
        self.faults.push(format!(
            "'{}' failed {} times; reconnecting",
            cmd.letter(),
            self.spec.retries + 1
        ));
        self.link = None;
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

    /// Executes `m` with the robot's own position control (`C`: it stops at the target by
    /// itself, so a move cut by a lost link ends there too), watching the counters until both
    /// wheels went their way or stopped turning for `stall_ms`; then stops the wheels. `None`
    /// if the link went down on the way.
    pub fn execute(&mut self, m: Move) -> Option<Moved> {
        let start = self.counters()?;
        let [left, right] = [0, 1].map(|i| start[i].saturating_add(m.pulses[i]));
        self.ask(&Command::SetTarget { left, right })?;
        let stall = Duration::from_millis(self.spec.stall_ms);
        let (mut last, mut since) = (start, Instant::now());
        let moved = loop {
            std::thread::sleep(Duration::from_millis(2));
            let now = self.counters()?;
            if m.done(start, now) {
                break Moved::Done;
            }
            if now != last {
                (last, since) = (now, Instant::now());
            } else if since.elapsed() >= stall {
                break Moved::Stalled;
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
