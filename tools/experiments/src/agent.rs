//! One robot learning online: the paper's steps 2-11 as the pipeline runs them, one component
//! after another, with each component's own random stream.

use crate::config::RunConfig;
use somnav_interfaces::{Input, Stream};
use somnav_metrics::StepRecord;
use somnav_q_learner::{MotorMap, Selector, reward};
use somnav_sensory_map::{Percept, SensoryMap};
use somnav_sim::{Body, World, WorldError};

/// Body, sensory map and motor map of one run, wired as the process graph wires them:
/// SensorFrame → sensory map → Percept → motor map → Action → body.
pub struct Agent {
    body: Body,
    map: Box<dyn SensoryMap>,
    motor: MotorMap,
    percept: Percept,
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
            map: cfg.sensory_map.build(Stream::MapInit.seed(seed)),
            motor: MotorMap::new(cfg.q_learner.clone(), Stream::ActionSelection.seed(seed)),
            percept: Percept::default(),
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

    /// Runs `steps` steps under the scheme of `cfg.learning`, calling `each` with every record
    /// and the agent after the step (for traces).
    pub fn run_scheme(
        &mut self,
        cfg: &RunConfig,
        steps: u64,
        mut each: impl FnMut(StepRecord, &Agent),
    ) {
        for t in 1..=steps {
            let phase = cfg.learning.phase(t);
            self.motor.set_selector(if phase.random_policy {
                Selector::Random
            } else {
                cfg.q_learner.selector
            });
            let r = self.step(phase.sensory, phase.motor);
            each(r, self);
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
