//! The graph's speed against the floor of this machine: what one blocking iceoryx2 hop costs
//! (a ping-pong between two processes over the same ports the graph uses), and what a
//! lockstep step of the graph costs (four hops: sim → map → Q → motor → sim), without and with
//! the logger recording every step to a `.rrd` file.

use iceoryx2::prelude::ZeroCopySend;
use somnav::GraphConfig;
use somnav::graph_config::BodyKind;
use somnav::launch::{self, LaunchArgs};
use somnav_node::Node;
use somnav_node::payload::{ActionMsg, LoggerStats, MAX_BUFFER, Payload};
use somnav_node::topology::Role;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// The ping of the ping-pong.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("somnav::bench::Ping@1")]
#[repr(C)]
struct Ping {
    seq: u64,
}

/// Its answer.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("somnav::bench::Pong@1")]
#[repr(C)]
struct Pong {
    seq: u64,
}

impl Payload for Ping {
    const TOPIC: &'static str = "ping";
}
impl Payload for Pong {
    const TOPIC: &'static str = "pong";
}

/// Median and 99th percentile of `v` (sorted in place), µs.
fn med_p99(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.99))
}

/// The answering process: sends back every ping until the last one (seq = u64::MAX).
pub fn pong(graph: &str) -> anyhow::Result<()> {
    let node = Node::open(graph, "pong", Role::Client)?;
    let inbox = node.subscriber::<Ping>(4)?;
    let outbox = node.publisher::<Pong>()?;
    outbox.wait_for_subscribers(1, &node)?;
    while !node.stopping() {
        if let Some(p) = inbox.recv_timeout(Duration::from_millis(100))? {
            if p.seq == u64::MAX {
                break;
            }
            outbox.send(Pong { seq: p.seq })?;
        }
    }
    Ok(())
}

/// One-way hop times of `n` round trips, µs (a round trip is two hops).
fn ping_pong(n: u64) -> anyhow::Result<Vec<f64>> {
    let graph = format!("bench{}", std::process::id());
    let node = Node::open(&graph, "ping", Role::Client)?;
    let inbox = node.subscriber::<Pong>(4)?;
    let outbox = node.publisher::<Ping>()?;
    let mut child = Command::new(std::env::current_exe()?)
        .args(["pong", "--graph", &graph])
        .spawn()?;
    outbox.wait_for_subscribers(1, &node)?;
    let mut hops = Vec::with_capacity(n as usize);
    let warmup = 1000;
    for seq in 0..n + warmup {
        let t = Instant::now();
        outbox.send(Ping { seq })?;
        loop {
            match inbox.recv_timeout(Duration::from_secs(2))? {
                Some(p) if p.seq == seq => break,
                Some(_) => continue,
                None => anyhow::bail!("the pong process stopped answering"),
            }
        }
        if seq >= warmup {
            hops.push(t.elapsed().as_secs_f64() * 1e6 / 2.0);
        }
    }
    outbox.send(Ping { seq: u64::MAX })?;
    child.wait()?;
    Ok(hops)
}

/// A lockstep run measured: step times (µs, from the arrival of each step's action), steps
/// per second, and what the logger said of itself (if one ran).
struct Lockstep {
    steps: Vec<f64>,
    rate: f64,
    logger: Option<LoggerStats>,
}

/// Runs the graph in lockstep for `n` steps after a warm-up, with or without the logger.
fn lockstep(n: u64, config: &Path, logger: bool) -> anyhow::Result<Lockstep> {
    let cfg = GraphConfig::load(config)?;
    let tmp = std::env::temp_dir().join(format!("somnav-bench-{}", std::process::id()));
    let args = LaunchArgs {
        config: config.to_path_buf(),
        graph: format!("benchg{}{}", std::process::id(), logger as u8),
        seed: cfg.seed,
        state_dir: tmp.join("state"),
        logger,
        logger_sinks: vec![
            "--record".into(),
            tmp.join("bench.rrd").display().to_string(),
        ],
        raw: None,
        last_step: None,
        part: None,
        externals: cfg.externals(),
        // The bench reads the actions itself and watches nothing else.
        progress: false,
    };
    std::fs::create_dir_all(&tmp)?;
    // The bench reads what the launcher reads: it takes the launcher's place.
    let node = Node::open(&args.graph, "bench", Role::Launcher)?;
    let actions = node.subscriber::<ActionMsg>(MAX_BUFFER)?;
    let stats = node.subscriber::<LoggerStats>(1)?;
    let mut procs = Vec::new();
    for role in args.processes() {
        procs.push((role, launch::spawn(role, BodyKind::Sim, &args, false, 1)?));
    }
    let warmup = 500;
    let total = n + warmup;
    let mut arrivals = Vec::with_capacity(total as usize);
    while (arrivals.len() as u64) < total {
        match actions.recv_timeout(Duration::from_secs(5))? {
            Some(_) => arrivals.push(Instant::now()),
            None => anyhow::bail!("the graph stalled"),
        }
    }
    // The graph first; the logger once it has caught up (its last count leaves with it).
    let deadline = Instant::now() + Duration::from_secs(2);
    for (_, child) in procs.iter_mut().rev().filter(|p| p.0 != Role::Logger) {
        launch::stop(child, deadline);
    }
    let mut last = None;
    if logger {
        let deadline = Instant::now() + Duration::from_secs(30);
        while last.is_none_or(|l: LoggerStats| l.steps < total) && Instant::now() < deadline {
            if let Some(l) = stats.recv_timeout(Duration::from_millis(100))? {
                last = Some(l);
            }
        }
        for (_, child) in procs.iter_mut().filter(|p| p.0 == Role::Logger) {
            launch::stop(child, Instant::now() + Duration::from_secs(120));
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    let measured = &arrivals[warmup as usize..];
    let secs = measured[measured.len() - 1]
        .duration_since(measured[0])
        .as_secs_f64();
    let steps: Vec<f64> = measured
        .windows(2)
        .map(|w| w[1].duration_since(w[0]).as_secs_f64() * 1e6)
        .collect();
    Ok(Lockstep {
        steps,
        rate: (measured.len() - 1) as f64 / secs,
        logger: last,
    })
}

/// Runs both and prints the figures.
pub fn run(n: u64, config: &Path) -> anyhow::Result<()> {
    let mut hops = ping_pong(n)?;
    let (hop_med, hop_p99) = med_p99(&mut hops);
    println!(
        "iceoryx2 ping-pong, 2 processes, blocking wake-up, {n} round trips: one-way median {hop_med:.1} µs, p99 {hop_p99:.1} µs"
    );
    let mut bare = lockstep(n, config, false)?;
    let (step_med, step_p99) = med_p99(&mut bare.steps);
    println!(
        "lockstep graph ({}), {n} steps: {:.0} steps/s; step median {step_med:.1} µs, p99 {step_p99:.1} µs; per hop median {:.1} µs, p99 {:.1} µs",
        ["sim", "sensory-map", "q-learner", "motor"].join(" + "),
        bare.rate,
        step_med / 4.0,
        step_p99 / 4.0
    );
    println!(
        "ratio of the step time to four raw hops (median): {:.2}",
        step_med / (4.0 * hop_med)
    );
    let mut logged = lockstep(n, config, true)?;
    let (med, p99) = med_p99(&mut logged.steps);
    let (steps, gaps) = logged.logger.map_or((0, 0), |l| (l.steps, l.gaps));
    println!(
        "the same with the logger recording to a .rrd file: {:.0} steps/s ({:.0} % of the bare graph); step median {med:.1} µs, p99 {p99:.1} µs; the logger recorded {steps} steps and missed {gaps} messages",
        logged.rate,
        100.0 * logged.rate / bare.rate
    );
    Ok(())
}
