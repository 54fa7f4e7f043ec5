//! Kohonen feature map on a 2-D grid: neighbours on the grid learn together (paper eq. 2 left).

use crate::{
    MapKind, MapState, Presentation, Schedule, SensoryMap, SensoryMapSpec, adapt, best_match,
};
use somnav_interfaces::Input;

/// A `rows × cols` grid of neurons; neuron `i` sits at grid position (i / cols, i % cols).
#[derive(Debug, Clone)]
pub struct Kohonen {
    rows: usize,
    cols: usize,
    refs: Vec<Input>,
    eta: Schedule,
    range: Schedule,
    floor: f32,
    t: u64,
}

impl Kohonen {
    /// A map over the given initial reference vectors (`rows * cols` of them).
    pub fn new(
        rows: usize,
        cols: usize,
        refs: Vec<Input>,
        eta: Schedule,
        range: Schedule,
        floor: f32,
    ) -> Self {
        assert_eq!(
            refs.len(),
            rows * cols,
            "one reference vector per grid cell"
        );
        Kohonen {
            rows,
            cols,
            refs,
            eta,
            range,
            floor,
            t: 0,
        }
    }

    /// Eq. 2 (Kohonen): y = exp(−‖r − r'‖² / 2b²) over grid positions, for every neuron with
    /// y ≥ the floor, the winner first.
    fn activations(&self, winner: usize, b: f32, out: &mut Vec<(u32, f32)>) {
        out.clear();
        out.push((winner as u32, 1.0));
        let two_b2 = 2.0 * b * b;
        // y ≥ floor  ⇔  d² ≤ 2b²·ln(1/floor).
        let max_d2 = two_b2 * (1.0 / self.floor).ln();
        let reach = max_d2.sqrt().floor() as isize;
        let (wr, wc) = ((winner / self.cols) as isize, (winner % self.cols) as isize);
        let (r0, r1) = (
            (wr - reach).max(0),
            (wr + reach).min(self.rows as isize - 1),
        );
        let (c0, c1) = (
            (wc - reach).max(0),
            (wc + reach).min(self.cols as isize - 1),
        );
        for r in r0..=r1 {
            for c in c0..=c1 {
                let d2 = ((r - wr).pow(2) + (c - wc).pow(2)) as f32;
                if d2 == 0.0 || d2 > max_d2 {
                    continue;
                }
                let y = (-d2 / two_b2).exp();
                if y >= self.floor {
                    out.push(((r as usize * self.cols + c as usize) as u32, y));
                }
            }
        }
    }
}

impl SensoryMap for Kohonen {
    fn present(&mut self, x: &Input, learn: bool, out: &mut Presentation) {
        let (winner, d2) = best_match(&self.refs, x);
        out.winner = winner as u32;
        out.quantization_error = d2.sqrt();
        let b = self.range.at(self.t);
        self.activations(winner, b, &mut out.activations);
        if learn {
            // Eq. 6 on the winner and its grid neighbours, weighted by y.
            let eta = self.eta.at(self.t);
            for &(r, y) in &out.activations {
                adapt(&mut self.refs[r as usize], x, eta, y);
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
        MapKind::Kohonen
    }

    fn retune(&mut self, cfg: &SensoryMapSpec) {
        self.eta = cfg.kohonen.eta;
        self.range = cfg.kohonen.range;
        self.floor = cfg.activation_floor;
    }

    fn restore(&mut self, state: &MapState) -> Result<(), String> {
        state.check(MapKind::Kohonen, self.refs.len())?;
        self.refs = state.vectors(self.dim())?;
        self.t = state.learning_steps;
        Ok(())
    }

    fn edges(&self) -> Vec<(u32, u32)> {
        let mut e = Vec::new();
        for r in 0..self.rows {
            for c in 0..self.cols {
                let i = (r * self.cols + c) as u32;
                if c + 1 < self.cols {
                    e.push((i, i + 1));
                }
                if r + 1 < self.rows {
                    e.push((i, i + self.cols as u32));
                }
            }
        }
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3 × 3 map whose neuron i sits at (i/10, 0, 0) in input space.
    fn map(b: f32) -> Kohonen {
        let refs = (0..9)
            .map(|i| Input::from([i as f32 / 10.0, 0.0, 0.0]))
            .collect();
        Kohonen::new(
            3,
            3,
            refs,
            Schedule::new(0.5, 0.5, 0),
            Schedule::new(b, b, 0),
            1e-3,
        )
    }

    #[test]
    fn activations_are_gaussian_over_grid_distance() {
        let m = map(1.0);
        let mut a = Vec::new();
        // Winner is the centre neuron 4 at grid (1, 1).
        m.activations(4, 1.0, &mut a);
        assert_eq!(a[0], (4, 1.0));
        assert_eq!(a.len(), 9);
        let y = |n: u32| a.iter().find(|p| p.0 == n).unwrap().1;
        // Grid distance 1 → exp(−1/2) = 0.60653; diagonal distance² 2 → exp(−1) = 0.36788.
        assert!((y(1) - 0.606_530_7).abs() < 1e-6);
        assert!((y(3) - 0.606_530_7).abs() < 1e-6);
        assert!((y(0) - 0.367_879_4).abs() < 1e-6);
        assert!((y(8) - 0.367_879_4).abs() < 1e-6);
    }

    #[test]
    fn narrow_range_drops_neighbours_below_the_floor() {
        let m = map(0.2);
        let mut a = Vec::new();
        // b = 0.2: distance 1 → exp(−12.5) = 3.7e-6 < 1e-3: only the winner.
        m.activations(0, 0.2, &mut a);
        assert_eq!(a, vec![(0, 1.0)]);
    }

    #[test]
    fn present_finds_the_winner_and_learns_eq6() {
        let mut m = map(1.0);
        let mut p = Presentation::default();
        let x = Input::from([0.42, 0.0, 0.0]);
        m.present(&x, false, &mut p);
        assert_eq!(p.winner, 4);
        assert!((p.quantization_error - 0.02).abs() < 1e-6);
        assert_eq!(m.learning_steps(), 0);
        m.present(&x, true, &mut p);
        // Winner: 0.4 + 0.5·1·0.02 = 0.41; neighbour 1 at 0.1: 0.1 + 0.5·0.60653·0.32.
        assert!((m.refs[4][0] - 0.41).abs() < 1e-6);
        assert!((m.refs[1][0] - (0.1 + 0.5 * 0.606_530_7 * 0.32)).abs() < 1e-6);
        assert_eq!(m.learning_steps(), 1);
    }

    #[test]
    fn grid_edges() {
        // 3 × 3 grid: 2 horizontal edges per row × 3 + 2 vertical per column × 3 = 12.
        let e = map(1.0).edges();
        assert_eq!(e.len(), 12);
        assert!(e.contains(&(0, 1)) && e.contains(&(0, 3)) && !e.contains(&(2, 3)));
    }
}
