//! The learning set-up every runner shares (the graph's processes and the in-process
//! experiments): who learns when, the default seed, and how a config's relative paths resolve.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Which parts learn, and how the phases of a run follow each other.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Learning {
    /// `simultaneous`: both maps learn from step 1. `sequential`: the sensory map first learns
    /// alone from random moves for `sequential_steps`, then is frozen while the motor map learns.
    pub scheme: Scheme,
    /// Length of the sensory-only phase of the sequential scheme.
    pub sequential_steps: u64,
    /// Whether the sensory map learns at all in this run.
    pub sensory: bool,
    /// Whether the motor map learns at all in this run.
    pub motor: bool,
    /// Neither map learns, whatever the scheme says; the robot keeps acting on what they
    /// learnt (the paper's deployment of learnt weights). Mostly set live
    /// (`somnav set learning.frozen true`, or a `[[change]]`).
    pub frozen: bool,
}

impl Default for Learning {
    fn default() -> Self {
        Learning {
            scheme: Scheme::Simultaneous,
            sequential_steps: 2000,
            sensory: true,
            motor: true,
            frozen: false,
        }
    }
}

/// The two learning schemes of the paper's Fig. 4 (right).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// Sensory and motor map learn together from the first step.
    Simultaneous,
    /// Sensory map first (random moves), then motor map with the sensory map frozen.
    Sequential,
}

/// Who learns and who chooses at step t under a [`Learning`] scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Phase {
    /// The sensory map learns (eq. 6).
    pub sensory: bool,
    /// The motor map learns (eq. 7-8).
    pub motor: bool,
    /// Actions are random instead of the configured selector's.
    pub random_policy: bool,
}

impl Learning {
    /// The phase of step `t` (1-based).
    pub fn phase(&self, t: u64) -> Phase {
        let mut phase = self.scheme_phase(t);
        if self.frozen {
            phase.sensory = false;
            phase.motor = false;
        }
        phase
    }

    fn scheme_phase(&self, t: u64) -> Phase {
        match self.scheme {
            Scheme::Simultaneous => Phase {
                sensory: self.sensory,
                motor: self.motor,
                random_policy: false,
            },
            Scheme::Sequential if t <= self.sequential_steps => Phase {
                sensory: self.sensory,
                motor: false,
                random_policy: true,
            },
            Scheme::Sequential => Phase {
                sensory: false,
                motor: self.motor,
                random_policy: false,
            },
        }
    }
}

/// The one key of `[robot]` every part of the graph reads: n, the dimension of the input
/// space (the maps' reference vectors, the payloads' readings). The rest of the table is the
/// body's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub struct Sensing {
    /// The robot's IR sensors: the paper's 3 or the Khepera's 8.
    #[serde(default = "paper_sensors")]
    pub sensors: usize,
}

impl Default for Sensing {
    fn default() -> Self {
        Sensing {
            sensors: paper_sensors(),
        }
    }
}

impl Sensing {
    /// Checks n is a sensor count a robot has ([`crate::SENSOR_COUNTS`]).
    pub fn validate(&self) -> Result<usize, String> {
        check_sensors(self.sensors)
    }
}

/// The paper's three sensors (left, front, right): the default.
pub fn paper_sensors() -> usize {
    3
}

/// `n` if it is one of [`crate::SENSOR_COUNTS`], else what to write instead.
pub fn check_sensors(n: usize) -> Result<usize, String> {
    if crate::SENSOR_COUNTS.contains(&n) {
        Ok(n)
    } else {
        Err(format!(
            "robot.sensors = {n}: a robot has 3 sensors (the paper's left, front, right) or 8 (the Khepera's ring); write 3 or 8"
        ))
    }
}

/// The seed of a run whose config names none.
pub fn default_seed() -> u64 {
    1
}

/// Resolves a relative path written in the config file `config`: as given if it exists
/// (relative to the working directory), else against each folder above the config, so
/// `config/worlds/w.toml` works from the repository root and from anywhere else.
pub fn resolve(path: &Path, config: &Path) -> PathBuf {
    if path.is_absolute() || path.exists() {
        return path.to_path_buf();
    }
    config
        .ancestors()
        .skip(1)
        .map(|dir| dir.join(path))
        .find(|p| p.exists())
        .unwrap_or_else(|| path.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_of_the_two_schemes() {
        let sim = Learning::default();
        assert_eq!(
            sim.phase(1),
            Phase {
                sensory: true,
                motor: true,
                random_policy: false
            }
        );
        let step = Learning {
            scheme: Scheme::Sequential,
            sequential_steps: 10,
            ..Learning::default()
        };
        assert!(step.phase(10).sensory && !step.phase(10).motor && step.phase(10).random_policy);
        assert!(!step.phase(11).sensory && step.phase(11).motor && !step.phase(11).random_policy);
    }

    #[test]
    fn frozen_stops_both_maps_whatever_the_scheme() {
        let seq = Learning {
            scheme: Scheme::Sequential,
            sequential_steps: 10,
            ..Learning::default()
        };
        let frozen = Learning {
            frozen: true,
            ..seq.clone()
        };
        for t in [1, 10, 11, 1000] {
            let (p, q) = (seq.phase(t), frozen.phase(t));
            assert!(!q.sensory && !q.motor, "step {t}");
            // The robot keeps acting as the scheme says.
            assert_eq!(p.random_policy, q.random_policy, "step {t}");
        }
    }

    #[test]
    fn resolve_tries_the_folders_above_the_config() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let cfg = root.join("config/experiments/paper.toml");
        let w = resolve(Path::new("config/worlds/world1.toml"), &cfg);
        assert!(w.exists(), "{}", w.display());
        assert_eq!(
            resolve(Path::new("nope.toml"), &cfg),
            Path::new("nope.toml")
        );
    }
}
