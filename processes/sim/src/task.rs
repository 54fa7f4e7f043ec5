//! The `sim` process's task: the simulated body in the graph. WheelCommand in, SensorFrame
//! out. Lockstep: it simulates step t+1 only when the command for step t arrives, so the graph
//! runs as fast as it can, deterministically; realtime: each step takes one period.

use crate::WORLD;
use crate::body::BodyState;
use crate::{Body, RobotSpec};
use serde::{Deserialize, Serialize};
use somnav_interfaces::{Action, MAX_SENSORS, Stream};
use somnav_node::config::{Mode, default_rate};
use somnav_node::declare::LiveTable;
use somnav_node::declare::{Declaration, Place};
use somnav_node::fleet::{FleetRobot, Seat};
use somnav_node::journal::{self, Journal};
use somnav_node::live::{ChangeSpec, Live, flatten};
use somnav_node::pacing::{PAUSE_POLL, Pacer, Pause, RESEND_AFTER, Shown};
use somnav_node::payload::{BodyKind, LiveChange, Payload, SensorFrame, WheelCommand, stamp_now};
use somnav_node::schedule::RATE;
use somnav_node::{Context, Events, ProcessError, Role, Task};
use somnav_world::WorldText;
use std::time::Instant;

/// The live tables the simulator owns: its pace and its world.
const LIVE: &[LiveTable] = &[RATE, WORLD];

/// Those of a fleet's robot in a world of its own: its pace only.
const OWN_WORLD: &[LiveTable] = &[RATE];

/// The world a `world` change names: its text as the plan read it, or its file now (a
/// change asked of the running graph).
fn world_of(
    texts: &std::collections::BTreeMap<String, WorldText>,
    c: &somnav_node::live::Change,
) -> Result<somnav_world::World, String> {
    match c.value.as_str().and_then(|f| texts.get(f)) {
        Some(text) => text.world().map_err(|e| e.to_string()),
        None => crate::world_change::load(&c.value),
    }
}

/// What the simulator is to the launcher: its role, the config's tables it reads (its [`Keys`]),
/// the live tables it owns.
pub const DECLARATION: Declaration = Declaration {
    role: Role::BODY,
    body: Some(somnav_node::payload::BodyKind::SIM),
    keys: somnav_node::declare::fields::<Keys>,
    live: LIVE,
    reads: || vec![WheelCommand::TOPIC, LiveChange::TOPIC],
    writes: || vec![SensorFrame::TOPIC, LiveChange::TOPIC],
    place: Place::Loop,
};

/// The keys of the graph config the simulator reads.
#[derive(Deserialize)]
pub struct Keys {
    world: WorldText,
    #[serde(default)]
    robot: RobotSpec,
    #[serde(default = "somnav_interfaces::config::default_seed")]
    seed: u64,
    #[serde(default)]
    mode: Mode,
    #[serde(default = "default_rate")]
    rate_hz: f64,
    #[serde(default)]
    change: Vec<ChangeSpec>,
    /// The run's pauses ([`somnav_node::declare::run_keys::PAUSES`]).
    #[serde(default)]
    pauses: Vec<(u64, std::path::PathBuf)>,
    /// The worlds the `[[change]]` schedule changes to, each file's text as the plan read it
    /// ([`crate::world_change::WORLD_TEXTS`]).
    #[serde(default)]
    world_texts: std::collections::BTreeMap<String, WorldText>,
    /// The fleet's robots (`[[fleet]]`): where this one starts, its world, who shares it.
    #[serde(default)]
    fleet: Vec<FleetRobot>,
    /// Which robot of the fleet it is ([`somnav_node::fleet::SEAT`]; none: the lone robot).
    #[serde(default)]
    seat: Option<Seat>,
}

/// The robots of a fleet a simulator shares its world with: where each stood at each step,
/// from their wheel commands (each carries its robot's pose at the frame it answers), so each
/// moves and senses with the others where they stood before the step — in lockstep only once
/// every one's command of the step came, as one process steps them. A robot whose command
/// is a Khepera's is not in the world at that step (swapped to its robot, or one from the
/// start): it is known there, and met nowhere.
#[derive(Debug, Clone, Default)]
struct Company {
    /// The other robots of the shared world, by index.
    robots: Vec<u32>,
    /// Their poses, by (step, robot), from the step of this robot's shown frame on; none
    /// for a robot in another body at that step.
    poses: std::collections::BTreeMap<(u64, u32), Option<[f32; 3]>>,
}

impl Company {
    /// Takes another robot's command: where it stood at its step, or that it is not in the
    /// world (its body is not a simulator).
    fn take(&mut self, cmd: &WheelCommand, from: u64) {
        if self.robots.contains(&cmd.robot) && cmd.step >= from {
            let pose = (cmd.body == BodyKind::SIM).then_some(cmd.pose);
            self.poses.insert((cmd.step, cmd.robot), pose);
        }
    }

    /// Whether every other robot's pose at `step` is known.
    fn all_at(&self, step: u64) -> bool {
        self.robots
            .iter()
            .all(|r| self.poses.contains_key(&(step, *r)))
    }

    /// The others' centres for the move of `step`: each at that step (lockstep), or where it
    /// was last seen (realtime). The poses before `step` are dropped.
    fn at(&mut self, step: u64, lockstep: bool) -> Vec<somnav_world::geometry::P2> {
        let mut out = Vec::with_capacity(self.robots.len());
        for r in &self.robots {
            let pose = if lockstep {
                self.poses.get(&(step, *r))
            } else {
                self.poses
                    .iter()
                    .filter(|((_, o), _)| o == r)
                    .map(|(_, p)| p)
                    .next_back()
            };
            if let Some(Some(p)) = pose {
                out.push(somnav_world::geometry::P2::new(
                    f64::from(p[0]),
                    f64::from(p[1]),
                ));
            }
        }
        if lockstep {
            self.poses = self.poses.split_off(&(step, 0));
        } else if let Some(&(s, _)) = self.poses.keys().next_back() {
            // Realtime: keep the newest few steps of each.
            self.poses = self.poses.split_off(&(s.saturating_sub(4), 0));
        }
        out
    }
}

/// The body and the step it is at.
pub struct Sim {
    body: Body,
    step: u64,
    collided: bool,
    /// The frame of the current step, and when it last went out.
    shown: Option<Shown<SensorFrame>>,
    pacer: Pacer,
    /// The graph's event log (resent frames are faults worth seeing).
    events: Events,
    /// Where the state of each step is kept for a restart (none in unit tests).
    journal: Option<Journal>,
    /// The run's last step (`--last-step`): no command after it moves the body.
    last_step: Option<u64>,
    /// The run's pauses (`--pause-at`), and the command they keep waiting.
    pauses: Vec<Pause>,
    waiting: Option<WheelCommand>,
    /// The live changes of its pace (`rate_hz`) and its world (`world`).
    live: Live,
    /// The scheduled worlds' texts, by file.
    world_texts: std::collections::BTreeMap<String, WorldText>,
    /// Which robot of a fleet it is (0: the lone robot).
    robot: u32,
    /// Its journal's name: the process's, or a fleet's robot's own.
    journal_name: String,
    /// The robots it shares its world with, and where they stood.
    company: Company,
    /// Its command of the shown step, waiting (lockstep) for the others' of the same step.
    awaiting: Option<WheelCommand>,
}

/// What the journal keeps of the body at a step: enough to show that step's frame again,
/// bit for bit, and go on from it.
#[derive(Serialize, Deserialize)]
struct Kept {
    body: BodyState,
    collided: bool,
    /// The live changes applied so far (its pace, its world): a restarted body goes on in
    /// the world it was in, at the pace it had.
    #[serde(default)]
    applied: Vec<somnav_node::live::Applied>,
}

impl Sim {
    /// The body `body` at step `first_step`, paced by `pacer`, reporting to `events`.
    pub fn with(mut body: Body, first_step: u64, pacer: Pacer, events: Events) -> Sim {
        body.set_step(first_step.max(1));
        Sim {
            body,
            step: first_step.max(1),
            collided: false,
            shown: None,
            pacer,
            events,
            journal: None,
            last_step: None,
            pauses: Vec::new(),
            waiting: None,
            live: Live::new(&[], LIVE, None),
            world_texts: Default::default(),
            robot: 0,
            journal_name: Sim::NAME.to_string(),
            company: Company::default(),
            awaiting: None,
        }
    }

    /// The same body as robot `robot` of a fleet, sharing its world with the robots
    /// `company` (none for a world of its own), its journal named `journal`.
    pub fn seated(mut self, robot: u32, company: Vec<u32>, journal: &str) -> Sim {
        self.robot = robot;
        self.company.robots = company;
        self.journal_name = journal.to_string();
        self
    }

    /// The changes due before the frame of `step` goes out: the pace from that frame on, and
    /// the world the move to it is made in (the body where it stands, or a refusal).
    fn take_changes(&mut self, step: u64) {
        self.live.take_orders(step);
        let (pacer, body, texts) = (&mut self.pacer, &mut self.body, &self.world_texts);
        self.live.apply_due(step, step, |c, _| {
            if c.key != WORLD.name {
                return somnav_node::live::set_rate(pacer, c);
            }
            body.rehome(world_of(texts, c)?)
        });
    }

    /// Holds the command after each pause's step and later ones until that pause ends.
    pub fn paused(mut self, pauses: Vec<Pause>) -> Sim {
        self.pauses = pauses;
        self
    }

    /// Whether a pause keeps the command of `step` waiting.
    fn held(&mut self, step: u64) -> bool {
        self.pauses.iter_mut().any(|p| p.holds(step))
    }

    /// Executes `cmd`, the command of the shown step: the next step's frame.
    fn execute(&mut self, cmd: &WheelCommand, now: Instant) -> Option<SensorFrame> {
        let action = Action::from_index(cmd.action as usize)?;
        // The pace and the world of the next frame are those that hold from its step.
        self.take_changes(cmd.step + 1);
        // Realtime: the body takes one period per step, however fast the decision came.
        let wait = self.pacer.delay(now);
        if !wait.is_zero() {
            std::thread::sleep(wait);
        }
        if !self.company.robots.is_empty() {
            let lockstep = self.pacer.mode() == Mode::Lockstep;
            let others = self.company.at(cmd.step, lockstep);
            self.body.set_others(others);
        }
        self.collided = self.body.execute(action).collided;
        self.step += 1;
        Some(self.frame(now + wait))
    }

    /// Executes `cmd` — in lockstep in a shared world, once the others' commands of its step
    /// came (it waits for them, answered, until then).
    fn move_with_company(&mut self, cmd: &WheelCommand, now: Instant) -> Option<SensorFrame> {
        if self.pacer.mode() == Mode::Lockstep && !self.company.all_at(cmd.step) {
            if let Some(s) = &mut self.shown {
                s.answer();
            }
            self.awaiting = Some(*cmd);
            return None;
        }
        self.execute(cmd, now)
    }

    /// Its own command waiting for the others' of its step, executed once they all came.
    fn go_on(&mut self, now: Instant) -> Option<SensorFrame> {
        let cmd = self.awaiting?;
        if !self.company.all_at(cmd.step) {
            return None;
        }
        self.awaiting = None;
        self.execute(&cmd, now)
    }

    /// Executes no command after step `last` (the run's end).
    pub fn until(mut self, last: Option<u64>) -> Sim {
        self.last_step = last;
        self
    }

    /// Whether the run's last step is done: the body stands, and its last frame is sent again
    /// only while no decision for it came (lost between hosts, both parts would wait for it
    /// for good).
    fn ended(&self) -> bool {
        self.last_step.is_some_and(|l| self.step > l)
    }

    /// Keeps each step's state in `journal` from now on.
    pub fn journaled(mut self, journal: Journal) -> Sim {
        self.journal = Some(journal);
        self
    }

    /// Goes on from the step and state the journal in `dir` holds, if any: its step's frame
    /// is shown again, as the body showed it.
    fn resume(&mut self, dir: &std::path::Path) -> Result<Option<u64>, ProcessError> {
        let Some((step, kept)) = journal::read::<Kept>(dir, &self.journal_name)? else {
            return Ok(None);
        };
        let file = journal::path(dir, &self.journal_name);
        // The world it was in first (its pose is checked there), then the pace it had.
        if let Some(c) = kept
            .applied
            .iter()
            .rev()
            .find(|a| a.change.key == WORLD.name)
        {
            let world = world_of(&self.world_texts, &c.change)
                .map_err(|m| ProcessError::invalid(&file, m))?;
            self.body.put_in(world);
        }
        self.body
            .restore(kept.body)
            .map_err(|m| ProcessError::invalid(&file, m))?;
        let pacer = &mut self.pacer;
        self.live
            .resume(step, &kept.applied, |c, _| {
                if c.key == WORLD.name {
                    Ok(())
                } else {
                    somnav_node::live::set_rate(pacer, c)
                }
            })
            .map_err(|m| ProcessError::invalid(&file, m))?;
        self.step = step;
        self.body.set_step(step);
        self.collided = kept.collided;
        Ok(Some(step))
    }

    fn frame(&mut self, now: Instant) -> SensorFrame {
        if self.journal.is_some() {
            let kept = Kept {
                body: self.body.state(),
                collided: self.collided,
                applied: self.live.applied(),
            };
            journal::keep(&mut self.journal, self.step, &kept, &self.events);
        }
        let x = self.body.sense();
        let pose = self.body.pose();
        let mut f = SensorFrame {
            step: self.step,
            stamp_ns: stamp_now(),
            body: BodyKind::SIM,
            robot: self.robot,
            collided: self.collided.into(),
            sensors: 0,
            ranges: [0.0; MAX_SENSORS],
            raw: [0; 8],
            pose: [pose.pos.x as f32, pose.pos.y as f32, pose.heading as f32],
        };
        f.set_input(&x);
        self.shown = Some(Shown::new(f, now));
        f
    }
}

impl Task for Sim {
    type In = WheelCommand;
    type Out = SensorFrame;
    type Keys = Keys;
    type State = ();
    const DECLARATION: &'static Declaration = &DECLARATION;
    const NAME: &'static str = "sim";

    fn new(keys: Keys, ctx: &Context, _: Option<(u64, ())>) -> Result<Sim, ProcessError> {
        let seat = keys.seat.clone().unwrap_or_default();
        let me = keys.fleet.get(seat.index as usize);
        // A robot of a fleet: its own world's text (as the plan read it), its own start.
        let mut world = match me.and_then(|r| r.world.as_ref()) {
            Some(w) => keys
                .world_texts
                .get(&w.display().to_string())
                .ok_or_else(|| {
                    ctx.invalid(format!(
                        "robot {:?}: the plan holds no text of its world {}; start the graph                          with somnav run",
                        seat.name,
                        w.display()
                    ))
                })?
                .world()?,
            None => keys.world.world()?,
        };
        if let Some(s) = me.and_then(|r| r.start) {
            world.start = somnav_world::StartSpec {
                x: s.x,
                y: s.y,
                heading_deg: s.heading_deg,
            };
        }
        let seed = ctx.seed(keys.seed);
        let body = Body::new(
            world,
            keys.robot,
            Stream::World.seed_of(seed, seat.index as usize),
        )?;
        let mut sim = Sim::with(
            body,
            ctx.args.first_step,
            Pacer::new(keys.mode, keys.rate_hz)
                .map_err(|m| ProcessError::invalid(&ctx.args.config, m))?,
            ctx.events()?,
        )
        .until(ctx.args.last_step)
        .paused(somnav_node::pacing::Pause::list(&keys.pauses));
        // A fleet's robot in a world of its own takes no change of world: the fleet's shared
        // world is the one changed (as the in-process runner does).
        let tables = if me.is_some_and(|r| r.world.is_some()) {
            OWN_WORLD
        } else {
            LIVE
        };
        sim.live = Live::new(&flatten(&keys.change), tables, Some(ctx.events()?))
            .reporting(&[WORLD.name])
            .asked_on(
                ctx.node,
                tables,
                &somnav_node::fleet::owner_name(Role::BODY.name(), keys.seat.as_ref()),
            )?;
        sim.world_texts = keys.world_texts;
        if let Some(seat) = &keys.seat {
            // The robots of the shared world beside it, if it is in it: whatever body each
            // is in now, its commands say whether it is there.
            let shares = |r: &FleetRobot| r.world.is_none();
            let company = match me {
                Some(r) if shares(r) => (0..keys.fleet.len() as u32)
                    .filter(|&j| j != seat.index && shares(&keys.fleet[j as usize]))
                    .collect(),
                _ => Vec::new(),
            };
            sim = sim.seated(seat.index, company, &format!("{}-{}", Sim::NAME, seat.name));
        }
        // No state folder (a process started by hand): nothing to go on from after a restart.
        let Some(dir) = &ctx.args.state_dir else {
            return Ok(sim);
        };
        // Restarted (or resumed): go on from the last step shown, not from the start.
        if ctx.args.resume
            && let Some(step) = sim.resume(dir)?
        {
            sim.events.info(
                step,
                &format!("sim goes on from step {step}, where its journal left it"),
            );
        }
        let journal = Journal::create(dir, &sim.journal_name)?;
        Ok(sim.journaled(journal))
    }

    fn start(&mut self, now: Instant) -> Option<SensorFrame> {
        self.pacer.begin(now);
        Some(self.frame(now))
    }

    fn process(&mut self, cmd: &WheelCommand, now: Instant) -> Option<SensorFrame> {
        // Another robot's command: where it stood, if it shares this world; the last of the
        // step lets this robot's own move go.
        if cmd.robot != self.robot {
            if !cmd.stop.is_yes() {
                self.company.take(cmd, self.step);
            }
            return self.go_on(now);
        }
        // A stop, or a command for another step than the one shown, moves nothing; past the
        // run, the decision for the last frame only says it arrived.
        if cmd.stop.is_yes() || cmd.step != self.step {
            return None;
        }
        if self.ended() {
            if let Some(last) = &mut self.shown {
                last.answer();
            }
            return None;
        }
        if self.held(cmd.step) {
            self.waiting = Some(*cmd);
            return None;
        }
        self.move_with_company(cmd, now)
    }

    fn idle(&mut self, now: Instant) -> Option<SensorFrame> {
        // A change asked of a held graph is answered while it waits.
        self.live.take_orders(self.step + 1);
        // Answered, waiting for the others of the fleet: nothing to send again.
        if self.awaiting.is_some() {
            return self.go_on(now);
        }
        if let Some(cmd) = self.waiting.filter(|_| !self.ended()) {
            // Paused: the command came, so the frame is not sent again.
            if self.held(cmd.step) {
                return None;
            }
            self.waiting = None;
            return self.move_with_company(&cmd, now);
        }
        // Unanswered for RESEND_AFTER: the frame again, the same (the run's last one too).
        let frame = self.shown.as_mut()?.resend(now)?;
        self.events.warn(
            frame.step,
            &format!(
                "no command for {} ms: frame of step {} sent again",
                RESEND_AFTER.as_millis(),
                frame.step
            ),
        );
        Some(frame)
    }

    fn idle_every(&self) -> std::time::Duration {
        if self.waiting.is_some() {
            PAUSE_POLL
        } else {
            somnav_node::task::IDLE
        }
    }
}

#[cfg(test)]
mod tests;
