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
pub mod paths;
mod rerun;
pub mod run;
pub mod segment;
pub mod tally;
pub mod track;
pub mod viewer;

pub use blueprint::blueprint;

use crate::rerun::{RecordingStream, RecordingStreamResult};
use columns::{ActionRow, FrameRow, MetricRow, MetricsOf, Rows};
use somnav_metrics::{FleetWindows, RobotStep, SlidingWindow, StepAssembler};
use somnav_node::payload::{
    ActionMsg, Event, LiveChange, LiveKind, LoggerStats, MapSnapshot, SensorFrame, stamp_now,
};
use somnav_world::{World, WorldText};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use track::{COLLISIONS_MAX, Paths, Span, TRAIL_MAX, Track};

/// A batch goes out when it holds this many steps...
pub const BATCH_STEPS: usize = 500;
/// ... or when its oldest row is this old (the live view's latency; what a kill -9 loses).
pub const BATCH_AGE: Duration = Duration::from_millis(100);
/// How long the end of a recording may take to reach its file: past it, the file sink is
/// taken to have failed (Rerun's flush waits without a bound otherwise).
pub const FLUSH_LIMIT: Duration = Duration::from_secs(10);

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

/// How the completed steps' sliding means are kept: a lone robot's one window, or a
/// fleet's window per robot and their pooled means (`metrics.csv`'s rows, one way).
enum Learning {
    Lone {
        steps: StepAssembler,
        window: SlidingWindow,
    },
    Fleet(FleetWindows),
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
    learning: Learning,
    /// Each robot's entities, rows waiting and counts, in the fleet's order (one: alone).
    tracks: Vec<Track>,
    /// The graph's metrics rows: the lone robot's, or a fleet's pooled.
    metrics: Rows<MetricRow>,
    /// When the oldest row waiting was taken.
    oldest: Option<Instant>,
    /// The events recorded, by sender and number: none twice, the gaps known.
    tally: tally::Tally,
    /// Set once the recording was stopped (its disk nearly full): the last step whose frame
    /// it holds. Later frames are counted as missed, not recorded.
    ended: Option<u64>,
    /// The live changes recorded, by order and step.
    live_seen: std::collections::HashSet<(u64, u64)>,
    /// Frames and decisions of a robot the fleet has not (a stranger's or garbage): counted,
    /// said once.
    strangers: u64,
}

/// The wall pieces of `world`, as line strips.
fn strips_of(world: &World) -> Vec<Vec<[f32; 2]>> {
    world
        .segments
        .iter()
        .map(|s| vec![[s.a.x as f32, s.a.y as f32], [s.b.x as f32, s.b.y as f32]])
        .collect()
}

impl Logger {
    /// A logger writing to `rec` for the fleet `robots` (by name, in the fleet's order, each
    /// with its world of its own if it has one; none: one robot); logs the worlds' walls and
    /// the robots' looks once, as static data.
    pub fn new(
        rec: RecordingStream,
        world: &World,
        robots: &[(String, Option<World>)],
    ) -> RecordingStreamResult<Logger> {
        let walls = rerun::LineStrips2D::update_fields().with_colors([[200, 200, 200]]);
        rec.log_static("world/walls", &walls)?;
        let tracks: Vec<Track> = if robots.is_empty() {
            vec![Track::new(0, None)]
        } else {
            robots
                .iter()
                .enumerate()
                .map(|(k, (n, own))| Track::at(k, Some(n), own.is_some()))
                .collect()
        };
        for t in &tracks {
            columns::log_static_styles(&rec, &t.paths, t.color)?;
        }
        // A robot's world of its own: its walls under its own root, drawn once.
        for (t, own) in tracks.iter().zip(robots.iter().map(|(_, w)| w)) {
            if let (Some(path), Some(w)) = (t.paths.own_walls(), own) {
                rec.log_static(path.as_str(), &walls)?;
                rec.log_static(path.as_str(), &rerun::LineStrips2D::new(strips_of(w)))?;
            }
        }
        let learning = if robots.is_empty() {
            Learning::Lone {
                steps: StepAssembler::default(),
                window: SlidingWindow::default(),
            }
        } else {
            Learning::Fleet(FleetWindows::new(robots.len()))
        };
        let mut log = Logger {
            worlds: Vec::new(),
            movers_styled: false,
            world_texts: Default::default(),
            rec,
            learning,
            tracks,
            metrics: Rows::default(),
            oldest: None,
            tally: tally::Tally::default(),
            ended: None,
            live_seen: std::collections::HashSet::new(),
            strangers: 0,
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
        self.at(step, None);
        self.rec
            .log("world/walls", &rerun::LineStrips2D::new(strips_of(world)))?;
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
        self.tracks
            .iter()
            .map(|t| t.frames_missed + t.decisions_missed)
            .sum()
    }

    /// Goes on after earlier segments that hold `before` (each robot's frames by the
    /// entity of its pose, [`Paths::robot`]), which end at step `last` where they hold none
    /// of a robot: the steps after each robot's last are missed until this logger's first
    /// frame of it, and counted.
    pub fn continue_after(&mut self, before: &BTreeMap<String, Span>, last: Option<u64>) {
        for t in &mut self.tracks {
            let prior = before.get(&t.paths.robot()).copied().unwrap_or_default();
            t.continue_after(prior, last);
        }
    }

    /// The first step whose frame this logger recorded (of any robot).
    pub fn first_step(&self) -> Option<u64> {
        self.tracks.iter().filter_map(|t| t.first_frame).min()
    }

    /// What is recorded so far over every segment, as the launcher shows it: frames recorded
    /// and missed add up to the span from the first step recorded to the last (of a fleet:
    /// summed over its robots, and the last step the one every robot has reached);
    /// decisions missed are this logger's own.
    pub fn stats(&self) -> LoggerStats {
        let (steps, gaps) = self
            .tracks
            .iter()
            .map(Track::span)
            .fold((0, 0), |(s, g), (ts, tg)| (s + ts, g + tg));
        let last_step = self
            .tracks
            .iter()
            .map(|t| t.last_frame.or(t.prior.last).unwrap_or(0))
            .min()
            .unwrap_or(0);
        LoggerStats {
            steps,
            gaps,
            last_step,
            decisions_missed: self.tracks.iter().map(|t| t.decisions_missed).sum(),
        }
    }

    /// The robot a frame or a decision names: its track, or none (counted, said once) for
    /// one the fleet has not.
    fn track_of(&mut self, robot: u32, step: u64) -> Option<usize> {
        let k = robot as usize;
        if k < self.tracks.len() {
            return Some(k);
        }
        self.strangers += 1;
        if self.strangers == 1 {
            let n = self.tracks.len();
            let text = format!(
                "a message of robot {robot}, which this graph has not (its {n} robot(s) are                  0..={}): not recorded, and every later one counted only",
                n - 1
            );
            let _ = self.note(step, &text);
        }
        None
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
    /// step already recorded of its robot (sent again after a silence or a restart of the
    /// body, the same frame) is not recorded twice: each robot's steps only go forward.
    pub fn frame(&mut self, f: &SensorFrame) {
        let Some(k) = self.track_of(f.robot, f.step) else {
            return;
        };
        let ended = self.ended.is_some();
        let t = &mut self.tracks[k];
        if t.last_frame.is_some_and(|l| f.step <= l) {
            return;
        }
        if ended {
            // Seen, not recorded: the span grows, the frames recorded do not.
            t.last_frame = Some(f.step);
            return;
        }
        t.frames_missed += missed(&mut t.last_frame, f.step);
        t.frames_recorded += 1;
        t.first_frame.get_or_insert(f.step);
        let [x, y, heading] = f.pose;
        t.frames.push(
            f.step,
            time_of(f.stamp_ns),
            FrameRow {
                position: [x, y],
                heading: [4.0 * heading.cos(), 4.0 * heading.sin()],
                sensors: f.readings().len(),
                ranges: f.ranges,
            },
        );
        t.mark([x, y], f.collided.is_yes());
        self.taken();
    }

    /// An action: the choice, its Q-values and temperature, the reward of the step it closed,
    /// and the sliding metrics of that step (of a fleet: the robot's, and the pooled once
    /// every robot has the step).
    pub fn action(&mut self, a: &ActionMsg) {
        if a.fault().is_some() {
            // Garbage from the action's writer: the motor dropped it and the event log says
            // why; it is no decision of the record (the launcher's rule too).
            return;
        }
        let Some(k) = self.track_of(a.robot, a.step) else {
            return;
        };
        let gaps = self.gaps();
        let t = &mut self.tracks[k];
        if t.last_action.is_some_and(|l| a.step + 1 < l) {
            // A step from the past: no decision of the record either.
            return;
        }
        t.decisions_missed += missed(&mut t.last_action, a.step);
        let time = time_of(a.stamp_ns);
        t.actions.push(
            a.step,
            time,
            ActionRow {
                q_values: a.q_values,
                action: a.action,
                winner: a.winner,
                temperature: a.temperature,
            },
        );
        // The step that just completed (a.step − 1): its metrics go there.
        match &mut self.learning {
            Learning::Lone { steps, window } => {
                if let Some((step, record)) = steps.push(a.decision()) {
                    let window = window.push(&record);
                    let row = MetricRow {
                        reward: record.reward,
                        window,
                        gaps,
                    };
                    self.metrics.push(step, time, row);
                }
            }
            Learning::Fleet(fleet) => {
                if let Some((step, record)) = fleet.assemble(k, a.decision())
                    && let Some(RobotStep { means, pooled, .. }) = fleet.complete(k, step, &record)
                {
                    let row = |window| MetricRow {
                        reward: record.reward,
                        window,
                        gaps,
                    };
                    t.metrics.push(step, time, row(means));
                    if let Some(all) = pooled {
                        self.metrics.push(step, time, row(all));
                    }
                }
            }
        }
        self.taken();
    }

    /// Whether the rows waiting make a batch (enough steps, or old enough).
    pub fn due(&self) -> bool {
        self.tracks.iter().map(Track::rows_waiting).sum::<usize>() >= BATCH_STEPS
            || self.oldest.is_some_and(|t| t.elapsed() >= BATCH_AGE)
    }

    /// Sends the rows waiting, one `send_columns` per entity, then each robot's trail and
    /// collision marks as they are now.
    pub fn send_batch(&mut self) -> RecordingStreamResult<()> {
        self.oldest = None;
        let lone = if self.tracks.len() == 1 && !self.tracks[0].paths.in_fleet() {
            MetricsOf::Lone
        } else {
            MetricsOf::Robot
        };
        // The movers where they are at the steps of the first robot's frames that has any.
        if let Some(t) = self.tracks.iter().find(|t| !t.frames.is_empty()) {
            columns::send_movers(&self.rec, &t.frames, &self.worlds)?;
        }
        for k in 0..self.tracks.len() {
            let t = &mut self.tracks[k];
            let last = t.frames.last();
            let (frames, actions, metrics) = (t.frames.take(), t.actions.take(), t.metrics.take());
            columns::send_frames(&self.rec, frames, &t.paths)?;
            columns::send_actions(&self.rec, actions, &t.paths)?;
            columns::send_metrics(&self.rec, metrics, &t.paths, lone)?;
            let Some((last, last_time)) = last else {
                continue;
            };
            self.at(last as u64, Some(last_time));
            let t = &mut self.tracks[k];
            let trail = &t.trail[t.trail.len().saturating_sub(TRAIL_MAX)..];
            self.rec.log(
                t.paths.trail(),
                &rerun::LineStrips2D::new([trail.to_vec()])
                    .with_colors([t.color])
                    .with_radii([0.15]),
            )?;
            if std::mem::take(&mut t.new_collisions) {
                let marks = &t.collisions[t.collisions.len().saturating_sub(COLLISIONS_MAX)..];
                self.rec.log(
                    t.paths.collisions(),
                    &rerun::Points2D::new(marks.iter().copied())
                        .with_radii([0.6])
                        .with_colors([[255, 60, 60]]),
                )?;
            }
        }
        let of = if lone == MetricsOf::Lone {
            MetricsOf::Lone
        } else {
            MetricsOf::Pooled
        };
        columns::send_metrics(&self.rec, self.metrics.take(), &Paths::lone(), of)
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
        let last = self.stats().last_step;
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
mod tests;
