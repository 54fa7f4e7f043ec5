//! The `motor` process's task: ActionMsg in, WheelCommand out; a stop when the actions stop
//! coming for `watchdog_ms` (the stop-on-silence watchdog) and when the process stops.

use crate::{LIVE, MotorSpec};
use serde::{Deserialize, Serialize};
use somnav_node::declare::{Declaration, Place};
use somnav_node::fleet::Seat;
use somnav_node::live::{Applied, Change, ChangeSpec, Live, flatten};
use somnav_node::payload::{ActionMsg, Flag, LiveChange, Payload, WheelCommand, stamp_now};
use somnav_node::{Context, Events, ProcessError, Role, Task};
use std::time::{Duration, Instant};

/// What the motor is to the launcher: its role, the config's tables it reads (its [`Keys`]),
/// the live tables it owns.
pub const DECLARATION: Declaration = Declaration {
    role: Role::MOTOR,
    body: None,
    keys: somnav_node::declare::fields::<Keys>,
    live: crate::LIVE,
    reads: || vec![ActionMsg::TOPIC, LiveChange::TOPIC],
    writes: || vec![WheelCommand::TOPIC, LiveChange::TOPIC],
    place: Place::Loop,
};

/// The keys of the graph config the motor reads.
#[derive(Deserialize)]
pub struct Keys {
    #[serde(default)]
    motor: MotorSpec,
    #[serde(default)]
    change: Vec<ChangeSpec>,
    /// The robot of a fleet it drives (none: the lone robot).
    #[serde(default)]
    seat: Option<Seat>,
}

/// What the motor checkpoints: the live changes it applied (the speed, its cap), so one
/// restarted by its policy drives as it did, not as the config says.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct MotorState {
    /// The changes applied, in order.
    pub live: Vec<Applied>,
}

/// Applies one live change of a `motor.*` key to `spec`.
fn apply(c: &Change, spec: &mut MotorSpec) -> Result<(), String> {
    let key = c.key.strip_prefix("motor.").unwrap_or(&c.key);
    *spec = spec.changed(key, &c.value)?;
    Ok(())
}

/// Actions to wheel commands, with the watchdog.
pub struct Motor {
    spec: MotorSpec,
    last: Option<WheelCommand>,
    /// When the last action came (or the task started).
    since: Option<Instant>,
    /// The graph's event log (a watchdog stop is a fault worth seeing).
    events: Events,
    /// Actions dropped as garbage or as a step from the past (the first is reported, the
    /// rest counted and reported at the stop).
    refused: u64,
    /// The live changes of the motor's keys.
    live: Live,
    /// The step of the last action, and whether a live change came with it.
    progress: Option<(u64, bool)>,
    /// The robot it drives: the others' actions are theirs (0: the lone robot).
    robot: u32,
}

/// Who writes the actions, for the messages that name it (a program of the user's may play
/// the role).
const WRITER: &str = "q-learner";

impl Motor {
    /// A motor with `spec`, reporting to `events`.
    pub fn with(spec: MotorSpec, events: Events) -> Motor {
        Motor {
            spec,
            last: None,
            since: None,
            events,
            refused: 0,
            live: Live::new(&[], LIVE, None),
            progress: None,
            robot: 0,
        }
    }

    /// The same motor, driving robot `robot` of a fleet.
    pub fn driving(self, robot: u32) -> Motor {
        Motor { robot, ..self }
    }

    /// Why `a` is dropped, if it is: garbage ([`ActionMsg::fault`]), or a step older than the
    /// one before the last forwarded (a re-sent step's late duplicate is the one before).
    fn refusal(&self, a: &ActionMsg) -> Option<String> {
        if let Some(why) = a.fault() {
            return Some(why);
        }
        let last = self.last.filter(|c| !c.stop.is_yes())?.step;
        (a.step + 1 < last).then(|| {
            format!(
                "it is for step {} after one for step {last} (a step from the past)",
                a.step
            )
        })
    }

    /// A stop for the step of the last command (nothing, if none was ever sent or it stopped).
    fn stop(&mut self) -> Option<WheelCommand> {
        let last = self.last.filter(|c| !c.stop.is_yes())?;
        let stop = WheelCommand {
            stamp_ns: stamp_now(),
            stop: Flag::YES,
            left: 0.0,
            right: 0.0,
            duration_ms: 0,
            ..last
        };
        self.last = Some(stop);
        Some(stop)
    }
}

impl Task for Motor {
    type In = ActionMsg;
    type Out = WheelCommand;
    type Keys = Keys;
    type State = MotorState;
    const DECLARATION: &'static Declaration = &DECLARATION;
    const NAME: &'static str = "motor";
    const CHECKPOINT: Option<&'static str> = Some("motor");

    fn new(
        keys: Keys,
        ctx: &Context,
        resumed: Option<(u64, MotorState)>,
    ) -> Result<Motor, ProcessError> {
        keys.motor.validate().map_err(|m| ctx.invalid(m))?;
        let robot = keys.seat.as_ref().map_or(0, |s| s.index);
        let mut m = Motor::with(keys.motor, ctx.events()?).driving(robot);
        m.live = Live::new(&flatten(&keys.change), LIVE, Some(ctx.events()?)).asked_on(
            ctx.node,
            LIVE,
            &somnav_node::fleet::owner_name(Self::NAME, keys.seat.as_ref()),
        )?;
        if let Some((step, state)) = resumed {
            let spec = &mut m.spec;
            m.live
                .resume(step, &state.live, |c, _| apply(c, spec))
                .map_err(|e| ctx.bad_checkpoint(e))?;
        }
        Ok(m)
    }

    fn progress(&self) -> Option<(u64, bool)> {
        self.progress
    }

    fn state(&self) -> Option<MotorState> {
        Some(MotorState {
            live: self.live.applied(),
        })
    }

    fn start(&mut self, now: Instant) -> Option<WheelCommand> {
        self.since = Some(now);
        None
    }

    fn process(&mut self, a: &ActionMsg, now: Instant) -> Option<WheelCommand> {
        // Another robot's action: its own motor drives it (and it is no sign of life of ours).
        if a.robot != self.robot {
            return None;
        }
        // The speed of this step's command is the one that holds from its step.
        self.live.take_orders(a.step);
        let spec = &mut self.spec;
        let changed = self.live.apply_due(a.step, a.step, |c, _| apply(c, spec));
        self.progress = Some((a.step, changed));
        if let Some(why) = self.refusal(a) {
            self.refused += 1;
            if self.refused == 1 {
                self.events.warn(
                    a.step,
                    &format!(
                        "dropped the {WRITER}'s action of step {}: {why}; the wheels get no \
                         command for it (the watchdog stops them if no good one comes; later \
                         drops are counted)",
                        a.step
                    ),
                );
            }
            return None;
        }
        let w = self.spec.wheels(a.action());
        let cmd = WheelCommand {
            step: a.step,
            stamp_ns: stamp_now(),
            body: a.body,
            robot: a.robot,
            pose: a.pose,
            action: a.action,
            stop: Flag::NO,
            left: w.left,
            right: w.right,
            duration_ms: w.duration_ms,
        };
        self.last = Some(cmd);
        self.since = Some(now);
        Some(cmd)
    }

    fn idle(&mut self, now: Instant) -> Option<WheelCommand> {
        // A change asked of a held graph is answered while it waits.
        self.live
            .take_orders(self.progress.map_or(1, |(s, _)| s + 1));
        let since = *self.since.get_or_insert(now);
        if now.saturating_duration_since(since) < Duration::from_millis(self.spec.watchdog_ms) {
            return None;
        }
        let stop = self.stop()?;
        self.events.warn(
            stop.step,
            &format!(
                "watchdog: no action for {} ms after step {}, wheels stopped",
                self.spec.watchdog_ms, stop.step
            ),
        );
        Some(stop)
    }

    fn finish(&mut self, _now: Instant) -> Option<WheelCommand> {
        if self.refused > 0 {
            let step = self.last.map_or(0, |c| c.step);
            self.events.warn(
                step,
                &format!(
                    "dropped {} actions of the {WRITER} in all (garbage or steps from the past)",
                    self.refused
                ),
            );
        }
        self.stop()
    }

    /// Often enough that a stop goes out within a few ms of the watchdog's time.
    fn idle_every(&self) -> Duration {
        Duration::from_millis(self.spec.watchdog_ms).min(somnav_node::task::IDLE)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use somnav_node::payload::{BodyKind, Level};

    fn action(step: u64, action: u32) -> ActionMsg {
        ActionMsg {
            step,
            stamp_ns: 0,
            body: BodyKind::SIM,
            robot: 0,
            pose: [0.0; 3],
            action,
            winner: 0,
            q_values: [0.0; 4],
            temperature: 0.5,
            quantization_error: 0.0,
            map_len: 1,
            closed: Flag::NO,
            closed_reward: 0.0,
            closed_collided: Flag::NO,
        }
    }

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    #[test]
    fn the_watchdog_stops_exactly_when_the_silence_passes_watchdog_ms() {
        let t0 = Instant::now();
        let mut m = Motor::with(MotorSpec::default(), Events::offline("motor"));
        assert_eq!(m.idle_every(), ms(50));
        m.start(t0);
        // Nothing was ever commanded: nothing to stop, however long the silence.
        assert_eq!(m.idle(t0 + ms(5000)), None);
        let cmd = m.process(&action(7, 2), t0 + ms(5000)).unwrap();
        assert_eq!(
            (cmd.step, cmd.stop, cmd.left, cmd.duration_ms),
            (7, Flag::NO, 4.0, 250)
        );
        // 499 ms of silence: not yet.
        assert_eq!(m.idle(t0 + ms(5499)), None);
        assert!(m.events.kept().is_empty());
        // 500 ms: the stop, for the step of the last command, wheels at 0.
        let stop = m.idle(t0 + ms(5500)).unwrap();
        assert_eq!(
            (stop.step, stop.stop, stop.left, stop.right),
            (7, Flag::YES, 0.0, 0.0)
        );
        let ev = m.events.kept();
        assert_eq!(ev.len(), 1);
        assert_eq!(ev[0].level, Level::WARN);
        assert!(
            ev[0].text().contains("no action for 500 ms after step 7"),
            "{}",
            ev[0].text()
        );
        // Once: a stopped robot is not stopped again.
        assert_eq!(m.idle(t0 + ms(9000)), None);
        // A new action resets the watchdog.
        m.process(&action(8, 0), t0 + ms(9000)).unwrap();
        assert_eq!(m.idle(t0 + ms(9499)), None);
        assert!(m.idle(t0 + ms(9500)).is_some());
    }

    #[test]
    fn a_fleets_motor_drives_its_own_robot_and_the_others_actions_do_not_feed_its_watchdog() {
        let t0 = Instant::now();
        let mut m = Motor::with(MotorSpec::default(), Events::offline("motor")).driving(1);
        m.start(t0);
        let of = |robot: u32, step: u64| ActionMsg {
            robot,
            ..action(step, 2)
        };
        assert_eq!(m.process(&of(0, 7), t0), None, "robot 0's: its own motor's");
        let cmd = m.process(&of(1, 7), t0).unwrap();
        assert_eq!((cmd.robot, cmd.step, cmd.left), (1, 7, 4.0));
        // Robot 0's actions keep coming, robot 1's stop: its wheels stop at 500 ms.
        assert_eq!(m.process(&of(0, 8), t0 + ms(400)), None);
        let stop = m.idle(t0 + ms(500)).unwrap();
        assert_eq!((stop.robot, stop.stop), (1, Flag::YES));
    }

    #[test]
    fn garbage_and_steps_from_the_past_are_dropped_named_and_do_not_feed_the_watchdog() {
        let t0 = Instant::now();
        let mut m = Motor::with(MotorSpec::default(), Events::offline("motor"));
        m.start(t0);
        assert!(m.process(&action(9, 2), t0).is_some());
        // An index past the four moves, a NaN, a step from the past: no command.
        assert_eq!(m.process(&action(10, 7), t0 + ms(100)), None);
        let nan = ActionMsg {
            closed_reward: f32::NAN,
            ..action(10, 2)
        };
        assert_eq!(m.process(&nan, t0 + ms(200)), None);
        assert_eq!(m.process(&action(4, 2), t0 + ms(300)), None);
        // The late duplicate of the step before is no fault (a re-sent frame's answer).
        assert!(m.process(&action(8, 2), t0 + ms(310)).is_some());
        assert!(m.process(&action(9, 2), t0 + ms(320)).is_some());
        let ev = m.events.kept();
        assert_eq!(
            ev.len(),
            1,
            "the first drop is reported, the others counted"
        );
        assert!(
            ev[0].text().contains(
                "dropped the q-learner's action of step 10: action 7 is none of the 4 moves"
            ),
            "{}",
            ev[0].text()
        );
        assert_eq!(m.refused, 3);
        // Dropped actions do not reset the watchdog: 500 ms after the last good one, a stop.
        assert_eq!(m.idle(t0 + ms(819)), None);
        assert_eq!(m.idle(t0 + ms(820)).map(|c| c.stop), Some(Flag::YES));
        // At the stop, the count.
        m.finish(t0 + ms(900));
        let last = m.events.kept().pop().unwrap();
        assert!(last.text().contains("dropped 3 actions"), "{}", last.text());
        // A step from the past by the first check: for step 4 after step 9.
        let mut m = Motor::with(MotorSpec::default(), Events::offline("motor"));
        m.process(&action(9, 2), t0);
        m.process(&action(4, 2), t0);
        assert!(
            m.events.kept()[0]
                .text()
                .contains("for step 4 after one for step 9")
        );
    }

    #[test]
    fn a_stop_goes_out_at_the_end_unless_the_wheels_stand_already() {
        let t0 = Instant::now();
        let mut m = Motor::with(
            MotorSpec {
                watchdog_ms: 20,
                ..MotorSpec::default()
            },
            Events::offline("motor"),
        );
        assert_eq!(
            m.idle_every(),
            ms(20),
            "checks at least as often as the watchdog"
        );
        assert_eq!(m.finish(t0), None);
        m.process(&action(3, 1), t0);
        assert_eq!(m.finish(t0).map(|c| (c.step, c.stop)), Some((3, Flag::YES)));
        assert_eq!(m.finish(t0), None);
    }
}
