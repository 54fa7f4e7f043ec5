//! `somnav`: start the process graph from a config, watch it, stop it cleanly.

use clap::{Parser, Subcommand};
use somnav_experiments::metrics::{CSV_HEADER, Curves};
use somnav_interfaces::ipc::{MAX_BUFFER, Node};
use somnav_interfaces::payload::ActionMsg;
use somnav_launcher::launch::{self, Proc, SIM_GRAPH};
use somnav_launcher::{GraphConfig, Recorder};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(version, about = "Run the somnav process graph")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Start every process of the graph and run it until --steps or Ctrl-C.
    Run {
        /// The graph config.
        #[arg(default_value = "config/sim.toml")]
        config: PathBuf,
        /// Stop after this many completed steps (default: run until Ctrl-C).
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
    },
    /// Check a graph config and exit: 0 if it can run, 2 with the reason if not.
    Check {
        /// The graph config.
        config: PathBuf,
    },
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Check { config } => match GraphConfig::load(&config) {
            Ok(_) => {
                println!("{}: ok", config.display());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
        Command::Run {
            config,
            steps,
            seed,
            graph,
            out,
        } => {
            let cfg = match GraphConfig::load(&config) {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            let graph = graph.unwrap_or_else(|| format!("g{}", std::process::id()));
            match run(
                &config,
                &cfg,
                &graph,
                seed.unwrap_or(cfg.seed),
                steps,
                out.as_deref(),
            ) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("error: {e:#}");
                    ExitCode::from(1)
                }
            }
        }
    }
}

fn run(
    config: &Path,
    cfg: &GraphConfig,
    graph: &str,
    seed: u64,
    steps: Option<u64>,
    out: Option<&Path>,
) -> anyhow::Result<()> {
    let node = Node::open(graph, "launcher")?;
    // Subscribe before any process starts, so no step's message is missed.
    let actions = node.subscriber::<ActionMsg>(MAX_BUFFER)?;
    let mut procs: Vec<Proc> = Vec::new();
    for name in SIM_GRAPH {
        match launch::spawn(name, config, graph, seed) {
            Ok(p) => procs.push(p),
            Err(e) => {
                launch::stop_all(&mut procs, Duration::from_secs(2));
                return Err(e.into());
            }
        }
    }
    eprintln!(
        "somnav: graph '{graph}' ({:?}, seed {seed}) from {}: {}",
        cfg.mode,
        config.display(),
        SIM_GRAPH.join(", ")
    );
    let mut rec = Recorder::default();
    let started = Instant::now();
    let mut last_status = Instant::now();
    let mut failure = None;
    loop {
        if let Some(msg) = actions.recv_timeout(Duration::from_millis(100))? {
            rec.push(msg);
            while let Some(m) = actions.try_recv()? {
                rec.push(m);
            }
        }
        let done = rec.records().len() as u64;
        if steps.is_some_and(|n| done >= n) || node.stopping() {
            break;
        }
        if let Some(p) = procs
            .iter_mut()
            .find_map(|p| (!matches!(p.child.try_wait(), Ok(None))).then_some(p.name))
        {
            failure = Some(format!("process {p} exited unexpectedly"));
            break;
        }
        if last_status.elapsed() >= Duration::from_millis(500) {
            last_status = Instant::now();
            let (c, r) = rec.recent();
            eprint!(
                "\rstep {done:>8}  {:>7.0} steps/s  collisions/100 {c:5.2}  reward {r:+.3}  gaps {}   ",
                done as f64 / started.elapsed().as_secs_f64(),
                rec.gaps()
            );
            let _ = std::io::stderr().flush();
        }
    }
    let secs = started.elapsed().as_secs_f64();
    let statuses = launch::stop_all(&mut procs, Duration::from_secs(2));
    let mut records = rec.records().to_vec();
    if let Some(n) = steps {
        records.truncate(n as usize);
    }
    eprintln!(
        "\rsomnav: {} steps in {secs:.1} s ({:.0} steps/s), {} gaps",
        records.len(),
        records.len() as f64 / secs,
        rec.gaps()
    );
    for (name, status) in &statuses {
        match status {
            Some(s) if s.success() => {}
            Some(s) => eprintln!("somnav: {name} exited with {s}"),
            None => eprintln!("somnav: {name} did not stop in time and was killed"),
        }
    }
    if let Some(dir) = out {
        std::fs::create_dir_all(dir)?;
        let path = dir.join("metrics.csv");
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path)?);
        writeln!(f, "{CSV_HEADER}")?;
        let name = config
            .file_stem()
            .map_or("graph".into(), |s| s.to_string_lossy().into_owned());
        Curves::of(&records).write_csv(&mut f, &name, seed)?;
        f.flush()?;
        eprintln!("somnav: wrote {}", path.display());
    }
    if let Some(f) = failure {
        anyhow::bail!(f);
    }
    Ok(())
}
