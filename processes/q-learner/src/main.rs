//! `somnav-q-learner`: the Motor Map as a process: Percept in, ActionMsg out. A gap in the
//! step sequence or a change of source ends the pending transition: no update spans a restart.

use serde::Deserialize;
use somnav_interfaces::config::{Learning, load};
use somnav_interfaces::ipc::{Task, serve};
use somnav_interfaces::payload::{ActionMsg, Percept};
use somnav_interfaces::process::{self, ProcessError};
use somnav_interfaces::{FileError, Stream};
use somnav_q_learner::{MotorMap, QConfig, Selector};
use std::process::ExitCode;
use std::time::Duration;

/// The keys of the graph config this process reads.
#[derive(Deserialize)]
struct Keys {
    #[serde(default)]
    q_learner: QConfig,
    #[serde(default)]
    learning: Learning,
    #[serde(default = "first_seed")]
    seed: u64,
}

fn first_seed() -> u64 {
    1
}

struct QTask {
    motor: MotorMap,
    learning: Learning,
    selector: Selector,
    last: Option<(u64, u32)>,
    activations: Vec<(u32, f32)>,
}

impl Task for QTask {
    type In = Percept;
    type Out = ActionMsg;

    fn process(&mut self, p: &Percept) -> Option<ActionMsg> {
        if self.last != Some((p.seq.wrapping_sub(1), p.source)) {
            self.motor.end_transition();
        }
        self.last = Some((p.seq, p.source));
        let phase = self.learning.phase(p.seq);
        self.motor.set_selector(if phase.random_policy {
            Selector::Random
        } else {
            self.selector
        });
        self.activations.clear();
        self.activations
            .extend(p.activations().iter().map(|a| (a.neuron, a.y)));
        let d = self
            .motor
            .process(p.winner, &self.activations, p.collided != 0, phase.motor);
        Some(ActionMsg {
            seq: p.seq,
            source: p.source,
            action: d.action.index() as u32,
            winner: p.winner,
            q_values: d.q_values,
            temperature: d.temperature,
            quantization_error: p.quantization_error,
            closed: d.reward.is_some() as u32,
            closed_reward: d.reward.unwrap_or(0.0),
            closed_collided: p.collided,
        })
    }
}

fn main() -> ExitCode {
    process::run("q-learner", |args, node| {
        let keys: Keys = load(&args.config)?;
        keys.q_learner.validate().map_err(|message| {
            ProcessError::Config(FileError {
                path: args.config.clone(),
                line: None,
                message,
            })
        })?;
        let seed = args.seed.unwrap_or(keys.seed);
        let mut task = QTask {
            selector: keys.q_learner.selector,
            motor: MotorMap::new(keys.q_learner, Stream::ActionSelection.seed(seed)),
            learning: keys.learning,
            last: None,
            activations: Vec::new(),
        };
        serve(node, &mut task, Duration::from_millis(50)).map_err(ProcessError::from)
    })
}
