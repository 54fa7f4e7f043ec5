//! The graph's control messages: the event log, the launcher's status, swap requests and their
//! answers, the logger's counts. None of them is on the per-step ring.

use super::{BodyKind, Flag, MAX_NODES, MAX_ROBOTS, Payload, put_text, text_of};
use iceoryx2::prelude::ZeroCopySend;

/// Processes a status can describe: a fleet of [`MAX_ROBOTS`] robots' bodies and motors, the
/// maps, the observers, a bridge and the `[[node]]`s.
pub const MAX_PROCS: usize = 32;

/// One process of the graph, as the launcher sees it.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("somnav::ProcStatus@13")]
#[repr(C)]
pub struct ProcStatus {
    /// Role name, NUL-padded UTF-8 (`sim`, `q-learner`, ...).
    pub name: [u8; 16],
    /// OS process id (0 while waiting for a restart).
    pub pid: u32,
    /// Restarts so far.
    pub restarts: u32,
    /// Whether it runs.
    pub alive: Flag,
    /// Where it is: [`ProcStatus::UP`], [`ProcStatus::RESTARTING`] or [`ProcStatus::GONE`].
    pub state: u32,
    /// For one restarting: in how many milliseconds it starts again.
    pub restart_in_ms: u32,
}

impl ProcStatus {
    /// It runs.
    pub const UP: u32 = 0;
    /// It exited and starts again after its backoff.
    pub const RESTARTING: u32 = 1;
    /// It ended for good (its policy said so) without ending the run.
    pub const GONE: u32 = 2;

    /// Its state as a word for a table: `up`, `restarting in 0.4 s`, `gone`.
    pub fn state_text(&self) -> String {
        match self.state {
            ProcStatus::UP if self.alive.is_yes() => "up".into(),
            ProcStatus::RESTARTING => {
                format!(
                    "restarting in {:.1} s",
                    f64::from(self.restart_in_ms) / 1000.0
                )
            }
            ProcStatus::GONE => "gone".into(),
            _ => "down".into(),
        }
    }

    /// The role name.
    pub fn name(&self) -> &str {
        text_of(&self.name)
    }

    /// Sets the role name (cut to 16 bytes).
    pub fn set_name(&mut self, n: &str) {
        put_text(&mut self.name, n);
    }
}

/// One robot of a fleet, as the launcher's record of its steps has it (`metrics.csv`'s rows of
/// the robot).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("somnav::RobotStatus@13")]
#[repr(C)]
pub struct RobotStatus {
    /// The robot's name in the fleet, NUL-padded UTF-8.
    pub name: [u8; 16],
    /// Its last completed step (0 before its first).
    pub step: u64,
    /// Its steps missing from the record (its gap rows' steps).
    pub missing: u64,
    /// Its collisions per 100 steps, mean reward and share of "straight ahead", over its
    /// last 100 steps.
    pub collisions_100: f32,
    pub reward_100: f32,
    pub forward_100: f32,
    /// The body it is ([`BodyKind`]: `sim`, `khepera`).
    pub body: BodyKind,
    /// Whether it left the fleet (its body given up for good): the others go on without it.
    pub gone: Flag,
}

impl RobotStatus {
    /// What the status shows of its body: the body, or `gone`.
    pub fn body_shown(&self) -> &'static str {
        if self.gone.is_yes() {
            "gone"
        } else {
            self.body.name()
        }
    }

    /// The robot's name.
    pub fn name(&self) -> &str {
        text_of(&self.name)
    }

    /// Sets the robot's name (cut to 16 bytes).
    pub fn set_name(&mut self, n: &str) {
        put_text(&mut self.name, n);
    }
}

/// The running graph as the launcher publishes it twice a second and once as the run ends,
/// for `somnav status` and the raw recording.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("somnav::GraphStatus@13")]
#[repr(C)]
pub struct GraphStatus {
    /// Launcher's pid.
    pub launcher_pid: u32,
    /// Number of used entries in `procs`.
    pub n_procs: u32,
    /// Completed steps.
    pub step: u64,
    /// Seconds since the start.
    pub uptime_s: f32,
    /// Steps per second since the start.
    pub steps_per_s: f32,
    /// Collisions per 100 steps over the last 100 steps.
    pub collisions_100: f32,
    /// Mean reward over the last 100 steps.
    pub reward_100: f32,
    /// Breaks in the step sequence seen by the launcher.
    pub gaps: u64,
    /// Steps the logger has recorded (0 without a logger).
    pub logger_steps: u64,
    /// Steps the logger missed (breaks in its frame sequence).
    pub logger_gaps: u64,
    /// The processes.
    pub procs: [ProcStatus; MAX_PROCS],
    /// Neurons of the sensory map at the last completed step (a growing map's size).
    pub map_size: u32,
    /// The host this launcher runs the graph's part of (`[hosts.<name>]`), NUL-padded UTF-8;
    /// empty on a graph on one host. Tells the launchers of one graph apart in `somnav status`.
    pub host: [u8; 16],
    /// The temperature T of the newest decision (eq. 4).
    pub temperature: f32,
    /// Share of "straight ahead" among the last 100 decisions.
    pub forward_100: f32,
    /// A fleet's robots in use in `robots` (0: one robot, whose figures are the graph's).
    pub n_robots: u32,
    /// A fleet's robots, in the fleet's order.
    pub robots: [RobotStatus; MAX_ROBOTS],
}

impl GraphStatus {
    /// A fleet's robots (none for one robot).
    pub fn robots(&self) -> &[RobotStatus] {
        &self.robots[..(self.n_robots as usize).min(MAX_ROBOTS)]
    }

    /// The host name (empty on one host).
    pub fn host(&self) -> &str {
        text_of(&self.host)
    }

    /// Sets the host name (cut to 16 bytes).
    pub fn set_host(&mut self, h: &str) {
        put_text(&mut self.host, h);
    }
}

impl Payload for GraphStatus {
    const TOPIC: &'static str = "status";
}

/// The link from one host of a graph to another, as that host's bridge sees it, published
/// once a second (and at each change) for `somnav status` and the launcher.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("somnav::LinkStatus@13")]
#[repr(C)]
pub struct LinkStatus {
    /// The bridge's host, NUL-padded UTF-8.
    pub host: [u8; 16],
    /// The host at the other end (empty while none ever answered).
    pub peer: [u8; 16],
    /// Whether the peer answered the last probe.
    pub up: Flag,
    /// Times the link went down since the bridge started.
    pub downs: u32,
    /// Round trip of the last probe over Zenoh, microseconds (0 while down).
    pub rtt_us: u32,
    /// Median round trip of the last 64 probes, microseconds.
    pub rtt_median_us: u32,
    /// Probes sent since the bridge started.
    pub probes: u64,
    /// Milliseconds since the link last changed state (up or down).
    pub since_ms: u64,
    /// 99th percentile of the last 64 round trips, microseconds.
    pub rtt_p99_us: u32,
}

impl LinkStatus {
    /// The bridge's host.
    pub fn host(&self) -> &str {
        text_of(&self.host)
    }

    /// The host at the other end.
    pub fn peer(&self) -> &str {
        text_of(&self.peer)
    }

    /// Sets both host names (each cut to 16 bytes).
    pub fn set_hosts(&mut self, host: &str, peer: &str) {
        put_text(&mut self.host, host);
        put_text(&mut self.peer, peer);
    }
}

impl Payload for LinkStatus {
    const TOPIC: &'static str = "link";
}

/// How serious an [`Event`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, ZeroCopySend)]
#[repr(C)]
pub struct Level(pub u32);

impl Level {
    /// Something normal happened (a start, a checkpoint).
    pub const INFO: Level = Level(0);
    /// Something went wrong and was handled (a restart, a retry, a resent frame).
    pub const WARN: Level = Level(1);
    /// Something failed for good (a process given up, a checkpoint that cannot be written).
    pub const ERROR: Level = Level(2);

    /// The level as Rerun's text-log levels name it; a value no process sends reads as an
    /// error, so it is not overlooked.
    pub fn name(self) -> &'static str {
        match self {
            Level::INFO => "INFO",
            Level::WARN => "WARN",
            _ => "ERROR",
        }
    }
}

/// Longest event text, bytes.
pub const EVENT_TEXT: usize = 240;

/// A line of the graph's event log: starts, restarts, swaps, faults, checkpoints. Any process
/// may publish one; the logger records them as a text log on the step timeline.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::Event@13")]
#[repr(C)]
pub struct Event {
    /// The step it happened at (as far as the sender knows).
    pub step: u64,
    /// How serious it is.
    pub level: Level,
    /// The sending process's name (its role: `sim`, `q-learner`, `launcher` …), NUL-padded UTF-8.
    pub process: [u8; 16],
    /// The sender's host in a graph on several (`[hosts.<name>]`), NUL-padded; empty on one
    /// machine.
    pub host: [u8; 16],
    /// The sender's process id: with the host and the number, the event's identity.
    pub pid: u32,
    /// The sender's count of its events, from 0: a reader sees a duplicate (a copy resent
    /// after an outage) and a gap (an event that never came) by it.
    pub number: u32,
    /// What happened, NUL-padded UTF-8.
    pub text: [u8; EVENT_TEXT],
}

impl Payload for Event {
    const TOPIC: &'static str = "event";
    /// Every process may report.
    const MAX_PUBLISHERS: usize = MAX_NODES;
}

/// Who sent an event and its number: unique in a run, across hosts and restarts.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct EventKey {
    /// The sender's host (empty on one machine).
    pub host: String,
    /// The sender's process id.
    pub pid: u32,
    /// The sender's count of its events.
    pub number: u32,
}

impl Event {
    /// An event of process `process` at step `step`; the text is cut to [`EVENT_TEXT`] bytes.
    pub fn new(step: u64, level: Level, process: &str, text: &str) -> Event {
        let mut e = Event {
            step,
            level,
            process: [0; 16],
            host: [0; 16],
            pid: 0,
            number: 0,
            text: [0; EVENT_TEXT],
        };
        put_text(&mut e.process, process);
        put_text(&mut e.text, text);
        e
    }

    /// The event as sent by process `pid` on `host`, its `number`-th.
    pub fn from_origin(mut self, host: &str, pid: u32, number: u32) -> Event {
        put_text(&mut self.host, host);
        self.pid = pid;
        self.number = number;
        self
    }

    /// The sender's role name.
    pub fn process(&self) -> &str {
        text_of(&self.process)
    }

    /// The sender's host (empty on one machine).
    pub fn host(&self) -> &str {
        text_of(&self.host)
    }

    /// Who sent it and its number.
    pub fn key(&self) -> EventKey {
        EventKey {
            host: self.host().to_string(),
            pid: self.pid,
            number: self.number,
        }
    }

    /// Its sender as people read it: the role, and the host on a graph on several
    /// (`launcher@robot`).
    pub fn sender(&self) -> String {
        match self.host() {
            "" => self.process().to_string(),
            h => format!("{}@{h}", self.process()),
        }
    }

    /// What happened.
    pub fn text(&self) -> &str {
        text_of(&self.text)
    }

    /// The level as Rerun's text-log levels name it.
    pub fn level_name(&self) -> &'static str {
        self.level.name()
    }
}

/// `somnav swap` to the launcher of a running graph: replace the body with another.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("somnav::SwapRequest@13")]
#[repr(C)]
pub struct SwapRequest {
    /// The body wanted.
    pub body: BodyKind,
    /// The requester's pid (for the event log).
    pub from_pid: u32,
    /// The robot whose body it is, NUL-padded: a fleet's robot by name; empty for the lone
    /// robot.
    pub robot: [u8; 16],
}

impl SwapRequest {
    /// The request-response service's topic (a swap is asked and answered, not broadcast).
    pub const TOPIC: &'static str = "swap";

    /// The request of pid `from_pid` to put robot `robot` (none: the lone robot) in `body`.
    pub fn new(body: BodyKind, robot: Option<&str>, from_pid: u32) -> SwapRequest {
        let mut r = SwapRequest {
            body,
            from_pid,
            robot: [0; 16],
        };
        put_text(&mut r.robot, robot.unwrap_or(""));
        r
    }

    /// The robot named, if any (none: the lone robot).
    pub fn robot(&self) -> Option<&str> {
        Some(text_of(&self.robot)).filter(|r| !r.is_empty())
    }
}

/// Longest text of a [`SwapReply`], bytes.
pub const REPLY_TEXT: usize = 200;

/// The launcher's answer to a [`SwapRequest`]: swapped at a step, or refused and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("somnav::SwapReply@13")]
#[repr(C)]
pub struct SwapReply {
    /// The first step of the new body (done), or the step the graph was at (refused).
    pub step: u64,
    /// Whether the body was swapped.
    pub done: Flag,
    /// What happened, NUL-padded UTF-8.
    pub text: [u8; REPLY_TEXT],
}

impl Default for SwapReply {
    fn default() -> Self {
        SwapReply {
            step: 0,
            done: Flag::NO,
            text: [0; REPLY_TEXT],
        }
    }
}

impl SwapReply {
    /// The body was swapped; the new one starts at `step`.
    pub fn done(step: u64, text: &str) -> SwapReply {
        let mut r = SwapReply {
            step,
            done: Flag::YES,
            ..SwapReply::default()
        };
        put_text(&mut r.text, text);
        r
    }

    /// The swap was refused at `step`, for the reason `why`.
    pub fn refused(step: u64, why: &str) -> SwapReply {
        let mut r = SwapReply {
            step,
            ..SwapReply::default()
        };
        put_text(&mut r.text, why);
        r
    }

    /// What happened.
    pub fn text(&self) -> &str {
        text_of(&self.text)
    }
}

/// A swap asked of a launcher whose host does not run the body, carried to the launcher of
/// the host that does: the link between hosts carries publish-subscribe, not
/// request-response, so the asking launcher holds its client's request and relays it.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::SwapOrder@13")]
#[repr(C)]
pub struct SwapOrder {
    /// Unique in the run (the asking launcher's pid and count): its answer names it.
    pub id: u64,
    /// The asking launcher's host, NUL-padded.
    pub from_host: [u8; 16],
    /// What its client asked.
    pub request: SwapRequest,
}

impl SwapOrder {
    /// The order `id` of the launcher on `host` for `request`.
    pub fn new(id: u64, host: &str, request: SwapRequest) -> SwapOrder {
        let mut o = SwapOrder {
            id,
            from_host: [0; 16],
            request,
        };
        put_text(&mut o.from_host, host);
        o
    }

    /// The asking launcher's host.
    pub fn from_host(&self) -> &str {
        text_of(&self.from_host)
    }
}

impl Payload for SwapOrder {
    const TOPIC: &'static str = "swap_order";
}

/// The answer of the launcher that runs the body to a [`SwapOrder`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::SwapAnswer@13")]
#[repr(C)]
pub struct SwapAnswer {
    /// The order's id.
    pub id: u64,
    /// What the asking launcher hands its client.
    pub reply: SwapReply,
}

impl Payload for SwapAnswer {
    const TOPIC: &'static str = "swap_answer";
}

/// What the logger has recorded so far, published for the launcher's status.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("somnav::LoggerStats@13")]
#[repr(C)]
pub struct LoggerStats {
    /// Steps whose frame is recorded.
    pub steps: u64,
    /// Steps whose frame was missed, from the first the logger saw to its last: with
    /// `steps` they add up to every step of that span.
    pub gaps: u64,
    /// The last step whose frame is recorded.
    pub last_step: u64,
    /// Decisions (actions) missed over the same span.
    pub decisions_missed: u64,
}

impl Payload for LoggerStats {
    const TOPIC: &'static str = "logger_stats";
}

/// A move asked by an operator (`tools/python-examples/remote.py`), for a graph whose config
/// takes them (`[teleop] enabled = true`): the Q-learner executes it instead of its own
/// choice while it is fresh, and learns from it off-policy as from a logged action.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::Teleop@13")]
#[repr(C)]
pub struct Teleop {
    /// The operator's count of its commands, from 0.
    pub number: u64,
    /// When it was sent ([`crate::payload::stamp_now`]).
    pub stamp_ns: u64,
    /// `Action::index()` of the move.
    pub action: u32,
    /// How long the move holds, ms: the steps the Q-learner decides within this time of its
    /// arrival execute it (at most [`TELEOP_HOLD_MAX_MS`]).
    pub hold_ms: u32,
    /// The operator's pid (for the event log).
    pub from_pid: u32,
}

/// The longest hold a teleop command may ask: an operator that goes silent gives the robot
/// back to the learner within this time.
pub const TELEOP_HOLD_MAX_MS: u32 = 2000;

impl Payload for Teleop {
    const TOPIC: &'static str = "teleop";
}
