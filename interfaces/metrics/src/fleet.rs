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
    /// The robots that left the fleet (given up for good): no step waits for them.
    left: Vec<bool>,
}

impl FleetWindows {
    /// The record of a fleet of `robots`.
    pub fn new(robots: usize) -> FleetWindows {
        FleetWindows {
            steps: (0..robots).map(|_| StepAssembler::default()).collect(),
            windows: (0..robots).map(|_| SlidingWindow::default()).collect(),
            last: vec![None; robots],
            means: BTreeMap::new(),
            left: vec![false; robots],
        }
    }

    /// Robot `k` left the fleet (its body given up for good): the steps the others have are
    /// pooled without it from now on. The pooled means of the steps that waited only for it,
    /// in step order.
    pub fn leave(&mut self, k: usize) -> Vec<(u64, Means)> {
        let Some(l) = self.left.get_mut(k) else {
            return Vec::new();
        };
        *l = true;
        let done: Vec<u64> = self
            .means
            .iter()
            .filter(|(_, at)| self.pooled(at).is_some())
            .map(|(s, _)| *s)
            .collect();
        let out = done
            .iter()
            .filter_map(|s| Some((*s, self.pooled(self.means.get(s)?)?)))
            .collect();
        if let Some(&last) = done.last() {
            self.means = self.means.split_off(&(last + 1));
        }
        out
    }

    /// The robots' means at a step averaged, if every robot still in the fleet has it.
    fn pooled(&self, at: &[Option<Means>]) -> Option<Means> {
        let all: Option<Vec<Means>> = at
            .iter()
            .zip(&self.left)
            .filter(|(_, left)| !**left)
            .map(|(m, _)| *m)
            .collect();
        all.filter(|a| !a.is_empty()).map(|a| Means::mean_of(&a))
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
        let pooled = self.means.get(&step).and_then(|at| self.pooled(at));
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

    #[test]
    fn a_robot_that_left_is_waited_for_no_more_and_the_steps_it_held_are_pooled_then() {
        let mut f = FleetWindows::new(3);
        // Steps 1 and 2 of robots 0 and 2; robot 1 has step 1 only, then its body gives up.
        for k in [0, 1, 2] {
            f.complete(k, 1, &record(false)).unwrap();
        }
        assert_eq!(f.complete(0, 2, &record(true)).unwrap().pooled, None);
        assert_eq!(f.complete(2, 2, &record(false)).unwrap().pooled, None);
        // It leaves: step 2 is pooled of robots 0 and 2 — (100 + 0) / 2 over their two steps
        // each: robot 0 collided once in 2 (50), robot 2 never (0): 25.
        let held = f.leave(1);
        assert_eq!(held.len(), 1);
        assert_eq!(held[0].0, 2);
        assert_eq!(held[0].1.collisions_100, 25.0);
        // From then on each step is pooled once robots 0 and 2 have it.
        assert_eq!(f.complete(0, 3, &record(false)).unwrap().pooled, None);
        let p = f.complete(2, 3, &record(false)).unwrap().pooled.unwrap();
        // Robot 0: 1 collision in 3 steps (33.3…), robot 2: 0.
        assert!(
            (p.collisions_100 - 100.0 / 6.0).abs() < 1e-9,
            "{}",
            p.collisions_100
        );
        assert_eq!(f.leave(7), Vec::new(), "no such robot");
    }
}
