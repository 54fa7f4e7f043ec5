//! Rebuilds the per-step records of a running graph from its action messages, so a graph
//! run gives the same metrics CSV (and the logger the same curves) as the in-process runner.

use crate::agent::StepRecord;
use crate::metrics::WINDOW;
use somnav_interfaces::Action;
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
    /// Takes the next action message; returns the step it completed, if any.
    pub fn push(&mut self, msg: ActionMsg) -> Option<StepRecord> {
        if let Some(prev) = self.pending {
            if msg.seq == prev.seq && msg.source == prev.source {
                // The same step answered again (a frame re-sent after a restart): the latest
                // answer is the one that goes on.
                self.pending = Some(msg);
                return None;
            }
            self.pending = Some(msg);
            if msg.seq == prev.seq + 1 && msg.source == prev.source && msg.closed != 0 {
                let r = StepRecord {
                    action: prev.action(),
                    collided: msg.closed_collided != 0,
                    reward: msg.closed_reward,
                    quantization_error: prev.quantization_error,
                    map_size: prev.map_len,
                };
                self.records.push(r);
                return Some(r);
            }
            self.gaps += 1;
            return None;
        }
        self.pending = Some(msg);
        None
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
        let w = self.window();
        (w.collisions_100, w.reward_mean_100)
    }

    /// The sliding means of the metrics CSV for the last completed step (its window of up to
    /// 100 steps), or zeros before the first.
    pub fn window(&self) -> Window {
        let tail = &self.records[self.records.len().saturating_sub(WINDOW)..];
        if tail.is_empty() {
            return Window::default();
        }
        let n = tail.len() as f64;
        let mean = |f: &dyn Fn(&StepRecord) -> f64| tail.iter().map(f).sum::<f64>() / n;
        Window {
            collisions_100: 100.0 * mean(&|r| r.collided as u8 as f64),
            reward_mean_100: mean(&|r| r.reward as f64),
            clustering_error_100: mean(&|r| r.quantization_error as f64),
            forward_frac_100: mean(&|r| (r.action == Action::Forward) as u8 as f64),
            map_size: tail.last().map_or(0.0, |r| r.map_size as f64),
        }
    }
}

/// One row of the sliding metrics (the columns of `metrics.csv`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Window {
    /// Collisions per 100 steps.
    pub collisions_100: f64,
    /// Mean reinforcement.
    pub reward_mean_100: f64,
    /// Mean clustering error.
    pub clustering_error_100: f64,
    /// Share of straight-ahead actions.
    pub forward_frac_100: f64,
    /// The sensory map's size after the step (not a mean).
    pub map_size: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::Curves;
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
            map_len: 2 + seq as u32,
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
                quantization_error: 0.01,
                map_size: 3
            }]
        );
        assert_eq!(r.recent(), (100.0, -0.8999999761581421));
    }

    #[test]
    fn the_window_matches_the_csv_curves() {
        let mut r = Recorder::default();
        for t in 1..=250u64 {
            let a = if t % 3 == 0 {
                Action::TurnLeft
            } else {
                Action::Forward
            };
            let closed = (t > 1).then_some(((t % 7) as f32 / 10.0, t % 5 == 0));
            r.push(msg(t, a, closed));
            if let Some(n) = r.records().len().checked_sub(1) {
                let c = Curves::of(r.records());
                let w = r.window();
                assert!((w.collisions_100 - c.collisions_100[n]).abs() < 1e-9);
                assert!((w.reward_mean_100 - c.reward_mean_100[n]).abs() < 1e-9);
                assert!((w.clustering_error_100 - c.clustering_error_100[n]).abs() < 1e-9);
                assert!((w.forward_frac_100 - c.forward_frac_100[n]).abs() < 1e-9);
                assert_eq!(w.map_size, c.map_size[n]);
            }
        }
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
