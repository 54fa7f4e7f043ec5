//! The emulated body: a Khepera-sized disc with two wheels, driven by wheel speeds in the
//! robot's own units, moving through a world file in continuous time, and eight proximity
//! sensors whose readings come from the world's geometry through the inverse of the
//! calibration curve — so the driver's calibration turns them back into the distances.

use rand::{RngExt, SeedableRng};
use somnav_khepera::Calibration;
use somnav_khepera::protocol::{N_PROXIMITY, PROXIMITY_MAX};
use somnav_world::World;
use somnav_world::geometry::{P2, Wedge};

/// Wheel travel per position pulse, cm (≈ 0.08 mm).
pub const PULSE_CM: f64 = 0.008;
/// Distance between the wheels, cm.
pub const WHEEL_BASE_CM: f64 = 5.3;
/// Body radius, cm (as the simulator's robot).
pub const RADIUS_CM: f64 = 2.75;
/// Sensor directions relative to the heading, degrees: 0 left 90°, 1 left 45°, 2-3 front,
/// 4 right 45°, 5 right 90°, 6-7 back.
pub const BEARINGS_DEG: [f64; N_PROXIMITY] = [90.0, 45.0, 10.0, -10.0, -45.0, -90.0, -170.0, 170.0];
/// Half opening of each sensor's cone, degrees.
pub const CONE_HALF_DEG: f64 = 20.0;
/// Wheel speed of the position controller (`C`), pulses per 10 ms (the firmware's default).
pub const TARGET_SPEED: i32 = 20;

/// The emulated robot's state.
pub struct EmuRobot {
    world: World,
    calibration: Calibration,
    /// Position, cm, and heading, radians.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// See `x`.
    pub heading: f64,
    /// Wheel speeds, pulses per 10 ms, as last commanded (speed mode, `D`).
    pub speeds: [i32; 2],
    /// The counters the position controller drives to (position mode, `C`), until reached.
    pub target: Option<[f64; 2]>,
    /// Position counters, pulses (fractional: the odometry integrates continuously).
    counters: [f64; 2],
    /// Amplitude of the uniform noise added to each reading.
    noise: f64,
    rng: rand_pcg::Pcg64,
}

impl EmuRobot {
    /// A robot at the world's start pose.
    pub fn new(world: World, calibration: Calibration, noise: f64, seed: u64) -> EmuRobot {
        let s = world.start;
        EmuRobot {
            x: s.x,
            y: s.y,
            heading: s.heading_deg.to_radians(),
            world,
            calibration,
            speeds: [0, 0],
            target: None,
            counters: [0.0; 2],
            noise,
            rng: rand_pcg::Pcg64::seed_from_u64(seed),
        }
    }

    /// The position counters as the robot reports them.
    pub fn counters(&self) -> [i32; 2] {
        self.counters.map(|c| c.round() as i32)
    }

    /// Sets the position counters (`G`).
    pub fn set_counters(&mut self, c: [i32; 2]) {
        self.counters = c.map(f64::from);
    }

    /// Speed mode: wheel speeds `D` sets (and the position controller let go).
    pub fn set_speeds(&mut self, s: [i32; 2]) {
        self.speeds = s;
        self.target = None;
    }

    /// Position mode: drive to counters `t` and stop there (`C`).
    pub fn set_target(&mut self, t: [i32; 2]) {
        self.speeds = [0, 0];
        self.target = Some(t.map(f64::from));
    }

    /// The wheel speeds now, pulses per 10 ms (in position mode the controller's).
    pub fn current_speeds(&self) -> [i32; 2] {
        match self.target {
            Some(t) => [0, 1].map(|i| {
                let left = t[i] - self.counters[i];
                if left.abs() < 0.5 {
                    0
                } else {
                    TARGET_SPEED * left.signum() as i32
                }
            }),
            None => self.speeds,
        }
    }

    /// Whether a wheel is commanded to turn.
    pub fn moving(&self) -> bool {
        self.current_speeds() != [0, 0]
    }

    /// Moves for `dt` seconds at the commanded speeds, or towards the target (differential
    /// drive, in small steps). A move that would touch a wall is not made: the wheels stall,
    /// the counters stand.
    pub fn advance(&mut self, dt: f64) {
        let steps = (dt / 0.005).ceil().max(1.0) as usize;
        let h = dt / steps as f64;
        for _ in 0..steps {
            // Pulses this sub-step: speed × time, or what is left to the target at most.
            let [pl, pr] = match self.target {
                Some(t) => {
                    let max = TARGET_SPEED as f64 * 100.0 * h;
                    [0, 1].map(|i| (t[i] - self.counters[i]).clamp(-max, max))
                }
                None => self.speeds.map(|s| s as f64 * 100.0 * h),
            };
            if pl == 0.0 && pr == 0.0 {
                return;
            }
            let (dl, dr) = (pl * PULSE_CM, pr * PULSE_CM);
            let turn = (dr - dl) / WHEEL_BASE_CM;
            let mid = self.heading + turn / 2.0;
            let ds = (dl + dr) / 2.0;
            let (nx, ny) = (self.x + ds * mid.cos(), self.y + ds * mid.sin());
            if ds != 0.0 && self.world.clearance(&P2::new(nx, ny)) < RADIUS_CM {
                return;
            }
            self.x = nx;
            self.y = ny;
            self.heading += turn;
            self.counters[0] += pl;
            self.counters[1] += pr;
            if self.target.is_some() && !self.moving() {
                self.target = None;
            }
        }
    }

    /// The eight proximity readings now: distance from the body to the nearest wall in each
    /// sensor's cone, through the inverse calibration curve, plus noise.
    pub fn proximity(&mut self) -> [u16; N_PROXIMITY] {
        let c = P2::new(self.x, self.y);
        let half = CONE_HALF_DEG.to_radians();
        let mut out = [0u16; N_PROXIMITY];
        for (o, b) in out.iter_mut().zip(BEARINGS_DEG) {
            let wedge = Wedge::new(c, self.heading + b.to_radians(), half);
            let nearest = self
                .world
                .segments
                .iter()
                .filter_map(|s| wedge.distance_to(s))
                .fold(f64::INFINITY, f64::min);
            let mm = ((nearest - RADIUS_CM) * 10.0).max(0.0);
            let clean = self.calibration.reading(mm) as f64;
            let noisy = clean + self.noise * (2.0 * self.rng.random::<f64>() - 1.0);
            *o = noisy.round().clamp(0.0, PROXIMITY_MAX as f64) as u16;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn robot() -> EmuRobot {
        let w = World::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/worlds/world1.toml"),
        )
        .unwrap();
        EmuRobot::new(w, Calibration::default(), 0.0, 1)
    }

    #[test]
    fn equal_speeds_drive_straight_and_count_pulses() {
        let mut r = robot();
        let (x0, y0, h0) = (r.x, r.y, r.heading);
        // 10 pulses per 10 ms for 0.1 s: 100 pulses = 0.8 cm along the heading.
        r.speeds = [10, 10];
        r.advance(0.1);
        assert_eq!(r.counters(), [100, 100]);
        let d = ((r.x - x0).powi(2) + (r.y - y0).powi(2)).sqrt();
        assert!((d - 0.8).abs() < 1e-9, "{d}");
        assert!((r.heading - h0).abs() < 1e-12);
    }

    #[test]
    fn the_position_controller_drives_to_the_target_and_stops() {
        let mut r = robot();
        r.set_target([125, 125]);
        assert!(r.moving());
        assert_eq!(r.current_speeds(), [TARGET_SPEED, TARGET_SPEED]);
        // 125 pulses at 20 per 10 ms: 62.5 ms; after 0.2 s it stands at the target.
        r.advance(0.2);
        assert_eq!(r.counters(), [125, 125]);
        assert!(!r.moving() && r.target.is_none());
        r.advance(0.2);
        assert_eq!(r.counters(), [125, 125]);
        // A speed command lets the controller go.
        r.set_target([0, 250]);
        r.set_speeds([0, 0]);
        r.advance(0.1);
        assert_eq!(r.counters(), [125, 125]);
    }

    #[test]
    fn opposite_speeds_turn_on_the_spot() {
        let mut r = robot();
        let (x0, h0) = (r.x, r.heading);
        // Each wheel 0.8 cm in 0.1 s, opposite: a turn of 1.6 / 5.3 rad.
        r.speeds = [-10, 10];
        r.advance(0.1);
        assert!((r.heading - h0 - 1.6 / WHEEL_BASE_CM).abs() < 1e-9);
        assert!((r.x - x0).abs() < 1e-9);
        assert_eq!(r.counters(), [-100, 100]);
    }

    #[test]
    fn a_wall_stalls_the_wheels_and_the_front_sensors_see_it() {
        let mut r = robot();
        let far = r.proximity();
        r.speeds = [20, 20];
        // Far enough to reach some wall whatever the start heading.
        for _ in 0..400 {
            r.advance(0.1);
        }
        let stalled = r.counters();
        r.advance(0.5);
        assert_eq!(r.counters(), stalled, "the wheels went on through the wall");
        let near = r.proximity();
        assert!(
            near[2].max(near[3]) > 450,
            "front at the wall: {near:?} (at the start {far:?})"
        );
    }
}
