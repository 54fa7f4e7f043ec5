//! `somnav-q-learner`: the Motor Map as a process: Percept in, ActionMsg out. A gap in the
//! step sequence or a change of source ends the pending transition: no update spans a restart.
//! A growing sensory map's insertions and removals arrive in the percepts and are applied after
//! the step, so the Q-rows follow the map's neurons.

use serde::Deserialize;
use somnav_interfaces::Stream;
use somnav_interfaces::checkpoint::Checkpointer;
use somnav_interfaces::config::{CheckpointSpec, Learning, load};
use somnav_interfaces::ipc::{Task, serve};
use somnav_interfaces::payload::{ActionMsg, Percept};
use somnav_interfaces::process::{self, ProcessError};
use somnav_q_learner::{MotorMap, QConfig, QState, Selector};
use std::process::ExitCode;
use std::time::Duration;

/// The keys of the graph config this process reads.
#[derive(Deserialize)]
struct Keys {
    #[serde(default)]
    q_learner: QConfig,
    #[serde(default)]
    learning: Learning,
    #[serde(default = "somnav_interfaces::config::default_seed")]
    seed: u64,
    #[serde(default)]
    checkpoint: CheckpointSpec,
}

/// Checkpoint name of this component's state.
const KIND: &str = "q_learner";

struct QTask {
    motor: MotorMap,
    learning: Learning,
    selector: Selector,
    last: Option<(u64, u32)>,
    /// The decision for `last`: a percept sent again gets the same answer, so the action
    /// executed is the one whose outcome the next update learns from.
    answer: Option<ActionMsg>,
    activations: Vec<(u32, f32)>,
    checkpoints: Checkpointer,
}

impl Task for QTask {
    type In = Percept;
    type Out = ActionMsg;

    fn process(&mut self, p: &Percept) -> Option<ActionMsg> {
        if self.last == Some((p.seq, p.source)) {
            return self.answer;
        }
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
        for c in p.changes() {
            self.motor.apply(c);
        }
        if phase.motor {
            let motor = &self.motor;
            let _ = self.checkpoints.save_due(p.seq, || motor.state());
        }
        self.answer = Some(ActionMsg {
            seq: p.seq,
            source: p.source,
            action: d.action.index() as u32,
            winner: p.winner,
            q_values: d.q_values,
            temperature: d.temperature,
            quantization_error: p.quantization_error,
            map_len: p.map_len,
            closed: d.reward.is_some() as u32,
            closed_reward: d.reward.unwrap_or(0.0),
            closed_collided: p.collided,
        });
        self.answer
    }

    fn finish(&mut self) -> Option<ActionMsg> {
        if let Some((seq, _)) = self.last {
            let _ = self.checkpoints.save(seq, &self.motor.state());
        }
        None
    }
}

fn main() -> ExitCode {
    process::run("q-learner", |args, node| {
        let keys: Keys = load(&args.config)?;
        keys.q_learner
            .validate()
            .map_err(|m| ProcessError::invalid(&args.config, m))?;
        let seed = args.seed.unwrap_or(keys.seed);
        let selector = keys.q_learner.selector;
        let checkpoints = Checkpointer::new(
            args.state_dir.clone(),
            KIND,
            keys.checkpoint.every,
            Some(node.events()?),
        );
        let motor = match checkpoints.resume::<QState>(args.resume)? {
            Some((step, state)) => {
                // A resumed run draws from a stream of its own, not the fresh run's again.
                let mut m = MotorMap::new(
                    keys.q_learner,
                    Stream::ActionSelection.seed(seed ^ step.rotate_left(32)),
                );
                m.restore(&state);
                m
            }
            None => MotorMap::new(keys.q_learner, Stream::ActionSelection.seed(seed)),
        };
        let mut task = QTask {
            selector,
            motor,
            learning: keys.learning,
            last: None,
            answer: None,
            activations: Vec::new(),
            checkpoints,
        };
        serve(node, &mut task, Duration::from_millis(50), args.readers).map_err(ProcessError::from)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use somnav_interfaces::MapChange;
    use somnav_interfaces::payload::{
        Activation, Change, MAX_ACTIVE, MAX_CHANGES, SOURCE_HARDWARE, SOURCE_SIM,
    };

    fn task() -> QTask {
        let cfg = QConfig::default();
        QTask {
            selector: cfg.selector,
            motor: MotorMap::new(cfg, 1),
            learning: Learning::default(),
            last: None,
            answer: None,
            activations: Vec::new(),
            checkpoints: Checkpointer::new(None, KIND, 0, None),
        }
    }

    fn percept(seq: u64, source: u32) -> Percept {
        let mut p = Percept {
            seq,
            source,
            collided: 0,
            winner: 3,
            quantization_error: 0.1,
            map_len: 10,
            n_active: 1,
            n_changes: 0,
            active: [Activation::default(); MAX_ACTIVE],
            changes: [Change::default(); MAX_CHANGES],
        };
        p.active[0] = Activation { neuron: 3, y: 1.0 };
        p
    }

    #[test]
    fn a_transition_closes_on_the_next_step_of_the_same_body_only() {
        let mut t = task();
        assert_eq!(t.process(&percept(10, SOURCE_SIM)).unwrap().closed, 0);
        // The next step of the same body closes (and learns) the pending transition.
        assert_eq!(t.process(&percept(11, SOURCE_SIM)).unwrap().closed, 1);
        // A swap: the first step of another body closes nothing, so no Q update spans it.
        assert_eq!(t.process(&percept(12, SOURCE_HARDWARE)).unwrap().closed, 0);
        assert_eq!(t.process(&percept(13, SOURCE_HARDWARE)).unwrap().closed, 1);
        // A gap (a lost step, a restart) closes nothing either.
        assert_eq!(t.process(&percept(20, SOURCE_HARDWARE)).unwrap().closed, 0);
        // The same percept again gets the same answer and learns nothing twice.
        let again = t.process(&percept(20, SOURCE_HARDWARE)).unwrap();
        assert_eq!(again, t.answer.unwrap());
    }

    #[test]
    fn the_changes_a_percept_carries_are_applied_once() {
        let mut t = task();
        t.process(&percept(1, SOURCE_SIM));
        // Percept 2 says: neuron 7 inserted between 3 and 5, then neuron 3 removed.
        let mut p = percept(2, SOURCE_SIM);
        p.changes[0] = MapChange::Inserted {
            id: 7,
            parents: [3, 5],
        }
        .into();
        p.changes[1] = MapChange::Removed { id: 3 }.into();
        p.n_changes = 2;
        t.process(&p);
        let ids: Vec<u32> = t.motor.q_rows().iter().map(|r| r.0).collect();
        assert_eq!(ids, [7], "3 removed, 7 made from 3 and 5 before that");
        // The same percept again (a resend) applies nothing twice.
        t.motor.apply(MapChange::Removed { id: 7 });
        t.process(&p);
        assert!(t.motor.q_rows().is_empty());
    }
}
