//! The robot's description — its body, its IR sensors (the paper's three or the Khepera's
//! eight), its moves and their noise — as the `[robot]` table writes it, and its checks.

use serde::Deserialize;
use somnav_interfaces::config::{check_sensors, paper_sensors};

/// The paper's three sensors' directions, degrees: left, front, right.
pub const PAPER_BEARINGS_DEG: [f64; 3] = [60.0, 0.0, -60.0];

pub use somnav_interfaces::{KHEPERA_BEARINGS_DEG, KHEPERA_PLACES_DEG};

/// The robot's body, sensors and moves; defaults are the Khepera of the paper.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotSpec {
    /// Body radius, cm (Khepera I: 5.5 cm across).
    pub radius: f64,
    /// n, the IR sensors: the paper's 3 or the Khepera's 8.
    pub sensors: usize,
    /// Sensor directions relative to the heading, degrees, one per sensor (counter-clockwise
    /// positive): the paper's left, front, right, or the Khepera's ring.
    pub sensor_bearings_deg: Vec<f64>,
    /// Where each sensor sits on the rim, degrees from the heading; empty: every wedge starts
    /// at the centre and reads from the body's surface (the paper's three).
    pub sensor_places_deg: Vec<f64>,
    /// Half opening of each sensor's wedge, degrees.
    pub wedge_half_deg: f64,
    /// Sensing range beyond the body surface, cm; farther obstacles read as free.
    pub range: f64,
    /// Standard deviation of the Gaussian noise added to each normalised reading.
    pub sensor_noise: f64,
    /// Angle of one turn, degrees.
    pub turn_deg: f64,
    /// Length of one straight or backward move, cm.
    pub step_cm: f64,
    /// Standard deviation of a turn's angle, degrees.
    pub turn_noise_deg: f64,
    /// Standard deviation of a move's length, cm.
    pub step_noise_cm: f64,
    /// Standard deviation of the heading drift during a move, degrees.
    pub drift_noise_deg: f64,
}

impl Default for RobotSpec {
    fn default() -> Self {
        RobotSpec::from(RobotToml::default())
    }
}

/// The `[robot]` table as written: the sensors' directions and places default by their count.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RobotToml {
    radius: Option<f64>,
    sensors: Option<usize>,
    sensor_bearings_deg: Option<Vec<f64>>,
    sensor_places_deg: Option<Vec<f64>>,
    wedge_half_deg: Option<f64>,
    range: Option<f64>,
    sensor_noise: Option<f64>,
    turn_deg: Option<f64>,
    step_cm: Option<f64>,
    turn_noise_deg: Option<f64>,
    step_noise_cm: Option<f64>,
    drift_noise_deg: Option<f64>,
}

impl<'de> Deserialize<'de> for RobotSpec {
    /// From the `[robot]` table (a table only: a list is refused, not read field by field).
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<RobotSpec, D::Error> {
        struct Table;
        impl<'de> serde::de::Visitor<'de> for Table {
            type Value = RobotToml;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("the [robot] table")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                map: A,
            ) -> Result<RobotToml, A::Error> {
                RobotToml::deserialize(serde::de::value::MapAccessDeserializer::new(map))
            }
        }
        d.deserialize_map(Table).map(RobotSpec::from)
    }
}

impl From<RobotToml> for RobotSpec {
    fn from(t: RobotToml) -> RobotSpec {
        let d = RobotSpec::paper();
        let sensors = t.sensors.unwrap_or(d.sensors);
        let (bearings, places) = if sensors == 8 {
            (KHEPERA_BEARINGS_DEG.to_vec(), KHEPERA_PLACES_DEG.to_vec())
        } else {
            (d.sensor_bearings_deg, d.sensor_places_deg)
        };
        RobotSpec {
            radius: t.radius.unwrap_or(d.radius),
            sensors,
            sensor_bearings_deg: t.sensor_bearings_deg.unwrap_or(bearings),
            sensor_places_deg: t.sensor_places_deg.unwrap_or(places),
            wedge_half_deg: t.wedge_half_deg.unwrap_or(d.wedge_half_deg),
            range: t.range.unwrap_or(d.range),
            sensor_noise: t.sensor_noise.unwrap_or(d.sensor_noise),
            turn_deg: t.turn_deg.unwrap_or(d.turn_deg),
            step_cm: t.step_cm.unwrap_or(d.step_cm),
            turn_noise_deg: t.turn_noise_deg.unwrap_or(d.turn_noise_deg),
            step_noise_cm: t.step_noise_cm.unwrap_or(d.step_noise_cm),
            drift_noise_deg: t.drift_noise_deg.unwrap_or(d.drift_noise_deg),
        }
    }
}

impl RobotSpec {
    /// The paper's robot: three sensors at 60° apart, wedges from the centre.
    fn paper() -> RobotSpec {
        RobotSpec {
            radius: 2.75,
            sensors: paper_sensors(),
            sensor_bearings_deg: PAPER_BEARINGS_DEG.to_vec(),
            sensor_places_deg: Vec::new(),
            wedge_half_deg: 30.0,
            range: 5.0,
            sensor_noise: 0.01,
            turn_deg: 20.0,
            step_cm: 1.0,
            turn_noise_deg: 1.0,
            step_noise_cm: 0.05,
            drift_noise_deg: 0.5,
        }
    }
}

impl RobotSpec {
    /// Checks the numbers make a robot; the error says which field and what range.
    pub fn validate(&self) -> Result<(), String> {
        let pos = [
            ("radius", self.radius),
            ("range", self.range),
            ("step_cm", self.step_cm),
            ("turn_deg", self.turn_deg),
        ];
        for (k, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("robot.{k} = {v} must be a positive number"));
            }
        }
        let nonneg = [
            ("sensor_noise", self.sensor_noise),
            ("turn_noise_deg", self.turn_noise_deg),
            ("step_noise_cm", self.step_noise_cm),
            ("drift_noise_deg", self.drift_noise_deg),
        ];
        for (k, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("robot.{k} = {v} must be >= 0"));
            }
        }
        if !(self.wedge_half_deg > 0.0 && self.wedge_half_deg < 90.0) {
            return Err(format!(
                "robot.wedge_half_deg = {} must be in (0, 90)",
                self.wedge_half_deg
            ));
        }
        let n = check_sensors(self.sensors)?;
        if self.sensor_bearings_deg.len() != n {
            return Err(format!(
                "robot.sensor_bearings_deg holds {} directions for {n} sensors; give one per sensor, or leave it out for the default of {n} sensors",
                self.sensor_bearings_deg.len()
            ));
        }
        if !(self.sensor_places_deg.is_empty() || self.sensor_places_deg.len() == n) {
            return Err(format!(
                "robot.sensor_places_deg holds {} places for {n} sensors; give one per sensor, [] for wedges from the centre, or leave it out for the default",
                self.sensor_places_deg.len()
            ));
        }
        for (key, angles) in [
            ("sensor_bearings_deg", &self.sensor_bearings_deg),
            ("sensor_places_deg", &self.sensor_places_deg),
        ] {
            if let Some(a) = angles.iter().find(|a| !a.is_finite()) {
                return Err(format!(
                    "robot.{key} must hold finite angles in degrees, not {a}"
                ));
            }
        }
        if self.step_cm >= self.radius {
            return Err(format!(
                "robot.step_cm = {} must be below the radius {} so a move cannot jump a thin wall",
                self.step_cm, self.radius
            ));
        }
        Ok(())
    }

    /// The farthest a single move can carry the centre before the grid is bypassed.
    pub fn max_move(&self) -> f64 {
        self.step_cm + 6.0 * self.step_noise_cm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sensor_count_is_three_or_eight_with_one_direction_each() {
        let spec = |t: &str| toml::from_str::<RobotSpec>(t).unwrap().validate();
        assert_eq!(spec(""), Ok(()));
        assert_eq!(spec("sensors = 8"), Ok(()));
        assert!(spec("sensors = 5").unwrap_err().contains("write 3 or 8"));
        let e = spec("sensors = 8\nsensor_bearings_deg = [60, 0, -60]").unwrap_err();
        assert!(e.contains("3 directions for 8 sensors"), "{e}");
        let e = spec("sensor_places_deg = [0, 1]").unwrap_err();
        assert!(e.contains("2 places for 3 sensors"), "{e}");
        assert!(spec("sensor_bearings_deg = [nan, 0, 0]").is_err());
        // The paper's three read from the centre, unless placed.
        assert!(RobotSpec::default().sensor_places_deg.is_empty());
    }
}
