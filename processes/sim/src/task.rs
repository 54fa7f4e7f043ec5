//! The `sim` process's task: the simulated body in the graph. WheelCommand in, SensorFrame
//! out. Lockstep: it simulates step t+1 only when the command for step t arrives, so the graph
//! runs as fast as it can, deterministically; realtime: each step takes one period.

use crate::{Body, RobotSpec, World};
use serde::Deserialize;
use somnav_interfaces::{Action, Stream, config::resolve};
use somnav_node::config::{Mode, default_rate};
use somnav_node::pacing::{Pacer, RESEND_AFTER, Shown};
use somnav_node::payload::{SensorFrame, Source, WheelCommand};
use somnav_node::{Context, Events, ProcessError, Role, Task};
use std::path::PathBuf;
use std::time::Instant;

/// The keys of the graph config the simulator reads.
#[derive(Deserialize)]
pub struct Keys {
    world: PathBuf,
    #[serde(default)]
    robot: RobotSpec,
    #[serde(default = "somnav_interfaces::config::default_seed")]
    seed: u64,
    #[serde(default)]
    mode: Mode,
    #[serde(default = "default_rate")]
    rate_hz: f64,
}

/// The body and the step it is at.
pub struct Sim {
    body: Body,
    seq: u64,
    collided: bool,
    /// The frame of the current step, and when it last went out.
    shown: Option<Shown<SensorFrame>>,
    pacer: Pacer,
    /// The graph's event log (resent frames are faults worth seeing).
    events: Events,
}

impl Sim {
    /// The body `body` at step `start_seq`, paced by `pacer`, reporting to `events`.
    pub fn with(body: Body, start_seq: u64, pacer: Pacer, events: Events) -> Sim {
        Sim {
            body,
            seq: start_seq.max(1),
            collided: false,
            shown: None,
            pacer,
            events,
        }
    }

    fn frame(&mut self, now: Instant) -> SensorFrame {
        let x = self.body.sense();
        let pose = self.body.pose();
        let f = SensorFrame {
            seq: self.seq,
            source: Source::SIM,
            collided: self.collided.into(),
            ranges: [x[0], x[1], x[2]],
            raw: [0; 8],
            pose: [pose.pos.x as f32, pose.pos.y as f32, pose.heading as f32],
        };
        self.shown = Some(Shown::new(f, now));
        f
    }
}

impl Task for Sim {
    type In = WheelCommand;
    type Out = SensorFrame;
    type Keys = Keys;
    type State = ();
    const ROLE: Role = Role::Body;
    const NAME: &'static str = "sim";

    fn new(keys: Keys, ctx: &Context, _: Option<(u64, ())>) -> Result<Sim, ProcessError> {
        let world = World::load(&resolve(&keys.world, &ctx.args.config))?;
        let seed = ctx.seed(keys.seed);
        let body = Body::new(world, keys.robot, Stream::World.seed(seed))?;
        Ok(Sim::with(
            body,
            ctx.args.start_seq,
            Pacer::new(keys.mode, keys.rate_hz),
            ctx.events()?,
        ))
    }

    fn start(&mut self, now: Instant) -> Option<SensorFrame> {
        self.pacer.begin(now);
        Some(self.frame(now))
    }

    fn process(&mut self, cmd: &WheelCommand, now: Instant) -> Option<SensorFrame> {
        // A stop, or a command for another step than the one shown, moves nothing.
        if cmd.stop.is_yes() || cmd.seq != self.seq {
            return None;
        }
        let action = Action::from_index(cmd.action as usize)?;
        // Realtime: the body takes one period per step, however fast the decision came.
        let wait = self.pacer.delay(now);
        if !wait.is_zero() {
            std::thread::sleep(wait);
        }
        self.collided = self.body.execute(action).collided;
        self.seq += 1;
        Some(self.frame(now + wait))
    }

    fn idle(&mut self, now: Instant) -> Option<SensorFrame> {
        let frame = self.shown.as_mut()?.resend(now)?;
        self.events.warn(
            frame.seq,
            &format!(
                "no command for {} ms: frame of step {} sent again",
                RESEND_AFTER.as_millis(),
                frame.seq
            ),
        );
        Some(frame)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use somnav_node::payload::{Flag, Level};
    use std::path::Path;
    use std::time::Duration;

    fn sim(mode: Mode) -> Sim {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let world = World::load(&root.join("config/worlds/world1.toml")).unwrap();
        let body = Body::new(world, RobotSpec::default(), 1).unwrap();
        Sim::with(body, 1, Pacer::new(mode, 20.0), Events::offline("sim"))
    }

    fn cmd(seq: u64, action: u32) -> WheelCommand {
        WheelCommand {
            seq,
            source: Source::SIM,
            action,
            stop: Flag::NO,
            left: 4.0,
            right: 4.0,
            duration_ms: 250,
        }
    }

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    #[test]
    fn a_command_for_the_shown_step_moves_and_others_do_not() {
        let t0 = Instant::now();
        let mut s = sim(Mode::Lockstep);
        let f1 = s.start(t0).unwrap();
        assert_eq!((f1.seq, f1.source, f1.collided), (1, Source::SIM, Flag::NO));
        // A command for another step, or a stop, moves nothing.
        assert_eq!(s.process(&cmd(5, 2), t0), None);
        assert_eq!(
            s.process(
                &WheelCommand {
                    stop: Flag::YES,
                    ..cmd(1, 2)
                },
                t0
            ),
            None
        );
        assert_eq!(s.process(&cmd(1, 9), t0), None, "no such action");
        let f2 = s.process(&cmd(1, 2), t0).unwrap();
        assert_eq!(f2.seq, 2);
        assert_ne!(f2.pose, f1.pose, "it moved");
        // The same command again (a resent frame's answer) is for a step gone: no move.
        assert_eq!(s.process(&cmd(1, 2), t0), None);
    }

    #[test]
    fn the_frame_is_sent_again_after_250_ms_without_a_command() {
        let t0 = Instant::now();
        let mut s = sim(Mode::Lockstep);
        let f1 = s.start(t0).unwrap();
        assert_eq!(s.idle(t0 + ms(249)), None);
        assert_eq!(s.idle(t0 + ms(250)), Some(f1));
        assert_eq!(s.idle(t0 + ms(400)), None, "once per 250 ms");
        let ev = s.events.kept();
        assert_eq!(ev.len(), 1);
        assert_eq!((ev[0].level, ev[0].seq), (Level::WARN, 1));
        assert!(ev[0].text().contains("frame of step 1 sent again"));
        // A new step's frame restarts the count.
        let f2 = s.process(&cmd(1, 0), t0 + ms(400)).unwrap();
        assert_eq!(s.idle(t0 + ms(649)), None);
        assert_eq!(s.idle(t0 + ms(650)), Some(f2));
    }

    #[test]
    fn realtime_waits_out_the_period_before_it_moves() {
        let t0 = Instant::now();
        let mut s = sim(Mode::Realtime);
        s.start(t0);
        // The command came at once (fake clock: t0): the step waits the real 50 ms period,
        // and its frame counts as shown at t0 + 50 ms.
        let wall = Instant::now();
        let f2 = s.process(&cmd(1, 2), t0).unwrap();
        assert!(wall.elapsed() >= ms(45), "{:?}", wall.elapsed());
        assert_eq!(s.idle(t0 + ms(299)), None);
        assert_eq!(s.idle(t0 + ms(300)), Some(f2));
    }
}
