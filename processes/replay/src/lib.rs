//! The replay body (`body = "replay"`): a raw recording's sensor frames fed into the graph
//! again, in the order they came, bit for bit — as fast as the graph answers (`pace =
//! "lockstep"`) or as they came (`"recorded"`). The frames carry what cut transitions in the
//! recorded run (a swap's change of body, a failed swap's missing step), so with the run's
//! seed and config the maps and the Q-learner decide as they did: each wheel command is
//! checked against the recorded action of its step, and the first that differs is reported
//! once, with how many more.
//!
//! WheelCommand in, SensorFrame out, like any body; a killed replay goes on from its journal.

use serde::Deserialize;
use somnav_interfaces::{Action, FileError, config::resolve};
use somnav_node::config::{Follow, Pace, ReplaySpec};
use somnav_node::declare::{Declaration, Place};
use somnav_node::journal::{self, Journal};
use somnav_node::pacing::{RESEND_AFTER, Shown};
use somnav_node::payload::{Payload, SensorFrame, WheelCommand};
use somnav_node::raw::{self, ActionLog, Meta};
use somnav_node::{Context, Events, ProcessError, Role, Task};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// What the replay body (it keeps the recorded pace: no live key) is to the launcher: its role, the config's tables it reads (its [`Keys`]),
/// the live tables it owns.
pub const DECLARATION: Declaration = Declaration {
    role: Role::BODY,
    body: Some(somnav_node::payload::BodyKind::REPLAY),
    keys: somnav_node::declare::fields::<Keys>,
    live: &[],
    reads: || vec![WheelCommand::TOPIC],
    writes: || vec![SensorFrame::TOPIC],
    place: Place::Loop,
};

/// The keys of the graph config the replay reads.
#[derive(Deserialize)]
pub struct Keys {
    replay: ReplaySpec,
    /// The recording's description, as the plan read it from `raw.toml` at the start.
    raw_index: Meta,
    #[serde(default = "somnav_interfaces::config::default_seed")]
    seed: u64,
}

/// What a raw recording gives a replay: its frames in order, and the action recorded for
/// each step (by step and body).
pub struct Recorded {
    /// The recording's description.
    pub meta: Meta,
    /// The frames, in the order the recorder took them.
    pub frames: Vec<SensorFrame>,
    /// The recorded actions; `None` if the recording holds none (an old or partial one).
    pub actions: Option<ActionLog>,
    /// What the reading noticed that the user should know (a torn end).
    pub notes: Vec<String>,
}

/// Ends a recording's frames before the first damaged one ([`SensorFrame::fault`]), with a
/// note naming its step, file and fault: fed in, it would be answered by nothing and sent
/// again for ever.
fn cut_at_damage(frames: &mut Vec<SensorFrame>, file: &Path, notes: &mut Vec<String>) {
    if let Some(k) = frames.iter().position(|f| f.fault().is_some()) {
        let f = &frames[k];
        notes.push(format!(
            "the frame of step {} in {} is damaged ({}): the replay ends before it",
            f.step,
            file.display(),
            f.fault().unwrap_or_default()
        ));
        frames.truncate(k);
    }
}

fn bad(path: &Path, message: String) -> FileError {
    FileError {
        path: path.to_path_buf(),
        line: None,
        message,
    }
}

impl Recorded {
    /// Reads the recording in `dir`: an error naming the file and the fix if it is none, of
    /// another layout, or holds another service.
    pub fn load(dir: &Path) -> Result<Recorded, FileError> {
        let meta = Meta::read(dir)?.ok_or_else(|| {
            bad(
                &dir.join(raw::META),
                "is missing: [replay] raw names no raw recording (make one with `somnav run \
                 --raw DIR`)"
                    .into(),
            )
        })?;
        Recorded::indexed(dir, meta)
    }

    /// Reads the recording in `dir` whose description is `meta` (as the plan carries it:
    /// `raw.toml` is not read again).
    pub fn indexed(dir: &Path, meta: Meta) -> Result<Recorded, FileError> {
        let mut notes = Vec::new();
        let mut frames = raw::read_topic::<SensorFrame>(dir, &meta.graph, &mut notes)?;
        cut_at_damage(&mut frames, &raw::path(dir, SensorFrame::TOPIC), &mut notes);
        if frames.is_empty() {
            return Err(bad(
                &raw::path(dir, SensorFrame::TOPIC),
                "holds no frame: there is nothing to replay".into(),
            ));
        }
        let actions = ActionLog::read(dir, &meta.graph, &mut notes)?;
        if actions.is_none() {
            notes.push(format!(
                "{} has no actions: the replay cannot check the graph decides as it did",
                dir.display()
            ));
        }
        Ok(Recorded {
            meta,
            frames,
            actions,
            notes,
        })
    }
}

/// How the graph's decisions compare with the recorded ones so far.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Check {
    /// Steps whose command was compared.
    pub checked: u64,
    /// Steps whose command differed from the recorded action.
    pub differed: u64,
    /// The first that differed: its step and what differed.
    pub first: Option<(u64, String)>,
    /// Steps with no recorded action to compare with (the recorder missed it).
    pub unrecorded: u64,
}

impl Check {
    /// Compares the command `cmd` (of its step, for its body) with the recorded action; the
    /// first difference is returned once, to be reported.
    fn command(&mut self, cmd: &WheelCommand, recorded: Option<&ActionLog>) -> Option<String> {
        let Some(want) = recorded.and_then(|r| r.get(cmd.step, cmd.body.0)) else {
            self.unrecorded += 1;
            return None;
        };
        self.checked += 1;
        if want == cmd.action {
            return None;
        }
        self.differed += 1;
        if self.first.is_some() {
            return None;
        }
        let name = |a: u32| match Action::from_index(a as usize) {
            Some(Action::TurnLeft) => "turn left",
            Some(Action::TurnRight) => "turn right",
            Some(Action::Forward) => "forward",
            Some(Action::Backward) => "backward",
            None => "no action",
        };
        let what = format!(
            "the graph chose action {} ({}) at step {}, the recorded run {} ({})",
            cmd.action,
            name(cmd.action),
            cmd.step,
            want,
            name(want)
        );
        self.first = Some((cmd.step, what.clone()));
        Some(what)
    }

    /// One line on the whole replay.
    pub fn summary(&self) -> String {
        let mut s = match &self.first {
            None => format!(
                "the graph's action equals the recorded one at all {} decisions checked",
                self.checked
            ),
            Some((step, what)) => format!(
                "the graph's action differs from the recorded one at {} of {} decisions checked, \
                 first at step {step}: {what}",
                self.differed, self.checked
            ),
        };
        if self.unrecorded > 0 {
            s.push_str(&format!(
                " ({} steps have no recorded action to compare with)",
                self.unrecorded
            ));
        }
        s
    }
}

/// The replay body: the recorded frames and the one shown now.
pub struct Replay {
    recorded: Recorded,
    dir: PathBuf,
    /// The index of the frame shown.
    at: usize,
    shown: Option<Shown<SensorFrame>>,
    /// Whether the shown frame's command was checked (a frame sent again is checked once).
    checked_at: Option<usize>,
    pace: Pace,
    follow: Follow,
    /// The what-if's changes, described (none: a re-simulation, which must not diverge).
    what_if: Vec<String>,
    /// When the first frame went out, and its stamp: the recorded pace counts from them.
    origin: Option<(Instant, u64)>,
    check: Check,
    events: Events,
    journal: Option<Journal>,
    finished: bool,
}

impl Replay {
    /// A replay of `recorded` (from folder `dir`) at `pace`, the actions chosen as `follow`
    /// says, reporting to `events`.
    pub fn with(
        recorded: Recorded,
        dir: PathBuf,
        (pace, follow): (Pace, Follow),
        events: Events,
    ) -> Replay {
        Replay {
            recorded,
            dir,
            at: 0,
            shown: None,
            checked_at: None,
            pace,
            follow,
            what_if: Vec::new(),
            origin: None,
            check: Check::default(),
            events,
            journal: None,
            finished: false,
        }
    }

    /// How the graph's decisions compared with the recorded ones so far.
    pub fn check(&self) -> &Check {
        &self.check
    }

    fn show(&mut self, now: Instant) -> SensorFrame {
        let f = self.recorded.frames[self.at];
        journal::keep(&mut self.journal, f.step, &(self.at as u64), &self.events);
        self.shown = Some(Shown::new(f, now));
        f
    }

    /// How long to wait before the frame at `at` goes out, at the recorded pace.
    fn wait(&mut self, now: Instant) -> Duration {
        let stamp = self.recorded.frames[self.at].stamp_ns;
        let Some((t0, s0)) = self.origin else {
            self.origin = Some((now, stamp));
            return Duration::ZERO;
        };
        if self.pace == Pace::Lockstep {
            return Duration::ZERO;
        }
        let due = t0 + Duration::from_nanos(stamp.saturating_sub(s0));
        due.saturating_duration_since(now)
    }

    /// The same replay as a what-if of `changes` (described): its divergence is reported as
    /// the answer, not as a fault.
    pub fn what_if(mut self, changes: Vec<String>) -> Replay {
        self.what_if = changes;
        self
    }

    /// "what-if (the changes): " for a what-if, nothing for a re-simulation.
    fn what_if_prefix(&self) -> String {
        if self.what_if.is_empty() {
            String::new()
        } else {
            format!("what-if ({}): ", self.what_if.join(", "))
        }
    }

    fn end(&mut self) {
        self.finished = true;
        let frames = &self.recorded.frames;
        let text = format!(
            "{}replay of {} done: {} frames fed (steps {}..={}); {}",
            self.what_if_prefix(),
            self.dir.display(),
            frames.len(),
            frames.first().map_or(0, |f| f.step),
            frames.last().map_or(0, |f| f.step),
            match self.follow {
                Follow::Graph => self.check.summary(),
                Follow::Log => format!(
                    "following the log, the learners learnt from its transitions: {}",
                    self.check.summary()
                ),
            }
        );
        let last = frames.last().map_or(0, |f| f.step);
        if self.check.first.is_some() && self.what_if.is_empty() {
            self.events.warn(last, &text);
        } else {
            self.events.announce(last, &text);
        }
    }
}

impl Task for Replay {
    type In = WheelCommand;
    type Out = SensorFrame;
    type Keys = Keys;
    type State = ();
    const DECLARATION: &'static Declaration = &DECLARATION;
    const NAME: &'static str = "replay";

    fn new(keys: Keys, ctx: &Context, _: Option<(u64, ())>) -> Result<Replay, ProcessError> {
        let dir = resolve(&keys.replay.raw, &ctx.args.config);
        let recorded = Recorded::indexed(&dir, keys.raw_index.clone())?;
        let events = ctx.events()?;
        for n in &recorded.notes {
            events.warn(0, n);
        }
        let seed = ctx.seed(keys.seed);
        // Following the log, the seed only seeds the learners' own draws: any seed is fine.
        if seed != recorded.meta.seed && !keys.replay.follows_log() {
            events.warn(
                0,
                &format!(
                    "the replay runs seed {seed}, the recording in {} was made with seed {}: \
                     the graph will not decide as it did (run it with --seed {})",
                    dir.display(),
                    recorded.meta.seed,
                    recorded.meta.seed
                ),
            );
        }
        let how = (keys.replay.pace, keys.replay.follow);
        let mut replay = Replay::with(recorded, dir, how, events).what_if(keys.replay.what_if);
        let Some(state) = &ctx.args.state_dir else {
            return Ok(replay);
        };
        // Restarted: go on from the frame shown last, as the simulator does.
        if ctx.args.resume
            && let Some((seq, at)) = journal::read::<u64>(state, Replay::NAME)?
            && (at as usize) < replay.recorded.frames.len()
        {
            replay.at = at as usize;
            replay.events.info(
                seq,
                &format!(
                    "replay goes on from frame {} (step {seq}), where its journal left it",
                    at + 1
                ),
            );
        }
        replay.journal = Some(Journal::create(state, Replay::NAME)?);
        Ok(replay)
    }

    fn start(&mut self, now: Instant) -> Option<SensorFrame> {
        self.wait(now);
        Some(self.show(now))
    }

    fn process(&mut self, cmd: &WheelCommand, now: Instant) -> Option<SensorFrame> {
        let shown = self.shown.as_ref()?.msg;
        // A stop, or a command for another frame than the one shown, moves nothing.
        if self.finished || cmd.stop.is_yes() || cmd.step != shown.step || cmd.body != shown.body {
            return None;
        }
        if self.checked_at != Some(self.at) {
            self.checked_at = Some(self.at);
            let differs = self.check.command(cmd, self.recorded.actions.as_ref());
            if let Some(what) = differs.as_ref().filter(|_| !self.what_if.is_empty()) {
                self.events.announce(
                    cmd.step,
                    &format!(
                        "{}the graph leaves the recorded run at step {}: {what}",
                        self.what_if_prefix(),
                        cmd.step
                    ),
                );
            } else if let Some(what) = differs {
                let why = match self.follow {
                    Follow::Graph => {
                        "the config, seed or build differs from the recorded run's, or a \
                         learner restarted from a checkpoint in it"
                    }
                    Follow::Log => {
                        "it follows the log, so the Q-learner did not execute the logged \
                         action: is [replay] in the config the Q-learner read?"
                    }
                };
                self.events.warn(
                    cmd.step,
                    &format!(
                        "the replay diverges from the recorded run at step {}: {what} ({why}); \
                         reported once",
                        cmd.step
                    ),
                );
            }
        }
        if self.at + 1 >= self.recorded.frames.len() {
            self.end();
            return None;
        }
        self.at += 1;
        let wait = self.wait(now);
        if !wait.is_zero() {
            std::thread::sleep(wait);
        }
        Some(self.show(now + wait))
    }

    fn idle(&mut self, now: Instant) -> Option<SensorFrame> {
        if self.finished {
            return None;
        }
        let frame = self.shown.as_mut()?.resend(now)?;
        self.events.warn(
            frame.step,
            &format!(
                "no command for {} ms: recorded frame of step {} sent again",
                RESEND_AFTER.as_millis(),
                frame.step
            ),
        );
        Some(frame)
    }

    fn done(&self) -> bool {
        self.finished
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use somnav_node::payload::padded;
    use somnav_node::payload::{BodyKind, Flag};

    fn frame(step: u64, stamp_ms: u64, body: BodyKind) -> SensorFrame {
        SensorFrame {
            step,
            stamp_ns: stamp_ms * 1_000_000,
            body,
            robot: 0,
            collided: Flag::NO,
            sensors: 3,
            ranges: padded([step as f32, 0.5, 0.25]),
            raw: [0; 8],
            pose: [0.0; 3],
        }
    }

    fn cmd(step: u64, action: u32, body: BodyKind) -> WheelCommand {
        WheelCommand {
            step,
            stamp_ns: 0,
            body,
            robot: 0,
            pose: [0.0; 3],
            action,
            stop: Flag::NO,
            left: 1.0,
            right: 1.0,
            duration_ms: 250,
        }
    }

    fn replay(frames: Vec<SensorFrame>, actions: &[(u64, u32)], pace: Pace) -> Replay {
        let recorded = Recorded {
            meta: Meta {
                graph: "g".into(),
                layout_version: somnav_node::payload::LAYOUT_VERSION,
                seed: 1,
                config: "c.toml".into(),
                started_ns: 0,
            },
            actions: Some(ActionLog::from_decisions(actions.iter().map(|&(s, a)| {
                (s, frames.iter().find(|f| f.step == s).unwrap().body.0, a)
            }))),
            frames,
            notes: Vec::new(),
        };
        let how = (pace, Follow::Graph);
        Replay::with(recorded, "raw".into(), how, Events::offline("replay"))
    }

    #[test]
    fn a_recording_ends_before_its_first_damaged_frame_and_says_where() {
        // (The helper's frames carry their step as ranges[0]: readings in [0, 1] here.)
        let sound = |k| SensorFrame {
            sensors: 3,
            ranges: padded([0.5; 3]),
            ..frame(k, 0, BodyKind::SIM)
        };
        let mut frames: Vec<SensorFrame> = (1..=5).map(sound).collect();
        frames[3].ranges[1] = f32::NAN;
        let mut notes = Vec::new();
        cut_at_damage(&mut frames, Path::new("raw/sensor_frame.iox2"), &mut notes);
        assert_eq!(frames.iter().map(|f| f.step).collect::<Vec<_>>(), [1, 2, 3]);
        assert_eq!(
            notes,
            [
                "the frame of step 4 in raw/sensor_frame.iox2 is damaged (ranges[1] is NaN, not \
              a reading in [0, 1]): the replay ends before it"
            ]
        );
        // A sound recording is kept whole.
        let mut whole: Vec<SensorFrame> = (1..=3).map(sound).collect();
        cut_at_damage(&mut whole, Path::new("x"), &mut notes);
        assert_eq!((whole.len(), notes.len()), (3, 1));
    }

    #[test]
    fn frames_go_out_in_order_one_per_answer_and_the_last_ends_it() {
        let t0 = Instant::now();
        let s = BodyKind::SIM;
        // Step 2 was sent twice in the recorded run; the swap to hardware starts at 4.
        let frames = vec![
            frame(1, 0, s),
            frame(2, 50, s),
            frame(2, 300, s),
            frame(3, 350, s),
            frame(4, 400, BodyKind::KHEPERA),
        ];
        let mut r = replay(
            frames.clone(),
            &[(1, 2), (2, 2), (3, 0), (4, 1)],
            Pace::Lockstep,
        );
        assert_eq!(r.start(t0), Some(frames[0]));
        // A command for another step or a stop moves nothing.
        assert_eq!(r.process(&cmd(7, 2, s), t0), None);
        assert_eq!(
            r.process(
                &WheelCommand {
                    stop: Flag::YES,
                    ..cmd(1, 2, s)
                },
                t0
            ),
            None
        );
        assert_eq!(r.process(&cmd(1, 2, s), t0), Some(frames[1]));
        assert_eq!(
            r.process(&cmd(2, 2, s), t0),
            Some(frames[2]),
            "sent again, as recorded"
        );
        assert_eq!(r.process(&cmd(2, 2, s), t0), Some(frames[3]));
        // A command from the other body is not this frame's.
        assert_eq!(r.process(&cmd(3, 0, BodyKind::KHEPERA), t0), None);
        assert_eq!(r.process(&cmd(3, 0, s), t0), Some(frames[4]));
        assert!(!r.done());
        assert_eq!(r.process(&cmd(4, 1, BodyKind::KHEPERA), t0), None);
        assert!(r.done());
        assert_eq!(
            r.check(),
            &Check {
                checked: 5,
                ..Check::default()
            }
        );
        let ev = r.events.kept();
        let last = ev.last().unwrap();
        assert!(
            last.text().contains("5 frames fed (steps 1..=4)")
                && last
                    .text()
                    .contains("equals the recorded one at all 5 decisions"),
            "{}",
            last.text()
        );
        // Nothing is sent again after the end.
        assert_eq!(r.idle(t0 + Duration::from_secs(5)), None);
    }

    #[test]
    fn the_first_divergence_is_reported_once_with_its_step_and_the_actions() {
        let t0 = Instant::now();
        let s = BodyKind::SIM;
        let frames: Vec<SensorFrame> = (1..=4).map(|i| frame(i, i * 10, s)).collect();
        // Step 3 has no recorded action (the recorder missed it).
        let mut r = replay(frames, &[(1, 2), (2, 2), (4, 2)], Pace::Lockstep);
        r.start(t0);
        r.process(&cmd(1, 2, s), t0);
        r.process(&cmd(2, 0, s), t0);
        r.process(&cmd(3, 1, s), t0);
        r.process(&cmd(4, 1, s), t0);
        let c = r.check().clone();
        assert_eq!((c.checked, c.differed, c.unrecorded), (3, 2, 1));
        assert_eq!(c.first.as_ref().map(|f| f.0), Some(2));
        let warns: Vec<String> = r
            .events
            .kept()
            .iter()
            .map(|e| e.text().to_string())
            .filter(|t| t.contains("diverges"))
            .collect();
        assert_eq!(warns.len(), 1, "{warns:?}");
        assert!(
            warns[0].contains("step 2: the graph chose action 0 (turn left) at step 2, the recorded run 2 (forward)"),
            "{}",
            warns[0]
        );
        assert!(c.summary().contains(
            "differs from the recorded one at 2 of 3 decisions checked, first at step 2"
        ));
        assert!(c.summary().contains("1 steps have no recorded action"));
    }

    #[test]
    fn at_the_recorded_pace_a_frame_waits_for_its_time_and_in_lockstep_none_does() {
        let t0 = Instant::now();
        let s = BodyKind::SIM;
        let frames = vec![frame(1, 1000, s), frame(2, 1060, s), frame(3, 1030, s)];
        for (pace, want) in [(Pace::Recorded, 60), (Pace::Lockstep, 0)] {
            let mut r = replay(frames.clone(), &[], pace);
            r.start(t0);
            r.at = 1;
            // Fake clock: the second frame is due 60 ms after the first went out.
            assert_eq!(r.wait(t0), Duration::from_millis(want), "{pace:?}");
            assert_eq!(r.wait(t0 + Duration::from_millis(80)), Duration::ZERO);
            // A stamp from before the last (another body's clock) waits for nothing.
            r.at = 2;
            assert!(r.wait(t0) <= Duration::from_millis(30));
        }
        // And the real clock: it sleeps until then.
        let mut r = replay(frames.clone(), &[], Pace::Recorded);
        r.start(Instant::now());
        let wall = Instant::now();
        assert_eq!(r.process(&cmd(1, 2, s), Instant::now()), Some(frames[1]));
        assert!(
            wall.elapsed() >= Duration::from_millis(55),
            "{:?}",
            wall.elapsed()
        );
    }

    #[test]
    fn a_frame_without_an_answer_is_sent_again_after_250_ms() {
        let t0 = Instant::now();
        let frames = vec![frame(1, 0, BodyKind::SIM), frame(2, 1, BodyKind::SIM)];
        let mut r = replay(frames.clone(), &[], Pace::Lockstep);
        r.start(t0);
        assert_eq!(r.idle(t0 + Duration::from_millis(249)), None);
        assert_eq!(r.idle(t0 + Duration::from_millis(250)), Some(frames[0]));
    }
}
