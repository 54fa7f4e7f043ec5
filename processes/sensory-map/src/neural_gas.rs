//! Neural Gas (Martinetz): neurons learn by their distance rank to the input, with no topology
//! (paper eq. 2 right), and the paper's d_min rule against overfitting.

use crate::{MapKind, MapState, Presentation, Schedule, SensoryMap, SensoryMapSpec, adapt};
use somnav_interfaces::Input;

/// A gas of reference vectors in input space.
#[derive(Debug, Clone)]
pub struct NeuralGas {
    refs: Vec<Input>,
    eta: Schedule,
    range: Schedule,
    d_min: f32,
    floor: f32,
    t: u64,
    /// Scratch for the ranking: squared distance and neuron packed as one sortable key (see
    /// `rank_key`), kept to avoid an allocation a step.
    ranked: Vec<u64>,
}

impl NeuralGas {
    /// A gas over the given initial reference vectors.
    pub fn new(refs: Vec<Input>, eta: Schedule, range: Schedule, d_min: f32, floor: f32) -> Self {
        assert!(!refs.is_empty(), "a neural gas needs at least one neuron");
        NeuralGas {
            ranked: Vec::with_capacity(refs.len()),
            refs,
            eta,
            range,
            d_min,
            floor,
            t: 0,
        }
    }

    /// Number of ranks k with exp(−k/b) ≥ floor: k ≤ b·ln(1/floor).
    fn active_count(&self, b: f32) -> usize {
        let k_max = (b * (1.0 / self.floor).ln()).floor() as usize;
        (k_max + 1).min(self.refs.len())
    }
}

impl SensoryMap for NeuralGas {
    fn present(&mut self, x: &Input, learn: bool, out: &mut Presentation) {
        let b = self.range.at(self.t);
        let k = self.active_count(b);
        // Neighbourhood ranking: the k nearest, in order (rank 0 is the winner r', eq. 1).
        // Ties in distance rank by neuron index, so the order is a pure function of the map.
        self.ranked.clear();
        self.ranked.extend(
            self.refs
                .iter()
                .enumerate()
                .map(|(i, w)| rank_key(w.distance_squared(x), i as u32)),
        );
        if k < self.ranked.len() {
            self.ranked.select_nth_unstable(k - 1);
            self.ranked.truncate(k);
        }
        self.ranked.sort_unstable();

        let (d2, winner) = unpack(self.ranked[0]);
        out.winner = winner;
        out.quantization_error = d2.sqrt();
        // Eq. 2 (Neural Gas): y = exp(−k_i / b), as successive powers of exp(−1/b).
        let ratio = (-1.0 / b).exp();
        let mut y = 1.0f32;
        out.activations.clear();
        for &key in &self.ranked {
            out.activations.push((unpack(key).1, y));
            y *= ratio;
        }

        if learn {
            // Eq. 6 on the k nearest, unless the winner already lies within d_min of x(t).
            if out.quantization_error > self.d_min {
                let eta = self.eta.at(self.t);
                for &(r, y) in &out.activations {
                    adapt(&mut self.refs[r as usize], x, eta, y);
                }
            }
            self.t += 1;
        }
    }

    fn reference_vectors(&self) -> &[Input] {
        &self.refs
    }

    fn learning_steps(&self) -> u64 {
        self.t
    }

    fn kind(&self) -> MapKind {
        MapKind::NeuralGas
    }

    fn retune(&mut self, cfg: &SensoryMapSpec) {
        let g = &cfg.neural_gas;
        (self.eta, self.range, self.d_min) = (g.eta, g.range, g.d_min);
        self.floor = cfg.activation_floor;
    }

    fn restore(&mut self, state: &MapState) -> Result<(), String> {
        state.check(MapKind::NeuralGas, self.refs.len())?;
        self.refs = state.vectors(self.dim())?;
        self.t = state.learning_steps;
        Ok(())
    }

    fn edges(&self) -> Vec<(u32, u32)> {
        Vec::new()
    }
}

/// Packs a squared distance and a neuron index into one integer whose order is (distance,
/// index): a non-negative f32's bits order like its value, so plain integer sorting ranks.
fn rank_key(d2: f32, neuron: u32) -> u64 {
    // Distances are sums of squares: never negative; NaN (a broken input) sorts last.
    let bits = if d2.is_nan() {
        u32::MAX
    } else {
        d2.max(0.0).to_bits()
    };
    ((bits as u64) << 32) | neuron as u64
}

/// The distance and neuron of a rank key.
fn unpack(key: u64) -> (f32, u32) {
    (f32::from_bits((key >> 32) as u32), key as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four neurons on the x axis at 0.0, 0.1, 0.3, 0.6.
    fn gas(b: f32, d_min: f32) -> NeuralGas {
        let refs = [0.0, 0.1, 0.3, 0.6]
            .iter()
            .map(|&v| Input::from([v, 0.0, 0.0]))
            .collect();
        NeuralGas::new(
            refs,
            Schedule::new(0.5, 0.5, 0),
            Schedule::new(b, b, 0),
            d_min,
            1e-3,
        )
    }

    #[test]
    fn ranks_give_exp_minus_k_over_b() {
        let mut g = gas(1.0, 0.0);
        let mut p = Presentation::default();
        // x = 0.32: ranking 0.3 (k=0), 0.1 (k=1, distance 0.22), 0.6 (k=2, 0.28), 0.0 (k=3).
        g.present(&Input::from([0.32, 0.0, 0.0]), false, &mut p);
        assert_eq!(p.winner, 2);
        assert!((p.quantization_error - 0.02).abs() < 1e-6);
        let ids: Vec<u32> = p.activations.iter().map(|a| a.0).collect();
        assert_eq!(ids, vec![2, 1, 3, 0]);
        let ys: Vec<f32> = p.activations.iter().map(|a| a.1).collect();
        for (k, y) in ys.iter().enumerate() {
            assert!((y - (-(k as f32)).exp()).abs() < 1e-6);
        }
    }

    #[test]
    fn small_range_keeps_only_the_k_nearest() {
        let g = gas(0.5, 0.0);
        // b = 0.5, floor 1e-3: k ≤ 0.5·ln(1000) = 3.45 → ranks 0..3 (all 4 here).
        assert_eq!(g.active_count(0.5), 4);
        // b = 0.2: k ≤ 1.38 → ranks 0 and 1.
        assert_eq!(g.active_count(0.2), 2);
        let mut g = gas(0.2, 0.0);
        let mut p = Presentation::default();
        g.present(&Input::from([0.55, 0.0, 0.0]), false, &mut p);
        assert_eq!(p.activations.len(), 2);
        assert_eq!(p.activations[0].0, 3);
        assert_eq!(p.activations[1].0, 2);
        assert!((p.activations[1].1 - (-5.0f32).exp()).abs() < 1e-7);
    }

    #[test]
    fn learning_is_eq6_by_rank() {
        let mut g = gas(1.0, 0.0);
        let mut p = Presentation::default();
        g.present(&Input::from([0.32, 0.0, 0.0]), true, &mut p);
        // Winner 0.3 → 0.3 + 0.5·1·0.02 = 0.31; rank 1 (0.1) → 0.1 + 0.5·e⁻¹·0.22.
        assert!((g.refs[2][0] - 0.31).abs() < 1e-6);
        assert!((g.refs[1][0] - (0.1 + 0.5 * (-1.0f32).exp() * 0.22)).abs() < 1e-6);
        assert_eq!(g.learning_steps(), 1);
    }

    #[test]
    fn d_min_blocks_the_update_when_the_winner_is_close_enough() {
        let mut g = gas(1.0, 0.05);
        let before = g.refs.clone();
        let mut p = Presentation::default();
        // Winner at distance 0.02 ≤ d_min 0.05: nothing moves, but the step counts.
        g.present(&Input::from([0.32, 0.0, 0.0]), true, &mut p);
        assert_eq!(g.refs, before);
        assert_eq!(g.learning_steps(), 1);
        // Winner at distance 0.1 > d_min: it moves.
        g.present(&Input::from([0.7, 0.0, 0.0]), true, &mut p);
        assert!((g.refs[3][0] - 0.65).abs() < 1e-6);
    }

    #[test]
    fn rank_keys_order_by_distance_then_index() {
        let mut keys = [
            rank_key(0.5, 0),
            rank_key(0.25, 3),
            rank_key(0.25, 1),
            rank_key(2.0, 2),
        ];
        keys.sort_unstable();
        let order: Vec<u32> = keys.iter().map(|&k| unpack(k).1).collect();
        assert_eq!(order, vec![1, 3, 0, 2]);
        assert_eq!(unpack(rank_key(0.25, 3)), (0.25, 3));
    }

    #[test]
    fn equal_distances_rank_by_index() {
        let refs = vec![Input::from([0.5, 0.0, 0.0]), Input::from([0.0, 0.0, 0.0])];
        let s = Schedule::new(1.0, 1.0, 0);
        let mut g = NeuralGas::new(refs, s, s, 0.0, 1e-3);
        let mut p = Presentation::default();
        // 0.25 is exactly equidistant from 0.0 and 0.5: the lower index ranks first.
        g.present(&Input::from([0.25, 0.0, 0.0]), false, &mut p);
        assert_eq!(p.activations[0].0, 0);
        assert_eq!(p.activations[1].0, 1);
    }
}
