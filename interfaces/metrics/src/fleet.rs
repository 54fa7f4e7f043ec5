//! A fleet's record, kept one way for the launcher's `metrics.csv` and the logger's curves:
//! each robot's steps assembled from its own decisions into its own sliding means, and once
//! every robot has a step, the pooled means of the step (the robots' means averaged, as
//! [`crate::Curves::pooled`] does for the in-process runner).

use crate::{Decision, Means, SlidingWindow, StepAssembler, StepRecord};
use std::collections::BTreeMap;

/// One robot's completed step, as [`FleetWindows::complete`] found it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotStep {
    /// The robot's sliding means after the step.
    pub means: Means,
    /// The robot's steps missing since its last one (first, last), if any: its means start
    /// again after them.
    pub gap: Option<(u64, u64)>,
    /// The pooled means of the step, if this robot was the last of the fleet to complete it.
    pub pooled: Option<Means>,
}

/// Each robot's steps and sliding means, and the pooled means of the steps all have.
#[derive(Debug)]
pub struct FleetWindows {
    steps: Vec<StepAssembler>,
    windows: Vec<SlidingWindow>,
    /// Each robot's last step completed.
    last: Vec<Option<u64>>,
    /// Each step's means of the robots that have it, until all have.
    means: BTreeMap<u64, Vec<Option<Means>>>,
}

impl FleetWindows {
    /// The record of a fleet of `robots`.
    pub fn new(robots: usize) -> FleetWindows {
        FleetWindows {
            steps: (0..robots).map(|_| StepAssembler::default()).collect(),
            windows: (0..robots).map(|_| SlidingWindow::default()).collect(),
            last: vec![None; robots],
            means: BTreeMap::new(),
        }
    }

    /// The robots of the fleet.
    pub fn robots(&self) -> usize {
        self.steps.len()
    }

    /// Robot `k`'s sliding means after its last step, and that step (none before its first).
    pub fn robot(&self, k: usize) -> (Means, Option<u64>) {
        match (self.windows.get(k), self.last.get(k)) {
            (Some(w), Some(&last)) => (w.means(), last),
            _ => (Means::default(), None),
        }
    }

    /// Robot `k`'s decision: the step it completed (the one before it), if any. `None` too
    /// for a robot past the fleet.
    pub fn assemble(&mut self, k: usize, d: Decision) -> Option<(u64, StepRecord)> {
        self.steps.get_mut(k)?.push(d)
    }

    /// Robot `k` completed `step` with `record`: its means, its gap since its last step and
    /// the pooled means if the step is now complete for every robot; `None` for a step not
    /// after the robot's last (a repeat) or a robot past the fleet.
    pub fn complete(&mut self, k: usize, step: u64, record: &StepRecord) -> Option<RobotStep> {
        let last = self.last.get_mut(k)?;
        if last.is_some_and(|l| step <= l) {
            return None;
        }
        let gap = last.filter(|&l| step > l + 1).map(|l| (l + 1, step - 1));
        if gap.is_some() {
            // The means never span a gap: after one they start again, like a run's first.
            self.windows[k] = SlidingWindow::default();
        }
        *last = Some(step);
        let means = self.windows[k].push(record);
        let n = self.steps.len();
        let at = self.means.entry(step).or_insert_with(|| vec![None; n]);
        at[k] = Some(means);
        let pooled = at
            .iter()
            .copied()
            .collect::<Option<Vec<Means>>>()
            .map(|all| Means::mean_of(&all));
        if pooled.is_some() {
            // A step every robot has: those before it will not be pooled any more.
            self.means = self.means.split_off(&(step + 1));
        }
        Some(RobotStep { means, gap, pooled })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use somnav_interfaces::Action;

    fn record(collided: bool) -> StepRecord {
        StepRecord {
            collided,
            reward: if collided { -1.0 } else { 0.5 },
            quantization_error: 0.1,
            action: Action::Forward,
            map_size: 7,
        }
    }

    #[test]
    fn a_step_is_pooled_once_every_robot_has_it() {
        let mut f = FleetWindows::new(2);
        // Robot 1 completes step 1 first: nothing pooled until robot 0 has it.
        let b = f.complete(1, 1, &record(true)).unwrap();
        assert_eq!(b.pooled, None);
        assert_eq!(b.means.collisions_100, 100.0);
        let a = f.complete(0, 1, &record(false)).unwrap();
        let all = a.pooled.unwrap();
        // (100 + 0) / 2 collisions per 100 steps; (−1 + 0.5) / 2 reward.
        assert_eq!(all.collisions_100, 50.0);
        assert_eq!(all.reward_mean_100, -0.25);
        assert_eq!(all.map_size, 7.0);
        // A repeat is no step; a robot past the fleet neither.
        assert_eq!(f.complete(0, 1, &record(false)), None);
        assert_eq!(f.complete(2, 1, &record(false)), None);
    }

    #[test]
    fn a_robots_gap_restarts_its_means() {
        let mut f = FleetWindows::new(1);
        f.complete(0, 1, &record(true)).unwrap();
        let after = f.complete(0, 5, &record(false)).unwrap();
        assert_eq!(after.gap, Some((2, 4)));
        // The window holds step 5 alone.
        assert_eq!(after.means.collisions_100, 0.0);
        assert_eq!(after.pooled.unwrap(), after.means);
    }
}
