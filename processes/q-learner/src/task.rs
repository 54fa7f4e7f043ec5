//! The `q-learner` process's task: the Motor Map in the graph, Percept in, ActionMsg out. A
//! gap in the step sequence or a change of body ends the pending transition: no update spans
//! a restart or a swap. A growing sensory map's insertions and removals arrive in the percepts
//! and are applied after the step, so the Q-rows follow the map's neurons.
//!
//! In a replay that follows the log (`[replay] follow = "log"`) the action of each step is the
//! one the recorded run executed, and the Motor Map learns off-policy from the log's
//! transitions.

use crate::{LIVE, MotorMap, QLearnerSpec, QState, Selector, apply};
use serde::Deserialize;
use somnav_interfaces::config::{Learning, default_seed, resolve};
use somnav_interfaces::{Action, FileError, Stream};
use somnav_node::config::{ReplaySpec, TeleopSpec};
use somnav_node::declare::{Declaration, Place};
use somnav_node::fleet::FleetRobot;
use somnav_node::live::{ChangeSpec, Live, flatten};
use somnav_node::payload::{
    ActionMsg, BodyKind, LiveChange, Payload, Percept, TELEOP_HOLD_MAX_MS, Teleop, stamp_now,
};
use somnav_node::raw::{ActionLog, Meta};
use somnav_node::{Context, Events, Inbox, ProcessError, Role, Task};
use std::time::{Duration, Instant};

/// What the Q-learner is to the launcher: its role, the config's tables it reads (its [`Keys`]),
/// the live tables it owns.
pub const DECLARATION: Declaration = Declaration {
    role: Role::Q_LEARNER,
    body: None,
    keys: somnav_node::declare::fields::<Keys>,
    live: LIVE,
    // The operator's commands only where `[teleop]` enables them.
    reads: || vec![Percept::TOPIC, Teleop::TOPIC, LiveChange::TOPIC],
    writes: || vec![ActionMsg::TOPIC, LiveChange::TOPIC],
    place: Place::Loop,
};

/// The keys of the graph config the q-learner reads.
#[derive(Deserialize)]
pub struct Keys {
    #[serde(default)]
    q_learner: QLearnerSpec,
    #[serde(default)]
    learning: Learning,
    #[serde(default = "default_seed")]
    seed: u64,
    /// Set in a replay graph: whether the log chooses the actions.
    #[serde(default)]
    replay: Option<ReplaySpec>,
    /// The description of the recording a replay follows, as the plan read it at the start.
    #[serde(default)]
    raw_index: Option<Meta>,
    /// Whether an operator may drive.
    #[serde(default)]
    teleop: TeleopSpec,
    /// The changes the config schedules (`[[change]]`); the q-learner's own are applied.
    #[serde(default)]
    change: Vec<ChangeSpec>,
    /// The fleet's robots (`[[fleet]]`): a seat at the Motor Map each.
    #[serde(default)]
    fleet: Vec<FleetRobot>,
}

/// An operator's commands (`[teleop] enabled = true`): the latest, while it holds, is
/// executed instead of the learner's choice and learnt from off-policy, as a logged action.
pub struct Teleoperation {
    inbox: Option<Inbox<Teleop>>,
    /// The latest command and when it came.
    latest: Option<(Teleop, Instant)>,
    /// Steps driven by the operator so far.
    pub steps: u64,
    /// Whether the last step was driven by the operator.
    driving: bool,
    /// Commands refused (an action index past the four moves).
    refused: u64,
    events: Events,
}

impl Teleoperation {
    /// Commands from `inbox` (none: fed by [`Teleoperation::take`], for tests), reported to
    /// `events`.
    pub fn new(inbox: Option<Inbox<Teleop>>, events: Events) -> Teleoperation {
        Teleoperation {
            inbox,
            latest: None,
            steps: 0,
            driving: false,
            refused: 0,
            events,
        }
    }

    /// Takes a command that came at `now`.
    pub fn take(&mut self, t: Teleop, now: Instant, step: u64) {
        if Action::from_index(t.action as usize).is_none() {
            self.refused += 1;
            if self.refused == 1 {
                self.events.warn(
                    step,
                    &format!(
                        "teleop from pid {}: action {} is none of the 4 moves; ignored (later \
                         ones are counted)",
                        t.from_pid, t.action
                    ),
                );
            }
            return;
        }
        self.latest = Some((t, now));
    }

    /// The operator's move for the step decided at `now`, if a command holds; announces a
    /// takeover and a release.
    fn action(&mut self, now: Instant, step: u64) -> Option<Action> {
        while let Some(t) = self
            .inbox
            .as_ref()
            .and_then(|i| i.try_recv().ok().flatten())
        {
            self.take(t, now, step);
        }
        let held = self.latest.filter(|(t, at)| {
            let hold = Duration::from_millis(u64::from(t.hold_ms.min(TELEOP_HOLD_MAX_MS)));
            now.saturating_duration_since(*at) < hold
        });
        match (held, self.driving) {
            (Some((t, _)), false) => self.events.announce(
                step,
                &format!("teleoperated by pid {} from step {step}", t.from_pid),
            ),
            (None, true) => self.events.announce(
                step,
                &format!(
                    "back to the learner at step {step} ({} steps teleoperated so far)",
                    self.steps
                ),
            ),
            _ => {}
        }
        self.driving = held.is_some();
        let a = held.and_then(|(t, _)| Action::from_index(t.action as usize))?;
        self.steps += 1;
        Some(a)
    }
}

/// The log a replay follows: the action executed at each recorded step.
pub struct Following {
    actions: ActionLog,
    /// Steps the log has no action for (the recorder missed them): the learner's own choice
    /// went out and the transition was not learnt, since what the robot did is unknown.
    missing: u64,
    /// Steps whose logged action was executed.
    followed: u64,
    events: Events,
}

impl Following {
    /// The log of the recording `dir`, reporting to `events`; an error naming the file if it
    /// holds no actions.
    /// `meta` is the recording's description as the plan carries it (`raw.toml` is not read
    /// again).
    pub fn read(
        dir: &std::path::Path,
        meta: &Meta,
        events: Events,
    ) -> Result<Following, FileError> {
        let fail = |message: String| FileError {
            path: dir.to_path_buf(),
            line: None,
            message,
        };
        let mut notes = Vec::new();
        let actions = ActionLog::read(dir, &meta.graph, &mut notes)?.ok_or_else(|| {
            fail(
                "holds no actions (action.iox2): follow = \"log\" needs the action of each \
                 step; replay it with follow = \"graph\""
                    .into(),
            )
        })?;
        for n in notes {
            events.warn(0, &n);
        }
        Ok(Following::with(actions, events))
    }

    /// Following `actions`, reporting to `events`.
    pub fn with(actions: ActionLog, events: Events) -> Following {
        Following {
            actions,
            missing: 0,
            followed: 0,
            events,
        }
    }
}

/// The Motor Map and the step it is at.
pub struct QTask {
    motor: MotorMap,
    learning: Learning,
    /// Its live changes: those to come and those applied.
    live: Live,
    /// Each robot's (step, body) of its last percept (one robot unless a fleet).
    last: Vec<Option<(u64, BodyKind)>>,
    /// The step of the last percept, of any robot.
    step: Option<u64>,
    /// Whether the last percept changed the state: learnt from, or a live change applied.
    learnt: bool,
    /// Each robot's decision for its `last`: a percept sent again gets the same answer, so
    /// the action executed is the one whose outcome the next update learns from.
    answer: Vec<Option<ActionMsg>>,
    activations: Vec<(u32, f32)>,
    /// The log it follows, in a replay with `follow = "log"`.
    log: Option<Following>,
    /// An operator's commands, where `[teleop]` enables them.
    teleop: Option<Teleoperation>,
}

impl QTask {
    /// The task around `motor`, choosing with its configured selector when the scheme lets
    /// it, applying its changes of `live` as they come due.
    pub fn with(motor: MotorMap, learning: Learning, live: Live) -> QTask {
        QTask {
            motor,
            learning,
            live,
            last: vec![None],
            step: None,
            learnt: false,
            answer: vec![None],
            activations: Vec::new(),
            log: None,
            teleop: None,
        }
    }

    /// The same task serving a fleet of `robots` (0 or 1: a lone robot), a seat each.
    pub fn fleet(mut self, robots: usize) -> QTask {
        self.last.resize(robots.max(1), None);
        self.answer.resize(robots.max(1), None);
        self
    }

    /// The same task, taking an operator's commands.
    pub fn teleoperated(mut self, t: Teleoperation) -> QTask {
        self.teleop = Some(t);
        self
    }

    /// The same task, executing the logged actions and learning from them.
    pub fn following(mut self, log: Following) -> QTask {
        self.motor.set_escape(false);
        self.log = Some(log);
        self
    }

    /// The Motor Map (for tests and tools).
    pub fn motor(&self) -> &MotorMap {
        &self.motor
    }
}

impl Task for QTask {
    type In = Percept;
    type Out = ActionMsg;
    type Keys = Keys;
    type State = QState;
    const DECLARATION: &'static Declaration = &DECLARATION;
    const NAME: &'static str = "q-learner";
    const CHECKPOINT: Option<&'static str> = Some("q_learner");

    fn new(
        keys: Keys,
        ctx: &Context,
        resumed: Option<(u64, QState)>,
    ) -> Result<QTask, ProcessError> {
        keys.q_learner.validate().map_err(|m| ctx.invalid(m))?;
        let seed = ctx.seed(keys.seed);
        let mut live = Live::new(&flatten(&keys.change), LIVE, Some(ctx.events()?)).asked_on(
            ctx.node,
            LIVE,
            Self::NAME,
        )?;
        let mut learning = keys.learning;
        let motor = match resumed {
            Some((step, state)) => {
                // A resumed run draws from a stream of its own, not the fresh run's again.
                let mut m = MotorMap::new(
                    keys.q_learner,
                    Stream::ActionSelection.seed(seed ^ step.rotate_left(32)),
                );
                m.restore(&state);
                live.resume(step, &state.live, |c, from| {
                    apply(c, &mut m, &mut learning, from)
                })
                .map_err(|e| ctx.bad_checkpoint(e))?;
                m
            }
            None => MotorMap::new(keys.q_learner, Stream::ActionSelection.seed(seed)),
        };
        let mut task = QTask::with(motor, learning, live).fleet(keys.fleet.len());
        if keys.teleop.enabled {
            let inbox = ctx.node.subscriber::<Teleop>(8)?;
            let events = ctx.events()?;
            events.info(
                0,
                "teleop enabled: an operator's fresh command is executed instead of the \
                 learner's choice and learnt from off-policy",
            );
            task = task.teleoperated(Teleoperation::new(Some(inbox), events));
        }
        match keys.replay.filter(|r| r.follows_log()) {
            None => Ok(task),
            Some(r) => {
                let dir = resolve(&r.raw, &ctx.args.config);
                let index = keys.raw_index.as_ref().ok_or_else(|| {
                    ctx.invalid(
                        "the plan gives no raw_index of the recording to follow; start the \
                         replay with `somnav replay`"
                            .into(),
                    )
                })?;
                let log = Following::read(&dir, index, ctx.events()?)?;
                log.events.announce(
                    0,
                    &format!(
                        "following the log of {} ({} steps): the recorded actions are executed \
                         and learnt from off-policy",
                        dir.display(),
                        log.actions.len()
                    ),
                );
                Ok(task.following(log))
            }
        }
    }

    fn idle(&mut self, _now: Instant) -> Option<ActionMsg> {
        // A change asked of a held graph is answered while it waits.
        self.live.take_orders(self.step.map_or(1, |s| s + 1));
        None
    }

    fn process(&mut self, p: &Percept, now: Instant) -> Option<ActionMsg> {
        // A percept of no robot of the fleet is nobody's: no answer.
        let k = p.robot as usize;
        let last = *self.last.get(k)?;
        self.motor.seat(k);
        if last == Some((p.step, p.body)) {
            self.learnt = false;
            return self.answer[k];
        }
        if last != Some((p.step.wrapping_sub(1), p.body)) {
            self.motor.end_transition();
        }
        self.last[k] = Some((p.step, p.body));
        self.step = Some(p.step);
        self.live.take_orders(p.step);
        let (motor, learning) = (&mut self.motor, &mut self.learning);
        let changed = self
            .live
            .apply_due(p.step, motor.learning_steps(), |c, from| {
                apply(c, motor, learning, from)
            });
        let phase = self.learning.phase(p.step);
        self.motor.set_selector(if phase.random_policy {
            Selector::Random
        } else {
            self.motor.config().selector
        });
        self.activations.clear();
        self.activations
            .extend(p.activations().iter().map(|a| (a.neuron, a.y)));
        let (winner, collided) = (p.winner, p.collided.is_yes());
        let logged = self.log.as_ref().map(|l| {
            l.actions
                .get(p.step, p.body.0)
                .and_then(|a| Action::from_index(a as usize))
        });
        let operated = self.teleop.as_mut().and_then(|t| t.action(now, p.step));
        let d = match (logged, operated) {
            (_, Some(a)) => self
                .motor
                .follow(winner, &self.activations, collided, phase.motor, a),
            (None, None) => self
                .motor
                .process(winner, &self.activations, collided, phase.motor),
            (Some(Some(a)), None) => {
                if let Some(l) = &mut self.log {
                    l.followed += 1;
                }
                self.motor
                    .follow(winner, &self.activations, collided, phase.motor, a)
            }
            (Some(None), None) => {
                // The recorder missed this step's action: what the robot did next is
                // unknown, so the learner's own choice goes out and nothing learns from it.
                let d = self
                    .motor
                    .process(winner, &self.activations, collided, phase.motor);
                self.motor.end_transition();
                if let Some(l) = &mut self.log {
                    l.missing += 1;
                    if l.missing == 1 {
                        l.events.warn(
                            p.step,
                            &format!(
                                "the log has no action for step {}: its transition is not \
                                 learnt (later such steps are counted, not reported)",
                                p.step
                            ),
                        );
                    }
                }
                d
            }
        };
        for c in p.changes() {
            self.motor.apply(c);
        }
        // A live change is state to checkpoint as a learnt step is.
        self.learnt = phase.motor || changed;
        self.answer[k] = Some(ActionMsg {
            step: p.step,
            stamp_ns: stamp_now(),
            body: p.body,
            robot: p.robot,
            pose: p.pose,
            action: d.action.index() as u32,
            winner: p.winner,
            q_values: d.q_values,
            temperature: d.temperature,
            quantization_error: p.quantization_error,
            map_len: p.map_len,
            closed: d.reward.is_some().into(),
            closed_reward: d.reward.unwrap_or(0.0),
            closed_collided: p.collided,
        });
        self.answer[k]
    }

    fn finish(&mut self, _now: Instant) -> Option<ActionMsg> {
        let step = self.step.unwrap_or(0);
        if let Some(t) = &self.teleop {
            t.events.announce(
                step,
                &format!(
                    "teleoperated {} steps in all ({} commands refused)",
                    t.steps, t.refused
                ),
            );
        }
        if let Some(l) = &self.log {
            l.events.announce(
                step,
                &format!(
                    "followed the log at {} steps; {} had no logged action (not learnt)",
                    l.followed, l.missing
                ),
            );
        }
        None
    }

    fn progress(&self) -> Option<(u64, bool)> {
        self.step.map(|step| (step, self.learnt))
    }

    fn state(&self) -> Option<QState> {
        Some(QState {
            live: self.live.applied(),
            ..self.motor.state()
        })
    }
}

#[cfg(test)]
mod tests;
