//! The paper's learning curves are 100-step sliding means (Fig. 4-5). One streaming window
//! computes them for every runner, in bounded memory: it keeps the running totals of the last
//! [`WINDOW`] + 1 steps, so a mean is (p[t] − p[s]) / (t − s) over prefix sums p, the same
//! arithmetic whether a run has 100 steps or a million.

use crate::record::StepRecord;
use somnav_interfaces::Action;
use std::collections::VecDeque;

/// Width of the sliding window, steps.
pub const WINDOW: usize = 100;

/// The sliding means after one step: the columns of `metrics.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Means {
    /// Collisions per 100 steps.
    pub collisions_100: f64,
    /// Mean reinforcement R.
    pub reward_mean_100: f64,
    /// e_k = 1/100 Σ |x(k) − w_{r'}(k)|, the clustering error.
    pub clustering_error_100: f64,
    /// Share of steps whose action was straight ahead.
    pub forward_frac_100: f64,
    /// Neurons in the sensory map after the step (not a mean).
    pub map_size: f64,
}

impl Means {
    /// The mean of several robots' means of one step (a fleet's pooled row): the window of
    /// the last 100 steps of every robot; `map_size`, one shared map's, stays what it is.
    pub fn mean_of(all: &[Means]) -> Means {
        let n = all.len() as f64;
        let mean = |f: fn(&Means) -> f64| all.iter().map(f).sum::<f64>() / n;
        Means {
            collisions_100: mean(|m| m.collisions_100),
            reward_mean_100: mean(|m| m.reward_mean_100),
            clustering_error_100: mean(|m| m.clustering_error_100),
            forward_frac_100: mean(|m| m.forward_frac_100),
            map_size: mean(|m| m.map_size),
        }
    }
}

/// Sliding means over the last [`WINDOW`] steps (fewer at the start: step t's window is
/// max(1, t−99)..t).
#[derive(Debug, Clone)]
pub struct SlidingWindow {
    /// Prefix sums (collisions, reward, error, forward) of the last `WINDOW + 1` steps,
    /// oldest first; the first is p[0] = 0 until the window is full.
    prefix: VecDeque<[f64; 4]>,
    /// The running totals p[t].
    acc: [f64; 4],
    /// The means after the last step.
    last: Means,
}

impl Default for SlidingWindow {
    fn default() -> Self {
        let mut prefix = VecDeque::with_capacity(WINDOW + 1);
        prefix.push_back([0.0; 4]);
        SlidingWindow {
            prefix,
            acc: [0.0; 4],
            last: Means::default(),
        }
    }
}

impl SlidingWindow {
    /// Takes step t's record; returns the means of step t's window.
    pub fn push(&mut self, r: &StepRecord) -> Means {
        let values = [
            r.collided as u8 as f64,
            r.reward as f64,
            r.quantization_error as f64,
            (r.action == Action::Forward) as u8 as f64,
        ];
        for (acc, v) in self.acc.iter_mut().zip(values) {
            *acc += v;
        }
        if self.prefix.len() == WINDOW + 1 {
            self.prefix.pop_front();
        }
        self.prefix.push_back(self.acc);
        let first = self.prefix[0];
        let n = (self.prefix.len() - 1) as f64;
        let mean = |k: usize, scale: f64| scale * (self.acc[k] - first[k]) / n;
        self.last = Means {
            collisions_100: mean(0, WINDOW as f64),
            reward_mean_100: mean(1, 1.0),
            clustering_error_100: mean(2, 1.0),
            forward_frac_100: mean(3, 1.0),
            map_size: r.map_size as f64,
        };
        self.last
    }

    /// The means after the last step (zeros before the first).
    pub fn means(&self) -> Means {
        self.last
    }

    /// Steps the window holds now (at most [`WINDOW`]).
    pub fn len(&self) -> usize {
        self.prefix.len() - 1
    }

    /// Whether no step was pushed yet.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(t: u64) -> StepRecord {
        StepRecord {
            action: if t.is_multiple_of(3) {
                Action::TurnLeft
            } else {
                Action::Forward
            },
            collided: t.is_multiple_of(5),
            reward: (t % 7) as f32 / 10.0,
            quantization_error: t as f32 / 1000.0,
            map_size: 2 + t as u32,
        }
    }

    #[test]
    fn means_worked_by_hand_over_the_first_steps() {
        let mut w = SlidingWindow::default();
        assert!(w.is_empty());
        // Step 1: forward, no collision, reward 0.1, error 0.001.
        let m = w.push(&rec(1));
        assert_eq!(m.collisions_100, 0.0);
        assert!((m.reward_mean_100 - 0.1).abs() < 1e-7);
        assert_eq!(m.forward_frac_100, 1.0);
        assert_eq!(m.map_size, 3.0);
        // Steps 2..5: a turn at 3, a collision at 5: 1 in 5 steps = 20 per 100; 4 of 5 forward.
        for t in 2..=5 {
            w.push(&rec(t));
        }
        let m = w.means();
        assert!((m.collisions_100 - 20.0).abs() < 1e-12);
        assert!((m.forward_frac_100 - 0.8).abs() < 1e-12);
        assert!((m.clustering_error_100 - 0.003).abs() < 1e-9);
    }

    #[test]
    fn the_window_is_bounded_and_equals_a_fresh_sum_of_its_steps() {
        let mut w = SlidingWindow::default();
        let all: Vec<StepRecord> = (1..=10_000).map(rec).collect();
        for (i, r) in all.iter().enumerate() {
            let m = w.push(r);
            assert!(w.len() <= WINDOW && w.prefix.len() <= WINDOW + 1);
            let tail = &all[(i + 1).saturating_sub(WINDOW)..=i];
            let n = tail.len() as f64;
            let fresh = |f: &dyn Fn(&StepRecord) -> f64| tail.iter().map(f).sum::<f64>() / n;
            assert!((m.collisions_100 - 100.0 * fresh(&|r| r.collided as u8 as f64)).abs() < 1e-6);
            assert!((m.reward_mean_100 - fresh(&|r| r.reward as f64)).abs() < 1e-6);
            assert!(
                (m.clustering_error_100 - fresh(&|r| r.quantization_error as f64)).abs() < 1e-6
            );
        }
        assert_eq!(w.len(), WINDOW);
    }
}
