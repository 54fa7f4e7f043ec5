//! Rebuilds the per-step records of a running graph from its decisions, one at a time, so a
//! graph run gives the same metrics (the launcher's CSV, the logger's curves) as the in-process
//! runner. It keeps only the decision waiting for its outcome: its memory does not grow.

use crate::record::StepRecord;
use somnav_interfaces::Action;

/// The outcome of the previous step that a decision reports (eq. 5's R and the collision).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closed {
    /// R(t−1).
    pub reward: f32,
    /// Whether a(t−1) collided.
    pub collided: bool,
}

/// What the Motor Map decided at step t, as the metrics need it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The step t.
    pub step: u64,
    /// The body it was made for (a change of body is a break in the sequence).
    pub body: u32,
    /// a(t).
    pub action: Action,
    /// |x(t) − w_{r'}(t)|.
    pub quantization_error: f32,
    /// Neurons in the sensory map after step t.
    pub map_len: u32,
    /// The outcome of step t−1, if this decision closed its transition.
    pub closed: Option<Closed>,
}

/// Turns the stream of decisions into [`StepRecord`]s: step t is complete when the decision of
/// step t+1 arrives with the outcome (collision, reward) of a(t).
#[derive(Debug, Default)]
pub struct StepAssembler {
    pending: Option<Decision>,
    completed: u64,
    gaps: u64,
}

impl StepAssembler {
    /// Takes the next decision; returns the step it completed (its number and record), if any.
    pub fn push(&mut self, d: Decision) -> Option<(u64, StepRecord)> {
        let prev = self.pending.replace(d)?;
        if d.step == prev.step && d.body == prev.body {
            // The same step answered again (a frame re-sent after a restart): the latest
            // answer is the one that goes on.
            return None;
        }
        match d.closed {
            Some(c) if d.step == prev.step + 1 && d.body == prev.body => {
                self.completed += 1;
                Some((
                    prev.step,
                    StepRecord {
                        action: prev.action,
                        collided: c.collided,
                        reward: c.reward,
                        quantization_error: prev.quantization_error,
                        map_size: prev.map_len,
                    },
                ))
            }
            _ => {
                self.gaps += 1;
                None
            }
        }
    }

    /// Steps completed so far.
    pub fn completed(&self) -> u64 {
        self.completed
    }

    /// Breaks in the step sequence seen (a missed message, a restart, a swap).
    pub fn gaps(&self) -> u64 {
        self.gaps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn d(step: u64, action: Action, closed: Option<(f32, bool)>) -> Decision {
        Decision {
            step,
            body: 1,
            action,
            quantization_error: step as f32 / 100.0,
            map_len: 2 + step as u32,
            closed: closed.map(|(reward, collided)| Closed { reward, collided }),
        }
    }

    #[test]
    fn a_step_completes_with_the_next_decision() {
        let mut a = StepAssembler::default();
        assert_eq!(a.push(d(1, Action::Forward, None)), None);
        assert_eq!(
            a.push(d(2, Action::TurnLeft, Some((-0.9, true)))),
            Some((
                1,
                StepRecord {
                    action: Action::Forward,
                    collided: true,
                    reward: -0.9,
                    quantization_error: 0.01,
                    map_size: 3
                }
            ))
        );
        assert_eq!((a.completed(), a.gaps()), (1, 0));
    }

    #[test]
    fn a_repeated_step_is_no_gap_and_the_latest_answer_counts() {
        let mut a = StepAssembler::default();
        a.push(d(1, Action::Forward, None));
        a.push(d(1, Action::TurnLeft, None));
        let (_, r) = a.push(d(2, Action::Forward, Some((0.0, false)))).unwrap();
        assert_eq!(a.gaps(), 0);
        assert_eq!(r.action, Action::TurnLeft);
    }

    #[test]
    fn a_gap_or_another_body_is_counted_and_records_nothing() {
        let mut a = StepAssembler::default();
        a.push(d(1, Action::Forward, None));
        assert_eq!(a.push(d(3, Action::Forward, Some((0.1, false)))), None);
        assert_eq!(
            a.push(d(4, Action::Forward, Some((0.1, false)))).unwrap().0,
            3
        );
        let other = Decision {
            body: 2,
            ..d(5, Action::Forward, Some((0.1, false)))
        };
        assert_eq!(a.push(other), None);
        assert_eq!((a.completed(), a.gaps()), (1, 2));
    }
}
