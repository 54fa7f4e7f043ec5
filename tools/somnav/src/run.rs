//! `somnav run`: start the graph, supervise it, answer swaps, publish its status, and stop
//! it in order. One [`Slot`] per process; the main loop is [`run`].

use crate::bridge::{self, Bridge};
use crate::graph_config::{BodyKind, GraphConfig};
use crate::launch::{self, LaunchArgs};
use crate::progress::Progress;
use crate::supervise::{Slot, StallWatch, State, Verdict};
use crate::swap_relay::SwapRelay;
use somnav_metrics::{MetricsCsv, SlidingWindow, StepAssembler, resume_point};
use somnav_node::Role;
use somnav_node::args::EXIT_GAVE_UP;
use somnav_node::payload::{
    ActionMsg, GraphStatus, LoggerStats, MAX_PROCS, Payload, SwapReply, SwapRequest,
};
use somnav_node::swap::SwapServer;
use somnav_node::viewer::SpawnedViewer;
use somnav_node::{Events, Inbox, Node};
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

/// Whether the graph stands at the run's pause (`--pause-at`) at `step`, its file not there
/// yet; says so once, on stderr and in the event log.
fn paused(args: &LaunchArgs, step: u64, said: &mut bool, events: &Events) -> bool {
    let Some((at, file)) = &args.pause else {
        return false;
    };
    if step < *at || file.exists() {
        return false;
    }
    if !*said {
        *said = true;
        let f = format!("paused at step {at} until {} exists", file.display());
        eprintln!("\rsomnav: {f}");
        events.info(step, &f);
    }
    true
}

/// How long the processes get to stop before they are killed.
const GRACE: Duration = Duration::from_secs(2);

/// How long the logger gets: last of all, it closes the recording and writes its footer (a
/// pass over the file: seconds for a million steps).
const LOGGER_GRACE: Duration = Duration::from_secs(120);

/// The launcher's record of the steps: decisions assembled into steps, the sliding means of
/// the status line, and `metrics.csv` streamed into its temporary file as steps complete
/// (put in place at the end). Nothing of the run's history is kept in memory.
///
/// The launcher reads the decisions as a supervisor that must never slow the loop: its
/// subscriber can overflow when it falls behind (stopped, starved of CPU). Every row carries
/// the graph's own step number, and a step it did not see is no row but part of a gap row,
/// so the table never renumbers; `--steps` counts graph steps.
pub struct StepLog {
    steps: StepAssembler,
    window: SlidingWindow,
    csv: Option<MetricsCsv<std::fs::File>>,
    condition: String,
    seed: u64,
    /// The last graph step written (`--steps`), and whether a step past it completed.
    limit: Option<u64>,
    past_limit: bool,
    /// The highest step any decision was for: a swapped-in body goes on from the next.
    last_seq: u64,
    /// The last step completed, and the steps completed (rows).
    last_step: Option<u64>,
    rows: u64,
    /// Steps absent between rows, and the gap rows that say so.
    missing: u64,
    gap_rows: u64,
    map_size: u32,
    /// Actions that were garbage ([`ActionMsg::fault`]) or of a step from the past, not
    /// taken.
    refused: u64,
}

impl StepLog {
    /// A log that writes `metrics.csv` into `out` (if given) for condition `condition`. The
    /// table is written as steps complete and flushed at every drain, so a launcher killed
    /// mid-run leaves every row but the last drain's; `resume` goes on after the table's last
    /// whole row (a gap row then says which steps the restart lost).
    pub fn new(
        out: Option<&Path>,
        condition: &str,
        seed: u64,
        limit: Option<u64>,
        resume: bool,
    ) -> anyhow::Result<StepLog> {
        let mut last_step = None;
        let csv = match out {
            Some(dir) => {
                std::fs::create_dir_all(dir)?;
                let (table, last) = open_table(&dir.join("metrics.csv"), resume)?;
                last_step = last;
                Some(table)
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
            past_limit: false,
            last_seq: 0,
            last_step,
            rows: 0,
            missing: 0,
            gap_rows: 0,
            map_size: 0,
            refused: 0,
        })
    }

    /// Takes one decision; writes the step it completed, after a gap row if steps since the
    /// last row are missing.
    pub fn push(&mut self, a: &ActionMsg) -> std::io::Result<()> {
        if a.fault().is_some() || a.seq + 1 < self.last_seq {
            // Garbage, or a step older than the one before the last (the motor drops both
            // and says why): no step of the record. A body that resumes from its journal
            // goes back one step at most.
            self.refused += 1;
            return Ok(());
        }
        self.last_seq = self.last_seq.max(a.seq);
        let Some((seq, record)) = self.steps.push(a.decision()) else {
            return Ok(());
        };
        if self.limit.is_some_and(|n| seq > n) {
            // A resumed graph may already be past the limit: nothing more to write.
            self.past_limit = true;
            return Ok(());
        }
        if self.last_step.is_some_and(|l| seq <= l) {
            return Ok(());
        }
        let gap = self
            .last_step
            .filter(|&l| seq > l + 1)
            .map(|l| (l + 1, seq - 1));
        self.last_step = Some(seq);
        self.rows += 1;
        if gap.is_some() {
            // The means never span a gap: after one they start again, like a run's first.
            self.window = SlidingWindow::default();
        }
        let m = self.window.push(&record);
        self.map_size = record.map_size;
        if let Some((first, last)) = gap {
            self.missing += last - first + 1;
            self.gap_rows += 1;
        }
        let Some(f) = &mut self.csv else {
            return Ok(());
        };
        if let Some((first, last)) = gap {
            f.gap(first, last, &self.condition, self.seed)?;
        }
        f.row(seq, &m, &self.condition, self.seed)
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
        if let Some(t) = &mut self.csv {
            t.flush()?;
        }
        Ok(true)
    }

    /// The graph's last completed step (0 before the first).
    pub fn step(&self) -> u64 {
        self.last_step.unwrap_or(0)
    }

    /// Whether the `--steps` limit is reached.
    pub fn reached_limit(&self) -> bool {
        self.past_limit || self.limit.is_some_and(|n| self.step() >= n)
    }

    /// Writes out the last rows of `metrics.csv`; its path.
    pub fn finish(self, out: Option<&Path>) -> anyhow::Result<Option<std::path::PathBuf>> {
        let Some(table) = self.csv else {
            return Ok(None);
        };
        table.into_inner()?.sync_all()?;
        Ok(out.map(|d| d.join("metrics.csv")))
    }
}

/// Opens `metrics.csv` at `path`: afresh with its header, or — resuming a table a killed
/// launcher left — after its last whole row (a cut last line is dropped); the last step the
/// table accounts for. A file that is not such a table is kept aside, never overwritten.
fn open_table(
    path: &Path,
    resume: bool,
) -> anyhow::Result<(MetricsCsv<std::fs::File>, Option<u64>)> {
    use anyhow::Context;
    let ctx = || format!("cannot write {}", path.display());
    if resume && path.exists() {
        let text = std::fs::read(path).with_context(ctx)?;
        if let Some((whole, last)) = resume_point(&text) {
            let f = std::fs::OpenOptions::new()
                .write(true)
                .open(path)
                .with_context(ctx)?;
            f.set_len(whole as u64).with_context(ctx)?;
            let f = std::fs::OpenOptions::new()
                .append(true)
                .open(path)
                .with_context(ctx)?;
            eprintln!("somnav: {} goes on after step {last}", path.display());
            return Ok((MetricsCsv::after(f), (last > 0).then_some(last)));
        }
        let aside = path.with_extension("csv.unreadable");
        std::fs::rename(path, &aside).with_context(ctx)?;
        eprintln!(
            "somnav: {} is not a metrics table this run can go on; kept as {}",
            path.display(),
            aside.display()
        );
    }
    let f = std::fs::File::create(path).with_context(ctx)?;
    Ok((MetricsCsv::new(f).with_context(ctx)?, None))
}

/// The logger's published counts (over every segment of the recording), as last received.
struct LoggerWatch {
    inbox: Inbox<LoggerStats>,
    last: LoggerStats,
    /// Loggers that died and were replaced.
    restarts: u32,
}

impl LoggerWatch {
    /// Takes the newest counts waiting.
    fn update(&mut self) -> anyhow::Result<()> {
        while let Some(l) = self.inbox.try_recv()? {
            self.last = l;
        }
        Ok(())
    }

    /// The running logger died; its successor counts its segment again from the file.
    fn retire(&mut self) {
        let _ = self.update();
        self.restarts += 1;
    }

    /// The counts over every segment.
    fn total(&self) -> LoggerStats {
        self.last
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
    let mut nodes_started = false;
    for role in args.processes() {
        // The user's [[node]]s after the observers, before the ring: what they read is
        // counted among its writers' readers, so they are there before its first message.
        if !role.observes() && !nodes_started {
            nodes_started = true;
            for (name, _) in args.externals.iter().filter(|(_, e)| e.node) {
                match launch::spawn_node(name, args) {
                    Ok(child) => {
                        let slot = Slot::node(name, child, cfg.node_spec(name));
                        events.info(0, &format!("started {} (pid {})", slot.name(), slot.pid()));
                        slots.push(slot);
                    }
                    Err(e) => {
                        stop(&mut slots, |_| true, GRACE);
                        close_viewer(&args.state_dir);
                        return Err(e.into());
                    }
                }
            }
        }
        let mut child = match launch::spawn(role, cfg.body, args, resume, 1) {
            Ok(c) => c,
            Err(e) => {
                stop(&mut slots, |_| true, GRACE);
                close_viewer(&args.state_dir);
                return Err(e.into());
            }
        };
        // Each observer reads the event log before the next process starts.
        let observers = slots.iter().filter(|s| s.role.observes()).count() + 1;
        if role.observes() && !launch::wait_for_observer(&mut child, events, node, observers) {
            eprintln!(
                "somnav: the {} did not come up; the run goes on without it",
                role.name()
            );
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
    let done = log.step();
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
    if want == BodyKind::Replay || slot.body == BodyKind::Replay {
        return refuse(format!(
            "swap {} → {} refused: a replay feeds a recorded run from its start to its end, \
             it is not swapped in or out",
            slot.body.name(),
            want.name()
        ));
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
    let before = slot.body;
    start_body(slot, want, first, args, cfg).map_err(|e| {
        let f = format!("cannot start {} for the swap: {e}", want.name());
        events.error(done, &f);
        f
    })?;
    slot.swapped_from = Some(before);
    Ok(SwapReply::done(first, &text))
}

/// Puts a new `body` into the body's `slot`, going on from step `first`.
fn start_body(
    slot: &mut Slot,
    body: BodyKind,
    first: u64,
    args: &LaunchArgs,
    cfg: &GraphConfig,
) -> anyhow::Result<()> {
    let child = launch::spawn(Role::Body, body, args, false, first)?;
    *slot = Slot::up(Role::Body, body, child, cfg.process(body.name()));
    Ok(())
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
fn supervise(
    slots: &mut [Slot],
    args: &LaunchArgs,
    cfg: &GraphConfig,
    log: &StepLog,
    events: &Events,
    logged: &mut LoggerWatch,
) -> Outcome {
    let now = Instant::now();
    let done = log.step();
    for s in slots.iter_mut() {
        if let Some(status) = s.exited() {
            // A process that gave up (a robot that never answered) is not restarted; a body
            // swapped in hands back to the one it replaced.
            if status.code() == Some(i32::from(EXIT_GAVE_UP))
                && let Some(back) = s.swapped_from
            {
                // Step last_seq + 1 was the failed body's and never happened: it stays a gap,
                // so no Q update spans the failed swap (the same body, the next step number
                // would close the pending transition across it).
                let first = log.last_seq + 2;
                let f = format!(
                    "{} gave up ({status}) after the swap: its reason is above; back to {} \
                     from step {first} (step {} never happened), the maps keep what they learnt",
                    s.name(),
                    back.name(),
                    first - 1
                );
                events.error(done, &f);
                if let Err(e) = start_body(s, back, first, args, cfg) {
                    let f = format!(
                        "cannot start {} again after the failed swap: {e}",
                        back.name()
                    );
                    events.error(done, &f);
                    return Outcome::Failed(f);
                }
                continue;
            }
            if status.code() == Some(i32::from(EXIT_GAVE_UP)) {
                let f = format!(
                    "{} gave up ({status}): its reason is above and in the event log; a \
                     restart would not help",
                    s.name()
                );
                events.error(done, &f);
                return Outcome::Failed(f);
            }
            match s.supervisor.on_exit(status.success(), now) {
                Verdict::Restart(wait) => {
                    if s.role == Role::Logger {
                        logged.retire();
                    }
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
                // Without its observers the graph goes on: what was recorded stays on disk.
                // A [[node]] of the user's is beside the graph: the graph goes on without it.
                Verdict::Done | Verdict::GiveUp(_) if s.role == Role::Node => {
                    let f = format!(
                        "[[node]] {} exited ({status}); the run goes on without it",
                        s.name()
                    );
                    if status.success() {
                        events.info(done, &f);
                    } else {
                        eprintln!("\rsomnav: {f}");
                        events.error(done, &f);
                    }
                    s.state = State::Gone;
                }
                Verdict::Done | Verdict::GiveUp(_) if s.role.observes() => {
                    let f = format!(
                        "the {} exited ({status}); the run goes on without it, what it \
                         recorded stays on disk",
                        s.name()
                    );
                    eprintln!("\rsomnav: {f}");
                    events.error(done, &f);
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
            // A restarted logger goes on in the next segment, from the step after the last
            // its predecessor recorded.
            let from = logged.total().last_step + 1;
            let started = match s.label {
                Some(name) => launch::spawn_node(name, args),
                None => launch::spawn(s.role, s.body, args, true, from),
            };
            match started {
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
    args: &LaunchArgs,
    slots: &mut [Slot],
    bridge: Option<&Bridge>,
    log: &StepLog,
    logged: &LoggerStats,
    started: Instant,
) -> GraphStatus {
    let m = log.window.means();
    let done = log.step();
    let mut st = GraphStatus {
        launcher_pid: std::process::id(),
        n_procs: slots.len().min(MAX_PROCS) as u32,
        step: done,
        uptime_s: started.elapsed().as_secs_f32(),
        steps_per_s: (log.rows as f64 / started.elapsed().as_secs_f64()) as f32,
        collisions_100: m.collisions_100 as f32,
        reward_100: m.reward_mean_100 as f32,
        gaps: log.gap_rows,
        logger_steps: logged.steps,
        logger_gaps: logged.gaps,
        map_size: log.map_size,
        ..GraphStatus::default()
    };
    if let Some(p) = &args.part {
        st.set_host(&p.name);
    }
    for (p, s) in st.procs.iter_mut().zip(slots.iter_mut()) {
        p.set_name(s.name());
        p.pid = s.pid();
        p.restarts = s.supervisor.total;
        p.alive = s.alive().into();
    }
    // The bridge is one more process of this host's part.
    if let Some(b) = bridge
        && let Some(p) = st.procs.get_mut(slots.len())
    {
        p.set_name(bridge::NAME);
        p.pid = b.pid();
        p.restarts = b.restarts();
        p.alive = (b.pid() != 0).into();
        st.n_procs += 1;
    }
    st
}

/// Runs the graph of `cfg` until `steps` steps are done, a stop is asked for, or a process
/// ends the run; writes `metrics.csv` into `out` if given.
pub fn run(
    args: &LaunchArgs,
    cfg: &GraphConfig,
    out: Option<&Path>,
    resume: bool,
) -> anyhow::Result<()> {
    let steps = args.last_step;
    let node = Node::open(&args.graph, "launcher", Role::Launcher)?;
    // Subscribe before any process starts, so no step's message is missed. A polling reader
    // (no listener): the Q-learner's notify never wakes the launcher, which takes the
    // decisions in batches, a 4096-deep buffer of them (160 ms at 25 000 steps/s).
    let actions = node.reader::<ActionMsg>(ActionMsg::MAX_BUFFER)?;
    // Before the processes too: each writer counts its readers among the subscribers it
    // waits for (`LaunchArgs::progress`). (Opened later, it made the launcher's own reader of
    // the actions miss tens of steps in 2 runs of 4.)
    let mut progress = Progress::open(&args.graph)?;
    let mut logged = LoggerWatch {
        inbox: node.subscriber::<LoggerStats>(1)?,
        last: LoggerStats::default(),
        restarts: 0,
    };
    let swaps = SwapServer::open(&node)?;
    // On several hosts, a swap asked where the body is not goes to where it is.
    let mut relay = args
        .part
        .as_ref()
        .map(|p| SwapRelay::open(&node, p))
        .transpose()?;
    let status_out = node.publisher::<GraphStatus>()?;
    let events = node.events()?;
    let condition = args
        .config
        .file_stem()
        .map_or("graph".into(), |s| s.to_string_lossy().into_owned());
    let mut log = StepLog::new(out, &condition, args.seed, steps, resume)?;
    // The bridge first: the graph's services reach the other hosts from the first step.
    let mut bridge = match &args.part {
        Some(p) => {
            let b = Bridge::start(
                &node,
                &args.state_dir,
                p,
                &cfg.zenoh,
                cfg.process(bridge::NAME),
            )?;
            // Its first port reads this host's events (to keep them for the other hosts
            // until the link is up): nothing is said before it listens, or for 3 s at most.
            let t0 = Instant::now();
            while events.readers() == 0 && t0.elapsed() < Duration::from_secs(3) {
                std::thread::sleep(Duration::from_millis(5));
            }
            events.announce(
                0,
                &format!(
                    "started {} (pid {}) for host '{}' to the others",
                    bridge::NAME,
                    b.pid(),
                    p.name
                ),
            );
            Some(b)
        }
        None => None,
    };
    let mut slots = match start(args, cfg, resume, &events, &node) {
        Ok(s) => s,
        Err(e) => {
            if let Some(b) = &mut bridge {
                b.stop(GRACE);
            }
            return Err(e);
        }
    };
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
    let mut last_status = started;
    let mut failure = None;
    let mut stall = StallWatch::new(Duration::from_secs_f64(cfg.stall_warn_s), started);
    let mut pause_said = false;
    loop {
        if log.drain(&actions, Duration::from_millis(20))?
            && let Some(d) = stall.progress(Instant::now())
        {
            let f = format!("steps again after {:.1} s", d.as_secs_f64());
            eprintln!("\rsomnav: {f}");
            events.info(log.step(), &f);
        }
        let mut swap_failed = None;
        let mut answer = |req: &SwapRequest| {
            swap(req, &mut slots, args, cfg, &log, &events).unwrap_or_else(|f| {
                swap_failed = Some(f.clone());
                SwapReply::refused(log.step(), &f)
            })
        };
        match relay.as_mut() {
            Some(r) if !r.runs_body => r.relay(&swaps, log.step(), &events)?,
            Some(r) => {
                swaps.serve_one(&mut answer)?;
                r.serve(&mut answer)?;
            }
            None => {
                swaps.serve_one(&mut answer)?;
            }
        }
        if swap_failed.is_some() {
            failure = swap_failed;
            break;
        }
        if log.reached_limit() || node.stopping() {
            break;
        }
        match supervise(&mut slots, args, cfg, &log, &events, &mut logged) {
            Outcome::Running => {}
            Outcome::Done => break,
            Outcome::Failed(f) => {
                failure = Some(f);
                break;
            }
        }
        if let Some(b) = &mut bridge
            && let Err(f) = b.supervise(Instant::now(), log.step(), &events)
        {
            failure = Some(f);
            break;
        }
        let seen = progress.poll()?;
        if paused(args, log.step(), &mut pause_said, &events) {
            // Held on purpose: no stall, and nothing to kill for it.
            stall.progress(Instant::now());
        } else if !slots.iter().any(Slot::restarting) {
            let now = Instant::now();
            let held = seen.held().and_then(|h| {
                let i = slots.iter().position(|s| s.role == h.role)?;
                Some((h, i))
            });
            if stall.check(now) {
                // A warning goes to stderr too.
                let who = match held {
                    Some((h, i)) => format!(
                        "the {} (pid {}) has the {} of step {} and has not answered it",
                        slots[i].name(),
                        slots[i].pid(),
                        h.input,
                        h.seq
                    ),
                    None => "one may be stopped or hung, waiting for readers that never came \
                             (--readers), or the body cannot move"
                        .into(),
                };
                events.warn(
                    log.step(),
                    &format!(
                        "no step for {:.1} s (last step {}) though every process runs: {who}",
                        cfg.stall_warn_s,
                        log.step()
                    ),
                );
            }
            if let Some((h, i)) = held {
                let slot = &mut slots[i];
                let name = slot.name();
                let stalled = stall.stalled_for(now).as_secs_f64();
                if slot
                    .supervisor
                    .hang_s()
                    .is_some_and(|limit| stalled >= limit)
                    && let State::Up(child) = &mut slot.state
                {
                    events.warn(
                        log.step(),
                        &format!(
                            "the {} (pid {}) held the {} of step {} for {stalled:.1} s without \
                             answering (hang_s): killed, to be restarted by its policy",
                            name,
                            child.id(),
                            h.input,
                            h.seq
                        ),
                    );
                    let _ = child.kill();
                    // Counted again from the kill: the restart gets its own time.
                    stall.progress(now);
                }
            }
        }
        if last_status.elapsed() >= Duration::from_millis(500) {
            last_status = Instant::now();
            logged.update()?;
            let st = status(
                args,
                &mut slots,
                bridge.as_ref(),
                &log,
                &logged.total(),
                started,
            );
            status_out.send(st)?;
            let restarts: u32 = slots.iter().map(|s| s.supervisor.total).sum();
            eprint!(
                "\rstep {:>8}  {:>7.0} steps/s  collisions/100 {:5.2}  reward {:+.3}  map {:>3}  restarts {restarts}  gaps {}   ",
                st.step, st.steps_per_s, st.collisions_100, st.reward_100, st.map_size, st.gaps
            );
            let _ = std::io::stderr().flush();
        }
    }
    // The last decisions in flight still complete steps.
    while let Some(a) = actions.try_recv()? {
        log.push(&a)?;
    }
    // The last status, as the run ends: a run shorter than the period still leaves one, and
    // `somnav status` and the raw recording see where it stopped.
    logged.update()?;
    status_out.send(status(
        args,
        &mut slots,
        bridge.as_ref(),
        &log,
        &logged.total(),
        started,
    ))?;
    let recording_failed = shut_down(args, &mut slots, &mut log, &mut logged, &events, started)?;
    // The bridge last: what the other hosts still need of this one's end goes out.
    if let Some(b) = &mut bridge {
        b.stop(GRACE);
    }
    if let Some(path) = log.finish(out)? {
        eprintln!("somnav: wrote {}", path.display());
    }
    match (cfg.body, cfg.replay.as_ref().map(|r| r.get_ref())) {
        (BodyKind::Replay, Some(r)) if r.follows_log() => eprintln!(
            "somnav: the learners trained from the log of {}: their checkpoints are in {} \
             (deploy them with --state-dir {} --resume)",
            r.raw.display(),
            args.state_dir.display(),
            args.state_dir.display()
        ),
        (BodyKind::Replay, Some(r)) => eprintln!(
            "somnav: {}",
            final_checkpoints(&args.state_dir, &r.raw.join(somnav_node::raw::FINAL))
        ),
        _ => {}
    }
    if let Some(f) = failure.or(recording_failed) {
        anyhow::bail!(f);
    }
    Ok(())
}

/// How the checkpoints in `state` compare, byte for byte, with those a recorded run ended
/// with (in `recorded`), as one line.
pub fn final_checkpoints(state: &Path, recorded: &Path) -> String {
    let Ok(rd) = std::fs::read_dir(recorded) else {
        return format!(
            "the recording has no final checkpoints ({} is missing: its recorder was killed \
             or ran without a state folder), so they cannot be compared",
            recorded.display()
        );
    };
    let mut names: Vec<String> = rd
        .flatten()
        .filter_map(|e| e.file_name().into_string().ok())
        .filter(|n| n.ends_with(".json"))
        .collect();
    names.sort();
    let (mut same, mut differ) = (Vec::new(), Vec::new());
    for n in &names {
        match (
            std::fs::read(recorded.join(n)),
            std::fs::read(state.join(n)),
        ) {
            (Ok(a), Ok(b)) if a == b => same.push(n.as_str()),
            _ => differ.push(n.as_str()),
        }
    }
    if differ.is_empty() && !same.is_empty() {
        format!(
            "the final checkpoints equal the recorded run's byte for byte ({})",
            same.join(", ")
        )
    } else if names.is_empty() {
        format!("the recording's {} holds no checkpoint", recorded.display())
    } else {
        format!(
            "the final checkpoints differ from the recorded run's: {} (in {}; equal: {})",
            differ.join(", "),
            recorded.display(),
            if same.is_empty() {
                "none".into()
            } else {
                same.join(", ")
            }
        )
    }
}

/// Stops the control loop (body first), lets the logger catch up with the last step, stops
/// it, closes the viewer it spawned, and reports how each process ended; what went wrong
/// with the recording, if anything (a failure of the run).
fn shut_down(
    args: &LaunchArgs,
    slots: &mut [Slot],
    log: &mut StepLog,
    logged: &mut LoggerWatch,
    events: &Events,
    started: Instant,
) -> anyhow::Result<Option<String>> {
    let secs = started.elapsed().as_secs_f64();
    let done = log.step();
    events.info(done, &format!("the graph stops after {done} steps"));
    for (name, status) in stop(slots, |s| !s.role.observes(), GRACE) {
        match status {
            Some(s) if s.success() => {}
            Some(s) => events.warn(done, &format!("{name} exited with {s}")),
            None => events.warn(done, &format!("{name} did not stop in time and was killed")),
        }
    }
    let logger = slots.iter_mut().find(|s| s.role == Role::Logger);
    let has_logger = logger.is_some();
    if let Some(l) = logger {
        // A logger that died and waits out its restart backoff is started now: it gives the
        // segment its predecessor left cut its footer, so the recording ends whole.
        if l.restarting() || l.exited().is_some() {
            let from = logged.total().last_step + 1;
            match launch::spawn(l.role, l.body, args, true, from) {
                Ok(child) => {
                    l.state = State::Up(child);
                    events.info(done, "restarted the logger for the end of the recording");
                }
                Err(e) => events.warn(done, &format!("cannot restart the logger: {e}")),
            }
        }
        // Its count goes with its publisher once it exits: wait for it first.
        let deadline = Instant::now() + Duration::from_secs(5);
        while logged.total().last_step < done && Instant::now() < deadline && l.alive() {
            if let Some(s) = logged.inbox.recv_timeout(Duration::from_millis(50))? {
                logged.last = s;
            }
        }
    }
    let mut logger_end = stop(slots, |s| s.role == Role::Logger, LOGGER_GRACE);
    // The recorder last: it records the others' last words (the logger's tally too).
    logger_end.extend(stop(slots, |s| s.role == Role::Recorder, GRACE));
    eprintln!(
        "\rsomnav: graph step {done} after {secs:.1} s ({:.0} steps/s), {} restarts; the \
         launcher saw {} steps, missed {} in {} gaps",
        log.rows as f64 / secs,
        slots.iter().map(|s| s.supervisor.total).sum::<u32>(),
        log.rows,
        log.missing,
        log.gap_rows,
    );
    if log.refused > 0 {
        eprintln!(
            "somnav: {} actions were garbage (an action index past the four moves, a NaN, an \
             unknown body or flag, a step from the past): not counted as steps; the motor's \
             event log says which",
            log.refused
        );
    }
    if has_logger {
        let t = logged.total();
        eprintln!(
            "somnav: the logger recorded the frames of {} steps and missed {} (to step {}), \
             and missed {} decisions; it was restarted {} times (each goes on in the \
             recording's next segment)",
            t.steps, t.gaps, t.last_step, t.decisions_missed, logged.restarts
        );
    }
    let mut failure = None;
    for (name, status) in logger_end {
        let what = if name == "recorder" {
            "the raw recording"
        } else {
            "the recording"
        };
        let f = match status {
            Some(s) if s.success() => continue,
            Some(s) if name == "recorder" => {
                format!("{name} exited with {s}: {what} may lack its last messages")
            }
            Some(s) => format!("{name} exited with {s}: {what} may lack its end"),
            None => format!(
                "{name} did not stop in time and was killed: the recording lacks its end \
                 (`rerun rrd verify` says so; `rerun rrd optimize` rewrites what it holds)"
            ),
        };
        eprintln!("somnav: {f}");
        failure = Some(f);
    }
    close_viewer(&args.state_dir);
    Ok(failure)
}

/// Ends the viewer the logger spawned for this run, unless the config keeps it open.
fn close_viewer(state_dir: &Path) {
    let Some(v) = SpawnedViewer::load(state_dir) else {
        return;
    };
    if v.keep {
        if v.alive() {
            eprintln!(
                "somnav: the viewer (pid {}) stays open at {} ([logger] keep_viewer); close it \
                 when done",
                v.pgid, v.url
            );
        }
        let _ = std::fs::remove_file(SpawnedViewer::path(state_dir));
    } else if !v.close(state_dir, GRACE) {
        eprintln!("somnav: the viewer (pid {}) did not end", v.pgid);
    }
}
