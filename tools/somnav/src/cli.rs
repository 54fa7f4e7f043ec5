//! The launcher's command line: every subcommand and option, with the help text `somnav
//! --help` prints (clap derives it from these doc comments).

use clap::{Parser, Subcommand};
use std::path::PathBuf;

/// `somnav`: its one subcommand.
#[derive(Parser)]
#[command(version, about = "Run the somnav process graph")]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

// Parsed once per process: the size of its largest variant is of no account.
#[allow(clippy::large_enum_variant)]
/// The subcommands.
#[derive(Subcommand)]
pub enum Command {
    /// Start every process of the graph and run it until --steps or Ctrl-C.
    Run {
        /// The graph config.
        #[arg(default_value = "config/sim.toml")]
        config: PathBuf,
        #[command(flatten)]
        opts: RunOpts,
    },
    /// Re-simulate a raw recording (`somnav run --raw DIR`): its frames fed into the graph
    /// again with its config and seed (`body = "replay"`); every decision is checked against
    /// the recorded one, and the final checkpoints against the recorded run's. With `--follow
    /// log` the recorded actions are executed instead and the learners learn from the log.
    Replay {
        /// The raw recording's folder.
        dir: PathBuf,
        /// Feed the frames as they came (`recorded`) instead of as fast as the graph answers.
        #[arg(long, value_enum, default_value = "lockstep")]
        pace: PaceArg,
        /// Who chooses the actions: the graph (re-simulation, checked against the log) or the
        /// log (off-policy learning from it).
        #[arg(long, value_enum, default_value = "graph")]
        follow: FollowArg,
        /// With `--follow log`: the learners to train, as the `[sensory_map]`, `[q_learner]`
        /// and `[learning]` tables of this graph config (absent ones: the defaults), in place
        /// of the recorded run's.
        #[arg(long)]
        learners: Option<PathBuf>,
        /// A what-if: the recorded frames with KEY (a live parameter) changed to VALUE (as
        /// the config writes it) from STEP on, e.g. `--set learning.frozen=true@2000`;
        /// repeatable. Its divergence from the recorded run is reported; the recording is
        /// left as it is.
        #[arg(long = "set", value_name = "KEY=VALUE@STEP")]
        what_if: Vec<String>,
        #[command(flatten)]
        opts: RunOpts,
    },
    /// Show the running graphs (or one): processes, pids, restarts, step rate, last metrics.
    Status {
        /// Only this graph.
        #[arg(long)]
        graph: Option<String>,
    },
    /// Replace the body of a running graph (the simulator or the Khepera): the sensory map and
    /// the Q-learner keep running with what they learnt. A fleet's robot is named first
    /// (`somnav swap b khepera`); the others go on as they were.
    Swap {
        /// `[ROBOT] BODY`: the new body (sim, khepera), after the fleet's robot it is for
        /// (its `[[fleet]]` name; none for a lone robot).
        #[arg(value_name = "[ROBOT] BODY", num_args = 1..=2, required = true)]
        what: Vec<String>,
        /// The graph (default: the only one running).
        #[arg(long)]
        graph: Option<String>,
    },
    /// Change a live parameter of a running graph (`q_learner.temperature`, `learning.frozen`,
    /// ...): checked as the config is, applied by the process that owns it at a step
    /// boundary, and kept in the record (`changes.csv`, the recording's events, `--raw`).
    Set {
        /// The config's dotted key.
        key: String,
        /// The value, as the config writes it (`0.01`, `true`, `"max"`, `{ initial = 0.3, rate = 0.99 }`).
        value: String,
        /// The first step that runs with it (default: the next step every owner can make;
        /// exact in lockstep).
        #[arg(long, value_name = "STEP")]
        at: Option<u64>,
        /// The graph (default: the only one running).
        #[arg(long)]
        graph: Option<String>,
    },
    /// List a running graph's live parameters (or those under KEY): each value and where it
    /// came from (the config, a `[[change]]` at step N, `somnav set` from step N).
    Get {
        /// A key or a table of them (`q_learner`).
        key: Option<String>,
        /// The graph (default: the only one running).
        #[arg(long)]
        graph: Option<String>,
    },
    /// Watch a running graph: every process's CPU, memory, step and hop times, every topic's
    /// rate, backlog and misses, the links between hosts and the learning curves, refreshed
    /// 4 times a second; keys s (swap), f (freeze), p (set), q (quit), Q (stop the graph).
    Top {
        /// The graph (default: the only one running).
        #[arg(long)]
        graph: Option<String>,
        /// Print one snapshot and exit (for scripts and CI).
        #[arg(long)]
        once: bool,
        /// With --once: the snapshot as JSON.
        #[arg(long, requires = "once")]
        json: bool,
    },
    /// Print each message of a topic, decoded, one line each (`somnav echo sensor_frame`).
    Echo {
        /// The topic (`sensor_frame`, `percept`, `action`, `wheel_command`, `event`, ...).
        topic: String,
        /// The graph (default: the only one running).
        #[arg(long)]
        graph: Option<String>,
        /// JSON lines, one object per message.
        #[arg(long)]
        json: bool,
        /// Print one message in N.
        #[arg(long, value_name = "N", default_value_t = 1)]
        every: u64,
    },
    /// Print a topic's rate each second, and the gaps in its step numbers.
    Hz {
        /// The topic.
        topic: String,
        /// The graph (default: the only one running).
        #[arg(long)]
        graph: Option<String>,
        /// Stop after this many seconds, with a summary (default: at Ctrl-C or when the
        /// graph ends); above 0, at most a day.
        #[arg(long, value_name = "S", value_parser = seconds)]
        seconds: Option<f64>,
    },
    /// Look into a raw recording (`somnav run --raw DIR`).
    Raw {
        #[command(subcommand)]
        command: RawCommand,
    },
    /// This build, its payload layout and (with --config) a digest of a config: what the
    /// launcher of another host compares before it starts this host's part over ssh.
    Version {
        /// Also a digest of this config's bytes.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// The lab's keys for a graph on several hosts: its own CA and a certificate per host,
    /// which the bridges use for mutual TLS (`[hosts.<name>] keys = "DIR"`).
    Keys {
        #[command(subcommand)]
        command: KeysCommand,
    },
    /// Check a graph config and exit: 0 if it can run, 2 with the reason if not.
    Check {
        /// The graph config.
        config: PathBuf,
    },
    /// Print the graph a config runs: its processes in start order, the readers each waits
    /// for, every topic with its writers and readers (from the topology table).
    Graph {
        /// The graph config.
        #[arg(default_value = "config/sim.toml")]
        config: PathBuf,
        /// Print Graphviz `dot` instead (e.g. `somnav graph --dot | dot -Tpng -o graph.png`).
        #[arg(long, conflicts_with = "json")]
        dot: bool,
        /// Print the plan as JSON instead: the document `somnav run` with the same options
        /// writes as `<state>/plan.json` — its header and every node, as its process
        /// receives it.
        #[arg(long)]
        json: bool,
        /// The options of the run to plan (`--graph`, `--seed`, `--steps`, `--no-record`,
        /// `--raw`, `--host` ...), as `somnav run` takes them.
        #[command(flatten)]
        opts: RunOpts,
    },
    /// Print the graph's contract for programs in other languages: every payload's size,
    /// alignment, fields (offset, type) and iceoryx2 type name, the constants, the tags'
    /// values and the topology table (the Python mirrors are checked against it).
    Layout {
        /// As JSON (the one format there is; the flag says so where it is used).
        #[arg(long, required = true)]
        json: bool,
    },
}

/// How a graph runs: `somnav run` and `somnav replay` take the same options.
#[derive(clap::Args)]
pub struct RunOpts {
    /// Stop when the graph's step number reaches this (default: run until Ctrl-C).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Seed of the run (overrides the config's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Name of the graph (the prefix of its services); default: unique per launch.
    #[arg(long)]
    pub graph: Option<String>,
    /// Write metrics.csv (the experiment runner's format) into this folder at the end.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Folder for the learned state (default: <runs-dir>/<graph>/state).
    #[arg(long)]
    pub state_dir: Option<PathBuf>,
    /// Where a run's default state and recording go: <runs-dir>/<graph>/.
    #[arg(long, env = "SOMNAV_RUNS_DIR", default_value = "runs")]
    pub runs_dir: PathBuf,
    /// Start the learning processes from the checkpoints in the state folder.
    #[arg(long)]
    pub resume: bool,
    /// Record the run to this .rrd file (default: <runs-dir>/<graph>/run.rrd).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Record nothing (no logger, unless --connect).
    #[arg(long, conflicts_with = "record")]
    pub no_record: bool,
    /// Also record every message of the graph, raw, into this folder: one stock iceoryx2
    /// record file per service (`somnav raw info DIR`; default: the config's `[record]
    /// raw`, else none).
    #[arg(long)]
    pub raw: Option<PathBuf>,
    /// Also stream to a running Rerun viewer at this gRPC URL
    /// (e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long)]
    pub connect: Option<String>,
    /// Also start a Rerun viewer (`rerun` on PATH; where it listens: the config's
    /// `[logger]`, loopback by default) and stream to it.
    #[arg(long, conflicts_with = "connect")]
    pub spawn: bool,
    /// For a graph on several hosts: which `[hosts.<name>]` this machine is; its launcher
    /// starts that host's processes and the bridge to the others.
    #[arg(long)]
    pub host: Option<String>,
    /// This launcher is one host's part, started over ssh by another host's launcher
    /// (`[hosts.<name>] ssh`): it runs only that part, stops when its stdin closes (the
    /// session's end), and writes its output to <runs-dir>/<graph>/<host>.log as it copies it
    /// to the session.
    #[arg(long, requires = "host")]
    pub remote: bool,
    /// Hold the graph once this step is complete: the simulator executes no command after
    /// this step's until the file of --pause-until exists (for a script or a test that acts
    /// on a lockstep graph at a known step, however fast it runs). Repeat the pair for more
    /// pauses; the n-th --pause-until releases the n-th --pause-at.
    #[arg(long, requires = "pause_until")]
    pub pause_at: Vec<u64>,
    /// The file whose existence ends the pause of the --pause-at given with it.
    #[arg(long, requires = "pause_at")]
    pub pause_until: Vec<PathBuf>,
}

impl Default for RunOpts {
    /// The options of a run given none (`somnav check` plans with them).
    fn default() -> RunOpts {
        RunOpts {
            steps: None,
            seed: None,
            graph: None,
            out: None,
            state_dir: None,
            runs_dir: PathBuf::from("runs"),
            resume: false,
            record: None,
            no_record: false,
            raw: None,
            connect: None,
            spawn: false,
            host: None,
            remote: false,
            pause_at: Vec::new(),
            pause_until: Vec::new(),
        }
    }
}

/// `somnav replay --follow`.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum FollowArg {
    /// The graph decides; each decision is checked against the recorded one.
    Graph,
    /// The recorded actions are executed; the learners learn from the log.
    Log,
}

/// `somnav replay --pace`.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum PaceArg {
    /// As fast as the graph answers.
    Lockstep,
    /// Each frame no earlier than it came.
    Recorded,
}

/// `somnav keys`: its subcommands.
#[derive(Subcommand)]
pub enum KeysCommand {
    /// Make the lab's CA and, for each host, a certificate it signed and its key, in DIR
    /// (`DIR/ca.pem`, `DIR/ca.key`, and `DIR/<host>/`: copy that folder to the host).
    Init {
        /// The folder to make (refused if it holds a CA already).
        dir: PathBuf,
        /// The hosts, as the config's `[hosts.<name>]` tables name them.
        #[arg(long, value_delimiter = ',', required = true)]
        hosts: Vec<String>,
        /// HOST=NAME: a name or IP address the other hosts dial HOST at (repeatable); its
        /// certificate is valid for it besides HOST, localhost, 127.0.0.1 and ::1.
        #[arg(long = "address", value_parser = host_address)]
        addresses: Vec<(String, String)>,
    },
}

/// Parses `HOST=NAME` of `--address` (`keys init` checks both).
fn host_address(s: &str) -> Result<(String, String), String> {
    s.split_once('=')
        .map(|(h, a)| (h.to_string(), a.to_string()))
        .ok_or_else(|| format!("'{s}': write HOST=NAME, e.g. robot=robot.lab"))
}

/// Parses a duration in seconds: a number above 0, at most a day (NaN, inf and 1e308 are
/// no durations).
fn seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .parse()
        .map_err(|_| format!("'{s}' is no number of seconds"))?;
    if v.is_finite() && v > 0.0 && v <= 86_400.0 {
        Ok(v)
    } else {
        Err(format!(
            "{s} seconds: give a number above 0 and at most 86400 (a day)"
        ))
    }
}

/// `somnav raw ...`.
#[derive(Subcommand)]
pub enum RawCommand {
    /// What it holds: each service's records, step range, span, gaps and torn ends.
    Info {
        /// The recording's folder.
        dir: PathBuf,
    },
    /// Write each service as a CSV table (`<out>/<topic>.csv`).
    Export {
        /// The recording's folder.
        dir: PathBuf,
        /// As CSV (the one format there is; the flag says so where it is used).
        #[arg(long, required = true)]
        csv: bool,
        /// Where the tables go (default: `<dir>/csv`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_duration_flag_refuses_nan_inf_and_beyond_a_day() {
        assert_eq!(seconds("2.5"), Ok(2.5));
        for bad in [
            "nan", "NaN", "inf", "-inf", "1e308", "0", "-1", "86401", "x",
        ] {
            assert!(seconds(bad).is_err(), "{bad}");
        }
    }
}
