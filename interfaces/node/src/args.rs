//! What every process's `main` shares: its node of the graph's plan, handed to it by the
//! launcher as one JSON document (the same for our binaries and a program of the user's),
//! and its exit codes. No process reads the graph's TOML file, nor any file the plan was made
//! from: a graph does not depend on its files once it started, and every process of it runs
//! with the same values.
//!
//! The document travels in an anonymous memory file ([`PLAN_ENV`] `= fd:N`, the descriptor
//! the process inherits), so no size breaks it: an environment string is capped at 128 KiB by
//! the kernel, and a world of many shapes or a schedule of 10 000 changes is larger.

use crate::declare::Player;
use crate::port::{IpcError, Node};
use crate::role::Role;
use clap::Parser;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use somnav_interfaces::FileError;
use std::os::fd::OwnedFd;
use std::path::PathBuf;
use std::process::ExitCode;

/// The environment variable that carries a process's node of the plan: `fd:N`, the
/// inherited descriptor of the memory file that holds its JSON document (from the
/// launcher), or the document itself (a process started by hand). The one `SOMNAV_*`
/// variable a process of the graph reads.
pub const PLAN_ENV: &str = "SOMNAV_PLAN";

/// The prefix of [`PLAN_ENV`]'s value that names a descriptor rather than holding JSON.
pub const PLAN_FD: &str = "fd:";

/// One node of the graph's plan: who the process is, where its data comes from and goes,
/// and the parameters it runs with (the config tables it uses, paths resolved). The launcher
/// builds it without starting anything (`somnav graph --json` prints every node's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodePlan {
    /// The node's name: its process name (`sim`, `q-learner`, a `[[node]]`'s name).
    pub name: String,
    /// The role it plays in the topology (`body`, `sensory-map`, ..., `node`).
    pub role: String,
    /// The graph's name: the prefix of its iceoryx2 services.
    pub graph: String,
    /// The config file the plan was made from: a label for errors, and the place relative
    /// paths were resolved from. The process never reads it.
    pub config: PathBuf,
    /// The run's seed (the config's unless `--seed` says otherwise).
    pub seed: Option<u64>,
    /// Folder for this process's checkpoints (none: no checkpoints).
    pub state_dir: Option<PathBuf>,
    /// Start from the checkpoint in `state_dir`, if there is one.
    #[serde(default)]
    pub resume: bool,
    /// How many subscribers read this process's output when the graph is up (its downstream
    /// and any launcher or logger, as the topology table counts them); it sends nothing
    /// before they are all connected.
    pub readers: usize,
    /// The topics it reads (its input first) and writes (its per-step output first).
    #[serde(default)]
    pub inputs: Vec<String>,
    /// See `inputs`.
    #[serde(default)]
    pub outputs: Vec<String>,
    /// A body's first step number: 1 for a new graph, the next step for a body swapped in
    /// while the graph runs (so step numbers never go back).
    pub first_step: u64,
    /// A body's last step (`somnav run --steps`): it executes the command of this step and
    /// no later one, so nothing moves, learns or is recorded past the run's end.
    pub last_step: Option<u64>,
    /// Its parameters, by the names its `Keys` type reads: the graph config's top-level keys,
    /// and what the run gives the process beside them ([`crate::declare::run_keys`]: a body's pauses, the
    /// logger's recording and viewer, the recorder's folder and the config's text), as JSON.
    /// What only one role takes travels here, not as a field of every node.
    #[serde(default)]
    pub params: serde_json::Map<String, serde_json::Value>,
    /// The host it runs on, in a graph on several machines (`--host`): every event it sends
    /// names it.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub host: String,
    /// The iceoryx2 config of its domain (`[hosts.<name>] iceoryx2_config`); none:
    /// iceoryx2's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iceoryx2: Option<crate::port::Domain>,
    /// How long it may take to finish after its launcher died, in seconds (the launcher's
    /// `$SOMNAV_CLOSE_GRACE_S`); none: [`crate::port::DEFAULT_CLOSE_GRACE`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub close_grace_s: Option<u64>,
}

/// The live viewer a logger streams to.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Viewer {
    /// One already running, at this gRPC URL (`rerun+http://127.0.0.1:9876/proxy`).
    Connect(String),
    /// One the logger starts itself, as the config's `[logger]` table says.
    Spawn,
}

/// A process's context as its `main` gets it: its node of the plan, from [`PLAN_ENV`] (or
/// `--plan JSON` for a process started by hand).
#[derive(Debug, Clone, PartialEq, Parser)]
pub struct ProcessArgs {
    /// This process's node of the graph's plan, as JSON (`somnav graph CONFIG --json`).
    #[arg(long = "plan", env = PLAN_ENV, hide_env_values = true, value_parser = NodePlan::parse)]
    pub node: NodePlan,
}

impl std::ops::Deref for ProcessArgs {
    type Target = NodePlan;
    fn deref(&self) -> &NodePlan {
        &self.node
    }
}

impl NodePlan {
    /// The node `name` in role `role` of graph `graph` made from `config`, otherwise
    /// defaults.
    pub fn new(name: &str, role: Role, config: PathBuf, graph: String) -> Self {
        NodePlan {
            name: name.into(),
            role: role.name().into(),
            graph,
            config,
            seed: None,
            state_dir: None,
            resume: false,
            readers: 1,
            inputs: Vec::new(),
            outputs: Vec::new(),
            first_step: 1,
            last_step: None,
            params: serde_json::Map::new(),
            host: String::new(),
            iceoryx2: None,
            close_grace_s: None,
        }
    }

    /// Parses a node from the value of [`PLAN_ENV`] (or `--plan`): `fd:N`, the memory file
    /// the launcher handed over, or a JSON document.
    pub fn parse(value: &str) -> Result<NodePlan, String> {
        let Some(fd) = value.strip_prefix(PLAN_FD) else {
            return NodePlan::from_json(value);
        };
        // Opened anew through /proc: its own offset, so the node can be read again (and by
        // a program of the user's as easily as here).
        let path = format!("/proc/self/fd/{fd}");
        let json = std::fs::read_to_string(&path).map_err(|e| {
            format!(
                "${PLAN_ENV} = {value}: cannot read the node of the plan from {path} ({e}); \
                 processes are started by `somnav run`"
            )
        })?;
        NodePlan::from_json(&json)
    }

    /// Parses the JSON document of a node.
    pub fn from_json(json: &str) -> Result<NodePlan, String> {
        serde_json::from_str(json).map_err(|e| {
            format!("${PLAN_ENV} is no node of a somnav plan ({e}); processes are started by `somnav run`")
        })
    }

    /// Where the process runs ([`crate::port::Site`]): its host, iceoryx2 domain and close
    /// grace, as its node says.
    pub fn site(&self) -> crate::port::Site {
        crate::port::Site {
            host: self.host.clone(),
            iceoryx2: self.iceoryx2.clone(),
            close_grace: self.close_grace_s.map_or(
                crate::port::DEFAULT_CLOSE_GRACE,
                std::time::Duration::from_secs,
            ),
        }
    }

    /// The JSON document the process receives.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Deserialises the parameters `T` names from the node's (others are left to others).
    pub fn params<T: DeserializeOwned>(&self) -> Result<T, FileError> {
        serde_json::from_value(serde_json::Value::Object(self.params.clone())).map_err(|e| {
            FileError {
                path: self.config.clone(),
                line: None,
                message: e.to_string(),
            }
        })
    }
}

/// Hands `node` to the process `cmd` starts: its JSON document in an anonymous memory file
/// whose descriptor the child alone inherits ([`PLAN_ENV`] `= fd:N`). The returned
/// descriptor is the launcher's copy, to be dropped once the child is spawned.
pub fn hand_over(cmd: &mut std::process::Command, node: &NodePlan) -> std::io::Result<OwnedFd> {
    use std::os::fd::AsRawFd;
    use std::os::unix::process::CommandExt;
    let fd = crate::memory_file::holding(c"somnav-plan", node.to_json().as_bytes())?;
    let raw = fd.as_raw_fd();
    cmd.env(PLAN_ENV, format!("{PLAN_FD}{raw}"));
    // SAFETY: fcntl is async-signal-safe and changes only the child's descriptor table: it
    // keeps this one descriptor open across the exec.
    unsafe {
        cmd.pre_exec(move || {
            if libc::fcntl(raw, libc::F_SETFD, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    Ok(fd)
}

/// Why a process stopped: a bad config (exit 2) or a runtime failure (exit 1).
#[derive(Debug)]
pub enum ProcessError {
    /// The config cannot be used.
    Config(FileError),
    /// IPC or I/O failed while running.
    Runtime(String),
    /// The process gave up on something it cannot do without (a robot that never answered):
    /// a restart would not help, so the launcher ends the run with this reason.
    GaveUp(String),
}

/// The exit code of a process that gave up ([`ProcessError::GaveUp`]): not restarted.
pub const EXIT_GAVE_UP: u8 = 3;

impl ProcessError {
    /// A config value the component rejected (its `validate` message), in file `path`.
    pub fn invalid(path: &std::path::Path, message: String) -> Self {
        ProcessError::Config(FileError {
            path: path.to_path_buf(),
            line: None,
            message,
        })
    }
}

impl From<FileError> for ProcessError {
    fn from(e: FileError) -> Self {
        ProcessError::Config(e)
    }
}

impl From<IpcError> for ProcessError {
    fn from(e: IpcError) -> Self {
        ProcessError::Runtime(e.0)
    }
}

/// Parses the command line, opens the node `name` (played by `player`) of the graph and runs
/// `body`; prints a failure as `somnav-<name>: error: ...` and turns it into the exit code.
pub fn run(
    name: &str,
    player: impl Into<Player>,
    body: impl FnOnce(&ProcessArgs, &Node) -> Result<(), ProcessError>,
) -> ExitCode {
    run_with::<ProcessArgs>(name, player, body)
}

/// [`run`] for a process whose command line holds the common one and options of its own.
pub fn run_with<A: Parser + AsRef<ProcessArgs>>(
    name: &str,
    player: impl Into<Player>,
    body: impl FnOnce(&A, &Node) -> Result<(), ProcessError>,
) -> ExitCode {
    let args = A::parse();
    let node = &args.as_ref().node;
    let player = player.into();
    if let Err(e) = node.fits(player.role()) {
        eprintln!("somnav-{name}: error: {e}");
        return ExitCode::from(2);
    }
    // A fleet's robot's process goes by its node of the plan (`sim-a`): its reports, events
    // and status are told apart from the other robots'.
    let seated = node.params.contains_key(crate::fleet::SEAT);
    let node_name = if seated { node.name.as_str() } else { name };
    let result = crate::port::set_site(node.site())
        .and_then(|()| Node::open(&node.graph, node_name, player))
        .map_err(ProcessError::from)
        .and_then(|node| body(&args, &node));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(ProcessError::Config(e)) => {
            eprintln!("somnav-{name}: error: {e}");
            ExitCode::from(2)
        }
        Err(ProcessError::Runtime(e)) => {
            eprintln!("somnav-{name}: error: {e}");
            ExitCode::from(1)
        }
        Err(ProcessError::GaveUp(e)) => {
            eprintln!("somnav-{name}: error: {e}");
            ExitCode::from(EXIT_GAVE_UP)
        }
    }
}

impl NodePlan {
    /// Whether this node is one the process playing `role` may run: of its role, in a
    /// graph of a sound name. A process checks its node as the launcher checks the config:
    /// `somnav-sim` given the Q-learner's node, or a graph named `../../x`, is refused.
    pub fn fits(&self, role: Role) -> Result<(), String> {
        if self.role != role.name() {
            return Err(format!(
                "its node of the plan is of role '{}', not '{}': hand each process the node of \
                 its own role (`somnav graph CONFIG --json` lists them)",
                self.role,
                role.name()
            ));
        }
        crate::port::graph_name(&self.graph).map_err(|e| {
            format!(
                "its node's graph {}; hand it a node of `somnav graph CONFIG --json`",
                e.trim_start_matches("name: ")
            )
        })
    }
}

impl AsRef<ProcessArgs> for ProcessArgs {
    fn as_ref(&self) -> &ProcessArgs {
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_process_refuses_a_node_of_another_role_or_of_no_graph_name() {
        let mut a = NodePlan::new("sim", Role::BODY, "config/sim.toml".into(), "g1".into());
        assert_eq!(a.fits(Role::BODY), Ok(()));
        let e = a.fits(Role::Q_LEARNER).unwrap_err();
        assert!(e.contains("of role 'body', not 'q-learner'"), "{e}");
        for bad in ["", "../../x/y", "a b"] {
            a.graph = bad.into();
            assert!(
                a.fits(Role::BODY).unwrap_err().contains("no graph name"),
                "{bad}"
            );
        }
    }

    #[test]
    fn a_node_of_the_plan_goes_through_its_json_document_unchanged() {
        let mut a = NodePlan::new("sim", Role::BODY, "config/sim.toml".into(), "g1".into());
        assert_eq!(NodePlan::parse(&a.to_json()), Ok(a.clone()));
        a.seed = Some(7);
        a.state_dir = Some("runs/g1/state".into());
        a.resume = true;
        a.readers = 3;
        a.first_step = 6400;
        a.last_step = Some(9000);
        a.params.insert("seed".into(), 7.into());
        a.params.insert(
            crate::declare::run_keys::PAUSES.into(),
            serde_json::json!([[2000, "runs/g1/go"]]),
        );
        assert_eq!(NodePlan::parse(&a.to_json()), Ok(a.clone()));
        a.host = "robot".into();
        a.iceoryx2 = Some(crate::port::Domain {
            file: "/etc/lab/iceoryx2.toml".into(),
            toml: "[global]\nprefix = \"lab_\"\n".into(),
        });
        a.close_grace_s = Some(5);
        assert_eq!(NodePlan::parse(&a.to_json()), Ok(a.clone()));
        assert_eq!(
            (a.site().host.as_str(), a.site().close_grace),
            ("robot", std::time::Duration::from_secs(5))
        );
        // And through the environment, as a process gets it.
        let parsed = ProcessArgs::try_parse_from(["somnav-sim", "--plan", &a.to_json()]).unwrap();
        assert_eq!(parsed.node, a);
    }

    #[test]
    fn a_node_larger_than_any_environment_string_is_handed_over_whole() {
        let mut a = NodePlan::new("sim", Role::BODY, "lab.toml".into(), "g".into());
        // 300 KB of parameters: past the kernel's 128 KiB cap on one environment string.
        let big: Vec<u64> = (0..40_000).collect();
        a.params.insert("change".into(), serde_json::json!(big));
        let mut cmd = std::process::Command::new("sh");
        cmd.args(["-c", "cat /proc/self/fd/${SOMNAV_PLAN#fd:}"]);
        let fd = hand_over(&mut cmd, &a).unwrap();
        let out = cmd.output().unwrap();
        drop(fd);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(out.stdout.len() > 200_000);
        assert_eq!(
            NodePlan::from_json(&String::from_utf8(out.stdout).unwrap()),
            Ok(a)
        );
        // A descriptor that is no memory file of ours is refused with the variable named.
        let e = NodePlan::parse("fd:987654").unwrap_err();
        assert!(e.contains(PLAN_ENV) && e.contains("somnav run"), "{e}");
    }

    #[test]
    fn parameters_are_read_from_the_node_and_a_wrong_one_names_the_config() {
        #[derive(Deserialize, Debug)]
        struct Part {
            seed: u64,
            #[serde(default)]
            rate_hz: f64,
        }
        let mut a = NodePlan::new("sim", Role::BODY, "lab.toml".into(), "g".into());
        a.params.insert("seed".into(), 3.into());
        a.params.insert("other".into(), "left to others".into());
        // An integer where a float is wanted reads as TOML would.
        a.params.insert("rate_hz".into(), 20.into());
        let p: Part = a.params().unwrap();
        assert_eq!((p.seed, p.rate_hz), (3, 20.0));
        a.params.insert("seed".into(), "three".into());
        let e = a.params::<Part>().unwrap_err();
        assert_eq!(e.path, PathBuf::from("lab.toml"));
        assert!(e.message.contains("three"), "{e}");
        assert!(NodePlan::parse("{}").unwrap_err().contains(PLAN_ENV));
    }
}
