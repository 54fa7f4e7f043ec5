//! Decaying parameters: the learning rate η(t) and the adaptation range b(t) of eq. 2 and 6.

use serde::{Deserialize, Serialize};

/// A value that decays exponentially from `initial` to `final` over `horizon` learning steps
/// and then stays at `final` (the schedule of Ritter et al. and Martinetz et al.):
/// v(t) = v_i · (v_f / v_i)^(min(t, T) / T).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// Value at t = 0.
    pub initial: f32,
    /// Value from t = horizon on.
    #[serde(rename = "final")]
    pub last: f32,
    /// Number of learning steps the decay takes.
    pub horizon: u64,
}

impl Schedule {
    /// A schedule from `initial` to `last` over `horizon` steps.
    pub const fn new(initial: f32, last: f32, horizon: u64) -> Self {
        Schedule {
            initial,
            last,
            horizon,
        }
    }

    /// The value at learning step `t`.
    pub fn at(&self, t: u64) -> f32 {
        if self.horizon == 0 || t >= self.horizon {
            return self.last;
        }
        let frac = t as f32 / self.horizon as f32;
        self.initial * (self.last / self.initial).powf(frac)
    }

    /// Checks both ends are positive and finite; `what` names the field in the error.
    pub fn validate(&self, what: &str) -> Result<(), String> {
        if !(self.initial.is_finite() && self.initial > 0.0) {
            return Err(format!("{what}.initial = {} must be > 0", self.initial));
        }
        if !(self.last.is_finite() && self.last > 0.0) {
            return Err(format!("{what}.final = {} must be > 0", self.last));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decays_geometrically_then_holds() {
        let s = Schedule::new(0.5, 0.005, 1000);
        assert_eq!(s.at(0), 0.5);
        // Halfway: the geometric mean sqrt(0.5 * 0.005) = 0.05.
        assert!((s.at(500) - 0.05).abs() < 1e-6);
        assert!((s.at(1000) - 0.005).abs() < 1e-9);
        assert_eq!(s.at(10_000), 0.005);
        // Monotone.
        assert!(s.at(100) > s.at(101));
    }

    #[test]
    fn zero_horizon_is_constant_final() {
        assert_eq!(Schedule::new(1.0, 0.1, 0).at(0), 0.1);
    }

    #[test]
    fn validation_names_the_field() {
        let e = Schedule::new(0.0, 0.1, 10).validate("eta").unwrap_err();
        assert!(e.starts_with("eta.initial"));
        assert!(Schedule::new(1.0, 0.1, 10).validate("eta").is_ok());
    }
}
