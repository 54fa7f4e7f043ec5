//! Action selection from one row of Q-values: the max selector and the Boltzmann selector of
//! eq. 3-4, with the temperature annealing that moves from exploration to exploitation.

use rand::RngExt;
use serde::{Deserialize, Serialize};
use somnav_interfaces::N_ACTIONS;

/// How the next action is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Selector {
    /// Max selector: the action with the largest Q-value, ties broken at random.
    Max,
    /// Controlled stochastic selector: Boltzmann distribution at temperature T (eq. 3-4).
    Boltzmann,
    /// Uniformly random: the baseline policy and the first phase of sequential learning.
    Random,
}

/// Temperature T(t) = max(floor, T0 · rate^t), annealed once per learning step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Annealing {
    /// T0, the starting temperature.
    pub initial: f32,
    /// Factor applied to T after each learning step (the annealing rate), in (0, 1].
    pub rate: f32,
    /// T never falls below this (> 0, so eq. 3 stays defined).
    pub floor: f32,
}

impl Annealing {
    /// T after `t` learning steps.
    pub fn at(&self, t: u64) -> f32 {
        (self.initial * self.rate.powf(t as f32)).max(self.floor)
    }

    /// Checks the numbers; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.floor.is_finite() && self.floor > 0.0) {
            return Err(format!(
                "q_learner.temperature.floor = {} must be > 0",
                self.floor
            ));
        }
        if !(self.initial.is_finite() && self.initial >= self.floor) {
            return Err(format!(
                "q_learner.temperature.initial = {} must be >= the floor {}",
                self.initial, self.floor
            ));
        }
        if !(self.rate > 0.0 && self.rate <= 1.0) {
            return Err(format!(
                "q_learner.temperature.rate = {} must be in (0, 1]",
                self.rate
            ));
        }
        Ok(())
    }
}

/// Eq. 3: P(a_i) = exp(w_i / T) / Σ_k exp(w_k / T), for the actions not in `masked`.
///
/// Computed as exp((w_i − max w) / T) so large Q/T ratios cannot overflow: the largest term
/// is exactly 1 and the others underflow harmlessly to 0.
pub fn boltzmann(q: &[f32; N_ACTIONS], t: f32, masked: u8) -> [f32; N_ACTIONS] {
    let max = (0..N_ACTIONS)
        .filter(|&i| masked & (1 << i) == 0)
        .map(|i| q[i])
        .fold(f32::NEG_INFINITY, f32::max);
    let mut p = [0.0; N_ACTIONS];
    let mut sum = 0.0;
    for i in 0..N_ACTIONS {
        if masked & (1 << i) == 0 {
            p[i] = ((q[i] - max) / t).exp();
            sum += p[i];
        }
    }
    for v in &mut p {
        *v /= sum;
    }
    p
}

/// Eq. 4: the first action whose cumulative probability reaches Z ∈ [0, 1].
pub fn pick_cumulative(p: &[f32; N_ACTIONS], z: f32) -> usize {
    let mut acc = 0.0;
    let mut last = 0;
    for (i, &pi) in p.iter().enumerate() {
        if pi <= 0.0 {
            continue;
        }
        acc += pi;
        last = i;
        if z <= acc {
            return i;
        }
    }
    // Rounding left the sum just under Z: the last possible action, as in eq. 4's last case.
    last
}

/// The action index with the largest Q-value among those not masked, ties at random.
pub fn argmax_random_tie<R: rand::Rng>(q: &[f32; N_ACTIONS], masked: u8, rng: &mut R) -> usize {
    let open = |i: usize| masked & (1 << i) == 0;
    let max = (0..N_ACTIONS)
        .filter(|&i| open(i))
        .map(|i| q[i])
        .fold(f32::NEG_INFINITY, f32::max);
    let mut ties = [0usize; N_ACTIONS];
    let mut n = 0;
    for i in (0..N_ACTIONS).filter(|&i| open(i) && q[i] == max) {
        ties[n] = i;
        n += 1;
    }
    // Draw only when there is a tie, so a clear winner costs no random number.
    if n > 1 {
        ties[rng.random_range(0..n)]
    } else {
        ties[0]
    }
}

/// A uniformly random action index among those not masked.
pub fn uniform<R: rand::Rng>(masked: u8, rng: &mut R) -> usize {
    let open: Vec<usize> = (0..N_ACTIONS).filter(|i| masked & (1 << i) == 0).collect();
    open[rng.random_range(0..open.len())]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn boltzmann_by_hand() {
        // Q = (0, ln 2, 0, ln 3) at T = 1: weights 1, 2, 1, 3 over 7.
        let q = [0.0, 2f32.ln(), 0.0, 3f32.ln()];
        let p = boltzmann(&q, 1.0, 0);
        let want = [1.0 / 7.0, 2.0 / 7.0, 1.0 / 7.0, 3.0 / 7.0];
        for i in 0..4 {
            assert!((p[i] - want[i]).abs() < 1e-6, "{p:?}");
        }
    }

    #[test]
    fn boltzmann_is_stable_at_huge_q_over_t() {
        // Q/T of 1e6 would overflow exp() without the max shift.
        let p = boltzmann(&[1000.0, 999.0, -1000.0, 0.0], 0.001, 0);
        assert!(p.iter().all(|v| v.is_finite()));
        assert_eq!(p[0], 1.0);
        assert_eq!(p[1] + p[2] + p[3], 0.0);
        // And equal Q at any T is uniform.
        let p = boltzmann(&[5.0; 4], 1e-6, 0);
        assert!(p.iter().all(|&v| (v - 0.25).abs() < 1e-7));
    }

    #[test]
    fn high_temperature_is_uniform_low_is_greedy() {
        let q = [0.1, 0.5, -0.2, 0.0];
        let hot = boltzmann(&q, 1e4, 0);
        assert!(hot.iter().all(|&v| (v - 0.25).abs() < 1e-4));
        let cold = boltzmann(&q, 1e-3, 0);
        assert!(cold[1] > 0.999_999);
    }

    #[test]
    fn masked_actions_get_no_probability() {
        let p = boltzmann(&[1.0, 1.0, 9.0, 1.0], 1.0, 0b0100);
        assert_eq!(p[2], 0.0);
        assert!((p[0] - 1.0 / 3.0).abs() < 1e-6);
    }

    #[test]
    fn cumulative_pick_is_eq4() {
        let p = [0.1, 0.2, 0.3, 0.4];
        assert_eq!(pick_cumulative(&p, 0.0), 0);
        assert_eq!(pick_cumulative(&p, 0.1), 0);
        assert_eq!(pick_cumulative(&p, 0.1000001), 1);
        assert_eq!(pick_cumulative(&p, 0.3), 1);
        assert_eq!(pick_cumulative(&p, 0.59), 2);
        assert_eq!(pick_cumulative(&p, 0.61), 3);
        assert_eq!(pick_cumulative(&p, 1.0), 3);
        // A zero-probability action is never picked, even at its boundary.
        assert_eq!(pick_cumulative(&[0.5, 0.0, 0.5, 0.0], 0.5), 0);
        assert_eq!(pick_cumulative(&[0.5, 0.0, 0.5, 0.0], 1.0), 2);
    }

    #[test]
    fn argmax_breaks_ties_at_random_and_respects_the_mask() {
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        assert_eq!(argmax_random_tie(&[0.0, 0.3, 0.1, 0.2], 0, &mut rng), 1);
        assert_eq!(
            argmax_random_tie(&[0.0, 0.3, 0.1, 0.2], 0b0010, &mut rng),
            3
        );
        let mut seen = [0; 4];
        for _ in 0..400 {
            seen[argmax_random_tie(&[0.0; 4], 0b1000, &mut rng)] += 1;
        }
        assert_eq!(seen[3], 0);
        assert!(seen[..3].iter().all(|&n| n > 90), "{seen:?}");
    }

    #[test]
    fn uniform_covers_the_open_actions() {
        let mut rng = Pcg64Mcg::seed_from_u64(2);
        let mut seen = [0; 4];
        for _ in 0..400 {
            seen[uniform(0b0001, &mut rng)] += 1;
        }
        assert_eq!(seen[0], 0);
        assert!(seen[1..].iter().all(|&n| n > 90));
    }

    #[test]
    fn annealing_decays_to_the_floor() {
        let a = Annealing {
            initial: 5.0,
            rate: 0.5,
            floor: 0.1,
        };
        assert_eq!(a.at(0), 5.0);
        assert_eq!(a.at(1), 2.5);
        assert_eq!(a.at(3), 0.625);
        assert_eq!(a.at(100), 0.1);
        assert!(a.validate().is_ok());
        assert!(Annealing { floor: 0.0, ..a }.validate().is_err());
    }
}
