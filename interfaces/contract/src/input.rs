//! One sensory situation x(t) ∈ IS ⊂ Rⁿ: the paper's n = 3 readings, or the Khepera's ring of
//! eight.
//!
//! A fixed-capacity vector (no heap, `Copy`) whose length is the run's sensor count. Its two
//! operations are the two the maps are made of — the distance of eq. 1 and the step of eq. 6 —
//! each summed in index order, so a run of n = 3 computes exactly what it always has.

use std::ops::{Index, IndexMut};

/// The most IR sensors a body has: the Khepera's eight.
pub const MAX_SENSORS: usize = 8;

/// The sensor counts a robot may have: the paper's three (left, front, right) and the
/// Khepera's eight (K-Team's numbering: 0-5 facing left to right, 6-7 at the back).
pub const SENSOR_COUNTS: [usize; 2] = [3, 8];

/// The Khepera's eight IR sensors' directions relative to the heading, degrees (K-Team's
/// numbering: 0 faces left, 2 and 3 ahead, 5 right, 6 and 7 back), as KiKS models them: the
/// simulator's ring and the emulated Khepera's.
pub const KHEPERA_BEARINGS_DEG: [f64; MAX_SENSORS] =
    [90.0, 45.0, 10.0, -10.0, -45.0, -90.0, -180.0, 180.0];

/// Where on the Khepera's rim each of its eight sensors sits, degrees from the heading.
pub const KHEPERA_PLACES_DEG: [f64; MAX_SENSORS] =
    [68.0, 43.0, 13.0, -13.0, -43.0, -68.0, -158.0, 158.0];

/// Which of the Khepera's eight sensors make each of the paper's three inputs: left = 0-1,
/// front = 2-3, right = 4-5 (the nearer of the pair counts); 6-7 look back.
pub const PAPER_GROUPS: [[usize; 2]; 3] = [[0, 1], [2, 3], [4, 5]];

/// A point of Rⁿ in the paper's R³ (left, front, right): itself for n = 3; of the Khepera's
/// eight, the nearer (smaller) reading of each pair of [`PAPER_GROUPS`]. How a Khepera
/// drives a map of three, and how a map of eight is drawn as the paper's Fig. 3.
pub fn in_paper_space(w: &[f32]) -> [f32; 3] {
    match w {
        [l, f, r] => [*l, *f, *r],
        w if w.len() == MAX_SENSORS => PAPER_GROUPS.map(|[a, b]| w[a].min(w[b])),
        _ => [0.0; 3],
    }
}

/// One sensory situation x(t): n normalised distances in [0, 1] (1 = nothing within range).
///
/// The components past n are zero and never read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Input {
    n: u8,
    x: [f32; MAX_SENSORS],
}

impl Input {
    /// The origin of Rⁿ, for an n the program checked (a validated config's sensor count):
    /// past [`MAX_SENSORS`] it panics, as a slice indexed past its end does.
    #[inline]
    pub fn zeros(n: usize) -> Input {
        assert!(n <= MAX_SENSORS, "{n} sensors: at most {MAX_SENSORS}");
        Input {
            n: n as u8,
            x: [0.0; MAX_SENSORS],
        }
    }

    /// The input of these readings (from a payload, a checkpoint: anyone's); `None` if there
    /// are more than [`MAX_SENSORS`].
    pub fn from_slice(v: &[f32]) -> Option<Input> {
        (v.len() <= MAX_SENSORS).then(|| {
            let mut x = Input::zeros(v.len());
            x.x[..v.len()].copy_from_slice(v);
            x
        })
    }

    /// The input whose component k is `f(k)`, drawn in index order (the map's random
    /// initialisation draws component after component); n as for [`Input::zeros`].
    pub fn from_fn(n: usize, mut f: impl FnMut(usize) -> f32) -> Input {
        let mut x = Input::zeros(n);
        for k in 0..n {
            x.x[k] = f(k);
        }
        x
    }

    /// n, the dimension of the input space.
    #[inline]
    pub fn dim(&self) -> usize {
        self.n as usize
    }

    /// The n readings.
    #[inline]
    pub fn as_slice(&self) -> &[f32] {
        &self.x[..self.dim()]
    }

    /// The n readings, to write.
    #[inline]
    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        let n = self.dim();
        &mut self.x[..n]
    }

    /// |x − w|², the squared Euclidean distance of eq. 1, summed in index order.
    #[inline]
    pub fn distance_squared(&self, w: &Input) -> f32 {
        let (a, b) = (&self.x, &w.x);
        let sq = |k: usize| {
            let d = a[k] - b[k];
            d * d
        };
        match self.dim() {
            // The paper's three, unrolled (the hot loop of every map): (a² + b²) + c².
            3 => sq(0) + sq(1) + sq(2),
            n => (1..n.min(MAX_SENSORS)).fold(sq(0), |sum, k| sum + sq(k)),
        }
    }

    /// |x − w|, the Euclidean distance (a clustering error's term).
    #[inline]
    pub fn distance(&self, w: &Input) -> f32 {
        self.distance_squared(w).sqrt()
    }

    /// Eq. 6's step for one reference vector: w ← w + rate·(x − w), with rate = η·y.
    #[inline]
    pub fn step_toward(&mut self, x: &Input, rate: f32) {
        let n = self.dim().min(x.dim());
        for k in 0..n {
            self.x[k] += (x.x[k] - self.x[k]) * rate;
        }
    }

    /// The point halfway to `w` (a growing map's new unit, between two of its units).
    pub fn midpoint(&self, w: &Input) -> Input {
        let mut m = *self;
        for (a, b) in m.as_mut_slice().iter_mut().zip(w.as_slice()) {
            *a = (*a + b) / 2.0;
        }
        m
    }
}

impl<const N: usize> From<[f32; N]> for Input {
    /// The input of N readings written out (`Input::from([0.2, 1.0, 0.5])`); N at most
    /// [`MAX_SENSORS`], checked when it compiles.
    fn from(v: [f32; N]) -> Input {
        const { assert!(N <= MAX_SENSORS) };
        let mut x = Input::zeros(N);
        x.x[..N].copy_from_slice(&v);
        x
    }
}

impl Index<usize> for Input {
    type Output = f32;

    /// Component k; past n it panics, as a slice does.
    #[inline]
    fn index(&self, k: usize) -> &f32 {
        &self.as_slice()[k]
    }
}

impl IndexMut<usize> for Input {
    #[inline]
    fn index_mut(&mut self, k: usize) -> &mut f32 {
        &mut self.as_mut_slice()[k]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_input_holds_its_n_readings_and_no_more_than_eight() {
        let x = Input::from_slice(&[0.1, 0.2, 0.3]).unwrap();
        assert_eq!((x.dim(), x.as_slice()), (3, &[0.1, 0.2, 0.3][..]));
        assert_eq!(x[2], 0.3);
        assert_eq!(Input::zeros(8).as_slice(), &[0.0; 8]);
        assert!(Input::from_slice(&[0.0; 9]).is_none());
        let mut k = 0.0;
        let y = Input::from_fn(4, |_| {
            k += 1.0;
            k
        });
        assert_eq!(y.as_slice(), &[1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn the_distance_of_eq_1_worked_by_hand() {
        // x − w = (0.5, −0.5, 1): 0.25 + 0.25 + 1 = 1.5.
        let x = Input::from_slice(&[1.0, 0.0, 1.0]).unwrap();
        let w = Input::from_slice(&[0.5, 0.5, 0.0]).unwrap();
        assert_eq!(x.distance_squared(&w), 1.5);
        // Eight: 8 × 0.5² = 2, its root √2.
        let (a, b) = (Input::zeros(8), Input::from_slice(&[0.5; 8]).unwrap());
        assert_eq!(a.distance_squared(&b), 2.0);
        assert_eq!(a.distance(&b), 2f32.sqrt());
    }

    #[test]
    fn the_distance_is_summed_in_index_order_as_the_papers_three_always_were() {
        // (a² + b²) + c², the order nalgebra's three-vector sums in: the same bits.
        let (x, w) = ([0.7f32, 0.1, 0.3], [0.2f32, 0.9, 0.35]);
        let d: Vec<f32> = x.iter().zip(&w).map(|(a, b)| a - b).collect();
        let expect = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let got = Input::from_slice(&x)
            .unwrap()
            .distance_squared(&Input::from_slice(&w).unwrap());
        assert_eq!(got.to_bits(), expect.to_bits());
    }

    #[test]
    fn eight_readings_seen_in_the_papers_three_take_the_nearer_of_each_pair() {
        let w = [0.9, 0.4, 1.0, 0.7, 0.2, 0.3, 0.0, 0.0];
        assert_eq!(in_paper_space(&w), [0.4, 0.7, 0.2]);
        assert_eq!(in_paper_space(&[0.1, 0.2, 0.3]), [0.1, 0.2, 0.3]);
    }

    #[test]
    fn the_step_of_eq_6_worked_by_hand() {
        // w = (0.2, 0.2, 1), x = (1, 0, 1), η·y = 0.25: w + 0.25·(0.8, −0.2, 0) = (0.4, 0.15, 1).
        let mut w = Input::from_slice(&[0.2, 0.2, 1.0]).unwrap();
        w.step_toward(&Input::from_slice(&[1.0, 0.0, 1.0]).unwrap(), 0.25);
        for (got, expect) in w.as_slice().iter().zip([0.4, 0.15, 1.0]) {
            assert!((got - expect).abs() < 1e-7, "{got} {expect}");
        }
    }
}
