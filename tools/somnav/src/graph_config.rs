//! The graph config file: the whole schema, checked before any process starts.
//!
//! Each process reads only its own keys; this is where unknown keys, bad values and missing
//! world files are caught, each with the file, the line and the fix.

use crate::hosts::{self, HostSpec, ZenohSpec};
use serde::Deserialize;
use somnav_experiments::RunConfig;
use somnav_interfaces::config::{Learning, resolve};
use somnav_interfaces::{FileError, limits, line_of};
use somnav_khepera::KheperaSpec;
use somnav_motor::MotorSpec;
use somnav_node::config::{
    CheckpointSpec, LoggerSpec, Mode, ReplaySpec, SnapshotSpec, TeleopSpec, parse,
};
use somnav_node::payload::BodyTag;
use somnav_node::topology::{self, Role};
use somnav_node::wait::IpcSpec;
use somnav_q_learner::QConfig;
use somnav_sensory_map::MapConfig;
use somnav_sim::{Body, RobotSpec};
use somnav_world::World;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use toml::Spanned;

mod process_tables;
pub use process_tables::{External, NodeSpec, ProcessSpec, ProcessTable, Restart};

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
    /// The graph's body: the simulator or the real (or emulated) Khepera.
    #[serde(default)]
    pub body: BodyKind,
    /// The simulator's world file (with a Khepera: where its odometry starts, for the logger).
    pub world: PathBuf,
    /// The robot.
    #[serde(default)]
    pub robot: RobotSpec,
    /// The sensory map.
    #[serde(default)]
    pub sensory_map: MapConfig,
    /// The motor map.
    #[serde(default)]
    pub q_learner: QConfig,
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

fn default_stall_warn_s() -> f64 {
    10.0
}

/// Which process is the graph's body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum BodyKind {
    /// `somnav-sim`.
    #[default]
    Sim,
    /// `somnav-khepera` on a serial port.
    Khepera,
    /// `somnav-replay`: a raw recording's frames fed in again (`[replay]`).
    Replay,
}

impl BodyKind {
    /// Both bodies.
    pub const ALL: [BodyKind; 3] = [BodyKind::Sim, BodyKind::Khepera, BodyKind::Replay];

    /// Its process name (`somnav-<name>`).
    pub fn name(&self) -> &'static str {
        match self {
            BodyKind::Sim => "sim",
            BodyKind::Khepera => "khepera",
            BodyKind::Replay => "replay",
        }
    }

    /// The body of a process name.
    pub fn from_name(name: &str) -> Option<BodyKind> {
        BodyKind::ALL.into_iter().find(|b| b.name() == name)
    }

    /// Its tag in a swap request.
    pub fn tag(self) -> BodyTag {
        match self {
            BodyKind::Sim => BodyTag::SIM,
            BodyKind::Khepera => BodyTag::KHEPERA,
            BodyKind::Replay => BodyTag::REPLAY,
        }
    }

    /// The body of a swap request's tag; `None` for a tag no client sends.
    pub fn of_tag(tag: BodyTag) -> Option<BodyKind> {
        BodyKind::ALL.into_iter().find(|b| b.tag() == tag)
    }
}

/// The process that plays `role` in a graph whose body is `body`: `sim`, `sensory-map`, ...
pub fn process_name(role: Role, body: BodyKind) -> &'static str {
    match role {
        Role::Body => body.name(),
        r => r.name(),
    }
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

/// Checks a graph name: it prefixes every service (`somnav/<name>/...`) and names lock files,
/// so letters, digits, `-` and `_` only, 1-64 of them.
pub fn graph_name(name: &str) -> Result<(), String> {
    let ok = |c: char| c.is_ascii_alphanumeric() || c == '-' || c == '_';
    if (1..=64).contains(&name.len()) && name.chars().all(ok) {
        Ok(())
    } else {
        Err(format!(
            "name: '{name}' is no graph name; use 1-64 letters, digits, '-' or '_'"
        ))
    }
}

impl GraphConfig {
    /// The supervision of process `name` (the defaults unless configured). A restarted
    /// logger goes on in the recording's next segment, so it is restarted like the others.
    pub fn process(&self, name: &str) -> ProcessSpec {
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
                    .filter_map(|r| topology::link(r.get_ref()).map(|l| l.topic))
                    .collect();
                Some((
                    name.clone(),
                    External {
                        command,
                        reads,
                        writes: Vec::new(),
                        node: false,
                    },
                ))
            })
            .chain(self.node.iter().map(|n| {
                let reads = n
                    .reads
                    .iter()
                    .filter_map(|r| topology::link(r.get_ref()).map(|l| l.topic))
                    .collect();
                (
                    n.name.get_ref().clone(),
                    External {
                        command: n.command.get_ref().clone(),
                        reads,
                        writes: n.writes.iter().map(|w| w.get_ref().clone()).collect(),
                        node: true,
                    },
                )
            }))
            .collect()
    }

    /// The supervision of `[[node]]` `name`.
    pub fn node_spec(&self, name: &str) -> ProcessSpec {
        self.node
            .iter()
            .find(|n| n.name.get_ref() == name)
            .map_or_else(ProcessSpec::default, NodeSpec::spec)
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
        cfg.check_processes(src, path)?;
        cfg.check_limits().map_err(bad)?;
        cfg.check_hosts(src, path)?;
        cfg.resolve_paths(path);
        cfg.check_host_files(src, path)?;
        cfg.check_replay(src, path)?;
        cfg.check_world(src, path)?;
        Ok(cfg)
    }

    /// The robot's, the maps', the motor's and (for its graph) the Khepera's tables.
    fn check_learning(&self) -> Result<(), String> {
        self.robot.validate()?;
        self.sensory_map.validate()?;
        self.q_learner.validate()?;
        self.motor.validate()?;
        if self.body == BodyKind::Khepera {
            self.khepera.validate()?;
        }
        Ok(())
    }

    /// The `[processes.*]` and `[[node]]` tables: names, supervision ranges, commands.
    fn check_processes(&self, src: &str, path: &Path) -> Result<(), FileError> {
        let bad = |message: String| at_key(src, path, message);
        let mut names: Vec<&str> = topology::start_order(&[Role::Recorder, Role::Logger])
            .into_iter()
            .map(|r| process_name(r, self.body))
            .collect();
        if !self.hosts.is_empty() {
            names.push(crate::hosts::BRIDGE);
        }
        for (name, spec) in &self.processes {
            if !names.contains(&name.as_str()) {
                return Err(bad(format!(
                    "[processes.{name}]: no such process; the graph has {}",
                    names.join(", ")
                )));
            }
            let key = |k: &str| format!("processes.{name}.{k}");
            limits::real(&key("window_s"), spec.window_s, 0.1, DAY_S, "seconds").map_err(bad)?;
            limits::whole(&key("backoff_ms"), spec.backoff_ms, 0, 60_000, "ms").map_err(bad)?;
            limits::whole(&key("max_restarts"), spec.max_restarts, 0, 1000, "restarts")
                .map_err(bad)?;
            if let Some(h) = spec.hang_s {
                limits::real(&key("hang_s"), h, 0.1, DAY_S, "seconds").map_err(bad)?;
            }
            process_tables::check_external(name, spec, self.body)
                .map_err(|(m, o)| at_line(src, path, m, o))?;
        }
        process_tables::check_nodes(self, &names).map_err(|(m, o)| at_line(src, path, m, o))?;
        if self.teleop.enabled
            && self
                .processes
                .get(Role::QLearner.name())
                .is_some_and(|t| t.command.is_some())
        {
            return Err(bad(
                "[teleop] enabled: the operator's commands are taken by somnav-q-learner; a \
                 program of yours in the q-learner's place reads the `teleop` topic itself"
                    .into(),
            ));
        }
        Ok(())
    }

    /// The graph's wait strategy (resolved for its mode), rates and periods.
    fn check_limits(&mut self) -> Result<(), String> {
        self.ipc.resolve(self.mode)?;
        limits::real("stall_warn_s", self.stall_warn_s, 0.1, DAY_S, "seconds")?;
        limits::real("rate_hz", self.rate_hz, 0.01, 1000.0, "steps per second")?;
        limits::whole(
            "checkpoint.every",
            self.checkpoint.every,
            1,
            u64::from(u32::MAX),
            "steps",
        )?;
        limits::whole(
            "snapshots.every",
            self.snapshots.every,
            1,
            u64::from(u32::MAX),
            "steps",
        )?;
        Ok(())
    }

    /// The graph's name, its hosts and the raw recording's folder.
    fn check_hosts(&self, src: &str, path: &Path) -> Result<(), FileError> {
        let at = |(message, offset): hosts::SplitError| FileError {
            path: path.to_path_buf(),
            line: offset.map(|o| line_of(src, o)).or_else(|| {
                somnav_interfaces::key_line::key_of(&message)
                    .and_then(|k| somnav_interfaces::key_line::key_line(src, k))
            }),
            message,
        };
        if let Some(n) = &self.name {
            graph_name(n.get_ref()).map_err(|m| at((m, Some(n.span().start))))?;
        }
        // A host's name goes into lock and folder names (`<graph>@<host>.lock`): a name's
        // rules (letters, digits, '-', '_'), so it can never be a path.
        for (host, h) in &self.hosts {
            graph_name(host).map_err(|m| {
                at((
                    format!(
                        "[hosts.{host:?}]: {}",
                        m.trim_start_matches("name: ")
                            .replace("graph name", "host name")
                    ),
                    Some(h.runs.span().start),
                ))
            })?;
        }
        hosts::check(&self.hosts, &self.zenoh).map_err(at)?;
        if let Some(raw) = &self.record.raw {
            raw_folder(raw.get_ref())
                .map_err(|m| at((format!("[record] raw: {m}"), Some(raw.span().start))))?;
        }
        if !self.hosts.is_empty() && self.name.is_none() {
            return Err(at((
                "a graph on several hosts needs a `name` both launchers share (e.g. name = \"lab\")"
                    .into(),
                hosts::first_host(&self.hosts),
            )));
        }
        Ok(())
    }

    /// Every path the config names, relative to the config's folder.
    fn resolve_paths(&mut self, path: &Path) {
        for h in self.hosts.values_mut() {
            for c in [&mut h.iceoryx2_config, &mut h.zenoh_config]
                .into_iter()
                .flatten()
            {
                *c = resolve(c, path);
            }
        }
        self.world = resolve(&self.world, path);
    }

    /// The files a host table names: each a config file that can be read (a Zenoh config:
    /// regular, at most 1 MiB, not empty; the bridge reads its JSON5) and an iceoryx2 config
    /// that iceoryx2 takes; a fault is reported at the host's table.
    fn check_host_files(&self, src: &str, path: &Path) -> Result<(), FileError> {
        for (host, h) in &self.hosts {
            let at = |message: String| FileError {
                path: path.to_path_buf(),
                line: Some(line_of(src, h.runs.span().start)),
                message,
            };
            if let Some(z) = &h.zenoh_config {
                let text = limits::read_text(z, "Zenoh config", "name a Zenoh json5 file")
                    .map_err(|e| at(format!("hosts.{host}.zenoh_config: {e}")))?;
                if text.trim().is_empty() {
                    return Err(at(format!(
                        "hosts.{host}.zenoh_config: {} is empty; a Zenoh config is a json5 \
                         object ({{ ... }})",
                        z.display()
                    )));
                }
            }
            if let Some(i) = &h.iceoryx2_config {
                limits::read_text(i, "iceoryx2 config", "name an iceoryx2 TOML file")
                    .map_err(|e| at(format!("hosts.{host}.iceoryx2_config: {e}")))?;
                if let Some(why) = somnav_node::port::iceoryx2_config_fault(i) {
                    return Err(at(format!(
                        "hosts.{host}.iceoryx2_config: iceoryx2 cannot use {} ({why}); fix \
                         the file (see iceoryx2's config/iceoryx2.toml)",
                        i.display()
                    )));
                }
            }
        }
        Ok(())
    }

    /// A replay's `[replay]` table: there exactly for a replay body, its recording readable.
    fn check_replay(&mut self, src: &str, path: &Path) -> Result<(), FileError> {
        match (&mut self.replay, self.body) {
            (None, BodyKind::Replay) => {
                return Err(FileError {
                    path: path.to_path_buf(),
                    line: None,
                    message: "body = \"replay\" needs a [replay] table naming the raw recording \
                     (raw = \"runs/<graph>/raw\"), or run `somnav replay DIR`"
                        .into(),
                });
            }
            (Some(r), BodyKind::Replay) => {
                let line = line_of(src, r.span().start);
                let spec = r.get_mut();
                spec.raw = resolve(&spec.raw, path);
                let at_replay = |message: String| FileError {
                    path: path.to_path_buf(),
                    line: Some(line),
                    message,
                };
                let recorded = somnav_replay::Recorded::load(&spec.raw)
                    .map_err(|e| at_replay(format!("[replay] raw: {e}")))?;
                if spec.follows_log() && recorded.actions.is_none() {
                    return Err(at_replay(format!(
                        "[replay] follow = \"log\": {} holds no actions (action.iox2) to \
                         follow; follow = \"graph\" replays it without",
                        spec.raw.display()
                    )));
                }
            }
            (Some(r), body) => {
                return Err(FileError {
                    path: path.to_path_buf(),
                    line: Some(line_of(src, r.span().start)),
                    message: format!(
                        "[replay] is for body = \"replay\"; this graph's body is {}: remove \
                         the table or set the body",
                        body.name()
                    ),
                });
            }
            (None, _) => {}
        }
        Ok(())
    }

    /// The world file, and the robot placed in it.
    fn check_world(&self, src: &str, path: &Path) -> Result<(), FileError> {
        // A world that cannot be used is reported at the config's `world` line, with the
        // world file's own message (which names its line, if the fault is inside it).
        let at_world = |e: FileError| {
            #[derive(Deserialize)]
            struct WorldKey {
                world: toml::Spanned<PathBuf>,
            }
            let line = parse::<WorldKey>(src, path)
                .ok()
                .map(|k| line_of(src, k.world.span().start));
            FileError {
                path: path.to_path_buf(),
                line,
                message: format!("world: {e}"),
            }
        };
        let world = World::load(&self.world).map_err(at_world)?;
        Body::new(world, self.robot.clone(), 0).map_err(at_world)?;
        Ok(())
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
        }
    }
}

#[cfg(test)]
mod tests;
