//! The graph config file: the whole schema, checked before any process starts.
//!
//! Each process reads only its own keys; this is where unknown keys, bad values and missing
//! world files are caught, each with the file, the line and the fix.

use crate::hosts::{self, HostSpec, ZenohSpec};
use crate::restart::RestartPolicy;
use serde::Deserialize;
use somnav_experiments::RunConfig;
use somnav_interfaces::config::{Learning, resolve};
use somnav_interfaces::{FileError, limits, line_of};
use somnav_khepera::KheperaSpec;
use somnav_motor::MotorSpec;
use somnav_node::Role;
use somnav_node::config::{
    CheckpointSpec, LoggerSpec, Mode, ReplaySpec, SnapshotSpec, TeleopSpec, parse,
};
use somnav_node::fleet::FleetRobot;
use somnav_node::live::ChangeSpec;
use somnav_node::payload::BodyKind;
use somnav_node::topology;
use somnav_node::wait::IpcSpec;
use somnav_q_learner::QLearnerSpec;
use somnav_sensory_map::SensoryMapSpec;
use somnav_sim::{Body, RobotSpec};
use somnav_world::World;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use toml::Spanned;

mod checks;
mod process_tables;
pub use process_tables::{External, NodeSpec, ProcessTable};

/// Everything a graph config may say.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraphConfig {
    /// The text it was parsed from (the plan's parameters are taken from it).
    #[serde(skip)]
    pub source: String,
    /// How the body paces the graph.
    #[serde(default)]
    pub mode: Mode,
    /// Steps per second of the body in realtime mode.
    #[serde(default = "somnav_node::config::default_rate")]
    pub rate_hz: f64,
    /// The run's seed (each component's random stream derives from it).
    #[serde(default = "somnav_interfaces::config::default_seed")]
    pub seed: u64,
    /// The graph's body: the simulator (the default), the real (or emulated) Khepera, or a
    /// replay.
    #[serde(default = "default_body")]
    pub body: BodyKind,
    /// The simulator's world file (with a Khepera: where its odometry starts, for the logger).
    pub world: PathBuf,
    /// The robot.
    #[serde(default)]
    pub robot: RobotSpec,
    /// The sensory map.
    #[serde(default)]
    pub sensory_map: SensoryMapSpec,
    /// The motor map.
    #[serde(default)]
    pub q_learner: QLearnerSpec,
    /// Who learns when.
    #[serde(default)]
    pub learning: Learning,
    /// Motor output.
    #[serde(default)]
    pub motor: MotorSpec,
    /// The real robot, when it is the body.
    #[serde(default)]
    pub khepera: KheperaSpec,
    /// How often learned state is saved.
    #[serde(default)]
    pub checkpoint: CheckpointSpec,
    /// How often the sensory map publishes a snapshot of itself.
    #[serde(default)]
    pub snapshots: SnapshotSpec,
    /// The viewer a run may spawn.
    #[serde(default)]
    pub logger: LoggerSpec,
    /// What a run records besides the Rerun recording.
    #[serde(default)]
    pub record: RecordSpec,
    /// The raw recording a replay body feeds in (with `body = "replay"`).
    #[serde(default)]
    pub replay: Option<Spanned<ReplaySpec>>,
    /// Whether an operator's program may drive the robot (`remote.py`).
    #[serde(default)]
    pub teleop: TeleopSpec,
    /// How the processes wait for their input (block, spin, adaptive).
    #[serde(default)]
    pub ipc: IpcSpec,
    /// Per-process supervision, and the user's program that plays a role, by process name.
    #[serde(default)]
    pub processes: BTreeMap<String, ProcessTable>,
    /// Programs of the user's beside the graph's roles (`[[node]]`): a watcher, a process
    /// that adds a topic of its own.
    #[serde(default)]
    pub node: Vec<NodeSpec>,
    /// The launcher warns when no step has completed for this long while every process runs.
    #[serde(default = "default_stall_warn_s")]
    pub stall_warn_s: f64,
    /// The graph's name (the prefix of its services) when `--graph` gives none; required for
    /// a graph on several hosts, whose launchers must agree on it.
    #[serde(default)]
    pub name: Option<Spanned<String>>,
    /// Which host runs which process, for a graph on several machines (empty: one machine).
    #[serde(default)]
    pub hosts: BTreeMap<String, HostSpec>,
    /// How the hosts' bridges run.
    #[serde(default)]
    pub zenoh: ZenohSpec,
    /// Live parameters changed at given steps: `[[change]] at = 20000, set = {
    /// "learning.frozen" = true }`, applied by the process that owns each key.
    #[serde(default)]
    pub change: Vec<Spanned<ChangeSpec>>,
    /// Several robots sharing one sensory map and one Motor Map (`[[fleet]]`), each with its
    /// own body and motor; none: one robot, as the `body` says.
    #[serde(default)]
    pub fleet: Vec<Spanned<FleetRobot>>,
}

/// The `[record]` table.
#[derive(Debug, Clone, PartialEq, Eq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordSpec {
    /// Record every message of the graph, raw, into this folder (relative to the working
    /// directory), as `somnav run --raw DIR` does.
    pub raw: Option<Spanned<PathBuf>>,
}

/// Whether `dir` can be a raw recording's folder: a folder, or one that can be made (its
/// nearest existing ancestor a folder). An empty path would record into the working
/// directory.
pub fn raw_folder(dir: &Path) -> Result<(), String> {
    if dir.as_os_str().is_empty() {
        return Err(
            "an empty path (it would record into the working directory); give a \
                    folder, made if missing (e.g. \"runs/raw\")"
                .into(),
        );
    }
    let mut at = dir;
    loop {
        match std::fs::metadata(at) {
            Ok(m) if m.is_dir() => return Ok(()),
            Ok(_) if at == dir => {
                return Err(format!(
                    "{} is a file, not a folder; give a folder (made if missing)",
                    dir.display()
                ));
            }
            Ok(_) => {
                return Err(format!(
                    "{} cannot be made: {} is a file; give a folder (made if missing)",
                    dir.display(),
                    at.display()
                ));
            }
            Err(_) => match at.parent().filter(|p| !p.as_os_str().is_empty()) {
                Some(p) => at = p,
                None => return Ok(()),
            },
        }
    }
}

/// The longest duration a config may give (a day, seconds): longer is a typo.
pub(crate) const DAY_S: f64 = 86_400.0;

fn default_body() -> BodyKind {
    BodyKind::SIM
}

fn default_stall_warn_s() -> f64 {
    10.0
}

/// A config error at byte `offset` of `src` (its line), or of the file.
/// A refusal of a value checked after parsing, at the line of the key it names first
/// (`rate_hz = 0 is out of range …`), if the key is written in `src`.
fn at_key(src: &str, path: &Path, message: String) -> FileError {
    FileError {
        path: path.to_path_buf(),
        line: somnav_interfaces::key_line::key_of(&message)
            .and_then(|k| somnav_interfaces::key_line::key_line(src, k)),
        message,
    }
}

fn at_line(src: &str, path: &Path, message: String, offset: Option<usize>) -> FileError {
    FileError {
        path: path.to_path_buf(),
        line: offset.map(|o| line_of(src, o)),
        message,
    }
}

pub use somnav_node::port::graph_name;

impl GraphConfig {
    /// The supervision of process `name` (the defaults unless configured). A restarted
    /// logger goes on in the recording's next segment, so it is restarted like the others.
    pub fn process(&self, name: &str) -> RestartPolicy {
        self.processes
            .get(name)
            .map(ProcessTable::spec)
            .unwrap_or_default()
    }

    /// The programs of the user's that play roles, by process name.
    pub fn externals(&self) -> BTreeMap<String, External> {
        self.processes
            .iter()
            .filter_map(|(name, t)| {
                let command = t.command.as_ref()?.get_ref().clone();
                let reads = t
                    .reads
                    .iter()
                    .filter_map(|r| topology::topic(r.get_ref()).map(|t| t.topic))
                    .collect();
                Some((
                    name.clone(),
                    External {
                        command,
                        reads,
                        writes: Vec::new(),
                        node: false,
                        keys: serde_json::Map::new(),
                    },
                ))
            })
            .chain(self.node.iter().map(|n| {
                let reads = n
                    .reads
                    .iter()
                    .filter_map(|r| topology::topic(r.get_ref()).map(|t| t.topic))
                    .collect();
                (
                    n.name.get_ref().clone(),
                    External {
                        command: n.command.get_ref().clone(),
                        reads,
                        writes: n.writes.iter().map(|w| w.get_ref().clone()).collect(),
                        node: true,
                        keys: n.keys.clone().into_iter().collect(),
                    },
                )
            }))
            .collect()
    }

    /// The supervision of `[[node]]` `name`.
    pub fn node_spec(&self, name: &str) -> RestartPolicy {
        self.node
            .iter()
            .find(|n| n.name.get_ref() == name)
            .map_or_else(RestartPolicy::default, NodeSpec::spec)
    }
}

impl GraphConfig {
    /// Loads and checks a graph config; `world` comes back resolved.
    pub fn load(path: &Path) -> Result<GraphConfig, FileError> {
        let src = limits::read_text(
            path,
            "graph config",
            "the simulator graph is config/sim.toml",
        )?;
        GraphConfig::from_text(&src, path)
    }

    /// Parses and checks graph-config text; `path` labels the errors and anchors the world.
    pub fn from_text(src: &str, path: &Path) -> Result<GraphConfig, FileError> {
        let mut cfg: GraphConfig = parse(src, path)?;
        cfg.source = src.to_string();
        let bad = |message: String| at_key(src, path, message);
        cfg.check_learning().map_err(bad)?;
        cfg.resolve_change_worlds(path);
        cfg.check_changes(src, path)?;
        cfg.check_processes(src, path)?;
        cfg.check_limits().map_err(bad)?;
        cfg.check_hosts(src, path)?;
        cfg.resolve_paths(path);
        cfg.check_host_files(src, path)?;
        cfg.check_replay(src, path)?;
        cfg.check_world(src, path)?;
        cfg.check_fleet(src, path)?;
        Ok(cfg)
    }

    /// The same learning set-up as an in-process run configuration (for the experiment
    /// runner, which must produce the same numbers for the same seed).
    pub fn run_config(&self) -> RunConfig {
        RunConfig {
            world: self.world.clone(),
            robot: self.robot.clone(),
            sensory_map: self.sensory_map.clone(),
            q_learner: self.q_learner.clone(),
            learning: self.learning.clone(),
            pretrain: None,
            change: self.change.iter().map(|c| c.get_ref().clone()).collect(),
            fleet: self.fleet.iter().map(|r| r.get_ref().clone()).collect(),
        }
    }

    /// The `[[change]]` schedule (with the `--set` changes).
    pub fn changes(&self) -> Vec<ChangeSpec> {
        self.change.iter().map(|c| c.get_ref().clone()).collect()
    }

    /// The keys each `[[node]]` declares, by node: live like the declared tables.
    pub fn node_keys(&self) -> BTreeMap<String, BTreeMap<String, somnav_node::live::Value>> {
        self.node
            .iter()
            .filter(|n| !n.keys.is_empty())
            .map(|n| (n.name.get_ref().clone(), n.keys.clone()))
            .collect()
    }
}

#[cfg(test)]
mod tests;
