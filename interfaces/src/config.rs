//! Reading a process's part of the graph config: each process deserialises the keys it needs
//! from the one TOML file; the launcher checks the whole file, unknown keys included.

use crate::{FileError, line_of};
use serde::Deserialize;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// How the body paces the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The body simulates step t+1 only after the command for step t: as fast as the graph
    /// can go, and deterministic for a seed.
    #[default]
    Lockstep,
    /// The body runs at a fixed rate, as the real robot does.
    Realtime,
}

/// Which parts learn, and how the phases of a run follow each other.
#[derive(Debug, Clone, PartialEq, Deserialize)]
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
}

impl Default for Learning {
    fn default() -> Self {
        Learning {
            scheme: Scheme::Simultaneous,
            sequential_steps: 2000,
            sensory: true,
            motor: true,
        }
    }
}

/// The two learning schemes of the paper's Fig. 4 (right).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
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

/// The `[checkpoint]` table: how often learned state is saved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CheckpointSpec {
    /// Save every this many steps (and always at a stop); 0 saves only at a stop.
    pub every: u64,
}

impl Default for CheckpointSpec {
    fn default() -> Self {
        CheckpointSpec { every: 500 }
    }
}

/// The `[snapshots]` table: how often the sensory map publishes its reference vectors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SnapshotSpec {
    /// Every this many steps (0: never).
    pub every: u64,
}

impl Default for SnapshotSpec {
    fn default() -> Self {
        SnapshotSpec { every: 100 }
    }
}

/// The `[logger]` table: the viewer `somnav run --spawn` starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoggerSpec {
    /// Address the spawned viewer's gRPC server binds to: loopback, so a run is not visible
    /// on the network unless the config says so (e.g. "0.0.0.0").
    pub viewer_bind: std::net::IpAddr,
    /// Its port.
    pub viewer_port: u16,
    /// Run the spawned viewer without a window (a machine without a display: it still
    /// serves gRPC and takes screenshots).
    pub viewer_headless: bool,
}

impl Default for LoggerSpec {
    fn default() -> Self {
        LoggerSpec {
            viewer_bind: std::net::Ipv4Addr::LOCALHOST.into(),
            viewer_port: 9876,
            viewer_headless: false,
        }
    }
}

/// Steps per second of a body in realtime mode when the config names none.
pub fn default_rate() -> f64 {
    20.0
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

/// Reads `path` and deserialises the keys `T` names (others are left to other processes).
pub fn load<T: DeserializeOwned>(path: &Path) -> Result<T, FileError> {
    let src = std::fs::read_to_string(path).map_err(|e| FileError {
        path: path.to_path_buf(),
        line: None,
        message: format!("cannot read the graph config ({e}); configs live in config/"),
    })?;
    parse(&src, path)
}

/// Deserialises `T` from config text; `path` labels the errors.
pub fn parse<T: DeserializeOwned>(src: &str, path: &Path) -> Result<T, FileError> {
    toml::from_str(src).map_err(|e| FileError {
        path: path.to_path_buf(),
        line: e.span().map(|s| line_of(src, s.start)),
        message: e.message().to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize, Debug)]
    struct Part {
        mode: Mode,
        #[serde(default)]
        seed: u64,
    }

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
        let seq = Learning {
            scheme: Scheme::Sequential,
            sequential_steps: 10,
            ..Learning::default()
        };
        assert!(seq.phase(10).sensory && !seq.phase(10).motor && seq.phase(10).random_policy);
        assert!(!seq.phase(11).sensory && seq.phase(11).motor && !seq.phase(11).random_policy);
    }

    #[test]
    fn resolve_tries_the_folders_above_the_config() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let cfg = root.join("config/experiments/paper.toml");
        let w = resolve(Path::new("config/worlds/world1.toml"), &cfg);
        assert!(w.exists(), "{}", w.display());
        assert_eq!(
            resolve(Path::new("nope.toml"), &cfg),
            Path::new("nope.toml")
        );
    }

    #[test]
    fn a_part_ignores_other_keys_and_names_bad_lines() {
        let p: Part = parse("mode = \"realtime\"\nother = 3\n", Path::new("g.toml")).unwrap();
        assert_eq!(p.mode, Mode::Realtime);
        assert_eq!(p.seed, 0);
        let e = parse::<Part>("seed = 1\nmode = \"fast\"\n", Path::new("g.toml")).unwrap_err();
        assert_eq!(e.line, Some(2));
        assert!(e.message.contains("fast"), "{e}");
    }
}
