//! A wheel command as the Khepera executes it: a speed for each wheel in its own units
//! (pulses per 10 ms) and the travel of each wheel in position pulses, reached by watching
//! the odometry counters; and the pose the counters say the robot has.

/// Wheel travel per position pulse, cm (≈ 0.08 mm).
pub const PULSE_CM: f64 = 0.008;

/// One move in the robot's units.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Move {
    /// Wheel speeds for `D`, pulses per 10 ms.
    pub speeds: [i32; 2],
    /// Travel of each wheel, pulses (signed like the speeds).
    pub pulses: [i32; 2],
}

impl Move {
    /// The move for wheel speeds `left`, `right` (cm/s) held for `duration_ms`: each wheel's
    /// travel is speed × duration, its speed in pulses per 10 ms is cm/s / (100 · PULSE_CM),
    /// at least 1 for a wheel that moves.
    pub fn of(left: f32, right: f32, duration_ms: u32) -> Move {
        let per_10ms = |v: f32| {
            let p = (v as f64 / (100.0 * PULSE_CM)).round() as i32;
            if p == 0 && v != 0.0 {
                v.signum() as i32
            } else {
                p
            }
        };
        let travel = |v: f32| (v as f64 * duration_ms as f64 / 1000.0 / PULSE_CM).round() as i32;
        Move {
            speeds: [per_10ms(left), per_10ms(right)],
            pulses: [travel(left), travel(right)],
        }
    }

    /// How far the wheels have got, from the counters at the start and now: a real position
    /// controller settles short of the target (its deadband, integer rounding), so a wheel
    /// within `tolerance` pulses of it may have arrived — once it has stopped.
    pub fn progress(&self, start: [i32; 2], now: [i32; 2], tolerance: u32) -> Progress {
        let mut near = false;
        for i in 0..2 {
            let went = now[i] as i64 - start[i] as i64;
            let want = self.pulses[i] as i64;
            // Pulses still to go in the wheel's own direction (≤ 0: there, or past it).
            let left = match want.signum() {
                0 => 0,
                s => (want - went) * s,
            };
            if left > tolerance as i64 {
                return Progress::Short;
            }
            near |= left > 0;
        }
        if near {
            Progress::Near
        } else {
            Progress::Arrived
        }
    }
}

/// Where a move stands (see [`Move::progress`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// Every wheel reached its target or went past it.
    Arrived,
    /// Every wheel is within the tolerance, some short of the target: done once stopped.
    Near,
    /// A wheel is further than the tolerance from its target: still going, or blocked.
    Short,
}

/// The pose dead-reckoned from the position counters (for the logger's picture of the
/// robot; learning never uses it).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Odometry {
    /// Position, cm, and heading, radians, from where the counters were last zeroed.
    pub pose: [f64; 3],
    last: Option<[i32; 2]>,
    wheel_base_cm: f64,
}

impl Odometry {
    /// Odometry for wheels `wheel_base_cm` apart, starting at the origin.
    pub fn new(wheel_base_cm: f64) -> Odometry {
        Odometry {
            pose: [0.0; 3],
            last: None,
            wheel_base_cm,
        }
    }

    /// Takes a reading of the counters: the arc each wheel travelled since the last one
    /// moves the pose (differential drive, midpoint heading).
    pub fn update(&mut self, counters: [i32; 2]) {
        if let Some(last) = self.last {
            let dl = (counters[0] as i64 - last[0] as i64) as f64 * PULSE_CM;
            let dr = (counters[1] as i64 - last[1] as i64) as f64 * PULSE_CM;
            let turn = (dr - dl) / self.wheel_base_cm;
            let mid = self.pose[2] + turn / 2.0;
            let ds = (dl + dr) / 2.0;
            self.pose[0] += ds * mid.cos();
            self.pose[1] += ds * mid.sin();
            self.pose[2] += turn;
        }
        self.last = Some(counters);
    }

    /// Forgets the last reading (the counters were reset, or the link was lost).
    pub fn rebase(&mut self) {
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moves_in_pulses_worked_by_hand() {
        // Forward 1 cm at 4 cm/s (250 ms): 4 / 0.8 = 5 pulses per 10 ms, 1 / 0.008 = 125.
        assert_eq!(
            Move::of(4.0, 4.0, 250),
            Move {
                speeds: [5, 5],
                pulses: [125, 125]
            }
        );
        // A 20° turn on a 5.3 cm wheel base: each wheel 2.65 · 0.349 = 0.925 cm, at 4 cm/s
        // in 231 ms: 0.924 cm = 115.5 → 116 pulses (rounded half away from zero).
        let m = Move::of(-4.0, 4.0, 231);
        assert_eq!(m.speeds, [-5, 5]);
        assert_eq!(m.pulses, [-116, 116]);
        // A slow wheel still turns.
        assert_eq!(Move::of(0.1, -0.1, 1000).speeds, [1, -1]);
    }

    #[test]
    fn a_move_has_arrived_when_both_wheels_went_their_way_and_is_near_within_the_tolerance() {
        // -116 / +116 pulses from 1000 / 1000, a tolerance of 3 pulses.
        let m = Move::of(-4.0, 4.0, 231);
        let at = |l, r| m.progress([1000, 1000], [l, r], 3);
        assert_eq!(at(950, 1050), Progress::Short);
        // The right wheel 6 short: further than the tolerance.
        assert_eq!(at(884, 1110), Progress::Short);
        // 3 and 1 short: within it.
        assert_eq!(at(887, 1115), Progress::Near);
        // 4 short on the left (it goes backwards: 888 is 4 pulses before 884).
        assert_eq!(at(888, 1116), Progress::Short);
        assert_eq!(at(884, 1116), Progress::Arrived);
        assert_eq!(at(880, 1120), Progress::Arrived);
        // With no tolerance only the exact pulse (or past it) counts.
        assert_eq!(m.progress([1000, 1000], [885, 1116], 0), Progress::Short);
        let still = Move::of(0.0, 0.0, 100);
        assert_eq!(still.progress([0, 0], [0, 0], 0), Progress::Arrived);
    }

    #[test]
    fn odometry_drives_straight_and_turns_in_place() {
        let mut o = Odometry::new(5.3);
        o.update([0, 0]);
        o.update([125, 125]);
        assert!((o.pose[0] - 1.0).abs() < 1e-12 && o.pose[1].abs() < 1e-12);
        // Opposite wheels 0.5 · 5.3 · π/2 / 0.008 pulses each: a quarter turn left.
        let q = (0.5 * 5.3 * std::f64::consts::FRAC_PI_2 / PULSE_CM).round() as i32;
        o.update([125 - q, 125 + q]);
        assert!(
            (o.pose[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-3,
            "{:?}",
            o.pose
        );
        assert!((o.pose[0] - 1.0).abs() < 1e-12);
        o.update([125 - q + 125, 125 + q + 125]);
        assert!((o.pose[1] - 1.0).abs() < 1e-3, "{:?}", o.pose);
        o.rebase();
        o.update([0, 0]);
        assert!((o.pose[1] - 1.0).abs() < 1e-3);
    }
}
