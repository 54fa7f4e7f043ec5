//! What every process's `main` shares: its command line, parsed here and built here (the
//! launcher builds it with [`ProcessArgs::to_args`]), and its exit codes.

use crate::port::{IpcError, Node};
use crate::topology::Role;
use clap::Parser;
use somnav_interfaces::FileError;
use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;

/// The command line the launcher gives every process.
#[derive(Debug, Clone, PartialEq, Parser)]
pub struct ProcessArgs {
    /// The graph config file.
    #[arg(long)]
    pub config: PathBuf,
    /// The graph's name: the prefix of its iceoryx2 services.
    #[arg(long)]
    pub graph: String,
    /// The run's seed (overrides the config's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Folder for this process's checkpoints (none: no checkpoints).
    #[arg(long)]
    pub state_dir: Option<PathBuf>,
    /// Start from the checkpoint in --state-dir, if there is one.
    #[arg(long)]
    pub resume: bool,
    /// How many subscribers read this process's output when the graph is up (its downstream
    /// and any launcher or logger, as the topology table counts them); it sends nothing
    /// before they are all connected.
    #[arg(long, default_value_t = 1)]
    pub readers: usize,
    /// A body's first step number: 1 for a new graph, the next step for a body swapped in
    /// while the graph runs (so step numbers never go back).
    #[arg(long, default_value_t = 1)]
    pub start_seq: u64,
    /// A body's last step (`somnav run --steps`): it executes the command of this step and
    /// no later one, so nothing moves, learns or is recorded past the run's end.
    #[arg(long)]
    pub last_step: Option<u64>,
    /// A body's pause (`somnav run --pause-at STEP --pause-until FILE`): it executes no
    /// command after this step's until the file exists, so a script or a test can
    /// act on a lockstep graph at a known step however fast the graph runs.
    #[arg(long, requires = "pause_until")]
    pub pause_at: Option<u64>,
    /// The file whose existence ends the pause.
    #[arg(long, requires = "pause_at")]
    pub pause_until: Option<PathBuf>,
}

impl ProcessArgs {
    /// The arguments of a process of graph `graph` with config `config`, otherwise defaults.
    pub fn new(config: PathBuf, graph: String) -> Self {
        ProcessArgs {
            config,
            graph,
            seed: None,
            state_dir: None,
            resume: false,
            readers: 1,
            start_seq: 1,
            last_step: None,
            pause_at: None,
            pause_until: None,
        }
    }

    /// The body's pause, if it has one: the step it holds at and the file that releases it.
    pub fn pause(&self) -> Option<crate::pacing::Pause> {
        Some(crate::pacing::Pause::new(
            self.pause_at?,
            self.pause_until.clone()?,
        ))
    }

    /// The command line that parses back into these arguments.
    pub fn to_args(&self) -> Vec<OsString> {
        let mut v: Vec<OsString> = vec![
            "--config".into(),
            self.config.clone().into(),
            "--graph".into(),
            self.graph.clone().into(),
        ];
        if let Some(s) = self.seed {
            v.extend(["--seed".into(), s.to_string().into()]);
        }
        if let Some(d) = &self.state_dir {
            v.extend(["--state-dir".into(), d.clone().into()]);
        }
        if self.resume {
            v.push("--resume".into());
        }
        v.extend(["--readers".into(), self.readers.to_string().into()]);
        if self.start_seq != 1 {
            v.extend(["--start-seq".into(), self.start_seq.to_string().into()]);
        }
        if let Some(l) = self.last_step {
            v.extend(["--last-step".into(), l.to_string().into()]);
        }
        if let (Some(at), Some(file)) = (self.pause_at, &self.pause_until) {
            v.extend(["--pause-at".into(), at.to_string().into()]);
            v.extend(["--pause-until".into(), file.clone().into()]);
        }
        v
    }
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

/// Parses the command line, opens the node `name` (in role `role`) of the graph and runs
/// `body`; prints a failure as `somnav-<name>: error: ...` and turns it into the exit code.
pub fn run(
    name: &str,
    role: Role,
    body: impl FnOnce(&ProcessArgs, &Node) -> Result<(), ProcessError>,
) -> ExitCode {
    run_with::<ProcessArgs>(name, role, body)
}

/// [`run`] for a process whose command line holds the common one and options of its own.
pub fn run_with<A: Parser + AsRef<ProcessArgs>>(
    name: &str,
    role: Role,
    body: impl FnOnce(&A, &Node) -> Result<(), ProcessError>,
) -> ExitCode {
    let args = A::parse();
    let result = Node::open(&args.as_ref().graph, name, role)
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

impl AsRef<ProcessArgs> for ProcessArgs {
    fn as_ref(&self) -> &ProcessArgs {
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_command_line_parses_back() {
        let mut a = ProcessArgs::new("config/sim.toml".into(), "g1".into());
        let parse = |a: &ProcessArgs| {
            let argv = std::iter::once(OsString::from("somnav-x")).chain(a.to_args());
            ProcessArgs::try_parse_from(argv).unwrap()
        };
        assert_eq!(parse(&a), a);
        a.seed = Some(7);
        a.state_dir = Some("runs/g1/state".into());
        a.resume = true;
        a.readers = 3;
        a.start_seq = 6400;
        assert_eq!(parse(&a), a);
        a.last_step = Some(9000);
        a.pause_at = Some(2000);
        a.pause_until = Some("runs/g1/go".into());
        assert_eq!(parse(&a), a);
        assert_eq!(a.pause().map(|p| p.at()), Some(2000));
    }
}
