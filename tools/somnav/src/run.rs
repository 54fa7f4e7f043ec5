//! `somnav run`: start the graph, supervise it, answer swaps, publish its status, and stop
//! it in order. One [`Slot`] per process; the main loop is [`run`].

use crate::graph_config::{BodyKind, GraphConfig};
use crate::launch::{self, LaunchArgs};
use crate::supervise::{Slot, StallWatch, State, Verdict};
use somnav_metrics::{AtomicFile, CSV_HEADER, SlidingWindow, StepAssembler, csv_row};
use somnav_node::payload::{
    ActionMsg, GraphStatus, LoggerStats, MAX_BUFFER, MAX_PROCS, SwapReply, SwapRequest,
};
use somnav_node::swap::SwapServer;
use somnav_node::topology::{self, Role};
use somnav_node::{Events, Inbox, Node};
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

/// How long the processes get to stop before they are killed.
const GRACE: Duration = Duration::from_secs(2);

/// How long the logger gets: last of all, it closes the recording and writes its footer (a
/// pass over the file: seconds for a million steps).
const LOGGER_GRACE: Duration = Duration::from_secs(120);

/// The launcher's record of the steps: decisions assembled into steps, the sliding means of
/// the status line, and `metrics.csv` streamed into its temporary file as steps complete
/// (put in place at the end). Nothing of the run's history is kept in memory.
pub struct StepLog {
    steps: StepAssembler,
    window: SlidingWindow,
    csv: Option<AtomicFile>,
    condition: String,
    seed: u64,
    /// Steps written at most (`--steps`).
    limit: Option<u64>,
    /// The highest step any decision was for: a swapped-in body goes on from the next.
    last_seq: u64,
    map_size: u32,
}

impl StepLog {
    /// A log that writes `metrics.csv` into `out` (if given) for condition `condition`.
    pub fn new(
        out: Option<&Path>,
        condition: &str,
        seed: u64,
        limit: Option<u64>,
    ) -> anyhow::Result<StepLog> {
        let csv = match out {
            Some(dir) => {
                std::fs::create_dir_all(dir)?;
                let mut f = AtomicFile::create(&dir.join("metrics.csv"))?;
                writeln!(f, "{CSV_HEADER}")?;
                Some(f)
            }
            None => None,
        };
        Ok(StepLog {
            steps: StepAssembler::default(),
            window: SlidingWindow::default(),
            csv,
            condition: condition.to_string(),
            seed,
            limit,
            last_seq: 0,
            map_size: 0,
        })
    }

    /// Takes one decision; writes the step it completed.
    pub fn push(&mut self, a: &ActionMsg) -> std::io::Result<()> {
        self.last_seq = self.last_seq.max(a.seq);
        let Some((seq, record)) = self.steps.push(a.decision()) else {
            return Ok(());
        };
        if self.limit.is_some_and(|n| self.steps.completed() > n) {
            return Ok(());
        }
        let m = self.window.push(&record);
        self.map_size = record.map_size;
        match &mut self.csv {
            Some(f) => csv_row(f, seq, &m, &self.condition, self.seed),
            None => Ok(()),
        }
    }

    /// Takes every decision waiting (up to `wait` for the first); whether any came.
    pub fn drain(&mut self, actions: &Inbox<ActionMsg>, wait: Duration) -> anyhow::Result<bool> {
        let Some(first) = actions.recv_timeout(wait)? else {
            return Ok(false);
        };
        self.push(&first)?;
        while let Some(a) = actions.try_recv()? {
            self.push(&a)?;
        }
        Ok(true)
    }

    /// Steps completed (those written, with `--steps`).
    pub fn completed(&self) -> u64 {
        self.limit
            .map_or(self.steps.completed(), |n| n.min(self.steps.completed()))
    }

    /// Puts `metrics.csv` in place; its path.
    pub fn finish(self) -> anyhow::Result<Option<std::path::PathBuf>> {
        let Some(f) = self.csv else {
            return Ok(None);
        };
        let path = f.path().to_path_buf();
        f.commit()?;
        Ok(Some(path))
    }
}

/// Starts the processes in the table's start order; the logger's reader of the event log
/// comes first, so it records every start.
fn start(
    args: &LaunchArgs,
    cfg: &GraphConfig,
    resume: bool,
    events: &Events,
    node: &Node,
) -> anyhow::Result<Vec<Slot>> {
    let mut slots: Vec<Slot> = Vec::new();
    for role in topology::start_order(args.logger) {
        let mut child = match launch::spawn(role, cfg.body, args, resume, 1) {
            Ok(c) => c,
            Err(e) => {
                stop(&mut slots, |_| true, GRACE);
                return Err(e.into());
            }
        };
        if role == Role::Logger && !launch::wait_for_logger(&mut child, events, node) {
            eprintln!("somnav: the logger did not come up; the run goes on unrecorded");
        }
        let slot = Slot::up(
            role,
            cfg.body,
            child,
            cfg.process(role_name(role, cfg.body)),
        );
        events.info(0, &format!("started {} (pid {})", slot.name(), slot.pid()));
        slots.push(slot);
    }
    Ok(slots)
}

fn role_name(role: Role, body: BodyKind) -> &'static str {
    crate::graph_config::process_name(role, body)
}

/// Stops the slots `which` selects in the reverse of their start order (the body first, so
/// no new step begins; the motor last, so its final stop goes out), within [`GRACE`]; the
/// exit status of each, in stop order (`None`: killed).
fn stop(
    slots: &mut [Slot],
    which: impl Fn(&Slot) -> bool,
    grace: Duration,
) -> Vec<(&'static str, Option<std::process::ExitStatus>)> {
    let deadline = Instant::now() + grace;
    let mut out = Vec::new();
    for s in slots.iter_mut().rev().filter(|s| which(s)) {
        let name = s.name();
        if let State::Up(child) = &mut s.state {
            out.push((name, launch::stop(child, deadline)));
        }
        s.state = State::Gone;
    }
    out
}

/// Answers a swap request: stops the body and starts the other from the next step.
fn swap(
    req: &SwapRequest,
    slots: &mut [Slot],
    args: &LaunchArgs,
    cfg: &GraphConfig,
    log: &StepLog,
    events: &Events,
) -> Result<SwapReply, String> {
    let done = log.completed();
    let Some(slot) = slots.iter_mut().find(|s| s.role == Role::Body) else {
        return Ok(SwapReply::refused(done, "the graph has no body"));
    };
    let refuse = |why: String| {
        events.warn(done, &why);
        Ok(SwapReply::refused(done, &why))
    };
    let Some(want) = BodyKind::of_tag(req.body) else {
        return refuse(format!("swap to body {}: no such body", req.body.0));
    };
    if want == slot.body {
        return refuse(format!("swap to {}: it is the body already", want.name()));
    }
    if want == BodyKind::Khepera
        && let Err(m) = cfg.khepera.validate()
    {
        return refuse(format!("swap to khepera refused: {m}"));
    }
    let from = slot.name();
    let first = log.last_seq + 1;
    let text = format!(
        "swap: {from} → {} at step {done} (asked by pid {}); the maps keep what they learnt",
        want.name(),
        req.from_pid
    );
    events.info(done, &text);
    eprintln!("\rsomnav: swap {from} → {} at step {done}", want.name());
    if let State::Up(child) = &mut slot.state {
        launch::stop(child, Instant::now() + GRACE);
    }
    match launch::spawn(Role::Body, want, args, false, first) {
        Ok(child) => {
            *slot = Slot::up(Role::Body, want, child, cfg.process(want.name()));
            Ok(SwapReply::done(first, &text))
        }
        Err(e) => {
            let f = format!("cannot start {} for the swap: {e}", want.name());
            events.error(done, &f);
            Err(f)
        }
    }
}

/// What the supervision of one round found.
enum Outcome {
    /// All is well (restarts may be pending).
    Running,
    /// A process ended as its policy allows: the run ends.
    Done,
    /// The run fails.
    Failed(String),
}

/// Looks at every slot: exits are judged by their restart policy, due restarts are started.
fn supervise(slots: &mut [Slot], args: &LaunchArgs, done: u64, events: &Events) -> Outcome {
    let now = Instant::now();
    for s in slots.iter_mut() {
        if let Some(status) = s.exited() {
            match s.supervisor.on_exit(status.success(), now) {
                Verdict::Restart(wait) => {
                    events.warn(
                        done,
                        &format!(
                            "{} exited ({status}) at step {done}; restart {} in {} ms",
                            s.name(),
                            s.supervisor.total,
                            wait.as_millis()
                        ),
                    );
                    s.state = State::RestartAt(now + wait);
                }
                // Without its logger the graph goes on: what was recorded stays on disk.
                Verdict::Done | Verdict::GiveUp(_) if s.role == Role::Logger => {
                    eprintln!("\rsomnav: the logger exited ({status}); the run goes on unrecorded");
                    s.state = State::Gone;
                }
                Verdict::Done => {
                    events.info(
                        done,
                        &format!("{} exited ({status}): the run ends", s.name()),
                    );
                    return Outcome::Done;
                }
                Verdict::GiveUp(why) => {
                    let f = format!("{} exited ({status}): {why}", s.name());
                    events.error(done, &f);
                    return Outcome::Failed(f);
                }
            }
        } else if s.due(now) {
            match launch::spawn(s.role, s.body, args, true, 1) {
                Ok(child) => {
                    s.state = State::Up(child);
                    events.info(
                        done,
                        &format!(
                            "restarted {} (pid {}) from its checkpoint",
                            s.name(),
                            s.pid()
                        ),
                    );
                }
                Err(e) => {
                    let f = format!("cannot restart {}: {e}", s.name());
                    events.error(done, &f);
                    return Outcome::Failed(f);
                }
            }
        }
    }
    Outcome::Running
}

/// The status message of the graph now.
fn status(
    slots: &mut [Slot],
    log: &StepLog,
    logged: &LoggerStats,
    started: Instant,
) -> GraphStatus {
    let m = log.window.means();
    let done = log.completed();
    let mut st = GraphStatus {
        launcher_pid: std::process::id(),
        n_procs: slots.len().min(MAX_PROCS) as u32,
        step: done,
        uptime_s: started.elapsed().as_secs_f32(),
        steps_per_s: (done as f64 / started.elapsed().as_secs_f64()) as f32,
        collisions_100: m.collisions_100 as f32,
        reward_100: m.reward_mean_100 as f32,
        gaps: log.steps.gaps(),
        logger_steps: logged.steps,
        logger_gaps: logged.gaps,
        map_size: log.map_size,
        ..GraphStatus::default()
    };
    for (p, s) in st.procs.iter_mut().zip(slots.iter_mut()) {
        p.set_name(s.name());
        p.pid = s.pid();
        p.restarts = s.supervisor.total;
        p.alive = s.alive().into();
    }
    st
}

/// Runs the graph of `cfg` until `steps` steps are done, a stop is asked for, or a process
/// ends the run; writes `metrics.csv` into `out` if given.
pub fn run(
    args: &LaunchArgs,
    cfg: &GraphConfig,
    steps: Option<u64>,
    out: Option<&Path>,
    resume: bool,
) -> anyhow::Result<()> {
    let node = Node::open(&args.graph, "launcher", Role::Launcher)?;
    // Subscribe before any process starts, so no step's message is missed.
    let actions = node.subscriber::<ActionMsg>(MAX_BUFFER)?;
    let logger_stats = node.subscriber::<LoggerStats>(1)?;
    let swaps = SwapServer::open(&node)?;
    let status_out = node.publisher::<GraphStatus>()?;
    let events = node.events()?;
    let condition = args
        .config
        .file_stem()
        .map_or("graph".into(), |s| s.to_string_lossy().into_owned());
    let mut log = StepLog::new(out, &condition, args.seed, steps)?;
    let mut slots = start(args, cfg, resume, &events, &node)?;
    let names: Vec<&str> = slots.iter().map(Slot::name).collect();
    eprintln!(
        "somnav: graph '{}' ({:?}, seed {}) from {}: {}; state in {}",
        args.graph,
        cfg.mode,
        args.seed,
        args.config.display(),
        names.join(", "),
        args.state_dir.display()
    );
    let started = Instant::now();
    let mut logged = LoggerStats::default();
    let mut last_status = started;
    let mut failure = None;
    let mut stall = StallWatch::new(Duration::from_secs_f64(cfg.stall_warn_s), started);
    loop {
        if log.drain(&actions, Duration::from_millis(20))?
            && let Some(d) = stall.progress(Instant::now())
        {
            let f = format!("steps again after {:.1} s", d.as_secs_f64());
            eprintln!("\rsomnav: {f}");
            events.info(log.completed(), &f);
        }
        let mut swap_failed = None;
        swaps.serve_one(|req| {
            swap(req, &mut slots, args, cfg, &log, &events).unwrap_or_else(|f| {
                swap_failed = Some(f.clone());
                SwapReply::refused(log.completed(), &f)
            })
        })?;
        if swap_failed.is_some() {
            failure = swap_failed;
            break;
        }
        if steps.is_some_and(|n| log.completed() >= n) || node.stopping() {
            break;
        }
        match supervise(&mut slots, args, log.completed(), &events) {
            Outcome::Running => {}
            Outcome::Done => break,
            Outcome::Failed(f) => {
                failure = Some(f);
                break;
            }
        }
        if !slots.iter().any(Slot::restarting) && stall.check(Instant::now()) {
            // A warning goes to stderr too.
            events.warn(
                log.completed(),
                &format!(
                    "no step for {:.1} s (last step {}) though every process runs: one may be \
                     stopped or hung, waiting for readers that never came (--readers), or the \
                     body cannot move",
                    cfg.stall_warn_s,
                    log.completed()
                ),
            );
        }
        if last_status.elapsed() >= Duration::from_millis(500) {
            last_status = Instant::now();
            while let Some(l) = logger_stats.try_recv()? {
                logged = l;
            }
            let st = status(&mut slots, &log, &logged, started);
            status_out.send(st)?;
            let restarts: u32 = slots.iter().map(|s| s.supervisor.total).sum();
            eprint!(
                "\rstep {:>8}  {:>7.0} steps/s  collisions/100 {:5.2}  reward {:+.3}  map {:>3}  restarts {restarts}  gaps {}   ",
                st.step, st.steps_per_s, st.collisions_100, st.reward_100, st.map_size, st.gaps
            );
            let _ = std::io::stderr().flush();
        }
    }
    shut_down(
        &mut slots,
        &mut log,
        &actions,
        &logger_stats,
        &mut logged,
        &events,
        started,
    )?;
    if let Some(path) = log.finish()? {
        eprintln!("somnav: wrote {}", path.display());
    }
    if let Some(f) = failure {
        anyhow::bail!(f);
    }
    Ok(())
}

/// Stops the control loop (body first), lets the logger catch up with the last step, stops
/// it, and reports how each process ended.
fn shut_down(
    slots: &mut [Slot],
    log: &mut StepLog,
    actions: &Inbox<ActionMsg>,
    logger_stats: &Inbox<LoggerStats>,
    logged: &mut LoggerStats,
    events: &Events,
    started: Instant,
) -> anyhow::Result<()> {
    let secs = started.elapsed().as_secs_f64();
    // The last decisions in flight still complete steps.
    while let Some(a) = actions.try_recv()? {
        log.push(&a)?;
    }
    let done = log.completed();
    events.info(done, &format!("the graph stops after {done} steps"));
    for (name, status) in stop(slots, |s| s.role != Role::Logger, GRACE) {
        match status {
            Some(s) if s.success() => {}
            Some(s) => events.warn(done, &format!("{name} exited with {s}")),
            None => events.warn(done, &format!("{name} did not stop in time and was killed")),
        }
    }
    let logger = slots.iter_mut().find(|s| s.role == Role::Logger);
    let has_logger = logger.is_some();
    if let Some(l) = logger {
        // Its count goes with its publisher once it exits: wait for it first.
        let deadline = Instant::now() + Duration::from_secs(5);
        while logged.steps < done && Instant::now() < deadline && l.alive() {
            if let Some(s) = logger_stats.recv_timeout(Duration::from_millis(50))? {
                *logged = s;
            }
        }
    }
    let logger_end = stop(slots, |s| s.role == Role::Logger, LOGGER_GRACE);
    eprintln!(
        "\rsomnav: {done} steps in {secs:.1} s ({:.0} steps/s), {} gaps, {} restarts",
        done as f64 / secs,
        log.steps.gaps(),
        slots.iter().map(|s| s.supervisor.total).sum::<u32>()
    );
    if has_logger {
        eprintln!(
            "somnav: the logger recorded {} steps, missed {}",
            logged.steps, logged.gaps
        );
    }
    for (name, status) in logger_end {
        match status {
            Some(s) if s.success() => {}
            Some(s) => eprintln!("somnav: {name} exited with {s}"),
            None => eprintln!("somnav: {name} did not stop in time and was killed"),
        }
    }
    Ok(())
}
