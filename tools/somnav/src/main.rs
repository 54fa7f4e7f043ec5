//! `somnav`: start the process graph from a config, watch it, stop it cleanly.

use clap::{Parser, Subcommand};
use somnav::claim::Claim;
use somnav::graph_config::BodyKind;
use somnav::hosts::HostPart;
use somnav::launch::LaunchArgs;
use somnav::{GraphConfig, client, graph_view, run};
use somnav_node::Role;
use somnav_node::args::Viewer;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(version, about = "Run the somnav process graph")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Parsed once per process: the size of its largest variant is of no account.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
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
    /// the Q-learner keep running with what they learnt.
    Swap {
        /// The new body.
        body: BodyKind,
        /// The graph (default: the only one running).
        #[arg(long)]
        graph: Option<String>,
    },
    /// Look into a raw recording (`somnav run --raw DIR`).
    Raw {
        #[command(subcommand)]
        command: RawCommand,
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
        /// Print the plan as JSON instead: every process's node, as the process receives it
        /// (`$SOMNAV_PLAN`).
        #[arg(long)]
        json: bool,
        /// Whether a logger runs (it does unless `somnav run --no-record`).
        #[arg(long)]
        no_logger: bool,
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
struct RunOpts {
    /// Stop when the graph's step number reaches this (default: run until Ctrl-C).
    #[arg(long)]
    steps: Option<u64>,
    /// Seed of the run (overrides the config's).
    #[arg(long)]
    seed: Option<u64>,
    /// Name of the graph (the prefix of its services); default: unique per launch.
    #[arg(long)]
    graph: Option<String>,
    /// Write metrics.csv (the experiment runner's format) into this folder at the end.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Folder for the learned state (default: <runs-dir>/<graph>/state).
    #[arg(long)]
    state_dir: Option<PathBuf>,
    /// Where a run's default state and recording go: <runs-dir>/<graph>/.
    #[arg(long, env = "SOMNAV_RUNS_DIR", default_value = "runs")]
    runs_dir: PathBuf,
    /// Start the learning processes from the checkpoints in the state folder.
    #[arg(long)]
    resume: bool,
    /// Record the run to this .rrd file (default: <runs-dir>/<graph>/run.rrd).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Record nothing (no logger, unless --connect).
    #[arg(long, conflicts_with = "record")]
    no_record: bool,
    /// Also record every message of the graph, raw, into this folder: one stock iceoryx2
    /// record file per service (`somnav raw info DIR`; default: the config's `[record]
    /// raw`, else none).
    #[arg(long)]
    raw: Option<PathBuf>,
    /// Also stream to a running Rerun viewer at this gRPC URL
    /// (e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long)]
    connect: Option<String>,
    /// Also start a Rerun viewer (`rerun` on PATH; where it listens: the config's
    /// `[logger]`, loopback by default) and stream to it.
    #[arg(long, conflicts_with = "connect")]
    spawn: bool,
    /// For a graph on several hosts: which `[hosts.<name>]` this machine is; its launcher
    /// starts that host's processes and the bridge to the others.
    #[arg(long)]
    host: Option<String>,
    /// Hold the graph once this step is complete: the simulator executes no command after
    /// this step's until the file of --pause-until exists (for a script or a test that acts
    /// on a lockstep graph at a known step, however fast it runs).
    #[arg(long, requires = "pause_until")]
    pause_at: Option<u64>,
    /// The file whose existence ends the pause of --pause-at.
    #[arg(long, requires = "pause_at")]
    pause_until: Option<PathBuf>,
}

/// `somnav replay --follow`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum FollowArg {
    /// The graph decides; each decision is checked against the recorded one.
    Graph,
    /// The recorded actions are executed; the learners learn from the log.
    Log,
}

/// `somnav replay --pace`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum PaceArg {
    /// As fast as the graph answers.
    Lockstep,
    /// Each frame no earlier than it came.
    Recorded,
}

/// `somnav raw ...`.
#[derive(Subcommand)]
enum RawCommand {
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

/// 0 if no file of a raw recording failed, else 1.
fn every_file_read(bad: &[somnav_interfaces::FileError]) -> ExitCode {
    if bad.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}

/// `somnav raw info` / `export`: 0 if every file was read, 1 if any was not, 2 if the folder
/// is no raw recording.
fn raw_command(command: RawCommand) -> ExitCode {
    use somnav::raw_info;
    match command {
        RawCommand::Info { dir } => match raw_info::summarize(&dir) {
            Ok(s) => {
                print!("{}", raw_info::text(&dir, &s));
                every_file_read(&s.bad)
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        RawCommand::Export { dir, csv: _, out } => {
            let out = out.unwrap_or_else(|| dir.join("csv"));
            match raw_info::export_csv(&dir, &out) {
                Ok(raw_info::Exported { tables, bad }) => {
                    for (path, rows) in &tables {
                        println!("{} ({rows} rows)", path.display());
                    }
                    for e in &bad {
                        eprintln!("error: {e}");
                    }
                    every_file_read(&bad)
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    ExitCode::from(2)
                }
            }
        }
    }
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Raw { command } => raw_command(command),
        Command::Layout { json: _ } => {
            let c = somnav_node::payload::layout::contract();
            match serde_json::to_string_pretty(&c) {
                Ok(text) => {
                    println!("{text}");
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("error: cannot write the contract as JSON: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Command::Status { graph } => match client::status(graph) {
            Ok(true) => ExitCode::SUCCESS,
            Ok(false) => ExitCode::from(1),
            Err(e) => {
                eprintln!("error: {e:#}");
                ExitCode::from(1)
            }
        },
        Command::Swap { body, graph } => match client::swap(body, graph) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e:#}");
                ExitCode::from(1)
            }
        },
        Command::Check { config } => match GraphConfig::load(&config) {
            Ok(cfg) => {
                let args = graph_args(&config, &cfg, true);
                if cfg.hosts.is_empty() {
                    println!(
                        "{}: ok; its plan (somnav graph {} --json: all of it):",
                        config.display(),
                        config.display()
                    );
                    for n in args.plan(&cfg) {
                        println!("  {}", n.line());
                    }
                } else {
                    // Where each process runs; every host also runs its launcher and a bridge.
                    let parts: Vec<String> = cfg
                        .hosts
                        .iter()
                        .map(|(name, h)| {
                            let runs: Vec<&str> = h
                                .runs
                                .get_ref()
                                .iter()
                                .map(|r| match somnav::hosts::role_named(r.get_ref()) {
                                    Some(role) => {
                                        somnav::graph_config::process_name(role, cfg.body)
                                    }
                                    None => r.get_ref().as_str(),
                                })
                                .collect();
                            format!("{name}: {} + bridge", runs.join(", "))
                        })
                        .collect();
                    println!("{}: ok ({})", config.display(), parts.join("; "));
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Command::Graph {
            config,
            dot,
            json,
            no_logger,
        } => match GraphConfig::load(&config) {
            Ok(cfg) => {
                let args = graph_args(&config, &cfg, !no_logger);
                if json {
                    let plan = serde_json::json!({
                        "graph": args.graph,
                        "config": args.config,
                        "nodes": args.plan(&cfg),
                    });
                    println!("{plan:#}");
                } else if dot {
                    print!("{}", graph_view::dot(&cfg, &args));
                } else {
                    print!("{}", graph_view::text(&cfg, &args));
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Command::Run { config, opts } => run_graph(config, opts),
        Command::Replay {
            dir,
            pace,
            follow,
            learners,
            opts,
        } => replay(&dir, (pace, follow), learners.as_deref(), opts),
    }
}

/// `somnav replay DIR`: writes the replay's config (`<runs-dir>/<graph>/replay.toml`) and
/// runs it.
fn replay(
    dir: &std::path::Path,
    (pace, follow): (PaceArg, FollowArg),
    learners: Option<&std::path::Path>,
    mut opts: RunOpts,
) -> ExitCode {
    use somnav_node::config::{Follow, Pace};
    let pace = match pace {
        PaceArg::Lockstep => Pace::Lockstep,
        PaceArg::Recorded => Pace::Recorded,
    };
    let follow = match follow {
        FollowArg::Graph => Follow::Graph,
        FollowArg::Log => Follow::Log,
    };
    if learners.is_some() && follow == Follow::Graph {
        eprintln!(
            "error: --learners needs --follow log: other learners than the recorded run's \
             cannot decide as it did, so they can only be trained from the log"
        );
        return ExitCode::from(2);
    }
    let how = somnav::replay_config::How {
        pace,
        follow,
        learners,
    };
    let (text, meta) = match somnav::replay_config::config_for(dir, &how) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let graph = opts
        .graph
        .clone()
        .unwrap_or_else(|| format!("replay{}", std::process::id()));
    let folder = opts.runs_dir.join(&graph);
    let config = folder.join("replay.toml");
    if let Err(e) = std::fs::create_dir_all(&folder).and_then(|_| std::fs::write(&config, text)) {
        eprintln!("error: cannot write {} ({e})", config.display());
        return ExitCode::from(2);
    }
    eprintln!(
        "somnav: replaying {} (graph '{}', seed {}) with {}",
        dir.display(),
        meta.graph,
        meta.seed,
        config.display()
    );
    opts.graph = Some(graph);
    opts.seed = opts.seed.or(Some(meta.seed));
    run_graph(config, opts)
}

/// `somnav run CONFIG`: the graph from its config, supervised until --steps or a stop.
fn run_graph(config: PathBuf, opts: RunOpts) -> ExitCode {
    let RunOpts {
        steps,
        seed,
        graph,
        out,
        state_dir,
        runs_dir,
        resume,
        record,
        no_record,
        raw,
        connect,
        spawn,
        host,
        pause_at,
        pause_until,
    } = opts;
    let cfg = match GraphConfig::load(&config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if let (somnav::graph_config::BodyKind::Replay, Some(r)) = (cfg.body, &cfg.replay)
        && !r.get_ref().follows_log()
    {
        let text = std::fs::read_to_string(&config).unwrap_or_default();
        let differ = somnav::replay_config::differs(&text, &config, &r.get_ref().raw);
        if !differ.is_empty() {
            eprintln!(
                "somnav: warning: {} differs from the recorded run's config ({}) in [{}]: the \
                 graph will not decide as it did (to re-simulate exactly, `somnav replay {}`)",
                config.display(),
                r.get_ref()
                    .raw
                    .join(somnav_node::raw::CONFIG_COPY)
                    .display(),
                differ.join("], ["),
                r.get_ref().raw.display()
            );
        }
    }
    let part = match host_part(&cfg, host.as_deref(), &config) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let graph = graph
        .or_else(|| cfg.name.as_ref().map(|n| n.get_ref().clone()))
        .unwrap_or_else(|| format!("g{}", std::process::id()));
    if let Err(e) = somnav::graph_config::graph_name(&graph) {
        eprintln!("error: --graph: {e}");
        return ExitCode::from(2);
    }
    // A host without the logger records nothing; asking it to is a mistake.
    let records_here = part.as_ref().is_none_or(|p| p.runs(Role::Logger));
    if !records_here && (record.is_some() || connect.is_some() || spawn) {
        eprintln!(
            "error: host '{}' does not run the logger, so it cannot record or stream; \
             pass --record / --connect / --spawn on the host whose runs has \"logger\"",
            host.as_deref().unwrap_or_default()
        );
        return ExitCode::from(2);
    }
    if let Some(c) = part.as_ref().and_then(|p| p.spec.iceoryx2_config.as_ref()) {
        // SAFETY: no other thread runs yet; every process started later inherits it.
        unsafe { std::env::set_var(somnav_node::port::ICEORYX2_CONFIG_ENV, c) };
    }
    if let Some(p) = &part {
        // SAFETY: as above. Every event of this host's processes names the host.
        unsafe { std::env::set_var(somnav_node::port::HOST_ENV, &p.name) };
    }
    let record = (!no_record && records_here)
        .then(|| record.unwrap_or_else(|| runs_dir.join(&graph).join("run.rrd")));
    if let Some(r) = &record
        && let Some(dir) = r.parent().filter(|d| !d.as_os_str().is_empty())
        && let Err(e) = std::fs::create_dir_all(dir)
    {
        eprintln!(
            "error: cannot create {} for the recording: {e}",
            dir.display()
        );
        return ExitCode::from(2);
    }
    let viewer = match (connect, spawn) {
        (Some(url), _) => Some(Viewer::Connect(url)),
        (None, true) => Some(Viewer::Spawn),
        (None, false) => None,
    };
    let tables = match somnav::plan::tables(&cfg.source, &config) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let pause = pause_at.zip(pause_until);
    if let Some((at, _)) = &pause
        && let Err(e) = pausable(&cfg, part.as_ref(), *at, steps)
    {
        eprintln!("error: --pause-at: {e}");
        return ExitCode::from(2);
    }
    let raw = raw.or_else(|| cfg.record.raw.as_ref().map(|r| r.get_ref().clone()));
    if raw.is_some() && part.is_some() {
        eprintln!(
            "error: a raw recording (--raw, [record] raw) is made of a graph on one \
             machine; this one runs on several hosts"
        );
        return ExitCode::from(2);
    }
    let args = LaunchArgs {
        raw,
        state_dir: state_dir.unwrap_or_else(|| runs_dir.join(&graph).join("state")),
        config,
        graph,
        seed: seed.unwrap_or(cfg.seed),
        logger: record.is_some() || viewer.is_some(),
        record: record.clone().map(|r| std::path::absolute(&r).unwrap_or(r)),
        viewer,
        last_step: steps,
        pause,
        part,
        externals: cfg.externals(),
        progress: true,
        affinity: cfg.ipc.affinity,
        tables,
        source: cfg.source.clone(),
    };
    // Held until the run ends: a second launcher with any of them is refused.
    let claims = match claim_all(&args, record.as_deref(), out.as_deref()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(r) = &record {
        eprintln!("somnav: recording to {}", r.display());
    }
    let _claims = claims;
    match run::run(&args, &cfg, out.as_deref(), resume) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}

/// Why this graph cannot pause at step `at`: the pause holds our simulator, run here.
fn pausable(
    cfg: &GraphConfig,
    part: Option<&HostPart>,
    at: u64,
    steps: Option<u64>,
) -> Result<(), String> {
    if cfg.body != BodyKind::Sim || cfg.externals().contains_key(BodyKind::Sim.name()) {
        return Err(format!(
            "the pause holds the simulator, and this graph's body is {}",
            cfg.body.name()
        ));
    }
    if part.is_some_and(|p| !p.runs(Role::Body)) {
        return Err(
            "this host does not run the body; pause the graph on the host that does".into(),
        );
    }
    match steps {
        Some(last) if at > last => {
            Err(format!("step {at} is past the run's last (--steps {last})"))
        }
        _ if at == 0 => Err("steps count from 1".into()),
        _ => Ok(()),
    }
}

/// This machine's part of the graph: `None` for a graph on one machine; for one on several,
/// the `[hosts.<host>]` table `--host` names (an error without it, or with it on one machine).
fn host_part(
    cfg: &GraphConfig,
    host: Option<&str>,
    config: &std::path::Path,
) -> Result<Option<HostPart>, String> {
    match (host, cfg.hosts.is_empty()) {
        (None, true) => Ok(None),
        (Some(h), true) => Err(format!(
            "--host {h}: {} names no [hosts]; it runs on one machine, without --host",
            config.display()
        )),
        (None, false) => Err(format!(
            "{} runs on the hosts {}: say which this machine is with --host NAME",
            config.display(),
            cfg.hosts.keys().cloned().collect::<Vec<_>>().join(", ")
        )),
        (Some(h), false) => HostPart::of(&cfg.hosts, h).map(Some),
    }
}

/// Claims what the run will own: its graph name, state folder, recording and `--out` folder.
fn claim_all(
    args: &LaunchArgs,
    record: Option<&std::path::Path>,
    out: Option<&std::path::Path>,
) -> Result<Vec<Claim>, Box<dyn std::error::Error>> {
    // Two hosts of one graph may share a machine (two iceoryx2 domains): each claims its part.
    let name = match &args.part {
        Some(p) => format!("{}@{}", args.graph, p.name),
        None => args.graph.clone(),
    };
    let mut claims = vec![Claim::graph(&name)?];
    std::fs::create_dir_all(&args.state_dir).map_err(|e| {
        format!(
            "cannot create the state folder {}: {e}",
            args.state_dir.display()
        )
    })?;
    claims.push(Claim::path(&args.state_dir, "the state folder")?);
    if let Some(r) = record {
        claims.push(Claim::path(r, "the recording")?);
    }
    if let Some(r) = &args.raw {
        somnav::graph_config::raw_folder(r).map_err(|m| format!("the raw folder: {m}"))?;
        std::fs::create_dir_all(r)
            .map_err(|e| format!("cannot create the raw folder {}: {e}", r.display()))?;
        claims.push(Claim::path(r, "the raw recording")?);
    }
    if let Some(o) = out {
        std::fs::create_dir_all(o)
            .map_err(|e| format!("cannot create the --out folder {}: {e}", o.display()))?;
        claims.push(Claim::path(o, "the --out folder")?);
    }
    Ok(claims)
}

/// The launch arguments `somnav graph` and `somnav check` describe (a run's defaults).
fn graph_args(config: &std::path::Path, cfg: &GraphConfig, logger: bool) -> LaunchArgs {
    LaunchArgs {
        config: config.to_path_buf(),
        graph: "<graph>".into(),
        seed: cfg.seed,
        state_dir: PathBuf::from("runs/<graph>/state"),
        logger,
        record: None,
        viewer: None,
        raw: cfg.record.raw.as_ref().map(|r| r.get_ref().clone()),
        last_step: None,
        pause: None,
        part: None,
        externals: cfg.externals(),
        progress: true,
        affinity: cfg.ipc.affinity,
        tables: somnav::plan::tables(&cfg.source, config).unwrap_or_default(),
        source: cfg.source.clone(),
    }
}
