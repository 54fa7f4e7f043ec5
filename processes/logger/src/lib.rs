//! The logger: turns the graph's messages into Rerun entities, so a run can be watched live or
//! opened later in the stock viewer. The library half of the `logger` process: [`run`] is
//! the process (its ports, sinks and polling loop), [`Logger`] what it does with a message.
//!
//! Entities: `world/walls` (from step 0, and from the step of each change of the world),
//! `world/movers/{discs,boxes}` (a world's movers where they are at each step), `world/robot`, `world/robot/heading`, `world/trail`,
//! `world/collisions` (the paper's Fig. 2), `sensors/ir/{left,front,right}`,
//! `sensory_map/winner`, `sensory_map/reference_vectors` (3-D) and `sensory_map/projection`
//! (left × front, Fig. 3) with the map's edges, `q/values`, `q/action`, `q/temperature`,
//! `q/reward`, `metrics/{collisions,reward,clustering_error,forward_share}` (the 100-step
//! sliding means of `metrics.csv`, Fig. 4-5), `logger/gaps` and `events`. Timelines: `step`
//! and the wall clock `time`.
//!
//! The per-step series are batched: rows wait in columns and go out in one `send_columns`
//! per entity every [`BATCH_STEPS`] steps or [`BATCH_AGE`], whichever comes first, so the
//! logger keeps up with a lockstep graph at full speed.

mod blueprint;
mod columns;
pub mod footer;
mod rerun;
pub mod run;
pub mod segment;
pub mod tally;
pub mod viewer;

pub use blueprint::blueprint;

use crate::rerun::{RecordingStream, RecordingStreamResult};
use columns::{ActionRow, FrameRow, MetricRow, Rows};
use somnav_metrics::{SlidingWindow, StepAssembler};
use somnav_node::payload::{
    ActionMsg, Event, LiveChange, LiveKind, LoggerStats, MapSnapshot, SensorFrame, stamp_now,
};
use somnav_world::{World, WorldText};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// A batch goes out when it holds this many steps...
pub const BATCH_STEPS: usize = 500;
/// ... or when its oldest row is this old (the live view's latency; what a kill -9 loses).
pub const BATCH_AGE: Duration = Duration::from_millis(100);
/// How long the end of a recording may take to reach its file: past it, the file sink is
/// taken to have failed (Rerun's flush waits without a bound otherwise).
pub const FLUSH_LIMIT: Duration = Duration::from_secs(10);
/// Trail points drawn: the robot's last this many positions.
const TRAIL_MAX: usize = 3000;
/// Collision marks drawn: the last this many.
const COLLISIONS_MAX: usize = 2000;

/// The steps skipped between the last step seen and `step` (a repeat or an older one skips
/// none; the first seen starts the count); advances `last`.
fn missed(last: &mut Option<u64>, step: u64) -> u64 {
    let n = last.map_or(0, |l| step.saturating_sub(l + 1));
    *last = Some(last.map_or(step, |l| l.max(step)));
    n
}

/// A message's place on the `time` timeline: its stamp (when the body sensed the frame, when
/// the learner chose), or — from a peer that left it 0 — when the logger took it.
fn time_of(stamp_ns: u64) -> i64 {
    let t = if stamp_ns == 0 { stamp_now() } else { stamp_ns };
    i64::try_from(t).unwrap_or(i64::MAX)
}

/// The state the logger keeps between messages.
pub struct Logger {
    rec: RecordingStream,
    /// The worlds' movers, each world from the step it took effect: drawn where they are at
    /// each frame's step.
    worlds: Vec<(u64, Vec<somnav_world::Mover>)>,
    /// Whether the movers' looks were logged.
    movers_styled: bool,
    /// The scheduled worlds' texts, by file.
    world_texts: BTreeMap<String, WorldText>,
    steps: StepAssembler,
    window: SlidingWindow,
    frames: Rows<FrameRow>,
    actions: Rows<ActionRow>,
    metrics: Rows<MetricRow>,
    /// When the oldest row waiting was taken.
    oldest: Option<Instant>,
    trail: Vec<[f32; 2]>,
    collisions: Vec<[f32; 2]>,
    /// New collisions since the marks were last drawn.
    new_collisions: bool,
    /// The last step seen of frames and of actions (none before the first).
    last_frame: Option<u64>,
    last_action: Option<u64>,
    /// The first step whose frame this logger recorded.
    first_frame: Option<u64>,
    /// What the recording's earlier segments hold: frames, first and last step.
    prior: (u64, Option<u64>, Option<u64>),
    /// Frames recorded, and the steps whose frame or decision was missed.
    frames_recorded: u64,
    frames_missed: u64,
    decisions_missed: u64,
    /// The events recorded, by sender and number: none twice, the gaps known.
    tally: tally::Tally,
    /// Set once the recording was stopped (its disk nearly full): the last step whose frame
    /// it holds. Later frames are counted as missed, not recorded.
    ended: Option<u64>,
    /// The live changes recorded, by order and step.
    live_seen: std::collections::HashSet<(u64, u64)>,
}

impl Logger {
    /// A logger writing to `rec`; logs the world's walls and the robot's looks once, as static
    /// data.
    pub fn new(rec: RecordingStream, world: &World) -> RecordingStreamResult<Logger> {
        rec.log_static(
            "world/walls",
            &rerun::LineStrips2D::update_fields().with_colors([[200, 200, 200]]),
        )?;
        columns::log_static_styles(&rec)?;
        let mut log = Logger {
            worlds: Vec::new(),
            movers_styled: false,
            world_texts: Default::default(),
            rec,
            steps: StepAssembler::default(),
            window: SlidingWindow::default(),
            frames: Rows::default(),
            actions: Rows::default(),
            metrics: Rows::default(),
            oldest: None,
            trail: Vec::new(),
            collisions: Vec::new(),
            new_collisions: false,
            last_frame: None,
            last_action: None,
            first_frame: None,
            prior: (0, None, None),
            frames_recorded: 0,
            frames_missed: 0,
            decisions_missed: 0,
            tally: tally::Tally::default(),
            ended: None,
            live_seen: std::collections::HashSet::new(),
        };
        log.world_from(0, world)?;
        Ok(log)
    }

    /// The worlds the `[[change]]` schedule changes to, as the plan read them (by file).
    pub fn with_world_texts(mut self, texts: BTreeMap<String, WorldText>) -> Logger {
        self.world_texts = texts;
        self
    }

    /// Draws `world` from step `step` on (step 0: the run's start): its walls, and its
    /// movers in the frames of that step and later.
    fn world_from(&mut self, step: u64, world: &World) -> RecordingStreamResult<()> {
        let strips: Vec<Vec<[f32; 2]>> = world
            .segments
            .iter()
            .map(|s| vec![[s.a.x as f32, s.a.y as f32], [s.b.x as f32, s.b.y as f32]])
            .collect();
        self.at(step, None);
        self.rec
            .log("world/walls", &rerun::LineStrips2D::new(strips))?;
        if !world.movers.is_empty() && !self.movers_styled {
            columns::log_mover_styles(&self.rec)?;
            self.movers_styled = true;
        }
        self.worlds.retain(|(from, _)| *from < step);
        self.worlds.push((step, world.movers.clone()));
        Ok(())
    }

    /// The body applied a change of its world (`world`, a file): drawn from that step. A
    /// world that cannot be read here is said in the event log's stead, the old one kept.
    fn world_changed(&mut self, m: &LiveChange) -> RecordingStreamResult<()> {
        let file = serde_json::from_str::<String>(m.value()).unwrap_or_default();
        let world = match self.world_texts.get(&file) {
            Some(text) => text.world(),
            None => WorldText::read(std::path::Path::new(&file)).and_then(|t| t.world()),
        };
        match world {
            Ok(w) => self.world_from(m.step, &w),
            Err(e) => {
                self.at(m.step, None);
                self.rec.log(
                    "events",
                    &rerun::TextLog::new(format!(
                        "the logger cannot draw the world of step {}: {e}",
                        m.step
                    )),
                )
            }
        }
    }

    /// Messages missed so far: the steps skipped in the frame sequence plus those skipped in
    /// the action sequence.
    pub fn gaps(&self) -> u64 {
        self.frames_missed + self.decisions_missed
    }

    /// Goes on after earlier segments that hold `frames` frames of steps `first..=last`: the
    /// steps after `last` are missed until this logger's first frame, and counted.
    pub fn continue_after(&mut self, frames: u64, first: Option<u64>, last: Option<u64>) {
        self.prior = (frames, first, last);
        if let Some(l) = last {
            self.last_frame = Some(l);
        }
    }

    /// The first step whose frame this logger recorded.
    pub fn first_step(&self) -> Option<u64> {
        self.first_frame
    }

    /// What is recorded so far over every segment, as the launcher shows it: frames recorded
    /// and missed add up to the span from the first step recorded to the last; decisions
    /// missed are this logger's own.
    pub fn stats(&self) -> LoggerStats {
        let (frames, first, last) = self.prior;
        let first = first.or(self.first_frame);
        let last = self.last_frame.or(last).unwrap_or(0);
        let steps = frames + self.frames_recorded;
        let span = first.map_or(0, |f| last.saturating_sub(f) + 1);
        LoggerStats {
            steps,
            gaps: span.saturating_sub(steps),
            last_step: last,
            decisions_missed: self.decisions_missed,
        }
    }

    /// Logs what follows at step `step`, time `time_ns` (now if `None`).
    fn at(&self, step: u64, time_ns: Option<i64>) {
        self.rec.set_time_sequence("step", step as i64);
        let t = time_ns.unwrap_or_else(|| time_of(0));
        self.rec.set_timestamp_nanos_since_epoch("time", t);
    }

    fn taken(&mut self) {
        self.oldest.get_or_insert_with(Instant::now);
    }

    /// A sensor frame: the robot, its trail, its collisions, the IR readings. A frame of a
    /// step already recorded (sent again after a silence or a restart of the body, the same
    /// frame) is not recorded twice: the step timeline only goes forward.
    pub fn frame(&mut self, f: &SensorFrame) {
        if self.last_frame.is_some_and(|l| f.step <= l) {
            return;
        }
        if self.ended.is_some() {
            // Seen, not recorded: the span grows, the frames recorded do not.
            self.last_frame = Some(f.step);
            return;
        }
        self.frames_missed += missed(&mut self.last_frame, f.step);
        self.frames_recorded += 1;
        self.first_frame.get_or_insert(f.step);
        let [x, y, heading] = f.pose;
        self.frames.push(
            f.step,
            time_of(f.stamp_ns),
            FrameRow {
                position: [x, y],
                heading: [4.0 * heading.cos(), 4.0 * heading.sin()],
                sensors: f.readings().len(),
                ranges: f.ranges,
            },
        );
        self.trail.push([x, y]);
        if self.trail.len() > 2 * TRAIL_MAX {
            self.trail.drain(..self.trail.len() - TRAIL_MAX);
        }
        if f.collided.is_yes() {
            self.collisions.push([x, y]);
            if self.collisions.len() > 2 * COLLISIONS_MAX {
                self.collisions
                    .drain(..self.collisions.len() - COLLISIONS_MAX);
            }
            self.new_collisions = true;
        }
        self.taken();
    }

    /// An action: the choice, its Q-values and temperature, the reward of the step it closed,
    /// and the sliding metrics of that step.
    pub fn action(&mut self, a: &ActionMsg) {
        if a.fault().is_some() || self.last_action.is_some_and(|l| a.step + 1 < l) {
            // Garbage or a step from the past from the action's writer: the motor dropped it
            // and the event log says why; it is no decision of the record (the launcher's
            // rule too).
            return;
        }
        self.decisions_missed += missed(&mut self.last_action, a.step);
        let t = time_of(a.stamp_ns);
        self.actions.push(
            a.step,
            t,
            ActionRow {
                q_values: a.q_values,
                action: a.action,
                winner: a.winner,
                temperature: a.temperature,
            },
        );
        if let Some((step, record)) = self.steps.push(a.decision()) {
            // The step that just completed (a.step − 1): its metrics go there.
            self.metrics.push(
                step,
                t,
                MetricRow {
                    reward: record.reward,
                    window: self.window.push(&record),
                    gaps: self.gaps(),
                },
            );
        }
        self.taken();
    }

    /// Whether the rows waiting make a batch (enough steps, or old enough).
    pub fn due(&self) -> bool {
        self.frames.len().max(self.actions.len()) >= BATCH_STEPS
            || self.oldest.is_some_and(|t| t.elapsed() >= BATCH_AGE)
    }

    /// Sends the rows waiting, one `send_columns` per entity, then the trail and the
    /// collision marks as they are now.
    pub fn send_batch(&mut self) -> RecordingStreamResult<()> {
        self.oldest = None;
        let Some((last, last_time)) = self.frames.last() else {
            columns::send_actions(&self.rec, self.actions.take())?;
            return columns::send_metrics(&self.rec, self.metrics.take());
        };
        let frames = self.frames.take();
        columns::send_movers(&self.rec, &frames, &self.worlds)?;
        columns::send_frames(&self.rec, frames)?;
        columns::send_actions(&self.rec, self.actions.take())?;
        columns::send_metrics(&self.rec, self.metrics.take())?;
        self.at(last as u64, Some(last_time));
        let trail = &self.trail[self.trail.len().saturating_sub(TRAIL_MAX)..];
        self.rec.log(
            "world/trail",
            &rerun::LineStrips2D::new([trail.to_vec()])
                .with_colors([[60, 140, 255]])
                .with_radii([0.15]),
        )?;
        if std::mem::take(&mut self.new_collisions) {
            let marks = &self.collisions[self.collisions.len().saturating_sub(COLLISIONS_MAX)..];
            self.rec.log(
                "world/collisions",
                &rerun::Points2D::new(marks.iter().copied())
                    .with_radii([0.6])
                    .with_colors([[255, 60, 60]]),
            )?;
        }
        Ok(())
    }

    /// A map snapshot: reference vectors in the paper's input space R³ (the eight of a
    /// Khepera folded into it, [`somnav_interfaces::in_paper_space`]) and projected on left ×
    /// front, as the paper's Fig. 3, with the map's topology.
    pub fn snapshot(&mut self, s: &MapSnapshot) -> RecordingStreamResult<()> {
        self.at(s.step, None);
        let refs: Vec<[f32; 3]> = s.neurons().map(somnav_interfaces::in_paper_space).collect();
        self.rec.log(
            "sensory_map/reference_vectors",
            &rerun::Points3D::new(refs.iter().copied()).with_radii([0.01]),
        )?;
        self.rec.log(
            "sensory_map/projection",
            &rerun::Points2D::new(refs.iter().map(|r| [r[0], r[1]])).with_radii([0.01]),
        )?;
        let get = |i: u32| refs.get(i as usize).copied();
        let edges3: Vec<Vec<[f32; 3]>> = s
            .topology()
            .iter()
            .filter_map(|e| Some(vec![get(e[0])?, get(e[1])?]))
            .collect();
        let edges2: Vec<Vec<[f32; 2]>> = edges3
            .iter()
            .map(|e| e.iter().map(|r| [r[0], r[1]]).collect())
            .collect();
        self.rec.log(
            "sensory_map/reference_vectors/edges",
            &rerun::LineStrips3D::new(edges3),
        )?;
        self.rec.log(
            "sensory_map/projection/edges",
            &rerun::LineStrips2D::new(edges2),
        )
    }

    /// An event of the graph's log (start, restart, swap, fault, checkpoint) as a text line
    /// at its step, prefixed with the process it came from (and its host, on several); a copy
    /// of one recorded already is not recorded again.
    pub fn event(&mut self, e: &Event) -> RecordingStreamResult<()> {
        let sender = e.sender();
        if !self.tally.first_time(&e.key(), &sender) {
            return Ok(());
        }
        self.at(e.step, None);
        self.rec.log(
            "events",
            &rerun::TextLog::new(format!("{sender}: {}", e.text())).with_level(e.level_name()),
        )
    }

    /// The live values' series at the run's start: frozen (1) or not (0), the wheels' cap.
    pub fn live_start(&mut self, frozen: bool, cap_cm_s: f32) -> RecordingStreamResult<()> {
        self.at(0, None);
        self.rec.log(
            "live/learning/frozen",
            &rerun::Scalars::new([f64::from(u8::from(frozen))]),
        )?;
        self.rec.log(
            "live/motor/max_speed_cm_s",
            &rerun::Scalars::new([f64::from(cap_cm_s)]),
        )
    }

    /// A live change its owner applied: a point of the key's series (`live/<key>`, dots as
    /// slashes) at the step it applied from — a number as it is, yes/no as 1/0, a schedule
    /// by its initial value; a word (a selector) is in the events only. Once per change and
    /// step, however many processes own the key.
    pub fn live(&mut self, m: &LiveChange) -> RecordingStreamResult<()> {
        if m.kind != LiveKind::APPLIED || !self.live_seen.insert((m.id, m.step)) {
            return Ok(());
        }
        if m.key() == "world" {
            return self.world_changed(m);
        }
        let value = match serde_json::from_str::<serde_json::Value>(m.value()) {
            Ok(serde_json::Value::Bool(b)) => f64::from(u8::from(b)),
            Ok(serde_json::Value::Number(n)) => n.as_f64().unwrap_or(f64::NAN),
            Ok(serde_json::Value::Object(o)) => match o.get("initial").and_then(|v| v.as_f64()) {
                Some(v) => v,
                None => return Ok(()),
            },
            _ => return Ok(()),
        };
        self.at(m.step, None);
        self.rec.log(
            format!("live/{}", m.key().replace('.', "/")),
            &rerun::Scalars::new([value]),
        )
    }

    /// The events that never came (by their senders' numbers), and how many came twice.
    pub fn events_missing(&self) -> (Vec<tally::Missing>, u64) {
        (self.tally.missing(), self.tally.duplicates)
    }

    /// Sends what waits and flushes everything to the sinks (on a stop); the sink's failure,
    /// if it could not write everything within [`FLUSH_LIMIT`] (a full disk: Rerun's file
    /// writer gives up at its first failed write, and a flush then may never return).
    pub fn flush(&mut self) -> RecordingStreamResult<Option<String>> {
        self.send_batch()?;
        Ok(self
            .rec
            .flush_with_timeout(FLUSH_LIMIT)
            .err()
            .map(|e| e.to_string()))
    }

    /// Stops the recording for good with `text` as its last event, at the last step seen:
    /// what waits is written and the file closed; the graph's later messages are counted,
    /// not recorded. The sink's failure, if the flush failed.
    pub fn stop_recording(&mut self, text: &str) -> RecordingStreamResult<Option<String>> {
        let last = self.last_frame.unwrap_or(0);
        self.note(last, text)?;
        let failed = self.flush()?;
        // Dropping the stream closes its sinks (the file sink writes the stream's end).
        self.rec = RecordingStream::disabled();
        self.ended = Some(last);
        Ok(failed)
    }

    /// The last step the recording holds, once it was stopped ([`Logger::stop_recording`]).
    pub fn recording_ended(&self) -> Option<u64> {
        self.ended
    }

    /// Records the warning `text` in the event log at step `step` directly (not through the
    /// graph's event service, whose copy would come back a drain later) and has it written
    /// out at once: a gap must be on disk before the batch after it.
    pub fn note(&mut self, step: u64, text: &str) -> RecordingStreamResult<()> {
        self.at(step, None);
        self.rec.log(
            "events",
            &rerun::TextLog::new(format!("logger: {text}")).with_level("WARN"),
        )?;
        self.flush_soon();
        Ok(())
    }

    /// Asks the sinks to write out what they hold, without waiting: a `kill -9` then loses
    /// only what came since (the file sink otherwise buffers hundreds of KB).
    pub fn flush_soon(&self) {
        let _ = self.rec.flush_async();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use somnav_node::payload::padded;
    use somnav_node::payload::{BodyKind, Flag};

    fn frame(step: u64) -> SensorFrame {
        SensorFrame {
            step,
            stamp_ns: step * 1_000_000,
            body: BodyKind::SIM,
            robot: 0,
            collided: Flag::NO,
            sensors: 3,
            ranges: padded([1.0; 3]),
            raw: [0; 8],
            pose: [10.0, 10.0, 0.0],
        }
    }

    #[test]
    fn a_continued_logger_counts_every_segment_and_the_gap_between() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let world = World::load(&root.join("config/worlds/world1.toml")).unwrap();
        let (rec, _storage) = rerun::RecordingStreamBuilder::new("t").memory().unwrap();
        let mut log = Logger::new(rec, &world).unwrap();
        // The earlier segments hold steps 1..=1124; this logger sees 1400..=1500, and a frame
        // sent again (1450) is not recorded twice.
        log.continue_after(1124, Some(1), Some(1124));
        for step in (1400..=1500).chain([1450]) {
            log.frame(&frame(step));
        }
        let st = log.stats();
        assert_eq!((st.steps, st.last_step), (1124 + 101, 1500));
        assert_eq!(st.gaps, 275, "steps 1125..=1399");
        assert_eq!(st.steps + st.gaps, 1500);
        assert_eq!(log.first_step(), Some(1400));
    }

    #[test]
    fn missed_counts_skipped_steps_from_the_first() {
        let mut last = None;
        assert_eq!(missed(&mut last, 1), 0);
        assert_eq!(missed(&mut last, 2), 0);
        // A repeat (a frame sent again) or an older step skips nothing.
        assert_eq!(missed(&mut last, 2), 0);
        assert_eq!(missed(&mut last, 1), 0);
        assert_eq!(missed(&mut last, 6), 3);
        assert_eq!(last, Some(6));
        // A resumed run's first step starts the count.
        let mut resumed = None;
        assert_eq!(missed(&mut resumed, 101), 0);
        assert_eq!(missed(&mut resumed, 105), 3);
    }
}
