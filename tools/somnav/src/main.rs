//! `somnav`: start the process graph from a config, watch it, stop it cleanly.

use clap::{Parser, Subcommand};
use somnav_experiments::Recorder;
use somnav_experiments::metrics::{CSV_HEADER, Curves};
use somnav_interfaces::ipc::{MAX_BUFFER, Node, running_graphs};
use somnav_interfaces::payload::{
    ActionMsg, BODY_KHEPERA, BODY_SIM, Event, GraphStatus, LoggerStats, MAX_PROCS, SwapRequest,
};
use somnav_launcher::GraphConfig;
use somnav_launcher::launch::{self, LOGGER, LaunchArgs, Proc, StallWatch, Supervisor, Verdict};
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
        /// Also stream to a running Rerun viewer at this gRPC URL
        /// (e.g. rerun+http://127.0.0.1:9876/proxy).
        #[arg(long)]
        connect: Option<String>,
        /// Also start a Rerun viewer (`rerun` on PATH; where it listens: the config's
        /// `[logger]`, loopback by default) and stream to it.
        #[arg(long, conflicts_with = "connect")]
        spawn: bool,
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
        /// The new body: `sim` or `khepera`.
        #[arg(value_parser = ["sim", "khepera"])]
        body: String,
        /// The graph (default: the only one running).
        #[arg(long)]
        graph: Option<String>,
    },
    /// Check a graph config and exit: 0 if it can run, 2 with the reason if not.
    Check {
        /// The graph config.
        config: PathBuf,
    },
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Status { graph } => match status(graph) {
            Ok(true) => ExitCode::SUCCESS,
            Ok(false) => ExitCode::from(1),
            Err(e) => {
                eprintln!("error: {e:#}");
                ExitCode::from(1)
            }
        },
        Command::Swap { body, graph } => match swap(&body, graph) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e:#}");
                ExitCode::from(1)
            }
        },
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
            state_dir,
            runs_dir,
            resume,
            record,
            no_record,
            connect,
            spawn,
        } => {
            let cfg = match GraphConfig::load(&config) {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            };
            let graph = graph.unwrap_or_else(|| format!("g{}", std::process::id()));
            let record = (!no_record)
                .then(|| record.unwrap_or_else(|| runs_dir.join(&graph).join("run.rrd")));
            let mut logger_sinks = Vec::new();
            if let Some(r) = &record {
                if let Some(dir) = r.parent().filter(|d| !d.as_os_str().is_empty())
                    && let Err(e) = std::fs::create_dir_all(dir)
                {
                    eprintln!(
                        "error: cannot create {} for the recording: {e}",
                        dir.display()
                    );
                    return ExitCode::from(2);
                }
                logger_sinks.extend(["--record".into(), r.display().to_string()]);
            }
            if let Some(url) = &connect {
                logger_sinks.extend(["--connect".into(), url.clone()]);
            }
            if spawn {
                logger_sinks.push("--spawn".into());
            }
            let args = LaunchArgs {
                state_dir: state_dir.unwrap_or_else(|| runs_dir.join(&graph).join("state")),
                config,
                graph,
                seed: seed.unwrap_or(cfg.seed),
                logger: !logger_sinks.is_empty(),
                logger_sinks,
            };
            if let Some(r) = &record {
                eprintln!("somnav: recording to {}", r.display());
            }
            match run(&args, &cfg, steps, out.as_deref(), resume) {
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
    args: &LaunchArgs,
    cfg: &GraphConfig,
    steps: Option<u64>,
    out: Option<&Path>,
    resume: bool,
) -> anyhow::Result<()> {
    let node = Node::open(&args.graph, "launcher")?;
    // Subscribe before any process starts, so no step's message is missed.
    let actions = node.subscriber::<ActionMsg>(MAX_BUFFER)?;
    let logger_stats = node.subscriber::<LoggerStats>(1)?;
    let swaps = node.subscriber::<SwapRequest>(4)?;
    let status_out = node.publisher::<GraphStatus>()?;
    let events = node.events()?;
    let names: Vec<&'static str> = args
        .logger
        .then_some(LOGGER)
        .into_iter()
        .chain(launch::graph(cfg.body.name()))
        .collect();
    let mut procs: Vec<Proc> = Vec::new();
    for &name in &names {
        match launch::spawn(name, args, resume) {
            Ok(mut p) => {
                // The logger's reader of the event log comes first, so it records every start.
                if name == LOGGER && !launch::wait_for_logger(&mut p, &events, &node) {
                    eprintln!("somnav: the logger did not come up; the run goes on unrecorded");
                }
                events.info(0, &format!("started {name} (pid {})", p.child.id()));
                procs.push(p);
            }
            Err(e) => {
                launch::stop_all(&mut procs, Duration::from_secs(2));
                return Err(e.into());
            }
        }
    }
    let mut supervisors: Vec<Supervisor> = names
        .iter()
        .map(|n| Supervisor::new(cfg.process(n)))
        .collect();
    // Restarts waiting for their backoff: (index in procs, when).
    let mut due: Vec<(usize, Instant)> = Vec::new();
    // Processes that ended for good without ending the run (a failed logger).
    let mut gone = vec![false; procs.len()];
    eprintln!(
        "somnav: graph '{}' ({:?}, seed {}) from {}: {}; state in {}",
        args.graph,
        cfg.mode,
        args.seed,
        args.config.display(),
        names.join(", "),
        args.state_dir.display()
    );
    let mut rec = Recorder::default();
    // The highest step answered so far: a swapped-in body goes on from the next.
    let mut last_seq = 0u64;
    let mut logged = LoggerStats::default();
    let started = Instant::now();
    let mut last_status = Instant::now();
    let mut failure = None;
    let mut stall = StallWatch::new(Duration::from_secs_f64(cfg.stall_warn_s), started);
    'run: loop {
        if let Some(msg) = actions.recv_timeout(Duration::from_millis(20))? {
            if let Some(d) = stall.progress(Instant::now()) {
                let f = format!("steps again after {:.1} s", d.as_secs_f64());
                eprintln!("\rsomnav: {f}");
                events.info(rec.records().len() as u64, &f);
            }
            last_seq = last_seq.max(msg.seq);
            rec.push(msg);
            while let Some(m) = actions.try_recv()? {
                last_seq = last_seq.max(m.seq);
                rec.push(m);
            }
        }
        let done = rec.records().len() as u64;
        if let Some(req) = swaps.try_recv()? {
            // The body is the last process started.
            let i = procs.len() - 1;
            if let Some(want) = swap_target(&req, procs[i].name, cfg, &events, done) {
                let from = procs[i].name;
                events.info(
                    done,
                    &format!(
                        "swap: {from} → {want} at step {done} (asked by pid {}); the maps keep what they learnt",
                        req.from_pid
                    ),
                );
                eprintln!("\rsomnav: swap {from} → {want} at step {done}");
                launch::stop_all(&mut procs[i..], Duration::from_secs(2));
                due.retain(|d| d.0 != i);
                match launch::spawn_at(want, args, false, last_seq + 1) {
                    Ok(p) => {
                        procs[i] = p;
                        supervisors[i] = Supervisor::new(cfg.process(want));
                    }
                    Err(e) => {
                        let f = format!("cannot start {want} for the swap: {e}");
                        events.error(done, &f);
                        failure = Some(f);
                        break 'run;
                    }
                }
            }
        }
        if steps.is_some_and(|n| done >= n) || node.stopping() {
            break;
        }
        for (i, p) in procs.iter_mut().enumerate() {
            if gone[i] || due.iter().any(|d| d.0 == i) {
                continue;
            }
            let Ok(Some(status)) = p.child.try_wait() else {
                continue;
            };
            match supervisors[i].on_exit(status.success(), Instant::now()) {
                Verdict::Restart(wait) => {
                    events.warn(
                        done,
                        &format!(
                            "{} exited ({status}) at step {done}; restart {} in {} ms",
                            p.name,
                            supervisors[i].total,
                            wait.as_millis()
                        ),
                    );
                    due.push((i, Instant::now() + wait));
                }
                // Without its logger the graph goes on: what was recorded stays on disk.
                Verdict::Done | Verdict::GiveUp(_) if p.name == LOGGER => {
                    eprintln!("\rsomnav: the logger exited ({status}); the run goes on unrecorded");
                    gone[i] = true;
                }
                Verdict::Done => {
                    events.info(done, &format!("{} exited ({status}): the run ends", p.name));
                    break 'run;
                }
                Verdict::GiveUp(why) => {
                    let f = format!("{} exited ({status}): {why}", p.name);
                    events.error(done, &f);
                    failure = Some(f);
                    break 'run;
                }
            }
        }
        let now = Instant::now();
        if due.is_empty() && stall.check(now) {
            let f = format!(
                "no step for {:.1} s (last step {done}) though every process runs: one may be \
                 stopped or hung, waiting for readers that never came (--readers), or the body \
                 cannot move",
                cfg.stall_warn_s
            );
            // A warning goes to stderr too.
            events.warn(done, &f);
        }
        let (ready, waiting): (Vec<_>, Vec<_>) = due.into_iter().partition(|d| d.1 <= now);
        due = waiting;
        for (i, _) in ready {
            match launch::spawn(procs[i].name, args, true) {
                Ok(p) => {
                    events.info(
                        done,
                        &format!(
                            "restarted {} (pid {}) from its checkpoint",
                            p.name,
                            p.child.id()
                        ),
                    );
                    procs[i] = p;
                }
                Err(e) => {
                    let f = format!("cannot restart {}: {e}", procs[i].name);
                    events.error(done, &f);
                    failure = Some(f);
                    break 'run;
                }
            }
        }
        if last_status.elapsed() >= Duration::from_millis(500) {
            last_status = Instant::now();
            while let Some(l) = logger_stats.try_recv()? {
                logged = l;
            }
            let (c, r) = rec.recent();
            let restarts: u32 = supervisors.iter().map(|s| s.total).sum();
            let mut st = GraphStatus {
                launcher_pid: std::process::id(),
                n_procs: procs.len().min(MAX_PROCS) as u32,
                step: done,
                uptime_s: started.elapsed().as_secs_f32(),
                steps_per_s: (done as f64 / started.elapsed().as_secs_f64()) as f32,
                collisions_100: c as f32,
                reward_100: r as f32,
                gaps: rec.gaps(),
                logger_steps: logged.steps,
                logger_gaps: logged.gaps,
                map_size: rec.records().last().map_or(0, |r| r.map_size),
                ..GraphStatus::default()
            };
            for (i, (p, sup)) in procs
                .iter_mut()
                .zip(&supervisors)
                .enumerate()
                .take(MAX_PROCS)
            {
                let waiting = due.iter().any(|d| d.0 == i);
                st.procs[i].set_name(p.name);
                st.procs[i].pid = if waiting { 0 } else { p.child.id() };
                st.procs[i].restarts = sup.total;
                st.procs[i].alive = (!waiting && matches!(p.child.try_wait(), Ok(None))) as u32;
            }
            status_out.send(st)?;
            eprint!(
                "\rstep {done:>8}  {:>7.0} steps/s  collisions/100 {c:5.2}  reward {r:+.3}  map {:>3}  restarts {restarts}  gaps {}   ",
                done as f64 / started.elapsed().as_secs_f64(),
                st.map_size,
                rec.gaps()
            );
            let _ = std::io::stderr().flush();
        }
    }
    let secs = started.elapsed().as_secs_f64();
    // The run's steps, as its CSV has them (a last batch may bring one or two more).
    let done = steps.map_or(rec.records().len() as u64, |n| {
        n.min(rec.records().len() as u64)
    });
    events.info(done, &format!("the graph stops after {done} steps"));
    // The graph first, the logger last, so it records how the others ended.
    let split = usize::from(args.logger);
    let mut statuses = launch::stop_all(&mut procs[split..], Duration::from_secs(2));
    for (name, status) in &statuses {
        match status {
            Some(s) if s.success() => {}
            Some(s) => events.warn(done, &format!("{name} exited with {s}")),
            None => events.warn(done, &format!("{name} did not stop in time and was killed")),
        }
    }
    // Let the logger catch up with the last step before it is stopped (its count goes with
    // its publisher once it exits).
    if args.logger && !gone[0] {
        let deadline = Instant::now() + Duration::from_secs(5);
        while logged.steps < done && Instant::now() < deadline {
            if let Some(l) = logger_stats.recv_timeout(Duration::from_millis(50))? {
                logged = l;
            }
            if !matches!(procs[0].child.try_wait(), Ok(None)) {
                break;
            }
        }
    }
    statuses.extend(launch::stop_all(
        &mut procs[..split],
        Duration::from_secs(2),
    ));
    let mut records = rec.records().to_vec();
    if let Some(n) = steps {
        records.truncate(n as usize);
    }
    eprintln!(
        "\rsomnav: {} steps in {secs:.1} s ({:.0} steps/s), {} gaps, {} restarts",
        records.len(),
        records.len() as f64 / secs,
        rec.gaps(),
        supervisors.iter().map(|s| s.total).sum::<u32>()
    );
    if args.logger {
        eprintln!(
            "somnav: the logger recorded {} steps, missed {}",
            logged.steps, logged.gaps
        );
    }
    for (name, status) in statuses.iter().filter(|s| s.0 == LOGGER) {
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
        let name = args
            .config
            .file_stem()
            .map_or("graph".into(), |s| s.to_string_lossy().into_owned());
        Curves::of(&records).write_csv(&mut f, &name, args.seed)?;
        f.flush()?;
        eprintln!("somnav: wrote {}", path.display());
    }
    if let Some(f) = failure {
        anyhow::bail!(f);
    }
    Ok(())
}

/// The body a swap request asks for, if it can be swapped in now (else the reason is an event).
fn swap_target(
    req: &SwapRequest,
    current: &str,
    cfg: &GraphConfig,
    events: &somnav_interfaces::ipc::Events,
    step: u64,
) -> Option<&'static str> {
    let want = match req.body {
        BODY_SIM => "sim",
        BODY_KHEPERA => "khepera",
        other => {
            events.warn(step, &format!("swap to body {other}: no such body"));
            return None;
        }
    };
    if want == current {
        events.warn(step, &format!("swap to {want}: it is the body already"));
        return None;
    }
    if want == "khepera"
        && let Err(m) = cfg.khepera.validate()
    {
        events.error(step, &format!("swap to khepera refused: {m}"));
        return None;
    }
    Some(want)
}

/// Asks the launcher of `graph` (or of the only running graph) to swap its body to `body`,
/// and waits for its answer in the event log.
fn swap(body: &str, graph: Option<String>) -> anyhow::Result<()> {
    let graph = match graph {
        Some(g) => g,
        None => {
            let running = running_graphs()?;
            match running.as_slice() {
                [one] => one.clone(),
                [] => anyhow::bail!("no somnav graph is running (start one with somnav run)"),
                many => anyhow::bail!(
                    "{} graphs are running ({}): name one with --graph",
                    many.len(),
                    many.join(", ")
                ),
            }
        }
    };
    let node = Node::open(&graph, &format!("swap-{}", std::process::id()))?;
    let answers = node.subscriber::<Event>(64)?;
    let out = node.publisher::<SwapRequest>()?;
    let t0 = Instant::now();
    while out.subscribers() == 0 {
        anyhow::ensure!(
            t0.elapsed() < Duration::from_secs(3),
            "no launcher of graph '{graph}' is listening (is it running? somnav status)"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    out.send(SwapRequest {
        body: if body == "khepera" {
            BODY_KHEPERA
        } else {
            BODY_SIM
        },
        from_pid: std::process::id(),
    })?;
    let t1 = Instant::now();
    while t1.elapsed() < Duration::from_secs(10) {
        if let Some(e) = answers.recv_timeout(Duration::from_millis(100))?
            && e.source() == "launcher"
            && e.text().starts_with("swap")
        {
            println!("graph {graph}: {}", e.text());
            anyhow::ensure!(
                e.level_name() == "INFO",
                "the launcher did not swap (see above)"
            );
            return Ok(());
        }
    }
    anyhow::bail!("graph '{graph}': the launcher did not answer the swap within 10 s")
}

/// Prints the status of the running graphs; `Ok(false)` if none answered.
fn status(only: Option<String>) -> anyhow::Result<bool> {
    let graphs = match only {
        Some(g) => vec![g],
        None => running_graphs()?,
    };
    let mut any = false;
    for g in graphs {
        let node = Node::open(&g, &format!("status-{}", std::process::id()))?;
        let inbox = node.subscriber::<GraphStatus>(1)?;
        // The launcher publishes twice a second.
        let Some(st) = inbox.recv_timeout(Duration::from_millis(1500))? else {
            println!("graph {g}: no status (no launcher running?)");
            continue;
        };
        any = true;
        println!(
            "graph {g}  launcher pid {}  up {:.1} s  step {}  {:.0} steps/s  collisions/100 {:.2}  reward {:+.3}  map {}  gaps {}",
            st.launcher_pid,
            st.uptime_s,
            st.step,
            st.steps_per_s,
            st.collisions_100,
            st.reward_100,
            st.map_size,
            st.gaps
        );
        if st.logger_steps > 0 {
            println!(
                "  logger: {} steps recorded, {} missed",
                st.logger_steps, st.logger_gaps
            );
        }
        println!(
            "  {:<12} {:>8} {:>9} {:>6}",
            "process", "pid", "restarts", "state"
        );
        for p in &st.procs[..(st.n_procs as usize).min(MAX_PROCS)] {
            let state = if p.alive != 0 { "up" } else { "down" };
            println!(
                "  {:<12} {:>8} {:>9} {:>6}",
                p.name(),
                p.pid,
                p.restarts,
                state
            );
        }
    }
    if !any {
        println!("no running somnav graph answered");
    }
    Ok(any)
}
