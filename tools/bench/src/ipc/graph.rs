//! The lockstep graph measured: the real processes, started as the launcher starts them, with
//! the graph config's `[ipc]` table set to the strategy under test. The bench takes the
//! launcher's place as a *polling* reader of the actions, so it costs the graph no wake-up,
//! and times each step from the actions' own stamps (the Q-learner's clock at each decision).

use super::Variant;
use somnav::GraphConfig;
use somnav::launch::{self, LaunchArgs};
use somnav::progress::Progress;
use somnav_node::Node;
use somnav_node::Role;
use somnav_node::payload::{ActionMsg, LoggerStats, Payload, SensorFrame, WheelCommand, stamp_now};
use somnav_node::wait::{Affinity, Relax, Strategy};
use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

/// A lockstep run measured.
pub struct Lockstep {
    /// Step times, µs (between two consecutive decisions).
    pub steps: Vec<f64>,
    /// Steps per second over the measured steps.
    pub rate: f64,
    /// CPU seconds per 1000 steps, summed over the graph's processes.
    pub cpu_per_1000: f64,
    /// The logger's last count of itself, if one ran.
    pub logger: Option<LoggerStats>,
    /// Decisions the Q-learner sent again (for frames the body sent again after 250 ms).
    pub resent: u64,
}

/// `config` with its `[ipc]` table set to `v`, its world made absolute, and in realtime at
/// `rate_hz` if given, written into `dir`: the file the processes of a measured run read.
fn config_with(
    config: &Path,
    v: &Variant,
    rate_hz: Option<f64>,
    dir: &Path,
) -> anyhow::Result<PathBuf> {
    let cfg = GraphConfig::load(config)?;
    let text = std::fs::read_to_string(config)?;
    let mut table: toml::Table = toml::from_str(&text)?;
    table.insert(
        "world".into(),
        toml::Value::String(cfg.world.display().to_string()),
    );
    if let Some(hz) = rate_hz {
        table.insert("mode".into(), "realtime".into());
        table.insert("rate_hz".into(), hz.into());
    }
    let mut ipc = toml::Table::new();
    let wait = &v.wait;
    let strategy = match wait.strategy {
        Strategy::Block => "block",
        Strategy::Spin => "spin",
        Strategy::Adaptive => "adaptive",
    };
    ipc.insert("wait".into(), strategy.into());
    ipc.insert("spin_us".into(), (wait.spin.as_micros() as i64).into());
    let relax = match wait.relax {
        Relax::Yield => "yield",
        Relax::Hint => "hint",
    };
    ipc.insert("relax".into(), relax.into());
    let affinity = match v.affinity {
        Affinity::Any => "any",
        Affinity::Split => "split",
    };
    ipc.insert("affinity".into(), affinity.into());
    table.insert("ipc".into(), toml::Value::Table(ipc));
    let path = dir.join("graph.toml");
    std::fs::write(&path, toml::to_string(&table)?)?;
    Ok(path)
}

/// A fresh scratch folder of the bench for runs of `kind`.
fn scratch(kind: &str) -> anyhow::Result<PathBuf> {
    let tmp = std::env::temp_dir().join(format!("somnav-bench-{}-{kind}", std::process::id()));
    std::fs::create_dir_all(&tmp)?;
    Ok(tmp)
}

/// What the launcher would start for `config` waiting as `wait` (in realtime at `rate_hz` if
/// given), its files in `tmp`.
fn launch_args(
    config: &Path,
    v: &Variant,
    rate_hz: Option<f64>,
    logger: bool,
    tmp: &Path,
) -> anyhow::Result<LaunchArgs> {
    let config = config_with(config, v, rate_hz, tmp)?;
    let cfg = GraphConfig::load(&config)?;
    Ok(LaunchArgs {
        config: config.clone(),
        graph: format!(
            "benchg{}{}",
            std::process::id(),
            tmp.file_name()
                .map_or(String::new(), |f| f.to_string_lossy().replace('-', ""))
        ),
        seed: cfg.seed,
        state_dir: tmp.join("state"),
        record: logger.then(|| tmp.join("bench.rrd")),
        viewer: None,
        raw: None,
        last_step: None,
        pause: Vec::new(),
        part: None,
        externals: cfg.externals(),
        // The bench reads the actions itself; `lockstep` may add the launcher's watch.
        progress: false,
        affinity: cfg.ipc.affinity,
        tables: somnav::plan::tables(&cfg.source, &config)?,
        source: cfg.source.clone(),
        iceoryx2: None,
        close_grace_s: None,
        resume: false,
        out: None,
    })
}

/// Starts the nodes of the plan of `args` as the launcher does, in its order.
fn start(args: &LaunchArgs) -> anyhow::Result<Vec<(Role, Child)>> {
    let cfg = GraphConfig::load(&args.config)?;
    let mut procs = Vec::new();
    for p in args.plan(&cfg).nodes {
        procs.push((p.kind.role, launch::start(&p, false, 1)?));
    }
    Ok(procs)
}

/// Stops `procs` in reverse start order.
fn stop_all(procs: &mut [(Role, Child)]) {
    let deadline = Instant::now() + Duration::from_secs(2);
    for (_, child) in procs.iter_mut().rev() {
        launch::stop(child, deadline);
    }
}

/// Runs the graph of `config` in lockstep for `n` steps after a warm-up, its readers waiting
/// and its processes placed as `v` says, with or without the logger recording to a `.rrd` file.
/// With `progress`, the bench also holds the launcher's progress watch (a polling reader of
/// one sample on each per-step topic, counted among each writer's readers), as `somnav run`
/// does, and looks at it every millisecond.
pub fn lockstep(
    n: u64,
    config: &Path,
    v: &Variant,
    logger: bool,
    progress: bool,
    top: bool,
) -> anyhow::Result<Lockstep> {
    let tmp = scratch(match (logger, top) {
        (true, _) => "logged",
        (_, true) => "watched",
        _ => "bare",
    })?;
    let mut args = launch_args(config, v, None, logger, &tmp)?;
    args.progress = progress;
    let mut watch = progress.then(|| Progress::open(&args.graph)).transpose()?;
    // The bench reads what the launcher reads: it takes the launcher's place.
    let node = Node::open(&args.graph, "bench", Role::LAUNCHER)?;
    let actions = node.reader::<ActionMsg>(ActionMsg::MAX_BUFFER)?;
    let stats = node.subscriber::<LoggerStats>(1)?;
    let mut procs = start(&args)?;
    let pids: Vec<u32> = procs.iter().map(|(_, c)| c.id()).collect();
    let _top = top.then(|| Monitor::open(&args.graph)).transpose()?;
    let warmup = 500;
    let total = n + warmup;
    let mut stamps = Vec::with_capacity(total as usize);
    let (mut cpu_from, mut cpu_to) = (0.0, 0.0);
    let mut heard = Instant::now();
    let mut resent = 0u64;
    while (stamps.len() as u64) < total {
        let mut got = false;
        while let Some(a) = actions.try_recv()? {
            got = true;
            // The answer to a frame the body sent again (no command for 250 ms: a stalled
            // disk under a checkpoint) is the same decision again.
            if a.step == stamps.len() as u64 {
                resent += 1;
                continue;
            }
            let expected = stamps.len() as u64 + 1;
            anyhow::ensure!(
                a.step == expected,
                "the bench read step {} where {expected} was due: its reader fell behind",
                a.step
            );
            stamps.push(a.stamp_ns);
            if a.step == warmup {
                cpu_from = super::cpu_of(&pids);
            }
            if a.step == total {
                cpu_to = super::cpu_of(&pids);
                break;
            }
        }
        if let Some(w) = &mut watch {
            w.poll()?;
        }
        if got {
            heard = Instant::now();
        } else {
            anyhow::ensure!(
                heard.elapsed() < Duration::from_secs(5),
                "the graph stalled at step {} ({})",
                stamps.len(),
                v.label()
            );
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    // The graph first; the logger once it has caught up (its last count leaves with it).
    let deadline = Instant::now() + Duration::from_secs(2);
    for (_, child) in procs.iter_mut().rev().filter(|p| p.0 != Role::LOGGER) {
        launch::stop(child, deadline);
    }
    let mut last = None;
    if logger {
        let deadline = Instant::now() + Duration::from_secs(60);
        while last.is_none_or(|l: LoggerStats| l.steps < total) && Instant::now() < deadline {
            if let Some(l) = stats.recv_timeout(Duration::from_millis(100))? {
                last = Some(l);
            }
        }
        for (_, child) in procs.iter_mut().filter(|p| p.0 == Role::LOGGER) {
            launch::stop(child, Instant::now() + Duration::from_secs(120));
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
    let measured = &stamps[warmup as usize - 1..];
    let secs = (measured[measured.len() - 1] - measured[0]) as f64 / 1e9;
    let steps: Vec<f64> = measured
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]) as f64 / 1e3)
        .collect();
    Ok(Lockstep {
        rate: steps.len() as f64 / secs,
        steps,
        cpu_per_1000: (cpu_to - cpu_from) * 1000.0 / n as f64,
        logger: last,
        resent,
    })
}

/// `somnav top` open on a graph, in a terminal of tmux's (as an operator has it), until
/// dropped.
struct Monitor(String);

impl Monitor {
    fn open(graph: &str) -> anyhow::Result<Monitor> {
        let somnav = std::env::current_exe()?.with_file_name("somnav");
        let session = format!("bench-top-{}", std::process::id());
        let ok = std::process::Command::new("tmux")
            .args(["new-session", "-d", "-s", &session, "-x", "160", "-y", "50"])
            .arg(format!("{} top --graph {graph}", somnav.display()))
            .status()
            .map_err(|e| anyhow::anyhow!("--top needs tmux (apt install tmux): {e}"))?
            .success();
        anyhow::ensure!(
            ok,
            "tmux could not start `somnav top` ({})",
            somnav.display()
        );
        Ok(Monitor(session))
    }
}

impl Drop for Monitor {
    fn drop(&mut self) {
        let _ = std::process::Command::new("tmux")
            .args(["kill-session", "-t", &self.0])
            .status();
    }
}

/// A realtime run measured: the sensor-to-motor latency of each step (the body publishes the
/// frame → a reader of the wheel commands that waits as the body does has the command for it:
/// four hops, the last one the body's own), and each process's share of a core.
pub struct Realtime {
    /// Latencies, µs.
    pub latencies: Vec<f64>,
    /// Of those, from the frame to the Q-learner's decision (two hops: the map's, the
    /// Q-learner's), µs.
    pub to_action: Vec<f64>,
    /// Each process's CPU over the measured time, % of one core.
    pub cpu: Vec<(&'static str, f64)>,
}

/// Runs the graph of `config` in realtime at `rate_hz` for `n` measured steps, its readers
/// waiting as `wait` says. The bench reads the wheel commands as the body does (woken by the
/// motor's notify, or polling, as `wait` says) and times each against its frame's stamp (the
/// body's clock when it published it).
pub fn realtime(n: u64, rate_hz: f64, config: &Path, v: &Variant) -> anyhow::Result<Realtime> {
    let tmp = scratch(&format!("rt{}", rate_hz as u64))?;
    let args = launch_args(config, v, Some(rate_hz), false, &tmp)?;
    // The bench reads the wheel commands in the body's place: on the body's CPUs.
    let allowed = launch::allowed_cpus();
    let _placed = Placed::on(v.affinity.cpus(true, &allowed), &allowed)?;
    let wait = &v.wait;
    let node = Node::open(&args.graph, "bench", Role::LAUNCHER)?;
    let actions = node.reader::<ActionMsg>(ActionMsg::MAX_BUFFER)?;
    let watch = Node::open(&args.graph, "bench-watch", Role::CLIENT)?;
    let frames = watch.reader::<SensorFrame>(64)?;
    let wheels = watch.subscriber::<WheelCommand>(64)?;
    let mut procs = start(&args)?;
    let pids: Vec<u32> = procs.iter().map(|(_, c)| c.id()).collect();
    let warmup = 20;
    let mut stamps = std::collections::HashMap::new();
    let mut decided = std::collections::HashMap::new();
    let mut latencies = Vec::with_capacity(n as usize);
    let mut to_action = Vec::with_capacity(n as usize);
    let (mut cpu_from, mut wall_from) = (Vec::new(), Instant::now());
    while (latencies.len() as u64) < n {
        let Some(w) = wheels.wait_recv(wait, Duration::from_secs(5))? else {
            anyhow::bail!("the realtime graph stalled ({})", v.label());
        };
        let now = stamp_now();
        while let Some(f) = frames.try_recv()? {
            stamps.insert(f.step, f.stamp_ns);
        }
        while let Some(a) = actions.try_recv()? {
            decided.insert(a.step, a.stamp_ns);
        }
        let Some(t) = stamps
            .remove(&w.step)
            .filter(|_| w.stop.get() != Some(true))
        else {
            continue;
        };
        let decision = decided.remove(&w.step);
        if w.step == warmup {
            cpu_from = pids.iter().map(|&p| super::cpu::seconds(p)).collect();
            wall_from = Instant::now();
        } else if w.step > warmup {
            latencies.push(now.saturating_sub(t) as f64 / 1e3);
            to_action.push(decision.map_or(f64::NAN, |d| d.saturating_sub(t) as f64 / 1e3));
        }
    }
    let wall = wall_from.elapsed().as_secs_f64();
    let cpu = procs
        .iter()
        .zip(&cpu_from)
        .map(|((role, child), from)| {
            let used = super::cpu::seconds(child.id())
                .zip(*from)
                .map_or(f64::NAN, |(b, a)| b - a);
            (role.name(), 100.0 * used / wall)
        })
        .collect();
    stop_all(&mut procs);
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(Realtime {
        latencies,
        to_action,
        cpu,
    })
}

/// The calling thread moved onto some CPUs until dropped.
struct Placed(Option<Vec<usize>>);

impl Placed {
    /// Moves the thread onto `cpus` (if any); back onto `allowed` when dropped.
    fn on(cpus: Option<Vec<usize>>, allowed: &[usize]) -> anyhow::Result<Placed> {
        let Some(c) = cpus else {
            return Ok(Placed(None));
        };
        launch::run_on(&c)?;
        Ok(Placed(Some(allowed.to_vec())))
    }
}

impl Drop for Placed {
    fn drop(&mut self) {
        if let Some(all) = &self.0 {
            let _ = launch::run_on(all);
        }
    }
}
