//! `somnav run`: start the graph, supervise it, answer swaps, publish its status, and stop
//! it in order. One [`Slot`] per process; the main loop is [`run`].

use crate::bridge::{self, Bridge};
use crate::launch::{self, LaunchArgs};
use crate::plan::Plan;
use crate::progress::Progress;
pub use crate::step_log::StepLog;

mod exits;
mod live_desk;
mod shutdown;
mod swaps;
mod watch;
use crate::supervise::{Slot, StallWatch, State};
use crate::swap_relay::SwapRelay;
use exits::{Outcome, Round};
use live_desk::LiveDesk;

mod checkpoints;
pub use shutdown::final_checkpoints;
use shutdown::{close_viewer, shut_down};
use somnav_node::Role;
use somnav_node::payload::{
    ActionMsg, GraphStatus, LearningCurves, LoggerStats, MAX_PROCS, Payload, ProcStatus,
};
use somnav_node::swap::SwapServer;
use somnav_node::{Events, Inbox, Node, Outbox};
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};
use swaps::serve_swaps;
use watch::{paused, status, status_line, watch_stall};

/// Leaves out the status line rewritten in place (`\r`): for a part started over ssh, whose
/// output is read line by line.
pub fn without_status_line() {
    watch::STATUS_LINE.store(false, std::sync::atomic::Ordering::Relaxed);
}

/// How long the processes get to stop before they are killed.
const GRACE: Duration = Duration::from_secs(2);

/// How long an observer gets: last of all, it closes its recording (the logger writes its
/// footer, a pass over the file: seconds for a million steps). The figure orphans have too.
fn close_grace() -> Duration {
    // Checked at the start (`prepare`).
    somnav_node::port::close_grace().unwrap_or(somnav_node::port::DEFAULT_CLOSE_GRACE)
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

/// Starts the plan's nodes in its start order; the logger's reader of the event log comes
/// first, so it records every start. On a graph on several hosts, the ring waits for the
/// bridge's link (see [`await_link`]).
fn start(
    plan: &Plan,
    events: &Events,
    node: &Node,
    mut bridge: Option<&mut Bridge>,
) -> anyhow::Result<Vec<Slot>> {
    let mut slots: Vec<Slot> = Vec::new();
    let mut linked = false;
    for p in plan.nodes.iter().filter(|p| p.kind.role != Role::BRIDGE) {
        let role = p.kind.role;
        // The ring and the [[node]]s start once the link is up.
        if !crate::declared::topology().observes(role) && !linked {
            linked = true;
            if let (Some(b), Some(host)) = (bridge.as_deref_mut(), &plan.host) {
                await_link(b, host, node, events);
            }
        }
        // The event log's readers before it starts (this host's bridge is one on a graph on
        // several hosts): an observer is up once there is one more.
        let readers_before = events.readers();
        let mut child = match launch::start(p, plan.resume, 1) {
            Ok(c) => c,
            Err(e) => {
                stop(&mut slots, |_| true, GRACE);
                close_viewer(&plan.state_dir);
                return Err(e.into());
            }
        };
        // Each observer reads the event log (its last reader opened) before the next
        // process starts.
        if crate::declared::topology().observes(role)
            && !launch::wait_for_observer(&mut child, events, node, readers_before + 1)
        {
            eprintln!(
                "somnav: the {} did not come up; the run goes on without it",
                role.name()
            );
        }
        let slot = Slot::up(p.clone(), child);
        events.info(0, &format!("started {} (pid {})", slot.name(), slot.pid()));
        slots.push(slot);
    }
    Ok(slots)
}

/// Waits ([`BRIDGE_READY`] at most) for the first link report of `host`'s bridge, which
/// follows the link's first discovery: every topic that leaves this host then has its
/// reader, the link, before its writer starts, so no writer waits out the link. After the
/// observers: what the bridge fetches of the other hosts' events meanwhile reaches them.
fn await_link(b: &mut Bridge, host: &str, node: &Node, events: &Events) {
    if !b.wait_first_report(BRIDGE_READY, node, events) && !node.stopping() {
        eprintln!(
            "somnav: the bridge of host '{host}' has not reported its link after {} s: this \
             host's processes start without it (their writers wait 5 s for it; its lines \
             above say why)",
            BRIDGE_READY.as_secs()
        );
    }
}

/// Stops the slots `which` selects in the reverse of their start order (the body first, so
/// no new step begins; the motor last, so its final stop goes out), within [`GRACE`]; the
/// exit status of each, in stop order (`None`: killed).
fn stop(
    slots: &mut [Slot],
    which: impl Fn(&Slot) -> bool,
    grace: Duration,
) -> Vec<(String, Option<std::process::ExitStatus>)> {
    let deadline = Instant::now() + grace;
    let mut out = Vec::new();
    for s in slots.iter_mut().rev().filter(|s| which(s)) {
        let name = s.name().to_string();
        if let State::Up(child) = &mut s.state {
            out.push((name, launch::stop(child, deadline)));
        }
        s.state = State::Gone;
    }
    out
}

/// How long the launcher waits for its bridge's first link report before it starts this
/// host's processes regardless (0.1-0.3 s on one machine; seconds for a Zenoh session on a
/// loaded one).
const BRIDGE_READY: Duration = Duration::from_secs(20);

/// Starts this host's bridge, for a graph on several hosts, and waits (3 s at most) for its
/// first port, which keeps this host's events for the others until the link is up.
fn start_bridge(plan: &Plan, node: &Node, events: &Events) -> anyhow::Result<Option<Bridge>> {
    let (Some(host), Some(b)) = (
        &plan.host,
        plan.nodes.iter().find(|n| n.kind.role == Role::BRIDGE),
    ) else {
        return Ok(None);
    };
    let b = Bridge::start(node, b.clone(), host)?;
    let t0 = Instant::now();
    while events.readers() == 0 && t0.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(5));
    }
    events.announce(
        0,
        &format!(
            "started {} (pid {}) for host '{host}' to the others",
            bridge::NAME,
            b.pid(),
        ),
    );
    Ok(Some(b))
}

/// What a replay's end means: where the learners trained from the log are, or how the
/// checkpoints compare with those the recorded run ended with.
fn replay_words(plan: &Plan) {
    match plan.replay() {
        Some(r) if r.follows_log() => eprintln!(
            "somnav: the learners trained from the log of {}: their checkpoints are in {} \
             (deploy them with --state-dir {} --resume)",
            r.raw.display(),
            plan.state_dir.display(),
            plan.state_dir.display()
        ),
        Some(r) => eprintln!(
            "somnav: {}",
            final_checkpoints(&plan.state_dir, &r.raw.join(somnav_node::raw::FINAL))
        ),
        None => {}
    }
}

/// How many changes the schedule held past the run's end, and the first few of them (a
/// schedule of thousands is not said whole).
fn never_applied(never: &[String]) -> String {
    const SHOWN: usize = 5;
    let first = never[..never.len().min(SHOWN)].join(", ");
    let more = match never.len().saturating_sub(SHOWN) {
        0 => String::new(),
        n => format!(" and {n} more"),
    };
    format!(
        "the run ended before {} of its scheduled changes: {first}{more}",
        never.len()
    )
}

/// The launcher's first line: the graph, its mode and seed, the processes, the state folder.
fn say_started(plan: &Plan, slots: &[Slot]) {
    let names: Vec<&str> = slots.iter().map(Slot::name).collect();
    eprintln!(
        "somnav: graph '{}' ({:?}, seed {}) from {}: {}; state in {}",
        plan.graph,
        plan.mode,
        plan.seed,
        plan.config.display(),
        names.join(", "),
        plan.state_dir.display()
    );
}

/// Runs the graph of `plan` until `steps` steps are done, a stop is asked for, or a process
/// ends the run; writes `metrics.csv` into `out` if given.
pub fn run(plan: &Plan, args: &LaunchArgs, out: Option<&Path>) -> anyhow::Result<()> {
    let mut g = Running::start(plan, args, out)?;
    let failure = loop {
        match g.round() {
            Ok(None) => {}
            Ok(Some(end)) => break end,
            Err(e) => break Some(format!("{e:#}")),
        }
    };
    g.finish(out, failure)
}

/// A started graph: the launcher's own ports, the step log, and one slot per process.
struct Running<'a> {
    plan: &'a Plan,
    args: &'a LaunchArgs,
    node: Node,
    actions: Inbox<ActionMsg>,
    progress: Progress,
    logged: LoggerWatch,
    swaps: SwapServer,
    relay: Option<SwapRelay>,
    desk: LiveDesk,
    status_out: Outbox<GraphStatus>,
    /// The run's learning so far, sent with each status (the monitor's curves).
    curves_out: Outbox<LearningCurves>,
    events: Events,
    log: StepLog,
    bridge: Option<Bridge>,
    slots: Vec<Slot>,
    started: Instant,
    last_status: Instant,
    stall: StallWatch,
    pause_said: u64,
}

impl<'a> Running<'a> {
    /// Opens the launcher's ports, then starts the bridge and the processes.
    fn start(
        plan: &'a Plan,
        args: &'a LaunchArgs,
        out: Option<&Path>,
    ) -> anyhow::Result<Running<'a>> {
        let resume = plan.resume;
        let node = Node::open(&args.graph, "launcher", Role::LAUNCHER)?;
        // Subscribe before any process starts, so no step's message is missed. A polling
        // reader (no listener): the Q-learner's notify never wakes the launcher, which takes
        // the decisions in batches, a 4096-deep buffer of them (160 ms at 25 000 steps/s).
        let actions = node.reader::<ActionMsg>(ActionMsg::MAX_BUFFER)?;
        // Before the processes too: each writer counts its readers among the subscribers it
        // waits for (`LaunchArgs::progress`). (Opened later, it made the launcher's own reader
        // of the actions miss tens of steps in 2 runs of 4.)
        let progress = Progress::open(&args.graph)?;
        let logged = LoggerWatch {
            inbox: node.subscriber::<LoggerStats>(1)?,
            last: LoggerStats::default(),
            restarts: 0,
        };
        let swaps = SwapServer::open(&node)?;
        // On several hosts, a swap asked where the body is not goes to where it is.
        let relay = args
            .part
            .as_ref()
            .map(|p| SwapRelay::open(&node, p))
            .transpose()?;
        let desk = LiveDesk::open(&node)?;
        let status_out = node.publisher::<GraphStatus>()?;
        let curves_out = node.publisher::<LearningCurves>()?;
        let events = node.events()?;
        let condition = args
            .config
            .file_stem()
            .map_or("graph".into(), |s| s.to_string_lossy().into_owned());
        let schedule = match args.tables.get("change") {
            Some(v) => somnav_node::live::flatten(&serde_json::from_value::<
                Vec<somnav_node::live::ChangeSpec>,
            >(v.clone())?),
            None => Vec::new(),
        };
        let robots = args.fleet().into_iter().map(|r| r.name).collect();
        let log = StepLog::new(
            out,
            (&condition, args.seed),
            (args.last_step, resume),
            schedule,
            robots,
        )?;
        // The bridge first: the graph's services reach the other hosts from the first step.
        let mut bridge = start_bridge(plan, &node, &events)?;
        let slots = match start(plan, &events, &node, bridge.as_mut()) {
            Ok(s) => s,
            Err(e) => {
                if let Some(b) = &mut bridge {
                    b.stop(GRACE);
                }
                return Err(e);
            }
        };
        say_started(plan, &slots);
        let started = Instant::now();
        Ok(Running {
            plan,
            args,
            node,
            actions,
            progress,
            logged,
            swaps,
            relay,
            desk,
            status_out,
            curves_out,
            events,
            log,
            bridge,
            slots,
            started,
            last_status: started,
            stall: StallWatch::new(Duration::from_secs_f64(plan.stall_warn_s), started),
            pause_said: 0,
        })
    }

    /// One round of the launcher's loop: the steps completed, swaps answered, exits judged,
    /// stalls watched, the status published. `Some` when the run ends: why it failed, if it
    /// did.
    fn round(&mut self) -> anyhow::Result<Option<Option<String>>> {
        let args = self.args;
        self.node.report();
        if self.log.drain(&self.actions, Duration::from_millis(20))?
            && let Some(d) = self.stall.progress(Instant::now())
        {
            let f = format!("steps again after {:.1} s", d.as_secs_f64());
            eprintln!("\rsomnav: {f}");
            self.events.info(self.log.step(), &f);
        }
        let (slots, log, events) = (&mut self.slots, &self.log, &self.events);
        if let Some(f) = serve_swaps(
            &self.swaps,
            self.relay.as_mut(),
            slots,
            self.plan,
            log,
            events,
        )? {
            return Ok(Some(Some(f)));
        }
        // A live change that cannot be answered must not end the run: its client says so.
        if let Err(e) = self
            .desk
            .serve(self.plan, &mut self.log, &mut self.slots, &self.events)
        {
            self.events.warn(
                self.log.step(),
                &format!("a live change went unanswered: {e:#}"),
            );
        }
        if self.log.reached_limit() || self.node.stopping() {
            return Ok(Some(None));
        }
        let round = Round {
            plan: self.plan,
            args,
            log: &self.log,
            events: &self.events,
        };
        match exits::supervise(&mut self.slots, &round, &mut self.logged) {
            Outcome::Running => {}
            Outcome::Done => return Ok(Some(None)),
            Outcome::Failed(f) => return Ok(Some(Some(f))),
            Outcome::RobotGone(robot) => self.log.gone(&robot)?,
        }
        if let Some(b) = &mut self.bridge
            && let Err(f) = b.supervise(Instant::now(), self.log.step(), &self.events)
        {
            return Ok(Some(Some(f)));
        }
        let seen = self.progress.poll()?;
        if paused(args, self.log.step(), &mut self.pause_said, &self.events) {
            // Held on purpose: no stall, and nothing to kill for it.
            self.stall.progress(Instant::now());
        } else if !self.slots.iter().any(Slot::restarting) {
            let (slots, stall) = (&mut self.slots, &mut self.stall);
            watch_stall(
                slots,
                &seen,
                stall,
                self.plan.stall_warn_s,
                &self.log,
                &self.events,
            );
        }
        if self.last_status.elapsed() >= Duration::from_millis(500) {
            self.last_status = Instant::now();
            let st = self.publish_status()?;
            status_line(&st, &self.slots);
        }
        Ok(None)
    }

    /// Sends the graph's status (`somnav status`, the raw recording) and returns it.
    fn publish_status(&mut self) -> anyhow::Result<GraphStatus> {
        self.logged.update()?;
        let st = status(
            self.args,
            &mut self.slots,
            self.bridge.as_ref(),
            &self.log,
            &self.logged.total(),
            self.started,
        );
        self.status_out.send(st)?;
        let mut curves = self.log.curves;
        curves.set_host(st.host());
        self.curves_out.send(curves)?;
        Ok(st)
    }

    /// Stops the graph in order, writes `metrics.csv` into `out`, and fails with `failure`
    /// (or the recording's failure) if there is one.
    fn finish(mut self, out: Option<&Path>, failure: Option<String>) -> anyhow::Result<()> {
        // The last decisions in flight still complete steps.
        while let Some(a) = self.actions.try_recv()? {
            self.log.push(&a)?;
        }
        // The last status, as the run ends: a run shorter than the period still leaves one,
        // and `somnav status` and the raw recording see where it stopped. Not sent, it must
        // not keep the graph from being stopped.
        if let Err(e) = self.publish_status() {
            eprintln!("somnav: warning: the last status was not sent: {e:#}");
        }
        // What the owners applied is recorded before they stop.
        if let Err(e) = self.desk.settle(&mut self.log, &self.events) {
            eprintln!("somnav: warning: the last live changes' answers were not heard: {e:#}");
        }
        let recording_failed = shut_down(
            self.args,
            &mut self.slots,
            &mut self.log,
            &mut self.logged,
            &self.events,
            self.started,
        )?;
        // The bridge last: what the other hosts still need of this one's end goes out.
        if let Some(b) = &mut self.bridge {
            b.stop(GRACE);
        }
        let mut written = self.log.finish(out)?;
        written.never.extend(self.desk.unreached());
        for path in written.metrics.iter().chain(&written.changes) {
            eprintln!("somnav: wrote {}", path.display());
        }
        if !written.never.is_empty() {
            eprintln!("somnav: {}", never_applied(&written.never));
        }
        for r in &written.refused {
            eprintln!(
                "somnav: a scheduled change was refused when it came (no row in changes.csv): {r}"
            );
        }
        for said in crate::node_output::summary(&self.args.state_dir) {
            eprintln!("somnav: {said}");
        }
        replay_words(self.plan);
        if let Some(f) = failure.or(recording_failed) {
            anyhow::bail!(f);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_changes_a_run_ended_before_are_counted_and_the_first_five_named() {
        let never: Vec<String> = (1..=7)
            .map(|i| format!("rate_hz = {i} at step {i}"))
            .collect();
        assert_eq!(
            super::never_applied(&never[..2]),
            "the run ended before 2 of its scheduled changes: rate_hz = 1 at step 1, rate_hz = 2 at step 2"
        );
        let said = super::never_applied(&never);
        assert!(said.starts_with("the run ended before 7 of its scheduled changes: rate_hz = 1"));
        assert!(said.ends_with("rate_hz = 5 at step 5 and 2 more"), "{said}");
    }
}
