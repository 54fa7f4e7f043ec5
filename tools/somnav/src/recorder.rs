//! Rebuilds the per-step records of a running graph from its action messages, so a graph
//! run gives the same metrics CSV as the in-process runner.

use somnav_experiments::StepRecord;
use somnav_interfaces::payload::ActionMsg;

/// Turns the stream of `ActionMsg` into `StepRecord`s: step t is complete when the message
/// of step t+1 arrives with the outcome (collision, reward) of a(t).
#[derive(Debug, Default)]
pub struct Recorder {
    pending: Option<ActionMsg>,
    records: Vec<StepRecord>,
    gaps: u64,
}

impl Recorder {
    /// Takes the next action message.
    pub fn push(&mut self, msg: ActionMsg) {
        if let Some(prev) = self.pending {
            if msg.seq == prev.seq && msg.source == prev.source {
                // The same step answered again (a frame re-sent after a restart): the latest
                // answer is the one that goes on.
                self.pending = Some(msg);
                return;
            }
            if msg.seq == prev.seq + 1 && msg.source == prev.source && msg.closed != 0 {
                self.records.push(StepRecord {
                    action: prev.action(),
                    collided: msg.closed_collided != 0,
                    reward: msg.closed_reward,
                    quantization_error: prev.quantization_error,
                });
            } else {
                self.gaps += 1;
            }
        }
        self.pending = Some(msg);
    }

    /// The completed steps, in order.
    pub fn records(&self) -> &[StepRecord] {
        &self.records
    }

    /// Breaks in the step sequence seen (a missed message, a restart).
    pub fn gaps(&self) -> u64 {
        self.gaps
    }

    /// Collisions per 100 steps and mean reward over the last 100 completed steps.
    pub fn recent(&self) -> (f64, f64) {
        let tail = &self.records[self.records.len().saturating_sub(100)..];
        if tail.is_empty() {
            return (0.0, 0.0);
        }
        let n = tail.len() as f64;
        let c = tail.iter().filter(|r| r.collided).count() as f64;
        let r: f64 = tail.iter().map(|r| r.reward as f64).sum();
        (100.0 * c / n, r / n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use somnav_interfaces::Action;
    use somnav_interfaces::payload::SOURCE_SIM;

    fn msg(seq: u64, action: Action, closed: Option<(f32, bool)>) -> ActionMsg {
        ActionMsg {
            seq,
            source: SOURCE_SIM,
            action: action.index() as u32,
            winner: 0,
            q_values: [0.0; 4],
            temperature: 0.5,
            quantization_error: seq as f32 / 100.0,
            closed: closed.is_some() as u32,
            closed_reward: closed.map_or(0.0, |c| c.0),
            closed_collided: closed.is_some_and(|c| c.1) as u32,
        }
    }

    #[test]
    fn a_step_completes_with_the_next_message() {
        let mut r = Recorder::default();
        r.push(msg(1, Action::Forward, None));
        assert!(r.records().is_empty());
        r.push(msg(2, Action::TurnLeft, Some((-0.9, true))));
        assert_eq!(
            r.records(),
            &[StepRecord {
                action: Action::Forward,
                collided: true,
                reward: -0.9,
                quantization_error: 0.01
            }]
        );
        assert_eq!(r.recent(), (100.0, -0.8999999761581421));
    }

    #[test]
    fn a_repeated_step_is_no_gap() {
        let mut r = Recorder::default();
        r.push(msg(1, Action::Forward, None));
        r.push(msg(1, Action::TurnLeft, None));
        r.push(msg(2, Action::Forward, Some((0.0, false))));
        assert_eq!(r.gaps(), 0);
        assert_eq!(r.records()[0].action, Action::TurnLeft);
    }

    #[test]
    fn a_gap_is_counted_and_records_nothing() {
        let mut r = Recorder::default();
        r.push(msg(1, Action::Forward, None));
        r.push(msg(3, Action::Forward, Some((0.1, false))));
        r.push(msg(4, Action::Forward, Some((0.1, false))));
        assert_eq!(r.gaps(), 1);
        assert_eq!(r.records().len(), 1);
    }
}
