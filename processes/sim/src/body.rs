//! The simulated Khepera: a disc with wedge IR sensors — the paper's three, or the Khepera's
//! ring of eight at their places on the body — that executes the four moves.
//!
//! `Body` is the sensor source and the body of the pipeline in one: `sense` gives x(t),
//! `execute` carries out a(t) and says whether it collided (the pain of eq. 5).

use crate::RobotSpec;
use crate::grid::SegmentGrid;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;
use somnav_interfaces::{Action, Input, MAX_SENSORS};
use somnav_world::geometry::{P2, Segment, Wedge, unit};
use somnav_world::{Shape, World, WorldError};

/// Position (cm) and heading (radians, counter-clockwise from +x) of the robot's centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Centre.
    pub pos: P2,
    /// Heading, radians.
    pub heading: f64,
}

/// What executing one action did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outcome {
    /// The move would have made the body intersect an obstacle and was not executed.
    pub collided: bool,
}

/// The simulated robot in its world, with its own noise stream and the step it is at (the
/// clock the world's movers go by).
#[derive(Debug, Clone)]
pub struct Body {
    world: World,
    grid: SegmentGrid,
    spec: RobotSpec,
    pose: Pose,
    rng: Pcg64Mcg,
    step: u64,
    /// The fleet's other robots in this world, where their last frames put them: discs of
    /// the robot's radius it senses and collides with as with movers.
    others: Vec<Shape>,
}

impl Body {
    /// Places the robot at the world's start pose; fails if the start is not free.
    pub fn new(world: World, spec: RobotSpec, seed: u64) -> Result<Body, WorldError> {
        spec.validate().map_err(|message| WorldError {
            path: world.source.clone(),
            line: None,
            message,
        })?;
        let start = P2::new(world.start.x, world.start.y);
        let clearance = world.clearance(&start);
        if clearance < spec.radius {
            return Err(WorldError {
                path: world.source.clone(),
                line: Some(world.start_line),
                message: format!(
                    "the start ({}, {}) is not free: the body (radius {} cm) overlaps a wall {:.2} cm away; move the start at least {} cm from every wall",
                    start.x, start.y, spec.radius, clearance, spec.radius
                ),
            });
        }
        // No mover may stand on the robot at the first step.
        if let Some((m, d)) = world
            .movers
            .iter()
            .filter_map(|m| Some((m, m.at(1)?.distance_to_point(&start))))
            .find(|(_, d)| *d < spec.radius)
        {
            return Err(WorldError {
                path: world.source.clone(),
                line: Some(m.line),
                message: format!(
                    "the mover is {d:.2} cm from the robot's start ({}, {}) at step 1: it \
                     overlaps the body (radius {} cm); move it at least {} cm away, or let it \
                     appear later",
                    start.x, start.y, spec.radius, spec.radius
                ),
            });
        }
        let reach = spec.radius + spec.range.max(spec.max_move());
        let grid = SegmentGrid::build(&world.segments, world.bounds, reach);
        let pose = Pose {
            pos: start,
            heading: world.start.heading_deg.to_radians(),
        };
        Ok(Body {
            world,
            grid,
            spec,
            pose,
            rng: Pcg64Mcg::seed_from_u64(seed),
            step: 1,
            others: Vec::new(),
        })
    }

    /// The step the body is at: the next `sense` reads the world of this step, the next
    /// `execute` moves in it (and the clock goes on to the next).
    pub fn step(&self) -> u64 {
        self.step
    }

    /// Sets the step (a body that starts or goes on later than step 1).
    pub fn set_step(&mut self, step: u64) {
        self.step = step;
    }

    /// The movers there at the body's step, where they are, and the fleet's other robots.
    fn movers(&self) -> impl Iterator<Item = Shape> + '_ {
        self.world
            .movers
            .iter()
            .filter_map(|m| m.at(self.step))
            .chain(self.others.iter().copied())
    }

    /// Puts the fleet's other robots sharing this world at `centres` (each a disc of this
    /// robot's radius: a fleet's robots are of one `[robot]`), for the next move and sense.
    /// One that stands on this robot lets it move only away, as a mover does.
    pub fn set_others(&mut self, centres: impl IntoIterator<Item = P2>) {
        let radius = self.spec.radius;
        self.others.clear();
        self.others.extend(
            centres
                .into_iter()
                .map(|centre| Shape::Disc { centre, radius }),
        );
    }

    /// The current pose.
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// The world the robot is in.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The robot's body and sensor description.
    pub fn spec(&self) -> &RobotSpec {
        &self.spec
    }

    /// Noise-free normalised readings at the current pose, in [0, 1] (1 = free): the first
    /// n of the array.
    pub fn readings_exact(&self) -> [f64; MAX_SENSORS] {
        let segs = self.grid.near(&self.pose.pos, &self.world.segments);
        let half = self.spec.wedge_half_deg.to_radians();
        let mut out = [1.0; MAX_SENSORS];
        for (k, bearing) in self.spec.sensor_bearings_deg.iter().enumerate() {
            // A sensor on the rim reads from where it sits; the paper's three from the
            // centre, less the radius: both the distance from the body's surface.
            let (apex, surface) = match self.spec.sensor_places_deg.get(k) {
                Some(place) => (
                    self.pose.pos + unit(self.pose.heading + place.to_radians()) * self.spec.radius,
                    0.0,
                ),
                None => (self.pose.pos, self.spec.radius),
            };
            let wedge = Wedge::new(apex, self.pose.heading + bearing.to_radians(), half);
            let walls = segs
                .iter()
                .filter_map(|s| wedge.distance_to(s))
                .fold(f64::INFINITY, f64::min);
            let nearest = self
                .movers()
                .filter_map(|m| m.seen_by(&wedge))
                .fold(walls, f64::min);
            // Distance from the body surface, clipped to the range, normalised.
            out[k] = ((nearest - surface) / self.spec.range).clamp(0.0, 1.0);
        }
        out
    }

    /// The sensory situation x(t): the n readings plus Gaussian noise, clipped to [0, 1].
    pub fn sense(&mut self) -> Input {
        let exact = self.readings_exact();
        // A validated spec (`Body::new` checks it) has 3 or 8.
        let mut x = Input::zeros(self.spec.sensors);
        for (k, e) in exact.iter().take(self.spec.sensors).enumerate() {
            let noisy = e + self.gauss(self.spec.sensor_noise);
            x[k] = noisy.clamp(0.0, 1.0) as f32;
        }
        x
    }

    fn gauss(&mut self, sigma: f64) -> f64 {
        if sigma > 0.0 {
            let z: f64 = StandardNormal.sample(&mut self.rng);
            sigma * z
        } else {
            0.0
        }
    }

    /// Executes one action with motion noise, in the world of the body's step; a move into
    /// an obstacle is not executed. The clock goes on to the next step.
    pub fn execute(&mut self, action: Action) -> Outcome {
        let outcome = self.act(action);
        self.step += 1;
        outcome
    }

    fn act(&mut self, action: Action) -> Outcome {
        let turn = self.spec.turn_deg.to_radians();
        match action {
            Action::TurnLeft | Action::TurnRight => {
                let sign = if action == Action::TurnLeft {
                    1.0
                } else {
                    -1.0
                };
                let noise = self.gauss(self.spec.turn_noise_deg.to_radians());
                // A disc turning in place sweeps no new area: a turn never collides.
                self.pose.heading = wrap_angle(self.pose.heading + sign * turn + noise);
                Outcome { collided: false }
            }
            Action::Forward | Action::Backward => {
                let sign = if action == Action::Forward { 1.0 } else { -1.0 };
                let len = (self.spec.step_cm + self.gauss(self.spec.step_noise_cm)).max(0.0);
                let drift = self.gauss(self.spec.drift_noise_deg.to_radians());
                let to = self.pose.pos + unit(self.pose.heading) * (sign * len);
                if self.sweep_hits(&self.pose.pos, &to, len) {
                    return Outcome { collided: true };
                }
                self.pose.pos = to;
                self.pose.heading = wrap_angle(self.pose.heading + drift);
                Outcome { collided: false }
            }
        }
    }

    /// Whether the body sweeping from `from` to `to` would come closer than its radius to a wall.
    fn sweep_hits(&self, from: &P2, to: &P2, len: f64) -> bool {
        let path = Segment::new(*from, *to);
        let segs: &[Segment] = if len <= self.spec.max_move() {
            self.grid.near(from, &self.world.segments)
        } else {
            &self.world.segments
        };
        let r = self.spec.radius;
        segs.iter().any(|s| s.distance_to_segment(&path) < r)
            || self.movers().any(|m| {
                let before = m.distance_to_point(from);
                if before < r {
                    // It came onto the robot: a move away from it is free, one that does
                    // not get further from it hits it.
                    m.distance_to_point(to) <= before
                } else {
                    m.distance_to_segment(&path) < r
                }
            })
    }

    /// Puts the body, where it stands, into `world` (the world changed while it learns): its
    /// pose, noise stream and step go on. Refused, the body left as it was, if its place is
    /// not free there: outside the outer wall, closer than its radius to a wall piece, or
    /// under a mover there at its step.
    pub fn rehome(&mut self, world: World) -> Result<(), String> {
        let (q, r) = (self.pose.pos, self.spec.radius);
        let at = format!("the robot's place ({:.2}, {:.2})", q.x, q.y);
        let file = world.source.display().to_string();
        if !world.contains(&q) {
            return Err(format!("{at} lies outside {file}'s outer wall"));
        }
        let clearance = world.clearance(&q);
        if clearance < r {
            return Err(format!(
                "{at} is not free in {file}: a wall {clearance:.2} cm from its centre (its \
                 radius is {r} cm); change the world where the robot is not, or at another step"
            ));
        }
        if let Some(m) = world
            .movers
            .iter()
            .find(|m| m.at(self.step).is_some_and(|s| s.distance_to_point(&q) < r))
        {
            return Err(format!(
                "{at} is not free in {file}: the mover of line {} is there at step {}",
                m.line, self.step
            ));
        }
        self.put_in(world);
        Ok(())
    }

    /// Puts the body into `world` unchecked: a restart's, whose saved pose is restored (and
    /// checked) next, in that world.
    pub fn put_in(&mut self, world: World) {
        let reach = self.spec.radius + self.spec.range.max(self.spec.max_move());
        self.grid = SegmentGrid::build(&world.segments, world.bounds, reach);
        self.world = world;
    }

    /// Puts the robot at `pose` (tests, and a deployment that starts elsewhere).
    pub fn set_pose(&mut self, pose: Pose) {
        self.pose = pose;
    }

    /// Where the robot is and its noise stream: what a restarted body must go on from.
    pub fn state(&self) -> BodyState {
        BodyState {
            x: self.pose.pos.x,
            y: self.pose.pos.y,
            heading: self.pose.heading,
            noise: self.rng.clone(),
        }
    }

    /// Goes on from `state`; refused (the message says why) if its pose is not free here.
    pub fn restore(&mut self, state: BodyState) -> Result<(), String> {
        let pos = P2::new(state.x, state.y);
        let clearance = self.world.clearance(&pos);
        if !(state.x.is_finite() && state.y.is_finite() && state.heading.is_finite())
            || clearance < self.spec.radius
        {
            return Err(format!(
                "the saved pose ({}, {}) is not free in this world (another world file?)",
                state.x, state.y
            ));
        }
        self.pose = Pose {
            pos,
            heading: state.heading,
        };
        self.rng = state.noise;
        Ok(())
    }
}

/// A body's state between steps (see [`Body::state`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BodyState {
    /// Centre, cm.
    pub x: f64,
    /// Centre, cm.
    pub y: f64,
    /// Heading, radians.
    pub heading: f64,
    /// The noise stream, where the next reading draws from.
    pub noise: Pcg64Mcg,
}

/// Wraps an angle to (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut r = a % t;
    if r > std::f64::consts::PI {
        r -= t;
    } else if r <= -std::f64::consts::PI {
        r += t;
    }
    r
}

#[cfg(test)]
mod tests;
