//! What every process's `main` shares: its command line and its exit codes.

use crate::FileError;
use crate::ipc::{IpcError, Node};
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// The command line the launcher gives every process.
#[derive(Debug, Clone, Parser)]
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
    /// and any launcher or logger); it sends nothing before they are all connected.
    #[arg(long, default_value_t = 1)]
    pub readers: usize,
    /// A body's first step number: 1 for a new graph, the next step for a body swapped in
    /// while the graph runs (so step numbers never go back).
    #[arg(long, default_value_t = 1)]
    pub start_seq: u64,
}

/// Why a process stopped: a bad config (exit 2) or a runtime failure (exit 1).
#[derive(Debug)]
pub enum ProcessError {
    /// The config cannot be used.
    Config(FileError),
    /// IPC or I/O failed while running.
    Runtime(String),
}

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

/// Parses the command line, opens the node `name` of the graph and runs `body`; prints a
/// failure as `somnav-<name>: error: ...` and turns it into the exit code.
pub fn run(
    name: &str,
    body: impl FnOnce(&ProcessArgs, &Node) -> Result<(), ProcessError>,
) -> ExitCode {
    run_with::<ProcessArgs>(name, body)
}

/// [`run`] for a process whose command line holds the common one and options of its own.
pub fn run_with<A: Parser + AsRef<ProcessArgs>>(
    name: &str,
    body: impl FnOnce(&A, &Node) -> Result<(), ProcessError>,
) -> ExitCode {
    let args = A::parse();
    let result = Node::open(&args.as_ref().graph, name)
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
    }
}

impl AsRef<ProcessArgs> for ProcessArgs {
    fn as_ref(&self) -> &ProcessArgs {
        self
    }
}
