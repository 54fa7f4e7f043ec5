//! Reading a process's part of the graph config: each process deserialises the keys it needs
//! from the one TOML file; the launcher checks the whole file, unknown keys included.

use serde::Deserialize;
use serde::de::DeserializeOwned;
use somnav_interfaces::{FileError, line_of};
use std::path::Path;

/// How the body paces the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// The body simulates step t+1 only after the command for step t: as fast as the graph
    /// can go, and deterministic for a seed.
    #[default]
    Lockstep,
    /// The body runs at a fixed rate, as the real robot does.
    Realtime,
}

/// The `[replay]` table of a graph whose body is `"replay"`: the raw recording it feeds into
/// the graph again, and how fast.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplaySpec {
    /// The raw recording's folder (`somnav run --raw DIR`).
    pub raw: std::path::PathBuf,
    /// How fast its frames go in.
    #[serde(default)]
    pub pace: Pace,
    /// Who chooses the actions: the graph (checked against the log) or the log.
    #[serde(default)]
    pub follow: Follow,
    /// The what-if's changes (`somnav replay --set`), described: the graph is meant to
    /// decide otherwise than the recorded run from their steps on, and its divergence is the
    /// answer, not a fault.
    #[serde(default)]
    pub what_if: Vec<String>,
}

/// The `[teleop]` table: whether an operator's program (`tools/python-examples/remote.py`)
/// may drive the robot. Off by default: a graph refuses moves nobody configured it to take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeleopSpec {
    /// The Q-learner reads the `teleop` topic and executes a fresh command instead of its
    /// own choice, learning from it off-policy.
    #[serde(default)]
    pub enabled: bool,
}

/// Who chooses the actions of a replay.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Follow {
    /// The graph decides, as in the recorded run; each decision is checked against the log
    /// (re-simulation: with the run's seed and config, the same actions and checkpoints).
    #[default]
    Graph,
    /// The log decides: the Q-learner executes the recorded action of each step and learns
    /// off-policy from the log's transitions (x, a, collided, x'), so maps of another kind or
    /// size, or other learning parameters, are trained from a robot's log without the robot.
    Log,
}

impl ReplaySpec {
    /// Whether the log chooses the actions (`follow = "log"`).
    pub fn follows_log(&self) -> bool {
        self.follow == Follow::Log
    }
}

/// How fast a replay feeds its frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pace {
    /// The next frame as soon as the graph answered the last: as fast as the graph goes.
    #[default]
    Lockstep,
    /// Each frame no earlier than it came in the recorded run, after the first.
    Recorded,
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

/// The `[zenoh]` table: how every host's bridge runs (checked by the launcher, read by the
/// bridge).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohSpec {
    /// How often the bridge looks for services that came or went (a process restarted), ms.
    /// Samples cross the moment they are written, whatever this is.
    pub discover_ms: u64,
    /// How often the bridge probes the other hosts for the link's state and round trip, ms:
    /// a link down is seen within this.
    pub probe_ms: u64,
}

impl Default for ZenohSpec {
    fn default() -> Self {
        ZenohSpec {
            discover_ms: 200,
            probe_ms: 500,
        }
    }
}

/// The `[logger]` table: the viewer `somnav run --spawn` starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoggerSpec {
    /// Address the spawned viewer's gRPC server binds to: loopback, so a run is not visible
    /// on the network unless the config says so (e.g. "0.0.0.0").
    pub viewer_bind: std::net::IpAddr,
    /// Its port; 0: one the OS gives. A port another program holds is never streamed to:
    /// the viewer then takes a free one.
    pub viewer_port: u16,
    /// Run the spawned viewer without a window (a machine without a display: it still
    /// serves gRPC and takes screenshots).
    pub viewer_headless: bool,
    /// Leave the spawned viewer open when the run ends (to go on looking); it is closed with
    /// the run otherwise.
    pub keep_viewer: bool,
}

impl Default for LoggerSpec {
    fn default() -> Self {
        LoggerSpec {
            viewer_bind: std::net::Ipv4Addr::LOCALHOST.into(),
            viewer_port: 9876,
            viewer_headless: false,
            keep_viewer: false,
        }
    }
}

/// Steps per second of a body in realtime mode when the config names none.
pub fn default_rate() -> f64 {
    20.0
}

/// Reads `path` and deserialises the keys `T` names (others are left to other processes).
pub fn load<T: DeserializeOwned>(path: &Path) -> Result<T, FileError> {
    let src =
        somnav_interfaces::limits::read_text(path, "graph config", "configs live in config/")?;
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
    fn a_part_ignores_other_keys_and_names_bad_lines() {
        let p: Part = parse("mode = \"realtime\"\nother = 3\n", Path::new("g.toml")).unwrap();
        assert_eq!(p.mode, Mode::Realtime);
        assert_eq!(p.seed, 0);
        let e = parse::<Part>("seed = 1\nmode = \"fast\"\n", Path::new("g.toml")).unwrap_err();
        assert_eq!(e.line, Some(2));
        assert!(e.message.contains("fast"), "{e}");
    }
}
