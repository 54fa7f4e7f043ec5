//! `somnav run`: start the graph, supervise it, answer swaps, publish its status, and stop
//! it in order. One [`Slot`] per process; the main loop is [`run`].

use crate::bridge::{self, Bridge};
use crate::graph_config::{BodyKind, GraphConfig};
use crate::launch::{self, LaunchArgs};
use crate::progress::Progress;
pub use crate::step_log::StepLog;

mod shutdown;
mod watch;
use crate::supervise::{Slot, StallWatch, State, Verdict};
use crate::swap_relay::SwapRelay;
pub use shutdown::final_checkpoints;
use shutdown::{close_viewer, shut_down};
use somnav_node::Role;
use somnav_node::args::EXIT_GAVE_UP;
use somnav_node::payload::{
    ActionMsg, GraphStatus, LoggerStats, MAX_PROCS, Payload, SwapReply, SwapRequest,
};
use somnav_node::swap::SwapServer;
use somnav_node::{Events, Inbox, Node};
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};
use watch::{paused, status, status_line, watch_stall};

/// How long the processes get to stop before they are killed.
const GRACE: Duration = Duration::from_secs(2);

/// How long the logger gets: last of all, it closes the recording and writes its footer (a
/// pass over the file: seconds for a million steps).
const LOGGER_GRACE: Duration = Duration::from_secs(120);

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
                // A process of the loop ends by itself only where its work ends (a replay at
                // its recording's end): one that exits before the run's last step, though it
                // succeeded, ends the run short.
                Verdict::Done => match args.last_step.filter(|&n| done < n) {
                    Some(n) if s.body != BodyKind::Replay || s.role != Role::Body => {
                        let f = format!(
                            "{} exited ({status}) at step {done} of {n}: a process of the \
                             control loop runs until the launcher stops it, so the run ends \
                             short (a program of yours in a role's place must not end by itself)",
                            s.name()
                        );
                        events.error(done, &f);
                        return Outcome::Failed(f);
                    }
                    _ => {
                        events.info(
                            done,
                            &format!("{} exited ({status}): the run ends", s.name()),
                        );
                        return Outcome::Done;
                    }
                },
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

/// Starts this host's bridge, for a graph on several hosts, and waits (3 s at most) for its
/// first port, which keeps this host's events for the others until the link is up.
fn start_bridge(
    args: &LaunchArgs,
    cfg: &GraphConfig,
    node: &Node,
    events: &Events,
) -> anyhow::Result<Option<Bridge>> {
    let (Some(p), Some(plan)) = (&args.part, args.bridge_node()) else {
        return Ok(None);
    };
    let b = Bridge::start(node, plan, p, &cfg.zenoh, cfg.process(bridge::NAME))?;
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
    Ok(Some(b))
}

/// What a replay's end means: where the learners trained from the log are, or how the
/// checkpoints compare with those the recorded run ended with.
fn replay_words(args: &LaunchArgs, cfg: &GraphConfig) {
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
}

/// Answers the swap requests that came (or relays them to the host that runs the body); why
/// the run must end, if a swap failed in a way it cannot go on from.
fn serve_swaps(
    swaps: &SwapServer,
    relay: Option<&mut SwapRelay>,
    slots: &mut [Slot],
    args: &LaunchArgs,
    cfg: &GraphConfig,
    log: &StepLog,
    events: &Events,
) -> anyhow::Result<Option<String>> {
    let mut swap_failed = None;
    let mut answer = |req: &SwapRequest| {
        swap(req, slots, args, cfg, log, events).unwrap_or_else(|f| {
            swap_failed = Some(f.clone());
            SwapReply::refused(log.step(), &f)
        })
    };
    match relay {
        Some(r) if !r.runs_body => r.relay(swaps, log.step(), events)?,
        Some(r) => {
            swaps.serve_one(&mut answer)?;
            r.serve(&mut answer)?;
        }
        None => {
            swaps.serve_one(&mut answer)?;
        }
    }
    Ok(swap_failed)
}

/// The launcher's first line: the graph, its mode and seed, the processes, the state folder.
fn say_started(args: &LaunchArgs, cfg: &GraphConfig, slots: &[Slot]) {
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
    let mut bridge = start_bridge(args, cfg, &node, &events)?;
    let mut slots = match start(args, cfg, resume, &events, &node) {
        Ok(s) => s,
        Err(e) => {
            if let Some(b) = &mut bridge {
                b.stop(GRACE);
            }
            return Err(e);
        }
    };
    say_started(args, cfg, &slots);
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
        if let Some(f) = serve_swaps(&swaps, relay.as_mut(), &mut slots, args, cfg, &log, &events)?
        {
            failure = Some(f);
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
            watch_stall(&mut slots, &seen, &mut stall, cfg, &log, &events);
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
            status_line(&st, &slots);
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
    replay_words(args, cfg);
    if let Some(f) = failure.or(recording_failed) {
        anyhow::bail!(f);
    }
    Ok(())
}
