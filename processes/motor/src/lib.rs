//! Motor output: turns a chosen action into wheel speeds and a duration for a differential
//! drive (the Khepera's), within speed limits, and stops the wheels when the actions stop
//! coming. The library half of the `motor` process; its task is [`task::Motor`].

pub mod task;

use serde::{Deserialize, Serialize};
use somnav_interfaces::Action;
use somnav_node::declare::LiveTable;
use somnav_node::live::{Value, not_live, with_key};
use somnav_node::schedule::{change_table, read_table};

/// The config tables whose keys the motor changes live, with their rules.
pub const LIVE: &[LiveTable] = &[LiveTable {
    name: "motor",
    read: |config| read_table::<MotorSpec>(config, "motor"),
    changed: |table, key, value| change_table(table, |m: &MotorSpec| m.changed(key, value)),
}];

/// The `[motor]` table of a graph config; defaults are a Khepera I.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotorSpec {
    /// Wheel speed for a move, cm/s.
    pub speed_cm_s: f32,
    /// No wheel is ever driven faster than this, cm/s.
    pub max_speed_cm_s: f32,
    /// Distance between the wheels, cm.
    pub wheel_base_cm: f32,
    /// Angle of one turn, degrees (the body's `turn_deg`).
    pub turn_deg: f32,
    /// Length of one move, cm (the body's `step_cm`).
    pub step_cm: f32,
    /// A stop is sent when no action arrived for this long, ms.
    pub watchdog_ms: u64,
}

impl Default for MotorSpec {
    fn default() -> Self {
        MotorSpec {
            speed_cm_s: 4.0,
            max_speed_cm_s: 8.0,
            wheel_base_cm: 5.3,
            turn_deg: 20.0,
            step_cm: 1.0,
            watchdog_ms: 500,
        }
    }
}

/// Wheel speeds (cm/s) and how long to hold them (ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wheels {
    /// Left wheel, cm/s (positive forward).
    pub left: f32,
    /// Right wheel, cm/s.
    pub right: f32,
    /// Duration, ms.
    pub duration_ms: u32,
}

impl MotorSpec {
    /// Checks the numbers; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        for (k, v) in [
            ("speed_cm_s", self.speed_cm_s),
            ("max_speed_cm_s", self.max_speed_cm_s),
            ("wheel_base_cm", self.wheel_base_cm),
            ("turn_deg", self.turn_deg),
            ("step_cm", self.step_cm),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("motor.{k} = {v} must be a positive number"));
            }
        }
        // Like every other duration of a config: at most a day.
        somnav_interfaces::limits::whole(
            "motor.watchdog_ms",
            self.watchdog_ms,
            1,
            86_400_000,
            "ms",
        )?;
        Ok(())
    }

    /// The spec with `motor.<key>` changed live to `value`, checked by [`MotorSpec::validate`]:
    /// the speed and its cap change; the geometry is the body's too, and the watchdog is
    /// also the Khepera driver's own, so those are fixed for a run.
    pub fn changed(&self, key: &str, value: &Value) -> Result<MotorSpec, String> {
        match key {
            "speed_cm_s" | "max_speed_cm_s" => {
                with_key(self, "motor", key, value, MotorSpec::validate)
            }
            "wheel_base_cm" | "turn_deg" | "step_cm" => Err(not_live(
                &format!("motor.{key}"),
                "the body moves by the same geometry; set it in the config for both",
            )),
            "watchdog_ms" => Err(not_live(
                "motor.watchdog_ms",
                "the Khepera driver keeps a watchdog of the same length; set it in the config",
            )),
            _ => Err(format!("motor.{key}: no such key")),
        }
    }

    /// The wheel command for `action`: a turn in place spins the wheels in opposite
    /// directions along an arc of (base/2)·θ, a move drives both the step length.
    pub fn wheels(&self, action: Action) -> Wheels {
        let v = self.speed_cm_s.min(self.max_speed_cm_s);
        let arc = self.wheel_base_cm / 2.0 * self.turn_deg.to_radians();
        let (left, right, dist) = match action {
            Action::TurnLeft => (-v, v, arc),
            Action::TurnRight => (v, -v, arc),
            Action::Forward => (v, v, self.step_cm),
            Action::Backward => (-v, -v, self.step_cm),
        };
        Wheels {
            left,
            right,
            duration_ms: (1000.0 * dist / v).round() as u32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wheels_by_hand() {
        let m = MotorSpec::default();
        // Forward 1 cm at 4 cm/s: 250 ms.
        assert_eq!(
            m.wheels(Action::Forward),
            Wheels {
                left: 4.0,
                right: 4.0,
                duration_ms: 250
            }
        );
        // Turn 20°: each wheel travels 2.65 · 0.349066 = 0.92503 cm → 231 ms at 4 cm/s.
        let t = m.wheels(Action::TurnLeft);
        assert_eq!((t.left, t.right, t.duration_ms), (-4.0, 4.0, 231));
        let t = m.wheels(Action::TurnRight);
        assert_eq!((t.left, t.right), (4.0, -4.0));
        assert_eq!(m.wheels(Action::Backward).left, -4.0);
    }

    #[test]
    fn the_speed_and_its_cap_change_live_the_geometry_does_not() {
        let m = MotorSpec::default();
        let slow = m.changed("max_speed_cm_s", &2.0.into()).unwrap();
        // The cap holds from then on: forward 1 cm at 2 cm/s is 500 ms.
        let w = slow.wheels(Action::Forward);
        assert_eq!((w.left, w.duration_ms), (2.0, 500));
        assert_eq!(
            m.changed("speed_cm_s", &(-1.0).into()).unwrap_err(),
            "motor.speed_cm_s = -1 must be a positive number"
        );
        let e = m.changed("turn_deg", &10.0.into()).unwrap_err();
        assert!(e.starts_with("motor.turn_deg cannot change live: "), "{e}");
        assert!(m.changed("watchdog_ms", &100.into()).is_err());
        assert_eq!(
            m.changed("speed", &1.0.into()).unwrap_err(),
            "motor.speed: no such key"
        );
    }

    #[test]
    fn speed_is_clamped_to_the_limit() {
        let m = MotorSpec {
            speed_cm_s: 20.0,
            max_speed_cm_s: 5.0,
            ..MotorSpec::default()
        };
        let w = m.wheels(Action::Forward);
        assert_eq!((w.left, w.duration_ms), (5.0, 200));
        assert!(MotorSpec::default().validate().is_ok());
        let bad = MotorSpec {
            watchdog_ms: 0,
            ..MotorSpec::default()
        };
        assert!(bad.validate().unwrap_err().contains("watchdog_ms"));
    }
}
