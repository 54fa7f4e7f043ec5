//! The emulated body: a Khepera-sized disc with two wheels, driven by wheel speeds in the
//! robot's own units, moving through a world file in continuous time, and eight proximity
//! sensors whose readings come from the world's geometry through the inverse of the
//! calibration curve — so the driver's calibration turns them back into the distances.

use rand::{RngExt, SeedableRng};
use somnav_interfaces::{KHEPERA_BEARINGS_DEG, KHEPERA_PLACES_DEG};
use somnav_khepera::Calibration;
use somnav_khepera::protocol::{N_PROXIMITY, PROXIMITY_MAX};
use somnav_world::geometry::{P2, Wedge, unit};
use somnav_world::{Shape, World};

/// Wheel travel per position pulse, cm (≈ 0.08 mm).
pub const PULSE_CM: f64 = 0.008;
/// Distance between the wheels, cm.
pub const WHEEL_BASE_CM: f64 = 5.3;
/// Body radius, cm (as the simulator's robot).
pub const RADIUS_CM: f64 = 2.75;
/// Sensor directions relative to the heading, degrees: 0 left 90°, 1 left 45°, 2-3 front,
/// 4 right 45°, 5 right 90°, 6-7 back — the simulator's ring, each from its place on the rim.
pub const BEARINGS_DEG: [f64; N_PROXIMITY] = KHEPERA_BEARINGS_DEG;
/// Where on the rim each sensor sits, degrees from the heading.
pub const PLACES_DEG: [f64; N_PROXIMITY] = KHEPERA_PLACES_DEG;
/// The steps per second of robot time the world's movers go by (a mover's speed is cm per
/// step): the realtime graph's default rate, unless `--rate-hz` says the graph's.
pub const STEP_RATE_HZ: f64 = 20.0;
/// Half opening of each sensor's cone, degrees.
pub const CONE_HALF_DEG: f64 = 20.0;
/// How the robot's motion controller behaves: a real one is not exact. Its defaults are
/// those of a Khepera-like controller; `Controller::EXACT` is the ideal one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Controller {
    /// The position controller stops this many pulses (or fewer) short of its target.
    pub deadband: f64,
    /// Time to reach `position_speed` from standing, ms (the acceleration ramp; 0 = at once).
    pub ramp_ms: f64,
    /// Wheel speed of position moves (`C`), pulses per 10 ms.
    pub position_speed: f64,
    /// After a position move stops, each wheel's counter creeps this many pulses more (the
    /// motor settling), `CREEP_AFTER_S` later.
    pub creep_pulses: f64,
    /// Whether the firmware answers `K` (the controller's status).
    pub status: bool,
}

/// How long after the stop the creep comes, s.
pub const CREEP_AFTER_S: f64 = 0.03;

impl Controller {
    /// The ideal controller: lands on the exact pulse at once, no ramp, no creep.
    pub const EXACT: Controller = Controller {
        deadband: 0.0,
        ramp_ms: 0.0,
        position_speed: 20.0,
        creep_pulses: 0.0,
        status: true,
    };
}

impl Default for Controller {
    fn default() -> Self {
        Controller {
            deadband: 2.0,
            ramp_ms: 40.0,
            position_speed: 20.0,
            creep_pulses: 1.0,
            status: true,
        }
    }
}

/// What the controller is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// Speed control (`D`): the wheel speeds asked, pulses per 10 ms.
    Speed([i32; 2]),
    /// Position control (`C`): the counters to reach.
    Position([f64; 2]),
}

/// The emulated robot's state.
pub struct EmuRobot {
    world: World,
    calibration: Calibration,
    controller: Controller,
    /// Position, cm, and heading, radians.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// See `x`.
    pub heading: f64,
    /// What the controller is told.
    pub mode: Mode,
    /// The wheel speeds now, pulses per 10 ms (they follow the mode through the ramp).
    speeds: [f64; 2],
    /// Position counters, pulses (fractional: the odometry integrates continuously).
    counters: [f64; 2],
    /// The creep still to come after a position move stopped: pulses per wheel, and when.
    creep: Option<([f64; 2], f64)>,
    /// The way each wheel went in the position move (the creep's direction).
    travel: [f64; 2],
    /// Seconds of robot time since the start (the creep's clock).
    clock: f64,
    /// Amplitude of the uniform noise added to each reading.
    noise: f64,
    rng: rand_pcg::Pcg64,
    /// Steps per second of robot time: the movers' clock.
    step_rate_hz: f64,
}

impl EmuRobot {
    /// A robot at the world's start pose, standing, its counters at 0.
    pub fn new(
        world: World,
        calibration: Calibration,
        controller: Controller,
        noise: f64,
        seed: u64,
    ) -> EmuRobot {
        let s = world.start;
        EmuRobot {
            x: s.x,
            y: s.y,
            heading: s.heading_deg.to_radians(),
            world,
            calibration,
            controller,
            mode: Mode::Speed([0, 0]),
            speeds: [0.0; 2],
            counters: [0.0; 2],
            creep: None,
            travel: [0.0; 2],
            clock: 0.0,
            noise,
            rng: rand_pcg::Pcg64::seed_from_u64(seed),
            step_rate_hz: STEP_RATE_HZ,
        }
    }

    /// Moves the world's movers at `hz` steps per second of robot time (the graph's rate).
    pub fn stepping_at(mut self, hz: f64) -> EmuRobot {
        self.step_rate_hz = hz;
        self
    }

    /// The step of the movers' clock now: step 1 for the first 1/rate s of robot time.
    pub fn step(&self) -> u64 {
        (self.clock * self.step_rate_hz) as u64 + 1
    }

    /// The movers there now, where they are.
    fn movers(&self) -> impl Iterator<Item = Shape> + '_ {
        let step = self.step();
        self.world.movers.iter().filter_map(move |m| m.at(step))
    }

    /// The controller it runs.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The position counters as the robot reports them.
    pub fn counters(&self) -> [i32; 2] {
        self.counters.map(|c| c.round() as i32)
    }

    /// Sets the position counters (`G`); a position target keeps its distance.
    pub fn set_counters(&mut self, c: [i32; 2]) {
        if let Mode::Position(t) = &mut self.mode {
            for i in 0..2 {
                t[i] += c[i] as f64 - self.counters[i];
            }
        }
        self.counters = c.map(f64::from);
    }

    /// Speed mode: wheel speeds `D` sets (and the position controller let go).
    pub fn set_speeds(&mut self, s: [i32; 2]) {
        self.mode = Mode::Speed(s);
        self.creep = None;
    }

    /// Position mode: drive to counters `t` and stop there (`C`), as near as the
    /// controller's deadband lets it.
    pub fn set_target(&mut self, t: [i32; 2]) {
        let t = t.map(f64::from);
        self.travel = [0, 1].map(|i| {
            let d = t[i] - self.counters[i];
            if d == 0.0 { 0.0 } else { d.signum() }
        });
        self.mode = Mode::Position(t);
        self.creep = None;
    }

    /// The wheel speeds now, pulses per 10 ms (`E`).
    pub fn current_speeds(&self) -> [i32; 2] {
        self.speeds.map(|v| v.round() as i32)
    }

    /// Whether wheel `i` is within the deadband of its position target (or in speed mode).
    fn within(&self, i: usize) -> bool {
        match self.mode {
            Mode::Position(t) => (t[i] - self.counters[i]).abs() <= self.controller.deadband + 0.5,
            Mode::Speed(_) => true,
        }
    }

    /// The `K` status of each wheel: on target (position mode, within the deadband,
    /// stopped), position mode, error in pulses.
    pub fn status(&self) -> [(bool, bool, i32); 2] {
        [0, 1].map(|i| match self.mode {
            Mode::Position(t) => (
                self.within(i) && self.speeds[i] == 0.0,
                true,
                (t[i] - self.counters[i]).round() as i32,
            ),
            Mode::Speed(s) => (false, false, (s[i] as f64 - self.speeds[i]).round() as i32),
        })
    }

    /// Whether a wheel turns or is commanded to.
    pub fn moving(&self) -> bool {
        self.speeds != [0.0; 2]
            || match self.mode {
                Mode::Speed(s) => s != [0, 0],
                Mode::Position(_) => !(self.within(0) && self.within(1)),
            }
    }

    /// The speed each wheel is driven towards now, pulses per 10 ms: the commanded one, or
    /// in position mode the position speed, slowed so the ramp can stop it at the target
    /// (stopping from v takes 50·v²/a pulses at a deceleration of a pulses/10 ms per s,
    /// so v ≤ √(a·d/50) at d pulses from the deadband's edge) and never
    /// further than the target in one sub-step `h`; 0 within the deadband.
    fn wanted(&self, i: usize, h: f64) -> f64 {
        match self.mode {
            Mode::Speed(s) => s[i] as f64,
            Mode::Position(t) => {
                let left = t[i] - self.counters[i];
                if self.within(i) {
                    return 0.0;
                }
                // It brakes for the edge of its deadband, not for the target itself.
                let c = &self.controller;
                let d = (left.abs() - c.deadband).max(0.0);
                let mut v = c.position_speed.min(d / (100.0 * h));
                if c.ramp_ms > 0.0 {
                    let a = c.position_speed / (c.ramp_ms / 1000.0);
                    v = v.min((2.0 * a * d).sqrt() / 10.0);
                }
                v * left.signum()
            }
        }
    }

    /// Moves for `dt` seconds (differential drive, in small steps): each wheel's speed
    /// follows what the controller wants through the ramp. A move that would touch a wall is
    /// not made: the wheels stall, the counters stand.
    pub fn advance(&mut self, dt: f64) {
        let steps = (dt / 0.005).ceil().max(1.0) as usize;
        let h = dt / steps as f64;
        for _ in 0..steps {
            self.clock += h;
            let positioning = matches!(self.mode, Mode::Position(_)) && self.moving();
            for i in 0..2 {
                let want = self.wanted(i, h);
                let c = &self.controller;
                self.speeds[i] = if c.ramp_ms > 0.0 {
                    let dv = c.position_speed / (c.ramp_ms / 1000.0) * h;
                    self.speeds[i] + (want - self.speeds[i]).clamp(-dv, dv)
                } else {
                    want
                };
                // Within the deadband a slow wheel stops (the controller lets go).
                if want == 0.0 && self.speeds[i].abs() < 0.5 {
                    self.speeds[i] = 0.0;
                }
            }
            let mut pulses = self.speeds.map(|v| v * 100.0 * h);
            if let Mode::Position(t) = self.mode {
                // The controller never drives past the edge of its deadband.
                for i in 0..2 {
                    let left = t[i] - self.counters[i];
                    let d = (left.abs() - self.controller.deadband).max(0.0);
                    if pulses[i] * left.signum() > d {
                        pulses[i] = d * left.signum();
                    }
                }
            }
            if let Some((creep, at)) = self.creep
                && self.clock >= at
            {
                self.creep = None;
                pulses = [pulses[0] + creep[0], pulses[1] + creep[1]];
            }
            self.roll(pulses);
            // The move has just stopped: the counters creep on a little, a moment later.
            if positioning && !self.moving() && self.controller.creep_pulses > 0.0 {
                let creep = self.travel.map(|d| d * self.controller.creep_pulses);
                self.creep = Some((creep, self.clock + CREEP_AFTER_S));
            }
        }
    }

    /// Turns the wheels by `pulses` (unless a wall is in the way).
    fn roll(&mut self, [pl, pr]: [f64; 2]) {
        if pl == 0.0 && pr == 0.0 {
            return;
        }
        let (dl, dr) = (pl * PULSE_CM, pr * PULSE_CM);
        let turn = (dr - dl) / WHEEL_BASE_CM;
        let mid = self.heading + turn / 2.0;
        let ds = (dl + dr) / 2.0;
        let (nx, ny) = (self.x + ds * mid.cos(), self.y + ds * mid.sin());
        let (from, to) = (P2::new(self.x, self.y), P2::new(nx, ny));
        // A mover that came onto the robot lets it go only further away, as in the simulator.
        let blocked = self.world.clearance(&to) < RADIUS_CM
            || self.movers().any(|m| {
                let d = m.distance_to_point(&to);
                d < RADIUS_CM && d <= m.distance_to_point(&from)
            });
        if ds != 0.0 && blocked {
            return;
        }
        self.x = nx;
        self.y = ny;
        self.heading += turn;
        self.counters[0] += pl;
        self.counters[1] += pr;
    }

    /// The eight proximity readings now: distance from each sensor's place on the rim to the
    /// nearest wall or mover in its cone, through the inverse calibration curve, plus noise.
    pub fn proximity(&mut self) -> [u16; N_PROXIMITY] {
        let c = P2::new(self.x, self.y);
        let half = CONE_HALF_DEG.to_radians();
        let mut out = [0u16; N_PROXIMITY];
        let movers: Vec<Shape> = self.movers().collect();
        for ((o, b), place) in out.iter_mut().zip(BEARINGS_DEG).zip(PLACES_DEG) {
            let apex = c + unit(self.heading + place.to_radians()) * RADIUS_CM;
            let wedge = Wedge::new(apex, self.heading + b.to_radians(), half);
            let walls = self
                .world
                .segments
                .iter()
                .filter_map(|s| wedge.distance_to(s))
                .fold(f64::INFINITY, f64::min);
            let nearest = movers
                .iter()
                .filter_map(|m| m.seen_by(&wedge))
                .fold(walls, f64::min);
            let mm = (nearest * 10.0).max(0.0);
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

    fn robot(c: Controller) -> EmuRobot {
        let w = World::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/worlds/world1.toml"),
        )
        .unwrap();
        EmuRobot::new(w, Calibration::default(), c, 0.0, 1)
    }

    #[test]
    fn equal_speeds_drive_straight_and_count_pulses() {
        let mut r = robot(Controller::EXACT);
        let (x0, y0, h0) = (r.x, r.y, r.heading);
        // 10 pulses per 10 ms for 0.1 s: 100 pulses = 0.8 cm along the heading.
        r.set_speeds([10, 10]);
        r.advance(0.1);
        assert_eq!(r.counters(), [100, 100]);
        let d = ((r.x - x0).powi(2) + (r.y - y0).powi(2)).sqrt();
        assert!((d - 0.8).abs() < 1e-9, "{d}");
        assert!((r.heading - h0).abs() < 1e-12);
    }

    #[test]
    fn the_exact_controller_drives_to_the_target_and_stops_on_it() {
        let mut r = robot(Controller::EXACT);
        r.set_target([125, 125]);
        assert!(r.moving());
        // 125 pulses at 20 per 10 ms: 62.5 ms; after 0.2 s it stands at the target.
        r.advance(0.2);
        assert_eq!(r.counters(), [125, 125]);
        assert!(!r.moving());
        assert_eq!(r.status(), [(true, true, 0), (true, true, 0)]);
        r.advance(0.2);
        assert_eq!(r.counters(), [125, 125]);
        // A speed command lets the controller go.
        r.set_target([0, 250]);
        r.set_speeds([0, 0]);
        r.advance(0.1);
        assert_eq!(r.counters(), [125, 125]);
        assert_eq!(r.status()[0], (false, false, 0));
    }

    #[test]
    fn a_real_controller_ramps_up_stops_short_by_its_deadband_and_creeps() {
        let c = Controller {
            deadband: 2.0,
            ramp_ms: 40.0,
            position_speed: 20.0,
            creep_pulses: 1.0,
            status: true,
        };
        let mut r = robot(c);
        r.set_speeds([20, 20]);
        // 10 ms into a 40 ms ramp to 20: a quarter of the speed.
        r.advance(0.01);
        assert_eq!(r.current_speeds(), [5, 5]);
        r.set_speeds([0, 0]);
        r.advance(0.1);
        r.set_counters([0, 0]);
        r.set_target([125, -125]);
        let mut t = 0.0;
        while r.moving() && t < 1.0 {
            r.advance(0.001);
            t += 0.001;
        }
        let stopped = r.counters();
        // Stopped at the edge of the deadband: 2 pulses short of the target.
        assert_eq!(stopped, [123, -123]);
        assert!(r.status().iter().all(|w| w.0 && w.1), "{:?}", r.status());
        // Slower than the exact controller's 62.5 ms: the ramp up and down.
        assert!(t > 0.08, "took {t} s");
        // 30 ms later the counters have crept a pulse on, the way each wheel went.
        r.advance(0.05);
        assert_eq!(r.counters(), [stopped[0] + 1, stopped[1] - 1]);
        r.advance(0.5);
        assert_eq!(r.counters(), [stopped[0] + 1, stopped[1] - 1]);
    }

    #[test]
    fn opposite_speeds_turn_on_the_spot() {
        let mut r = robot(Controller::EXACT);
        let (x0, h0) = (r.x, r.heading);
        // Each wheel 0.8 cm in 0.1 s, opposite: a turn of 1.6 / 5.3 rad.
        r.set_speeds([-10, 10]);
        r.advance(0.1);
        assert!((r.heading - h0 - 1.6 / WHEEL_BASE_CM).abs() < 1e-9);
        assert!((r.x - x0).abs() < 1e-9);
        assert_eq!(r.counters(), [-100, 100]);
    }

    #[test]
    fn a_mover_appears_on_the_step_clock_is_seen_and_stalls_the_wheels() {
        // A disc of radius 2 that appears at step 10 (0.45 s of robot time at 20 Hz), 8 cm
        // ahead of the robot's centre.
        let w = World::parse(
            "name = \"t\"\nouter = [[0, 0], [100, 0], [100, 100], [0, 100], [0, 0]]\n\
             [start]\nx = 50.0\ny = 50.0\nheading_deg = 0.0\n\
             [[mover]]\ndisc = 2.0\nat = [58, 50]\nappears = 10\n",
            Path::new("t.toml"),
        )
        .unwrap();
        let mut r = EmuRobot::new(w, Calibration::default(), Controller::EXACT, 0.0, 1);
        assert_eq!(r.step(), 1);
        let before = r.proximity();
        r.advance(0.5);
        assert_eq!(r.step(), 11);
        let after = r.proximity();
        assert!(
            after[2].min(after[3]) > before[2].max(before[3]) + 100,
            "{before:?} then {after:?}"
        );
        // Driving at it: the wheels stall a sub-step short of the body touching it (centre
        // at 58 − 2 − 2.75 = 53.25).
        r.set_speeds([20, 20]);
        r.advance(2.0);
        assert!(r.x <= 53.25 && r.x > 53.25 - 0.1, "{}", r.x);
    }

    #[test]
    fn a_wall_stalls_the_wheels_and_the_front_sensors_see_it() {
        let mut r = robot(Controller::default());
        let far = r.proximity();
        r.set_speeds([20, 20]);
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
