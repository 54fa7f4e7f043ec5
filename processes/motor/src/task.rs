//! The `motor` process's task: ActionMsg in, WheelCommand out; a stop when the actions stop
//! coming for `watchdog_ms` (the stop-on-silence watchdog) and when the process stops.

use crate::MotorSpec;
use serde::Deserialize;
use somnav_node::payload::{ActionMsg, Flag, WheelCommand};
use somnav_node::{Context, Events, ProcessError, Role, Task};
use std::time::{Duration, Instant};

/// The keys of the graph config the motor reads.
#[derive(Deserialize)]
pub struct Keys {
    #[serde(default)]
    motor: MotorSpec,
}

/// Actions to wheel commands, with the watchdog.
pub struct Motor {
    spec: MotorSpec,
    last: Option<WheelCommand>,
    /// When the last action came (or the task started).
    since: Option<Instant>,
    /// The graph's event log (a watchdog stop is a fault worth seeing).
    events: Events,
}

impl Motor {
    /// A motor with `spec`, reporting to `events`.
    pub fn with(spec: MotorSpec, events: Events) -> Motor {
        Motor {
            spec,
            last: None,
            since: None,
            events,
        }
    }

    /// A stop for the step of the last command (nothing, if none was ever sent or it stopped).
    fn stop(&mut self) -> Option<WheelCommand> {
        let last = self.last.filter(|c| !c.stop.is_yes())?;
        let stop = WheelCommand {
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
    type State = ();
    const ROLE: Role = Role::Motor;
    const NAME: &'static str = "motor";

    fn new(keys: Keys, ctx: &Context, _: Option<(u64, ())>) -> Result<Motor, ProcessError> {
        keys.motor.validate().map_err(|m| ctx.invalid(m))?;
        Ok(Motor::with(keys.motor, ctx.events()?))
    }

    fn start(&mut self, now: Instant) -> Option<WheelCommand> {
        self.since = Some(now);
        None
    }

    fn process(&mut self, a: &ActionMsg, now: Instant) -> Option<WheelCommand> {
        let w = self.spec.wheels(a.action());
        let cmd = WheelCommand {
            seq: a.seq,
            source: a.source,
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
        let since = *self.since.get_or_insert(now);
        if now.saturating_duration_since(since) < Duration::from_millis(self.spec.watchdog_ms) {
            return None;
        }
        let stop = self.stop()?;
        self.events.warn(
            stop.seq,
            &format!(
                "watchdog: no action for {} ms after step {}, wheels stopped",
                self.spec.watchdog_ms, stop.seq
            ),
        );
        Some(stop)
    }

    fn finish(&mut self, _now: Instant) -> Option<WheelCommand> {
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
    use somnav_node::payload::{Level, Source};

    fn action(seq: u64, action: u32) -> ActionMsg {
        ActionMsg {
            seq,
            stamp_ns: 0,
            source: Source::SIM,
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
            (cmd.seq, cmd.stop, cmd.left, cmd.duration_ms),
            (7, Flag::NO, 4.0, 250)
        );
        // 499 ms of silence: not yet.
        assert_eq!(m.idle(t0 + ms(5499)), None);
        assert!(m.events.kept().is_empty());
        // 500 ms: the stop, for the step of the last command, wheels at 0.
        let stop = m.idle(t0 + ms(5500)).unwrap();
        assert_eq!(
            (stop.seq, stop.stop, stop.left, stop.right),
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
        assert_eq!(m.finish(t0).map(|c| (c.seq, c.stop)), Some((3, Flag::YES)));
        assert_eq!(m.finish(t0), None);
    }
}
