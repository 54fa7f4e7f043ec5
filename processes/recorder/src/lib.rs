//! The recorder: one more observer of the graph, like the logger, that writes every message
//! of every publish-subscribe service, raw, as the stock iceoryx2 record format has it (one
//! file per service, see `somnav_node::raw`), so a run can be replayed into a graph again
//! (`body = "replay"`) or any one service by the stock `iox2 service replay -i FILE`.
//!
//! A process of its own rather than part of the logger: the logger's Rerun encoding and
//! batching is its own cost, and a raw recording is wanted without a viewer's recording
//! too. It only reads, polling (no writer spends a wake-up on it), with the deepest buffer
//! each topic allows; what a slow recorder still misses shows as a gap in the steps and is
//! counted. A restarted recorder (supervised like the others) cuts a torn last record off
//! each file and appends.

use iceoryx2::service::header::publish_subscribe::Header;
use iceoryx2::service::static_config::message_type_details::{TypeDetail, TypeVariant};
use iceoryx2_userland_record_and_replay::prelude::ServiceTypes;
use somnav_node::args::{ProcessArgs, ProcessError};
use somnav_node::declare::Player;
use somnav_node::observe::{Look, Observer, Sleep};
use somnav_node::payload::{Event, Payload, stamp_now};
use somnav_node::port::service_name;
use somnav_node::raw::{self, ForTopic, Meta, RawWriter, for_topic};
use somnav_node::task::Context;
use somnav_node::{Events, Inbox, Node, disk};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How often the recorder drains every topic: at a lockstep graph's ~7 000 steps/s a few
/// per-step messages of each topic wait, far fewer than any buffer holds.
const POLL: Duration = Duration::from_millis(2);

/// Messages taken from one topic before the next topic's turn, so a topic of big messages
/// (percepts) never keeps the others waiting past their buffers.
const BATCH: usize = 16;

fn runtime(e: impl std::fmt::Display) -> ProcessError {
    ProcessError::Runtime(e.to_string())
}

/// What the recorder keeps of one topic: its reader, its file and its counts.
struct Tap<T: Payload> {
    inbox: Inbox<T>,
    file: RawWriter,
    /// The last step seen (a message of a step), and the steps jumped over since the start.
    last_step: Option<u64>,
    jumped: u64,
}

/// One topic's tap, whatever its type.
trait Drain {
    /// Writes up to [`BATCH`] messages waiting into the file's buffer, timed `since_start`;
    /// how many.
    fn drain(&mut self, since_start: &dyn Fn() -> Duration) -> Result<usize, ProcessError>;
    /// Writes the buffer out.
    fn flush(&mut self) -> Result<(), ProcessError>;
    /// Its topic, records written and steps jumped over.
    fn counts(&self) -> (&'static str, u64, u64);
    /// The last step it recorded a message of.
    fn last_step(&self) -> Option<u64>;
}

impl<T: Payload> Tap<T> {
    /// Opens the reader and the file of `T` in `dir`: a new file, or — resumed — the one
    /// there, after checking it holds this service with this build's types.
    fn open(node: &Node, dir: &Path, resume: bool) -> Result<Tap<T>, ProcessError> {
        let inbox = node.reader::<T>(T::MAX_BUFFER)?;
        let details = node.message_types::<T>()?;
        let types = ServiceTypes {
            payload: details.payload,
            user_header: details.user_header,
            // What `iox2 service record` writes, so `iox2 service replay` takes the file.
            system_header: TypeDetail::new::<Header>(TypeVariant::FixedSize),
        };
        let service = service_name(node.graph(), T::TOPIC);
        let path = raw::path(dir, T::TOPIC);
        let (file, last_step) = if resume && path.exists() {
            let (w, held) = RawWriter::resume(&path, &service, &types)?;
            let last = held
                .records
                .last()
                .and_then(|r| raw::decode::<T>(&r.payload)?.step());
            (w, last)
        } else {
            (RawWriter::create(&path, &service, &types)?, None)
        };
        Ok(Tap {
            inbox,
            file,
            last_step,
            jumped: 0,
        })
    }
}

impl<T: Payload> Drain for Tap<T> {
    fn drain(&mut self, since_start: &dyn Fn() -> Duration) -> Result<usize, ProcessError> {
        for n in 0..BATCH {
            let step = self.inbox.try_recv_raw(|msg, header, payload| {
                self.file.push(since_start(), header, payload);
                msg.step()
            })?;
            let Some(step) = step else {
                return Ok(n);
            };
            // Only a message of every step says a step is missing (snapshots come every N).
            let per_step = somnav_node::topology::topic(T::TOPIC).is_some_and(|t| t.per_step);
            if let (Some(s), true) = (step, per_step) {
                if let Some(l) = self.last_step {
                    self.jumped += s.saturating_sub(l + 1);
                }
                self.last_step = Some(self.last_step.map_or(s, |l| l.max(s)));
            }
        }
        Ok(BATCH)
    }

    fn flush(&mut self) -> Result<(), ProcessError> {
        self.file.flush().map_err(ProcessError::from)
    }

    fn counts(&self) -> (&'static str, u64, u64) {
        (T::TOPIC, self.file.written(), self.jumped)
    }

    fn last_step(&self) -> Option<u64> {
        self.last_step
    }
}

/// Opens the tap of one topic (see [`taps`]).
struct OpenTap<'a> {
    node: &'a Node,
    dir: &'a Path,
    resume: bool,
}

impl ForTopic for OpenTap<'_> {
    type Out = Result<Box<dyn Drain>, ProcessError>;
    fn run<T: raw::Columns>(self) -> Self::Out {
        Ok(Box::new(Tap::<T>::open(self.node, self.dir, self.resume)?))
    }
}

/// The taps of every topic it declares it reads (every publish-subscribe topic of the
/// graph), the event log's last:
/// the launcher starts the next process once the recorder reads the event log, so every
/// other topic has its reader here before the first message of a writer started after it
/// (on a graph on several hosts, the topics arriving from the others wait for no reader).
fn taps(node: &Node, dir: &Path, resume: bool) -> Result<Vec<Box<dyn Drain>>, ProcessError> {
    tap_order()
        .into_iter()
        .map(|topic| {
            for_topic(topic, OpenTap { node, dir, resume }).unwrap_or_else(|| {
                Err(runtime(format!(
                    "topic '{topic}' has no payload type in somnav_node::raw::for_topic; add it there"
                )))
            })
        })
        .collect()
}

/// The topics it reads in the order their readers open: the event log's last.
fn tap_order() -> Vec<&'static str> {
    let (events, others): (Vec<&str>, Vec<&str>) = (DECLARATION.reads)()
        .into_iter()
        .partition(|t| *t == Event::TOPIC);
    others.into_iter().chain(events).collect()
}

/// The recording's description: the one in `dir` if this run goes on in it (resumed, the
/// same graph), a new one otherwise (and then `dir` must hold no recording yet).
fn describe(
    args: &ProcessArgs,
    dir: &Path,
    seed: u64,
    config_text: Option<&str>,
) -> Result<Meta, ProcessError> {
    std::fs::create_dir_all(dir).map_err(|e| {
        runtime(format!(
            "cannot create the raw recording's folder {} ({e}); is it writable?",
            dir.display()
        ))
    })?;
    let config = std::fs::canonicalize(&args.config).unwrap_or(args.config.clone());
    if let Some(m) = Meta::read(dir)? {
        if args.resume && m.graph == args.graph {
            return Ok(m);
        }
        return Err(runtime(format!(
            "{} already holds a raw recording (of graph '{}'); record into another folder, or \
             remove it",
            dir.display(),
            m.graph
        )));
    }
    let text = config_text.ok_or_else(|| {
        runtime(format!(
            "the plan gives no text of the graph config {} to keep a copy of; start the \
             recorder with `somnav run --raw`",
            args.config.display()
        ))
    })?;
    let meta = Meta {
        graph: args.graph.clone(),
        layout_version: somnav_node::payload::LAYOUT_VERSION,
        seed,
        config,
        started_ns: stamp_now(),
    };
    meta.write(dir, text)?;
    Ok(meta)
}

/// Copies the checkpoints (`*.json`) of the state folder `state` into `to`.
fn keep_final(state: &Path, to: &Path) -> Result<(), ProcessError> {
    let Ok(rd) = std::fs::read_dir(state) else {
        return Ok(());
    };
    std::fs::create_dir_all(to)
        .map_err(|e| runtime(format!("cannot create {} ({e})", to.display())))?;
    for e in rd.flatten() {
        let p = e.path();
        if somnav_node::checkpoint::is_checkpoint(&e.file_name()) {
            std::fs::copy(&p, to.join(e.file_name())).map_err(|err| {
                runtime(format!(
                    "cannot keep {} in {} ({err})",
                    p.display(),
                    to.display()
                ))
            })?;
        }
    }
    Ok(())
}

/// What the recorder says when it stops: each file's records and the steps it jumped.
fn summary(taps: &[Box<dyn Drain>]) -> String {
    let parts: Vec<String> = taps
        .iter()
        .map(|t| t.counts())
        .filter(|(_, n, _)| *n > 0)
        .map(|(topic, n, jumped)| {
            if jumped > 0 {
                format!("{topic} {n} ({jumped} steps jumped)")
            } else {
                format!("{topic} {n}")
            }
        })
        .collect();
    parts.join(", ")
}

/// Why the recording in `dir` stops now, if its disk has less than [`disk::RESERVE`] left:
/// every file stays whole (a write that failed half-way tore the file it went to, and each
/// restart of the recorder tore another), and the graph goes on unrecorded.
fn no_room(dir: &Path, taps: &[Box<dyn Drain>]) -> Option<(u64, String)> {
    let free = disk::free_bytes(&dir.join(raw::CONFIG_COPY)).filter(|&b| b < disk::RESERVE)?;
    let step = taps.iter().filter_map(|t| t.last_step()).max().unwrap_or(0);
    let text = format!(
        "the disk of {} has {} KiB left, less than the {} MiB a recording keeps free: the raw \
         recording stops at step {step}, every file whole; the graph goes on unrecorded (free \
         room, or record elsewhere with --raw)",
        dir.display(),
        free >> 10,
        disk::RESERVE >> 20
    );
    Some((step, text))
}

/// What the recorder is to the launcher, kept in `somnav_node::observers` so the launcher does
/// not compile this crate (its taps cost the README's build ~90 s); a test here holds it to
/// [`Keys`].
pub use somnav_node::observers::RECORDER as DECLARATION;

/// The seed the plan's parameters name (the run's unless `--seed` says otherwise): the one
/// key of the graph config the recorder reads.
#[derive(serde::Deserialize)]
pub struct Keys {
    #[serde(default = "somnav_interfaces::config::default_seed")]
    seed: u64,
    /// The folder to record into ([`somnav_node::declare::run_keys::RAW_DIR`]).
    raw_dir: Option<PathBuf>,
    /// The config's text, kept with the recording
    /// ([`somnav_node::declare::run_keys::CONFIG_TEXT`]).
    config_text: Option<String>,
}

/// The recorder process: every topic's tap, and where their files are.
pub struct Recorder {
    taps: Vec<Box<dyn Drain>>,
    dir: PathBuf,
    events: Events,
    /// When the recording started (the files' timestamps count from it).
    started_ns: u64,
    /// The run's state folder: its checkpoints are kept with the recording at the stop.
    state_dir: Option<PathBuf>,
    /// Stopped for want of room: the files end where they are.
    full: bool,
}

impl Recorder {
    /// Time since the recording started, for a record's timestamp.
    fn since_start(started_ns: u64) -> impl Fn() -> Duration {
        move || Duration::from_nanos(stamp_now().saturating_sub(started_ns))
    }

    /// Rounds the topics until every one is empty, then writes the files' buffers out.
    fn drain_all(&mut self) -> Result<(), ProcessError> {
        let since_start = Self::since_start(self.started_ns);
        loop {
            let mut taken = 0;
            for t in self.taps.iter_mut() {
                taken += t.drain(&since_start)?;
            }
            if taken == 0 {
                break;
            }
        }
        for t in self.taps.iter_mut() {
            t.flush()?;
        }
        Ok(())
    }
}

impl Observer for Recorder {
    type Keys = Keys;
    type Wake = Sleep;
    const PLAYS: Player = Player::Process(&DECLARATION);
    const NAME: &'static str = "recorder";
    const EVERY: Duration = POLL;

    fn new(keys: Keys, ctx: &Context) -> Result<(Self, Sleep), ProcessError> {
        let args = ctx.args;
        let dir = keys.raw_dir.clone().ok_or_else(|| {
            ProcessError::invalid(
                &args.config,
                "the recorder's node of the plan names no folder to record into (`raw_dir`; \
                 somnav run --raw DIR)"
                    .into(),
            )
        })?;
        let seed = args.seed.unwrap_or(keys.seed);
        let meta = describe(args, &dir, seed, keys.config_text.as_deref())?;
        let taps = taps(ctx.node, &dir, args.resume)?;
        let events: Events = ctx.node.events()?;
        events.info(
            0,
            &format!(
                "recorder started for graph '{}': every message to {}",
                args.graph,
                dir.display()
            ),
        );
        Ok((
            Recorder {
                taps,
                dir,
                events,
                started_ns: meta.started_ns,
                state_dir: args.state_dir.clone(),
                full: false,
            },
            Sleep,
        ))
    }

    fn look(&mut self, _now: Instant, _: bool) -> Result<Look, ProcessError> {
        self.drain_all()?;
        let Some((step, text)) = no_room(&self.dir, &self.taps) else {
            return Ok(Look::On);
        };
        self.events.warn(step, &text);
        // Its own last event too, and nothing else: the files end at `step`.
        std::thread::sleep(POLL);
        let since_start = Self::since_start(self.started_ns);
        for t in self
            .taps
            .iter_mut()
            .filter(|t| t.counts().0 == Event::TOPIC)
        {
            while t.drain(&since_start)? > 0 {}
            t.flush()?;
        }
        self.full = true;
        Ok(Look::Hold)
    }

    fn finish(mut self) -> Result<(), ProcessError> {
        if self.full {
            return Ok(());
        }
        self.drain_all()?;
        let text = format!("recorder stopped: {}", summary(&self.taps));
        eprintln!("somnav-recorder: {text}");
        self.events.info(0, &text);
        // Its own last event too.
        std::thread::sleep(POLL);
        self.drain_all()?;
        // Stopped after the learners: their checkpoints are the state the run ended with,
        // which a replay of this recording must end with too.
        if let Some(state) = &self.state_dir {
            keep_final(state, &self.dir.join(raw::FINAL))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recorder_reads_the_keys_its_declaration_names() {
        // The launcher gives the recorder's node what `somnav_node::observers::RECORDER` names.
        let mut mine = somnav_node::declare::fields::<Keys>();
        let mut declared = (DECLARATION.keys)();
        mine.sort_unstable();
        declared.sort_unstable();
        assert_eq!(mine, declared);
    }

    #[test]
    fn every_publish_subscribe_topic_has_a_tap_and_a_file() {
        let graph = format!("rectest{}", std::process::id());
        let node = Node::open(&graph, "recorder", &DECLARATION).unwrap();
        let dir = std::env::temp_dir().join(format!("somnav-rec-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let taps = taps(&node, &dir, false).unwrap();
        let mut tapped: Vec<&str> = taps.iter().map(|t| t.counts().0).collect();
        // The event log's reader last: the launcher waits for it, and then every other
        // topic has its reader here.
        assert_eq!(tapped.last(), Some(&Event::TOPIC));
        assert_eq!(tap_order().len(), tapped.len());
        let mut table = somnav_node::topology::pubsub();
        tapped.sort();
        table.sort();
        assert_eq!(tapped, table);
        for t in table {
            let r = raw::RawReader::open(&raw::path(&dir, t)).unwrap();
            assert_eq!(r.service(), service_name(&graph, t));
            assert!(r.records.is_empty());
        }
        // A second recorder in the same folder, not resumed, is refused by describe(); the
        // files themselves are never overwritten.
        assert!(taps_again_fails(&node, &dir));
    }

    fn taps_again_fails(node: &Node, dir: &Path) -> bool {
        taps(node, dir, false).is_err()
    }
}
