//! One robot learning online: the paper's steps 2-11 as the pipeline runs them, one component
//! after another, with each component's own random stream.

use crate::config::RunConfig;
use somnav_interfaces::config::Learning;
use somnav_interfaces::{Input, Stream};
use somnav_metrics::StepRecord;
use somnav_node::live::{Change, flatten};
use somnav_q_learner::{MotorMap, Selector, reward};
use somnav_sensory_map::{Presentation, SensoryMap, SensoryMapSpec};
use somnav_sim::{Body, WORLD, World, WorldError};

/// Body, sensory map and motor map of one run, wired as the process graph wires them:
/// SensorFrame → sensory map → Presentation → motor map → Action → body.
pub struct Agent {
    body: Body,
    map: Box<dyn SensoryMap>,
    /// The config the map runs by, as changed live.
    map_cfg: SensoryMapSpec,
    motor: MotorMap,
    /// Who learns, as changed live.
    learning: Learning,
    percept: Presentation,
    x: Input,
    collided: bool,
    /// The body's changes still to come (`world`), in step order: each applied where the
    /// simulator applies it, before the move that leads to the frame of its step.
    body_changes: std::collections::VecDeque<Change>,
    /// The body's changes refused (the new world's walls or movers stood on the robot), each
    /// with its step and why: the run went on in the world it was in.
    refused: Vec<(u64, String)>,
}

impl Agent {
    /// A fresh robot in `world`, every component seeded from `seed` on its own stream.
    pub fn new(cfg: &RunConfig, world: World, seed: u64) -> Result<Agent, WorldError> {
        let mut body = Body::new(world, cfg.robot.clone(), Stream::World.seed(seed))?;
        let x = body.sense();
        Ok(Agent {
            body,
            map: cfg
                .sensory_map
                .build(Stream::MapInit.seed(seed), cfg.robot.sensors),
            map_cfg: cfg.sensory_map.clone(),
            motor: MotorMap::new(cfg.q_learner.clone(), Stream::ActionSelection.seed(seed)),
            learning: cfg.learning.clone(),
            percept: Presentation::default(),
            x,
            collided: false,
            body_changes: Default::default(),
            refused: Vec::new(),
        })
    }

    /// Moves the robot into another body (a new world): the maps keep what they learnt, and
    /// the pending transition ends so no Q update spans two bodies.
    pub fn replace_body(&mut self, mut body: Body) {
        self.x = body.sense();
        self.body = body;
        self.collided = false;
        self.motor.end_transition();
    }

    /// One step: present x(t) (eq. 1, 2, 6), close the previous transition and choose a(t)
    /// (eq. 3-5, 7-9), execute it, and sense x(t+1).
    pub fn step(&mut self, learn_sensory: bool, learn_motor: bool) -> StepRecord {
        self.map.present(&self.x, learn_sensory, &mut self.percept);
        let d = self.motor.process(
            self.percept.winner,
            &self.percept.activations,
            self.collided,
            learn_motor,
        );
        // A growing map's insertions and removals, after the step (as the q-learner does).
        for &c in &self.percept.changes {
            self.motor.apply(c);
        }
        // The body's changes due at the next step: the move to it is made in the new world.
        while let Some(c) = self
            .body_changes
            .pop_front_if(|c| c.at <= self.body.step() + 1)
        {
            // A world whose walls stand on the robot is refused: it goes on where it is.
            if let Err(why) = self.apply(&c) {
                self.refused.push((self.body.step() + 1, why));
            }
        }
        let collided = self.body.execute(d.action).collided;
        self.collided = collided;
        self.x = self.body.sense();
        StepRecord {
            action: d.action,
            collided,
            reward: reward(d.action, collided),
            quantization_error: self.percept.quantization_error,
            map_size: self.map.len() as u32,
        }
    }

    /// Runs `steps` steps under the scheme of `cfg.learning`, applying the changes of
    /// `cfg.change` at their steps as the graph's processes do, calling `each` with every
    /// record and the agent after the step (for traces).
    pub fn run_scheme(
        &mut self,
        cfg: &RunConfig,
        steps: u64,
        mut each: impl FnMut(StepRecord, &Agent),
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
            let r = self.step(phase.sensory, phase.motor);
            each(r, self);
        }
    }

    /// Applies a live change to the part that owns its key, as that part's process does.
    pub fn apply(&mut self, c: &Change) -> Result<(), String> {
        if c.key == WORLD.name {
            return self.body.rehome(somnav_sim::world_change::load(&c.value)?);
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

    /// The input x(t+1) sensed after the last step, which the next step presents.
    pub fn input(&self) -> Input {
        self.x
    }

    /// The body (pose, world) for traces and tests.
    pub fn body(&self) -> &Body {
        &self.body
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
        agent.run_scheme(cfg, 60, |_, a| {
            let b = a.body();
            after.push((b.step(), b.world().name.clone(), b.pose()));
        });
        (agent, after)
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
