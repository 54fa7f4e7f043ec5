//! One robot learning online: the paper's steps 2-11 as the pipeline runs them, one component
//! after another, with each component's own random stream.

use crate::config::RunConfig;
use somnav_interfaces::config::Learning;
use somnav_interfaces::{Input, Stream};
use somnav_metrics::StepRecord;
use somnav_node::live::{Change, flatten};
use somnav_q_learner::{MotorMap, Selector, reward};
use somnav_sensory_map::{Presentation, SensoryMap, SensoryMapSpec};
use somnav_sim::fleet::{Placed, as_framed, others};
use somnav_sim::{Body, WORLD, World, WorldError};
use somnav_world::geometry::P2;

/// One robot of the agent: its body, what it senses and whether its last move collided.
struct Robot {
    body: Body,
    x: Input,
    collided: bool,
}

/// Bodies, sensory map and motor map of one run, wired as the process graph wires them:
/// SensorFrame → sensory map → Presentation → motor map → Action → body. A fleet's robots
/// (`[[fleet]]`) share the two maps: each step every robot's frame is presented and decided
/// in the fleet's order, then every robot moves, each seeing the others sharing its world
/// where they stood before the step.
pub struct Agent {
    robots: Vec<Robot>,
    /// Which robots are in the shared world (they sense and collide with each other).
    shared: Vec<bool>,
    map: Box<dyn SensoryMap>,
    /// The config the map runs by, as changed live.
    map_cfg: SensoryMapSpec,
    motor: MotorMap,
    /// Who learns, as changed live.
    learning: Learning,
    percept: Presentation,
    /// The records of the last step, one per robot.
    records: Vec<StepRecord>,
    /// The body's changes still to come (`world`), in step order: each applied where the
    /// simulator applies it, before the move that leads to the frame of its step.
    body_changes: std::collections::VecDeque<Change>,
    /// The body's changes refused (the new world's walls or movers stood on a robot), each
    /// with its step and why: the run went on in the world it was in.
    refused: Vec<(u64, String)>,
}

impl Agent {
    /// A fresh robot in `world`, every component seeded from `seed` on its own stream.
    pub fn new(cfg: &RunConfig, world: World, seed: u64) -> Result<Agent, WorldError> {
        let body = Body::new(world, cfg.robot.clone(), Stream::World.seed(seed))?;
        Ok(Agent::with_bodies(cfg, vec![body], vec![true], seed))
    }

    /// A fresh fleet of robots `placed`, in the fleet's order (robot 0's noise is the lone
    /// robot's). Refused, with the robot at fault and why, if a start is not free.
    pub fn fleet(cfg: &RunConfig, placed: &[Placed], seed: u64) -> Result<Agent, (usize, String)> {
        let bodies = somnav_sim::fleet::bodies(placed, &cfg.robot, seed)?;
        let shared = placed.iter().map(|p| p.shared).collect();
        Ok(Agent::with_bodies(cfg, bodies, shared, seed))
    }

    fn with_bodies(cfg: &RunConfig, bodies: Vec<Body>, shared: Vec<bool>, seed: u64) -> Agent {
        let robots = bodies
            .into_iter()
            .map(|mut body| Robot {
                x: body.sense(),
                body,
                collided: false,
            })
            .collect();
        Agent {
            robots,
            shared,
            map: cfg
                .sensory_map
                .build(Stream::MapInit.seed(seed), cfg.robot.sensors),
            map_cfg: cfg.sensory_map.clone(),
            motor: MotorMap::new(cfg.q_learner.clone(), Stream::ActionSelection.seed(seed)),
            learning: cfg.learning.clone(),
            percept: Presentation::default(),
            records: Vec::new(),
            body_changes: Default::default(),
            refused: Vec::new(),
        }
    }

    /// Moves the lone robot (robot 0) into another body (a new world): the maps keep what
    /// they learnt, and its pending transition ends so no Q update spans two bodies. A
    /// fleet's other robots stay behind: robot 0 goes on alone (a deployment of what the
    /// fleet learnt).
    pub fn replace_body(&mut self, mut body: Body) {
        self.robots.truncate(1);
        self.shared.truncate(1);
        let r = &mut self.robots[0];
        r.x = body.sense();
        r.body = body;
        r.collided = false;
        self.motor.seat(0);
        self.motor.end_transition();
    }

    /// One step of every robot: in the fleet's order, present x(t) (eq. 1, 2, 6), close its
    /// previous transition and choose a(t) (eq. 3-5, 7-9); then each executes its action and
    /// senses x(t+1). The records of the step, one per robot in order.
    pub fn step(&mut self, learn_sensory: bool, learn_motor: bool) -> &[StepRecord] {
        self.records.clear();
        for (k, robot) in self.robots.iter().enumerate() {
            self.map.present(&robot.x, learn_sensory, &mut self.percept);
            self.motor.seat(k);
            let d = self.motor.process(
                self.percept.winner,
                &self.percept.activations,
                robot.collided,
                learn_motor,
            );
            // A growing map's insertions and removals, after the step (as the q-learner does).
            for &c in &self.percept.changes {
                self.motor.apply(c);
            }
            self.records.push(StepRecord {
                action: d.action,
                collided: false,
                reward: 0.0,
                quantization_error: self.percept.quantization_error,
                map_size: self.map.len() as u32,
            });
        }
        // The body's changes due at the next step: the move to it is made in the new world.
        let next = self.robots[0].body.step() + 1;
        while let Some(c) = self.body_changes.pop_front_if(|c| c.at <= next) {
            self.apply_to_bodies(&c, next);
        }
        if self.robots.len() > 1 {
            let at: Vec<P2> = self
                .robots
                .iter()
                .map(|r| as_framed(r.body.pose().pos))
                .collect();
            for (k, r) in self.robots.iter_mut().enumerate() {
                r.body.set_others(others(&at, &self.shared, k));
            }
        }
        for (robot, rec) in self.robots.iter_mut().zip(&mut self.records) {
            let collided = robot.body.execute(rec.action).collided;
            robot.collided = collided;
            robot.x = robot.body.sense();
            rec.collided = collided;
            rec.reward = reward(rec.action, collided);
        }
        &self.records
    }

    /// A change of world, applied to each robot of the shared world where it stands; one
    /// whose place is not free there is refused and goes on where it was.
    fn apply_to_bodies(&mut self, c: &Change, step: u64) {
        let world = match somnav_sim::world_change::load(&c.value) {
            Ok(w) => w,
            Err(why) => return self.refused.push((step, why)),
        };
        let fleet = self.robots.len() > 1;
        for (k, robot) in self.robots.iter_mut().enumerate() {
            if !self.shared[k] {
                continue;
            }
            if let Err(why) = robot.body.rehome(world.clone()) {
                let why = if fleet {
                    format!("robot {}: {why}", k + 1)
                } else {
                    why
                };
                self.refused.push((step, why));
            }
        }
    }

    /// Runs `steps` steps under the scheme of `cfg.learning`, applying the changes of
    /// `cfg.change` at their steps as the graph's processes do, calling `each` with every
    /// robot's index and record and the agent after the step (for traces).
    pub fn run_scheme(
        &mut self,
        cfg: &RunConfig,
        steps: u64,
        mut each: impl FnMut(usize, StepRecord, &Agent),
    ) {
        let (body, changes): (Vec<Change>, Vec<Change>) = flatten(&cfg.change)
            .into_iter()
            .partition(|c| c.key == WORLD.name);
        self.body_changes = body.into();
        let mut due = changes.iter().peekable();
        for t in 1..=steps {
            while let Some(c) = due.next_if(|c| c.at <= t) {
                // Checked with the config in order (`RunConfig::validate`): none is refused
                // here; were one, the graph's owner would go on without it too.
                let _ = self.apply(c);
            }
            let phase = self.learning.phase(t);
            self.motor.set_selector(if phase.random_policy {
                Selector::Random
            } else {
                self.motor.config().selector
            });
            self.step(phase.sensory, phase.motor);
            for k in 0..self.records.len() {
                each(k, self.records[k], self);
            }
        }
    }

    /// Applies a live change to the part that owns its key, as that part's process does.
    pub fn apply(&mut self, c: &Change) -> Result<(), String> {
        if c.key == WORLD.name {
            let world = somnav_sim::world_change::load(&c.value)?;
            return self.robots[0].body.rehome(world);
        }
        match c.key.split_once('.') {
            Some(("sensory_map", _)) => somnav_sensory_map::apply(
                c,
                self.map.as_mut(),
                &mut self.map_cfg,
                &mut self.learning,
            ),
            // The sensory map and the q-learner each hold the learning set-up; here it is one.
            Some(("q_learner" | "learning", _)) => {
                let from = self.motor.learning_steps();
                somnav_q_learner::apply(c, &mut self.motor, &mut self.learning, from)
            }
            _ => Err(format!("{}: no part of the robot owns it", c.key)),
        }
    }

    /// The body's changes refused so far: the step each was due at, and why.
    pub fn refused(&self) -> &[(u64, String)] {
        &self.refused
    }

    /// The input x(t+1) robot 0 sensed after the last step, which the next step presents.
    pub fn input(&self) -> Input {
        self.robots[0].x
    }

    /// Robot 0's body (pose, world) for traces and tests.
    pub fn body(&self) -> &Body {
        &self.robots[0].body
    }

    /// Robot `k`'s body.
    pub fn body_of(&self, k: usize) -> &Body {
        &self.robots[k].body
    }

    /// How many robots it has.
    pub fn robots(&self) -> usize {
        self.robots.len()
    }

    /// The sensory map.
    pub fn map(&self) -> &dyn SensoryMap {
        self.map.as_ref()
    }

    /// The motor map.
    pub fn motor(&self) -> &MotorMap {
        &self.motor
    }

    /// The motor map, to change its selector for a deployment.
    pub fn motor_mut(&mut self) -> &mut MotorMap {
        &mut self.motor
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use somnav_interfaces::Action;
    use std::path::{Path, PathBuf};

    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
    }

    /// World 1's run, changing to the world file `to` at step 40.
    fn changing_to(to: &Path) -> RunConfig {
        let w1 = root().join("config/worlds/world1.toml");
        toml::from_str(&format!(
            "world = \"{}\"\n[[change]]\nat = 40\nset = {{ world = \"{}\" }}\n",
            w1.display(),
            to.display()
        ))
        .unwrap()
    }

    /// After each of 60 steps: the body's step, its world's name and where it is.
    fn run(cfg: &RunConfig) -> (Agent, Vec<(u64, String, somnav_sim::Pose)>) {
        let mut agent = Agent::new(cfg, World::load(&cfg.world).unwrap(), 1).unwrap();
        let mut after = Vec::new();
        agent.run_scheme(cfg, 60, |_, _, a| {
            let b = a.body();
            after.push((b.step(), b.world().name.clone(), b.pose()));
        });
        (agent, after)
    }

    /// World 1's run with a fleet of `robots` (a name and a start each).
    fn fleet_of(robots: &[(&str, f64, f64, f64)]) -> (RunConfig, Vec<Placed>) {
        let w1 = root().join("config/worlds/world1.toml");
        let mut text = format!("world = \"{}\"\n", w1.display());
        for (name, x, y, h) in robots {
            text += &format!(
                "[[fleet]]\nname = \"{name}\"\nstart = {{ x = {x}, y = {y}, heading_deg = {h} }}\n"
            );
        }
        let cfg: RunConfig = toml::from_str(&text).unwrap();
        cfg.validate().unwrap();
        let world = World::load(&cfg.world).unwrap();
        let placed = cfg
            .fleet
            .iter()
            .map(|r| Placed {
                world: world.clone(),
                start: r.start,
                shared: true,
            })
            .collect();
        (cfg, placed)
    }

    fn records(agent: &mut Agent, cfg: &RunConfig, steps: u64) -> Vec<(usize, StepRecord)> {
        let mut out = Vec::new();
        agent.run_scheme(cfg, steps, |k, r, _| out.push((k, r)));
        out
    }

    fn agent_start(x: f64, deg: f64) -> somnav_sim::Pose {
        somnav_sim::Pose {
            pos: P2::new(x, 50.0),
            heading: deg.to_radians(),
        }
    }

    #[test]
    fn a_fleet_of_one_is_the_lone_robot() {
        let (cfg, placed) = fleet_of(&[("a", 10.0, 10.0, 30.0)]);
        let mut one = Agent::fleet(&cfg, &placed, 3).unwrap();
        let lone_cfg: RunConfig = RunConfig {
            fleet: Vec::new(),
            ..cfg.clone()
        };
        let mut lone = Agent::new(&lone_cfg, World::load(&cfg.world).unwrap(), 3).unwrap();
        assert_eq!(
            records(&mut one, &cfg, 400),
            records(&mut lone, &lone_cfg, 400)
        );
        assert_eq!(one.body().pose(), lone.body().pose());
    }

    #[test]
    fn a_fleet_steps_every_robot_in_order_and_they_meet_each_other() {
        // Two robots 6 cm apart, facing each other: each senses the other straight ahead, and
        // a forward move into the other collides.
        let (cfg, placed) = fleet_of(&[("a", 37.0, 50.0, 0.0), ("b", 43.0, 50.0, 180.0)]);
        let mut agent = Agent::fleet(&cfg, &placed, 1).unwrap();
        assert_eq!(agent.robots(), 2);
        let front = |a: &Agent, k: usize| a.body_of(k).readings_exact()[1];
        let before = (front(&agent, 0), front(&agent, 1));
        assert_eq!(
            before,
            (1.0, 1.0),
            "nobody has seen anybody before the first step"
        );
        // Until one robot has driven forward into the other (0.5 cm between the bodies, a
        // step is 1 cm): that move collides, every other is free.
        let mut met = false;
        while !met {
            let rs = agent.step(true, true).to_vec();
            assert_eq!(rs.len(), 2);
            for r in &rs {
                met |= r.action == Action::Forward;
                assert_eq!(r.collided, r.action == Action::Forward, "{rs:?}");
            }
            if !met {
                // Turned or backed off: back to the start, to try again.
                agent.robots[0].body.set_pose(agent_start(37.0, 0.0));
                agent.robots[1].body.set_pose(agent_start(43.0, 180.0));
            }
        }
        // Each has the other where it stood, straight ahead: it reads it.
        assert!(front(&agent, 0) < 0.5 && front(&agent, 1) < 0.5);
        // Twenty steps of two robots: a record per robot per step, in the fleet's order.
        let all = records(&mut agent, &cfg, 20);
        assert_eq!(all.len(), 40);
        assert!(all.chunks(2).all(|p| p[0].0 == 0 && p[1].0 == 1));
        // Never inside each other: the two centres stay at least two radii apart, less the
        // one step a robot may take into the other's old place as it drives off.
        let gap = (agent.body_of(0).pose().pos - agent.body_of(1).pose().pos).norm();
        assert!(
            gap > 2.0 * cfg.robot.radius - cfg.robot.step_cm - 0.5,
            "{gap}"
        );
        // The same seed, the same run.
        let mut one = Agent::fleet(&cfg, &placed, 1).unwrap();
        let mut two = Agent::fleet(&cfg, &placed, 1).unwrap();
        assert_eq!(records(&mut one, &cfg, 50), records(&mut two, &cfg, 50));
    }

    #[test]
    fn a_fleet_refuses_robots_on_each_other_and_robots_it_cannot_simulate() {
        let (cfg, placed) = fleet_of(&[("a", 37.0, 50.0, 0.0), ("b", 40.0, 50.0, 180.0)]);
        let (i, m) = Agent::fleet(&cfg, &placed, 1).err().unwrap();
        assert_eq!(i, 1);
        assert!(m.contains("overlap"), "{m}");
        let mut k = cfg.clone();
        k.fleet[1].body = somnav_node::payload::BodyKind::KHEPERA;
        k.fleet[1].port = Some("/dev/ttyUSB0".into());
        assert!(
            k.validate()
                .unwrap_err()
                .contains("[[fleet]] 2: body = \"khepera\"")
        );
        let mut twice = cfg.clone();
        twice.fleet[1].name = "a".into();
        assert!(
            twice
                .validate()
                .unwrap_err()
                .contains("[[fleet]] 2: name = \"a\"")
        );
    }

    #[test]
    fn a_world_change_takes_the_robot_where_it_stands_from_the_frame_of_its_step() {
        let cfg = changing_to(&root().join("config/worlds/world1-rearranged.toml"));
        let (agent, after) = run(&cfg);
        assert!(agent.refused().is_empty(), "{:?}", agent.refused());
        // After step 38 the body stands at step 39 in world 1; the move of step 39 is made in
        // the new world, whose frame of step 40 is the first it senses (as the simulator).
        assert_eq!(after[37].0, 39);
        assert!(
            after[37].1.starts_with("world 1: training arena"),
            "{}",
            after[37].1
        );
        assert_eq!(after[38].0, 40);
        assert!(
            after[38].1.starts_with("world 1, rearranged"),
            "{}",
            after[38].1
        );
        // Where it stood: one step (1 cm and its noise) or none from there.
        assert!((after[38].2.pos - after[37].2.pos).norm() < 1.2);
    }

    #[test]
    fn a_world_whose_walls_stand_on_the_robot_is_refused_and_the_run_goes_on() {
        let dir = std::env::temp_dir().join(format!("somnav-agent-world-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A room far from world 1's start corner: the robot, near (10, 10), is outside it.
        let far = dir.join("far.toml");
        std::fs::write(
            &far,
            "name = \"far\"\nouter = [[50, 30], [80, 30], [80, 60], [50, 60], [50, 30]]\n\
             [start]\nx = 60.0\ny = 40.0\nheading_deg = 0.0\n",
        )
        .unwrap();
        let (agent, after) = run(&changing_to(&far));
        assert_eq!(agent.refused().len(), 1);
        let (step, why) = &agent.refused()[0];
        assert_eq!(*step, 40);
        assert!(
            why.contains("lies outside") && why.contains("far.toml"),
            "{why}"
        );
        assert!(
            after
                .iter()
                .all(|a| a.1.starts_with("world 1: training arena"))
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
