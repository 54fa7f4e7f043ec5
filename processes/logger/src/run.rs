//! The `logger` process: subscribes to every topic of the graph and streams it to Rerun: a
//! `.rrd` file, a viewer over gRPC (one it spawns, or one already running), or both. It only
//! reads, polling: a slow logger loses messages (and counts them), never slows the control loop.

use crate::rerun;
use crate::track::Span;
use crate::{Logger, blueprint, footer, segment, viewer};
use serde::Deserialize;

use somnav_node::args::{ProcessArgs, ProcessError, Viewer};
use somnav_node::config::LoggerSpec;
use somnav_node::declare::Player;
use somnav_node::observe::{Look, Observer, Sleep};
use somnav_node::payload::{
    ActionMsg, Event, LiveChange, LoggerStats, MapSnapshot, Payload, SensorFrame,
};
use somnav_node::task::Context;
use somnav_node::{Events, Inbox, Outbox, disk};
use somnav_world::WorldText;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The keys of the graph config this process reads.
#[derive(Deserialize)]
pub struct Keys {
    world: WorldText,
    #[serde(default)]
    logger: LoggerSpec,
    /// Where the live values' time series start (`live/learning/frozen`, the speed cap).
    #[serde(default)]
    learning: somnav_interfaces::config::Learning,
    #[serde(default)]
    motor: somnav_motor::MotorSpec,
    /// Where to record ([`somnav_node::declare::run_keys::RRD`]); none: stream only.
    rrd: Option<PathBuf>,
    /// The live viewer ([`somnav_node::declare::run_keys::VIEWER`]); none: record only.
    viewer: Option<Viewer>,
    /// The worlds the schedule changes to (`world_texts` of the plan), drawn when the body
    /// applies each.
    #[serde(default)]
    world_texts: std::collections::BTreeMap<String, WorldText>,
    /// A fleet's robots ([`somnav_node::declare::run_keys`]'s `fleet`): each drawn as its own.
    #[serde(default)]
    fleet: Vec<somnav_node::fleet::FleetRobot>,
}

/// How often the logger looks for new messages.
const POLL: Duration = Duration::from_millis(10);

fn runtime(e: impl std::fmt::Display) -> ProcessError {
    ProcessError::Runtime(e.to_string())
}

/// What the segments before a restarted logger's hold.
struct Before {
    /// The last of them (the one a crash cut).
    last: PathBuf,
    /// Each robot's frames (by its pose's entity), and the last step of any.
    robots: std::collections::BTreeMap<String, Span>,
    last_step: Option<u64>,
}

/// Where this logger records, and what the segments before it hold: a fresh run writes the
/// recording itself; a restarted (or resumed) logger with a recording already on disk goes
/// on in the next segment, after giving the last its footer (a killed logger's lacks it) and
/// counting what they all hold.
fn segment_for(base: &Path, resume: bool) -> (PathBuf, Option<Before>) {
    let Some(n) = segment::last(base).filter(|_| resume) else {
        return (base.to_path_buf(), None);
    };
    let prev = segment::path(base, n);
    let mut before = Before {
        last: prev.clone(),
        robots: Default::default(),
        last_step: None,
    };
    for k in 0..=n {
        let seg = segment::path(base, k);
        // The last one is rewritten with its footer; the earlier ones already have theirs,
        // and were counted when they were finished.
        let read = if k == n {
            footer::add_footer(&seg, true).inspect(|c| footer::remember(&seg, c))
        } else {
            footer::contents_counted(&seg)
        };
        match read {
            Ok(c) => {
                if let (Some(why), true) = (&c.cut, k == n) {
                    eprintln!(
                        "somnav-logger: {} was cut by a crash ({why}); kept its {} whole \
                         messages, up to step {}",
                        seg.display(),
                        c.messages,
                        c.last_step.unwrap_or(0)
                    );
                }
                for (robot, span) in &c.robots {
                    before.robots.entry(robot.clone()).or_default().join(span);
                }
                before.last_step = c.last_step.or(before.last_step);
            }
            Err(e) => eprintln!("somnav-logger: {e}"),
        }
    }
    (segment::path(base, n + 1), Some(before))
}

/// The recording stream to the sinks asked for, laid out by [`blueprint`].
fn open_stream(
    args: &ProcessArgs,
    record: Option<&Path>,
    viewer: Option<&Viewer>,
    spec: &LoggerSpec,
    own_worlds: &[&str],
) -> Result<rerun::RecordingStream, ProcessError> {
    let url = match viewer {
        Some(Viewer::Connect(url)) => Some(url.clone()),
        Some(Viewer::Spawn) => Some(viewer::spawn(spec, args.state_dir.as_deref())?),
        None => None,
    };
    let builder = rerun::RecordingStreamBuilder::new("somnav")
        .recording_id(args.graph.clone())
        .with_default_blueprint(blueprint(own_worlds));
    // No footer while streaming: its index would grow with every chunk (see `footer`). The
    // file is made ours first, never through a link or into a FIFO planted at its name (the
    // sink then opens a regular file of this user's, which in a sticky folder such as /tmp
    // no other user can replace).
    let file = |path: &PathBuf| {
        somnav_node::new_file::create(path).map_err(|e| {
            ProcessError::Runtime(format!("cannot record into {}: {e}", path.display()))
        })?;
        rerun::sink::FileSink::with_options(
            path,
            rerun::sink::FileSinkOptions {
                write_footer: false,
            },
        )
        .map_err(runtime)
    };
    let rec = match (record.map(Path::to_path_buf), url) {
        (Some(path), None) => builder.set_sinks((file(&path)?,)),
        (None, Some(url)) => builder.connect_grpc_opts(url),
        (Some(path), Some(url)) => {
            let uri = url.parse().map_err(runtime)?;
            builder.set_sinks((file(&path)?, rerun::sink::GrpcSink::new(uri)))
        }
        (None, None) => {
            return Err(ProcessError::Runtime(
                "nothing to log to: its node of the plan names no record and no viewer (somnav run \
                 --record FILE, --connect URL and/or --spawn)"
                    .into(),
            ));
        }
    };
    rec.map_err(runtime)
}

/// Stops the recording at `path` once its disk has less than [`disk::RESERVE`] left, saying
/// so in the recording and the event log: what it holds stays whole, and the graph goes on.
fn keep_room(log: &mut Logger, path: &Path, events: &Events) -> Result<(), String> {
    if log.recording_ended().is_some() {
        return Ok(());
    }
    let Some(free) = disk::free_bytes(path).filter(|&b| b < disk::RESERVE) else {
        return Ok(());
    };
    let step = log.stats().last_step;
    let text = format!(
        "the disk of {} has {} KiB left, less than the {} MiB a recording keeps free: the \
         recording stops at step {step}, whole; the graph goes on unrecorded (free room, or \
         record elsewhere with --record)",
        path.display(),
        free >> 10,
        disk::RESERVE >> 20
    );
    events.warn(step, &text);
    match log.stop_recording(&text).map_err(|e| e.to_string())? {
        None => Ok(()),
        Some(e) => Err(format!(
            "the recording {} could not be written whole ({e})",
            path.display()
        )),
    }
}

/// The logger process: its readers, the recording it streams to, and what a restart left.
pub struct LoggerProcess {
    frames: Inbox<SensorFrame>,
    actions: Inbox<ActionMsg>,
    snapshots: Inbox<MapSnapshot>,
    events_in: Inbox<Event>,
    changes_in: Inbox<LiveChange>,
    stats: Outbox<LoggerStats>,
    events: Events,
    log: Logger,
    /// The file this logger writes (a segment of `base` after a restart).
    record: Option<PathBuf>,
    /// The recording asked for (`--record`).
    base: Option<PathBuf>,
    /// After a restart: the new segment, the last one before it, and the first step it may
    /// hold; the gap is noted once the first frame comes.
    continued: Option<(PathBuf, PathBuf, u64)>,
    gap_reported: bool,
    last_stats: Instant,
}

impl LoggerProcess {
    /// Takes every topic's messages that came.
    fn drain(&mut self) -> Result<(), ProcessError> {
        let log = &mut self.log;
        while let Some(f) = self.frames.try_recv()? {
            log.frame(&f);
        }
        if let (false, Some((seg, prev, from)), Some(first)) =
            (self.gap_reported, &self.continued, log.first_step())
        {
            self.gap_reported = true;
            let text = segment::restart_note(seg, prev, *from, Some(first));
            eprintln!("somnav-logger: {text}");
            log.note(first, &text).map_err(runtime)?;
        }
        while let Some(a) = self.actions.try_recv()? {
            log.action(&a);
        }
        while let Some(s) = self.snapshots.try_recv()? {
            log.snapshot(&s).map_err(runtime)?;
        }
        while let Some(e) = self.events_in.try_recv()? {
            log.event(&e).map_err(runtime)?;
        }
        while let Some(c) = self.changes_in.try_recv()? {
            log.live(&c).map_err(runtime)?;
        }
        if log.due() {
            log.send_batch().map_err(runtime)?;
        }
        Ok(())
    }

    fn publish(&self) {
        let _ = self.stats.send(self.log.stats());
    }
}

impl Observer for LoggerProcess {
    type Keys = Keys;
    type Wake = Sleep;
    const PLAYS: Player = Player::Process(&somnav_node::observers::LOGGER);
    const NAME: &'static str = "logger";
    /// Every topic is drained each look: at most a few hundred steps wait.
    const EVERY: Duration = POLL;

    fn new(keys: Keys, ctx: &Context) -> Result<(Self, Sleep), ProcessError> {
        let (args, node) = (ctx.args, ctx.node);
        let world = keys.world.world()?;
        // Subscribe before opening the sinks: the graph waits for this reader. Polling
        // readers, so the control loop never spends a wake-up on the logger; deep buffers
        // for the two messages of every step, so a logger that falls behind for a while
        // catches up instead of losing steps; the winner comes with the action.
        let frames = node.reader::<SensorFrame>(4096)?;
        let actions = node.reader::<ActionMsg>(4096)?;
        let snapshots = node.reader::<MapSnapshot>(4)?;
        let events_in = node.reader::<Event>(256)?;
        let changes_in = node.reader::<LiveChange>(LiveChange::MAX_BUFFER)?;
        let stats = node.publisher::<LoggerStats>()?;
        let events = node.events()?;
        let segment = keys
            .rrd
            .as_deref()
            .map(|base| segment_for(base, args.resume));
        let record = segment.as_ref().map(|(p, _)| p.clone());
        // Each robot of a fleet, with its world of its own (as the plan read it) if it has one.
        let mut robots = Vec::with_capacity(keys.fleet.len());
        for r in &keys.fleet {
            let own = match &r.world {
                Some(w) => Some(
                    keys.world_texts
                        .get(&w.display().to_string())
                        .ok_or_else(|| {
                            ProcessError::invalid(
                                &args.config,
                                format!(
                                    "robot {:?}: the plan holds no text of its world {}; start \
                                     the graph with somnav run",
                                    r.name,
                                    w.display()
                                ),
                            )
                        })?
                        .world()?,
                ),
                None => None,
            };
            robots.push((r.name.clone(), own));
        }
        let own: Vec<&str> = robots
            .iter()
            .filter(|(_, w)| w.is_some())
            .map(|(n, _)| n.as_str())
            .collect();
        let rec = open_stream(
            args,
            record.as_deref(),
            keys.viewer.as_ref(),
            &keys.logger,
            &own,
        )?;
        let mut log = Logger::new(rec, &world, &robots)
            .map_err(runtime)?
            .with_world_texts(keys.world_texts);
        events.info(0, &format!("logger started for graph '{}'", args.graph));
        if args.first_step <= 1 && !args.resume {
            // A run from its start: the series begin with the config's values.
            log.live_start(keys.learning.frozen, keys.motor.max_speed_cm_s)
                .map_err(runtime)?;
        }
        // Restarted: the steps after the last one the previous segment holds are missed
        // until the first frame comes; the gap is recorded as an event.
        let continued = segment.as_ref().and_then(|(p, before)| {
            before.as_ref().map(|b| {
                // Unreadable segments: the launcher's last word on where the logger got to.
                let last = b.last_step.or(args.first_step.checked_sub(1));
                log.continue_after(&b.robots, last);
                (p.clone(), b.last.clone(), last.map_or(1, |l| l + 1))
            })
        });
        // Said once its readers are open: every frame from now on is in the new segment.
        if let Some((seg, prev, from)) = &continued {
            eprintln!(
                "somnav-logger: restarted: recording into {} from the next frame; {} ends \
                 before step {from}",
                seg.display(),
                prev.display()
            );
        }
        let logger = LoggerProcess {
            frames,
            actions,
            snapshots,
            events_in,
            changes_in,
            stats,
            events,
            log,
            record,
            base: keys.rrd.clone(),
            gap_reported: continued.is_none(),
            continued,
            last_stats: Instant::now(),
        };
        Ok((logger, Sleep))
    }

    fn look(&mut self, now: Instant, _: bool) -> Result<Look, ProcessError> {
        self.drain()?;
        if let Some(path) = &self.record {
            keep_room(&mut self.log, path, &self.events).map_err(runtime)?;
        }
        if now.duration_since(self.last_stats) >= Duration::from_millis(250) {
            self.last_stats = now;
            self.log.flush_soon();
            self.publish();
        }
        Ok(Look::On)
    }

    fn finish(mut self) -> Result<(), ProcessError> {
        self.drain()?;
        let st = self.log.stats();
        // A restart no frame followed: its steps are marked missing all the same.
        if let (false, Some((seg, prev, from))) = (self.gap_reported, &self.continued) {
            let text = segment::restart_note(seg, prev, *from, None);
            eprintln!("somnav-logger: {text}");
            self.log.note(st.last_step, &text).map_err(runtime)?;
        }
        // What never came is marked where it would be, in the recording itself.
        let (missing, copies) = self.log.events_missing();
        for m in &missing {
            self.log.note(st.last_step, &m.text()).map_err(runtime)?;
        }
        let lost: u32 = missing
            .iter()
            .map(|m| m.numbers.end() - m.numbers.start() + 1)
            .sum();
        self.events.info(
            st.last_step,
            &format!(
                "logger stopped at step {}: frames of {} steps recorded, {} missed; {} decisions \
                 missed; events: {lost} never came, {copies} came twice and were kept once",
                st.last_step, st.steps, st.gaps, st.decisions_missed
            ),
        );
        self.drain()?;
        let flushed = self.log.flush().map_err(runtime)?;
        self.publish();
        let (record, base) = (self.record.take(), self.base.take());
        if let (Some(e), Some(path)) = (flushed, &record) {
            // Its writer is gone: dropping the stream could wait on it.
            std::mem::forget(self.log);
            return Err(ProcessError::Runtime(format!(
                "the recording {} could not be written whole ({e}): it holds what reached the \
                 file before; `rerun rrd verify` says where it ends",
                path.display()
            )));
        }
        // Close the stream (the file sink writes the end of the stream and its thread ends),
        // then give the file its footer.
        drop(self);
        if let Some(path) = &record {
            let c = footer::add_footer(path, false).map_err(ProcessError::Runtime)?;
            footer::remember(path, &c);
        }
        // A recording in segments (the logger restarted) is also written as one file: the
        // stock viewer opens that with the run's layout, the segments together without it.
        if let Some(base) = base.as_deref()
            && let parts = segment::all(base)
            && parts.len() > 1
        {
            let whole = segment::whole(base);
            let c = footer::merge(&parts, &whole).map_err(ProcessError::Runtime)?;
            eprintln!(
                "somnav-logger: the recording's {} segments are also in {} ({} steps' frames): \
                 open that one in the viewer",
                parts.len(),
                whole.display(),
                c.frames
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_logger_reads_the_keys_its_declaration_names() {
        // The launcher gives the logger's node what `somnav_node::observers::LOGGER` names.
        let mut mine = somnav_node::declare::fields::<super::Keys>();
        let mut declared = (somnav_node::observers::LOGGER.keys)();
        mine.sort_unstable();
        declared.sort_unstable();
        assert_eq!(mine, declared);
    }
}
