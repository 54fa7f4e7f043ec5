//! From the robot's eight proximity readings to the inputs — the paper's three, or all eight —
//! normalised like the simulator's: a calibration curve turns a reading into a distance from the body, and the
//! distance over the sensing range (clipped to [0, 1], 1 = free) is what the maps learnt in
//! simulation expect.

use crate::protocol::{N_PROXIMITY, PROXIMITY_MAX};
use serde::Deserialize;
use somnav_interfaces::{Input, in_paper_space};

/// Proximity reading → distance from the body surface, mm, as (reading, mm) points; readings
/// between two points are interpolated linearly.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Calibration {
    /// Points with the reading falling and the distance rising.
    pub curve: Vec<[f64; 2]>,
}

impl Default for Calibration {
    /// The manufacturer's typical curve of a Khepera II sensor facing a white wall.
    fn default() -> Self {
        Calibration {
            curve: vec![
                [1023.0, 10.0],
                [450.0, 20.0],
                [275.0, 30.0],
                [190.0, 40.0],
                [150.0, 50.0],
                [100.0, 80.0],
                [80.0, 100.0],
            ],
        }
    }
}

impl Calibration {
    /// Checks the curve; the message says what to fix.
    pub fn validate(&self) -> Result<(), String> {
        if self.curve.len() < 2 {
            return Err("khepera.calibration.curve needs at least two [reading, mm] points".into());
        }
        for w in self.curve.windows(2) {
            let ([p0, d0], [p1, d1]) = (w[0], w[1]);
            if !(p1 < p0 && d1 > d0) {
                return Err(format!(
                    "khepera.calibration.curve: {w:?}: readings must fall and distances rise from one point to the next"
                ));
            }
        }
        for &[p, d] in &self.curve {
            if !((0.0..=PROXIMITY_MAX as f64).contains(&p) && d > 0.0 && d.is_finite()) {
                return Err(format!(
                    "khepera.calibration.curve: [{p}, {d}]: readings are 0-{PROXIMITY_MAX} and distances positive mm"
                ));
            }
        }
        Ok(())
    }

    /// The distance a reading means, mm: the nearest point's distance above the curve's
    /// highest reading, the farthest below its lowest (the noise floor reads as far).
    pub fn distance_mm(&self, reading: u16) -> f64 {
        let p = reading as f64;
        let (first, last) = (self.curve[0], self.curve[self.curve.len() - 1]);
        if p >= first[0] {
            return first[1];
        }
        if p <= last[0] {
            return last[1];
        }
        for w in self.curve.windows(2) {
            let ([p0, d0], [p1, d1]) = (w[0], w[1]);
            if p <= p0 && p >= p1 {
                return d0 + (d1 - d0) * (p0 - p) / (p0 - p1);
            }
        }
        last[1]
    }

    /// The reading a distance gives (the curve inverted; the emulator's side): the highest
    /// reading nearer than the curve's first point, 0 beyond its last.
    pub fn reading(&self, distance_mm: f64) -> u16 {
        let (first, last) = (self.curve[0], self.curve[self.curve.len() - 1]);
        if distance_mm <= first[1] {
            return first[0].round() as u16;
        }
        if distance_mm > last[1] {
            return 0;
        }
        for w in self.curve.windows(2) {
            let ([p0, d0], [p1, d1]) = (w[0], w[1]);
            if distance_mm >= d0 && distance_mm <= d1 {
                return (p0 + (p1 - p0) * (distance_mm - d0) / (d1 - d0)).round() as u16;
            }
        }
        0
    }

    /// The inputs x for readings `raw`, with the simulator's sensing range `range_cm`:
    /// distance / range, clipped to [0, 1]. All eight, in K-Team's order (`sensors` = 8), or
    /// the paper's three: left, front, right, the nearer of each pair of
    /// [`somnav_interfaces::PAPER_GROUPS`] (6-7, looking back, unused).
    pub fn inputs(&self, raw: &[u16; N_PROXIMITY], range_cm: f64, sensors: usize) -> Input {
        let eight = raw.map(|r| (self.distance_mm(r) / 10.0 / range_cm).clamp(0.0, 1.0) as f32);
        if sensors == N_PROXIMITY {
            Input::from(eight)
        } else {
            Input::from(in_paper_space(&eight))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readings_map_to_distances_on_the_typical_curve() {
        let c = Calibration::default();
        c.validate().unwrap();
        assert_eq!(c.distance_mm(1023), 10.0);
        assert_eq!(c.distance_mm(450), 20.0);
        // Half-way between (450, 20) and (275, 30): 362.5 → 25 mm; 362 → 25 + 10·0.5/175.
        assert!((c.distance_mm(362) - (25.0 + 5.0 / 175.0)).abs() < 1e-12);
        assert_eq!(c.distance_mm(150), 50.0);
        // (100, 80)–(80, 100): 90 → 90 mm. The noise floor reads as the farthest point.
        assert!((c.distance_mm(90) - 90.0).abs() < 1e-12);
        assert_eq!(c.distance_mm(12), 100.0);
    }

    #[test]
    fn the_inverse_curve_round_trips_within_a_reading() {
        let c = Calibration::default();
        assert_eq!(c.reading(5.0), 1023);
        assert_eq!(c.reading(20.0), 450);
        assert_eq!(c.reading(25.0), 363); // 362.5 rounded
        assert_eq!(c.reading(150.0), 0);
        for r in (80..=1023).step_by(7) {
            let back = c.reading(c.distance_mm(r));
            assert!((back as i32 - r as i32).abs() <= 1, "{r} → {back}");
        }
    }

    #[test]
    fn eight_readings_make_the_three_inputs_of_the_simulator_or_eight_of_their_own() {
        let c = Calibration::default();
        // Left pair: the closer (450 → 20 mm) counts: 2 cm over a 5 cm range = 0.4.
        // Front: 150 → 50 mm = the range: 1 (free). Right: 1023 → 10 mm: 0.2. Back ignored.
        let raw = [12, 450, 150, 40, 1023, 300, 1023, 1023];
        assert_eq!(c.inputs(&raw, 5.0, 3).as_slice(), [0.4, 1.0, 0.2]);
        assert_eq!(c.inputs(&[0; 8], 5.0, 3).as_slice(), [1.0; 3]);
        // Eight: each its own. 12 and 40 are below the curve: 100 mm, past the range. 300 lies
        // between (450, 20) and (275, 30): 20 + 10·150/175 = 28.57 mm → 0.5714.
        let eight = [
            1.0,
            0.4,
            1.0,
            1.0,
            0.2,
            (20.0 + 1500.0 / 175.0) / 50.0,
            0.2,
            0.2,
        ];
        let got = c.inputs(&raw, 5.0, 8);
        assert_eq!(got.dim(), 8);
        for (g, e) in got.as_slice().iter().zip(eight) {
            assert!((f64::from(*g) - e).abs() < 1e-6, "{got:?}");
        }
    }

    #[test]
    fn a_bad_curve_is_named_with_the_fix() {
        let flat = Calibration {
            curve: vec![[1023.0, 10.0], [1023.0, 20.0]],
        };
        assert!(flat.validate().unwrap_err().contains("must fall"));
        let short = Calibration {
            curve: vec![[1023.0, 10.0]],
        };
        assert!(short.validate().unwrap_err().contains("two"));
        let neg = Calibration {
            curve: vec![[2000.0, 10.0], [100.0, 20.0]],
        };
        assert!(neg.validate().unwrap_err().contains("0-1023"));
    }
}
