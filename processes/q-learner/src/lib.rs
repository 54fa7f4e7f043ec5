//! The Motor Map of the paper: Q-values between the Sensory Map's neurons and the four moves,
//! the reward of eq. 5, the update of eq. 7-9 and the selectors of eq. 3-4.
//!
//! This is the library half of the `q-learner` process; it has no IPC.

pub mod motor_map;
pub mod reward;
pub mod selection;
pub mod task;

pub use motor_map::{Decision, MotorMap, QState};
pub use reward::reward;
pub use selection::{Annealing, Selector};

use serde::Deserialize;

/// The evaluation function V(t) of eq. 9.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Evaluation {
    /// Maximum learning rule: optimistic.
    Max,
    /// Minimum learning rule: pessimistic, risk-free.
    Min,
    /// Averaging learning rule.
    Average,
}

/// The `[q_learner]` table of a config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QConfig {
    /// α, the constant learning rate of eq. 7.
    pub alpha: f32,
    /// γ, the discount of eq. 8.
    pub gamma: f32,
    /// The fixed initial value of every Q-value (paper step 1).
    pub q_init: f32,
    /// V(t) of eq. 9.
    pub evaluation: Evaluation,
    /// How actions are chosen.
    pub selector: Selector,
    /// T(t) for the Boltzmann selector.
    pub temperature: Annealing,
    /// Deployment escape rule: a turn is never undone by the next action; after a collision,
    /// the blocked move is not repeated until the robot has turned, and that turn is not
    /// reversed until a forward move succeeds. Keeps a robot with frozen maps from repeating one
    /// collision, or one left-right swing, forever.
    pub escape: bool,
}

impl Default for QConfig {
    fn default() -> Self {
        QConfig {
            alpha: 0.5,
            gamma: 0.8,
            q_init: 0.0,
            evaluation: Evaluation::Max,
            selector: Selector::Boltzmann,
            temperature: Annealing {
                initial: 0.5,
                rate: 0.999,
                floor: 0.01,
            },
            escape: false,
        }
    }
}

impl QConfig {
    /// Checks the numbers; the error names the field and the allowed range.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.alpha > 0.0 && self.alpha <= 1.0) {
            return Err(format!(
                "q_learner.alpha = {} must be in (0, 1]",
                self.alpha
            ));
        }
        if !(self.gamma >= 0.0 && self.gamma < 1.0) {
            return Err(format!(
                "q_learner.gamma = {} must be in [0, 1)",
                self.gamma
            ));
        }
        if !self.q_init.is_finite() {
            return Err("q_learner.q_init must be a finite number".into());
        }
        self.temperature.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_bad_values_are_named() {
        assert!(QConfig::default().validate().is_ok());
        let c = QConfig {
            gamma: 1.0,
            ..QConfig::default()
        };
        assert!(c.validate().unwrap_err().contains("q_learner.gamma"));
        let c = QConfig {
            alpha: 0.0,
            ..QConfig::default()
        };
        assert!(c.validate().unwrap_err().contains("q_learner.alpha"));
    }
}
