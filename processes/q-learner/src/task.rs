//! The `q-learner` process's task: the Motor Map in the graph, Percept in, ActionMsg out. A
//! gap in the step sequence or a change of source ends the pending transition: no update spans
//! a restart or a swap. A growing sensory map's insertions and removals arrive in the percepts
//! and are applied after the step, so the Q-rows follow the map's neurons.

use crate::{MotorMap, QConfig, QState, Selector};
use serde::Deserialize;
use somnav_interfaces::Stream;
use somnav_interfaces::config::{Learning, default_seed};
use somnav_node::payload::{ActionMsg, Percept, Source, stamp_now};
use somnav_node::{Context, ProcessError, Role, Task};
use std::time::Instant;

/// The keys of the graph config the q-learner reads.
#[derive(Deserialize)]
pub struct Keys {
    #[serde(default)]
    q_learner: QConfig,
    #[serde(default)]
    learning: Learning,
    #[serde(default = "default_seed")]
    seed: u64,
}

/// The Motor Map and the step it is at.
pub struct QTask {
    motor: MotorMap,
    learning: Learning,
    selector: Selector,
    last: Option<(u64, Source)>,
    /// Whether the last percept was learnt from.
    learnt: bool,
    /// The decision for `last`: a percept sent again gets the same answer, so the action
    /// executed is the one whose outcome the next update learns from.
    answer: Option<ActionMsg>,
    activations: Vec<(u32, f32)>,
}

impl QTask {
    /// The task around `motor`, choosing with `selector` when the scheme lets it.
    pub fn with(motor: MotorMap, selector: Selector, learning: Learning) -> QTask {
        QTask {
            motor,
            learning,
            selector,
            last: None,
            learnt: false,
            answer: None,
            activations: Vec::new(),
        }
    }

    /// The Motor Map (for tests and tools).
    pub fn motor(&self) -> &MotorMap {
        &self.motor
    }
}

impl Task for QTask {
    type In = Percept;
    type Out = ActionMsg;
    type Keys = Keys;
    type State = QState;
    const ROLE: Role = Role::QLearner;
    const NAME: &'static str = "q-learner";
    const CHECKPOINT: Option<&'static str> = Some("q_learner");

    fn new(
        keys: Keys,
        ctx: &Context,
        resumed: Option<(u64, QState)>,
    ) -> Result<QTask, ProcessError> {
        keys.q_learner.validate().map_err(|m| ctx.invalid(m))?;
        let seed = ctx.seed(keys.seed);
        let selector = keys.q_learner.selector;
        let motor = match resumed {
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
        Ok(QTask::with(motor, selector, keys.learning))
    }

    fn process(&mut self, p: &Percept, _now: Instant) -> Option<ActionMsg> {
        if self.last == Some((p.seq, p.source)) {
            self.learnt = false;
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
        let d = self.motor.process(
            p.winner,
            &self.activations,
            p.collided.is_yes(),
            phase.motor,
        );
        for c in p.changes() {
            self.motor.apply(c);
        }
        self.learnt = phase.motor;
        self.answer = Some(ActionMsg {
            seq: p.seq,
            stamp_ns: stamp_now(),
            source: p.source,
            action: d.action.index() as u32,
            winner: p.winner,
            q_values: d.q_values,
            temperature: d.temperature,
            quantization_error: p.quantization_error,
            map_len: p.map_len,
            closed: d.reward.is_some().into(),
            closed_reward: d.reward.unwrap_or(0.0),
            closed_collided: p.collided,
        });
        self.answer
    }

    fn progress(&self) -> Option<(u64, bool)> {
        self.last.map(|(seq, _)| (seq, self.learnt))
    }

    fn state(&self) -> Option<QState> {
        Some(self.motor.state())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use somnav_interfaces::MapChange;
    use somnav_node::payload::{Flag, SensorFrame};

    fn task() -> QTask {
        let cfg = QConfig::default();
        QTask::with(
            MotorMap::new(cfg.clone(), 1),
            cfg.selector,
            Learning::default(),
        )
    }

    fn percept(seq: u64, source: Source) -> Percept {
        let frame = SensorFrame {
            seq,
            stamp_ns: seq * 1_000_000,
            source,
            collided: Flag::NO,
            ranges: [1.0; 3],
            raw: [0; 8],
            pose: [0.0; 3],
        };
        let mut p = Percept::new(&frame, 3, 0.1, 10);
        p.push_activation(3, 1.0);
        p
    }

    #[test]
    fn a_transition_closes_on_the_next_step_of_the_same_body_only() {
        let mut t = task();
        let now = Instant::now();
        let closed = |t: &mut QTask, seq, src| t.process(&percept(seq, src), now).unwrap().closed;
        assert_eq!(closed(&mut t, 10, Source::SIM), Flag::NO);
        // The next step of the same body closes (and learns) the pending transition.
        assert_eq!(closed(&mut t, 11, Source::SIM), Flag::YES);
        assert_eq!(t.progress(), Some((11, true)));
        // A swap: the first step of another body closes nothing, so no Q update spans it.
        assert_eq!(closed(&mut t, 12, Source::HARDWARE), Flag::NO);
        assert_eq!(closed(&mut t, 13, Source::HARDWARE), Flag::YES);
        // A gap (a lost step, a restart) closes nothing either.
        assert_eq!(closed(&mut t, 20, Source::HARDWARE), Flag::NO);
        // The same percept again gets the same answer and learns nothing twice.
        let again = t.process(&percept(20, Source::HARDWARE), now).unwrap();
        assert_eq!(Some(again), t.answer);
        assert_eq!(t.progress(), Some((20, false)));
    }

    #[test]
    fn the_changes_a_percept_carries_are_applied_once() {
        let mut t = task();
        let now = Instant::now();
        t.process(&percept(1, Source::SIM), now);
        // Percept 2 says: neuron 7 inserted between 3 and 5, then neuron 3 removed.
        let mut p = percept(2, Source::SIM);
        p.changes[0] = MapChange::Inserted {
            id: 7,
            parents: [3, 5],
        }
        .into();
        p.changes[1] = MapChange::Removed { id: 3 }.into();
        p.n_changes = 2;
        t.process(&p, now);
        let ids: Vec<u32> = t.motor.q_rows().iter().map(|r| r.0).collect();
        assert_eq!(ids, [7], "3 removed, 7 made from 3 and 5 before that");
        // The same percept again (a resend) applies nothing twice.
        t.motor.apply(MapChange::Removed { id: 7 });
        t.process(&p, now);
        assert!(t.motor.q_rows().is_empty());
    }
}
