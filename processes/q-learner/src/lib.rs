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

use serde::{Deserialize, Serialize};
use serde_json::Value;
use somnav_interfaces::config::Learning;
use somnav_node::declare::LiveTable;
use somnav_node::live::{Change, learning_changed, not_live, with_key};
use somnav_node::schedule::{LEARNING, change_table, read_table};

/// The config tables whose keys the q-learner changes live.
pub const LIVE: &[LiveTable] = &[
    LiveTable {
        name: "q_learner",
        read: |config| read_table::<QLearnerSpec>(config, "q_learner"),
        changed: |table, key, value| change_table(table, |q: &QLearnerSpec| q.changed(key, value)),
    },
    LEARNING,
];

/// Applies `change`, a key of `q_learner` or `learning`, to the Motor Map and the learning
/// set-up the q-learner holds, at the map's learning step `from`; nothing changes on a
/// refusal.
pub fn apply(
    change: &Change,
    motor: &mut MotorMap,
    learning: &mut Learning,
    from: u64,
) -> Result<(), String> {
    match change.key.split_once('.') {
        Some(("q_learner", key)) => motor.set(key, &change.value, from),
        Some(("learning", key)) => {
            *learning = learning_changed(learning, key, &change.value)?;
            Ok(())
        }
        _ => Err(format!("{}: not a key of the q-learner", change.key)),
    }
}

/// The evaluation function V(t) of eq. 9.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QLearnerSpec {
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

impl Default for QLearnerSpec {
    fn default() -> Self {
        QLearnerSpec {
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

impl QLearnerSpec {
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

    /// This table with `q_learner.<key>` changed live to `value`, checked as the config is.
    /// `temperature` takes a whole schedule or a number, T from now on (the annealing goes on
    /// from it at the rate and to the floor in force); `q_init` is fixed for a run.
    pub fn changed(&self, key: &str, value: &Value) -> Result<QLearnerSpec, String> {
        let value = match (key, value) {
            ("temperature", Value::Number(_)) => serde_json::json!({
                "initial": value,
                "rate": self.temperature.rate,
                "floor": self.temperature.floor,
            }),
            _ => value.clone(),
        };
        match key {
            "alpha" | "gamma" | "evaluation" | "selector" | "escape" | "temperature" => {
                with_key(self, "q_learner", key, &value, QLearnerSpec::validate)
            }
            "q_init" => Err(not_live(
                "q_learner.q_init",
                "it is the value of the rows not yet made: rows made before and after the \
                 change would start apart; set it in the config",
            )),
            _ if key.starts_with("temperature.") => Err(format!(
                "q_learner.{key}: the temperature changes as a whole: a number (T from now on) \
                 or {{ initial = .., rate = .., floor = .. }}"
            )),
            _ => Err(format!("q_learner.{key}: no such key")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_bad_values_are_named() {
        assert!(QLearnerSpec::default().validate().is_ok());
        let c = QLearnerSpec {
            gamma: 1.0,
            ..QLearnerSpec::default()
        };
        assert!(c.validate().unwrap_err().contains("q_learner.gamma"));
        let c = QLearnerSpec {
            alpha: 0.0,
            ..QLearnerSpec::default()
        };
        assert!(c.validate().unwrap_err().contains("q_learner.alpha"));
    }

    #[test]
    fn a_live_change_is_checked_as_the_config_is() {
        let c = QLearnerSpec::default();
        let t = c.changed("temperature", &serde_json::json!(0.05)).unwrap();
        // A number is T from now on; the rate and the floor stay.
        assert_eq!(
            t.temperature,
            Annealing {
                initial: 0.05,
                rate: 0.999,
                floor: 0.01
            }
        );
        let e = c
            .changed("temperature", &serde_json::json!(0.001))
            .unwrap_err();
        assert_eq!(
            e,
            "q_learner.temperature.initial = 0.001 must be >= the floor 0.01"
        );
        let s = c.changed("selector", &serde_json::json!("max")).unwrap();
        assert_eq!(s.selector, Selector::Max);
        let e = c
            .changed("selector", &serde_json::json!("best"))
            .unwrap_err();
        assert!(
            e.starts_with("q_learner.selector = \"best\": unknown variant"),
            "{e}"
        );
        let e = c.changed("alpha", &serde_json::json!(2.0)).unwrap_err();
        assert_eq!(e, "q_learner.alpha = 2 must be in (0, 1]");
        let e = c.changed("q_init", &serde_json::json!(1.0)).unwrap_err();
        assert!(
            e.starts_with("q_learner.q_init cannot change live: "),
            "{e}"
        );
        let e = c
            .changed("temperature.rate", &serde_json::json!(0.9))
            .unwrap_err();
        assert!(e.contains("changes as a whole"), "{e}");
        assert_eq!(
            c.changed("beta", &serde_json::json!(1)).unwrap_err(),
            "q_learner.beta: no such key"
        );
    }
}
