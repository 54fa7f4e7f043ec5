//! One robot learning online: the paper's steps 2-11 as the pipeline runs them, one component
//! after another, with each component's own random stream.

use crate::config::RunConfig;
use somnav_interfaces::config::Learning;
use somnav_interfaces::{Input, Stream};
use somnav_metrics::StepRecord;
use somnav_node::live::{Change, flatten};
use somnav_q_learner::{MotorMap, Selector, reward};
use somnav_sensory_map::{Presentation, SensoryMap, SensoryMapSpec};
use somnav_sim::{Body, World, WorldError};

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
        let changes = flatten(&cfg.change);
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
