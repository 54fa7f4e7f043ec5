//! `somnav-sim`: the simulated body as a process. Lockstep: it simulates step t+1 only when
//! the wheel command for step t arrives, so the graph runs as fast as it can, deterministically.

use serde::Deserialize;
use somnav_interfaces::config::{Mode, load, resolve};
use somnav_interfaces::ipc::{Events, Task, serve};
use somnav_interfaces::payload::{SOURCE_SIM, SensorFrame, WheelCommand};
use somnav_interfaces::process::{self, ProcessError};
use somnav_interfaces::{Action, Stream};
use somnav_sim::{Body, RobotSpec, World};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The keys of the graph config this process reads.
#[derive(Deserialize)]
struct Keys {
    world: PathBuf,
    #[serde(default)]
    robot: RobotSpec,
    #[serde(default = "somnav_interfaces::config::default_seed")]
    seed: u64,
    #[serde(default)]
    mode: Mode,
    #[serde(default = "somnav_interfaces::config::default_rate")]
    rate_hz: f64,
}

/// With no command for this long, the current frame is sent again: a restarted peer lost it.
const RESEND_AFTER: Duration = Duration::from_millis(250);

/// The body and the step it is at.
struct Sim {
    body: Body,
    seq: u64,
    collided: bool,
    /// The frame of the current step, and when it was last sent.
    shown: Option<(SensorFrame, Instant)>,
    /// Realtime: the step period; the next step starts no earlier than one period after the
    /// last. `None` in lockstep.
    period: Option<Duration>,
    /// When the current step started (realtime pacing).
    step_started: Instant,
    /// The graph's event log (resent frames are faults worth seeing).
    events: Events,
}

impl Sim {
    fn frame(&mut self) -> SensorFrame {
        let x = self.body.sense();
        let pose = self.body.pose();
        let f = SensorFrame {
            seq: self.seq,
            source: SOURCE_SIM,
            collided: self.collided as u32,
            ranges: [x[0], x[1], x[2]],
            raw: [0; 8],
            pose: [pose.pos.x as f32, pose.pos.y as f32, pose.heading as f32],
        };
        self.shown = Some((f, Instant::now()));
        f
    }
}

impl Task for Sim {
    type In = WheelCommand;
    type Out = SensorFrame;

    fn start(&mut self) -> Option<SensorFrame> {
        Some(self.frame())
    }

    fn process(&mut self, cmd: &WheelCommand) -> Option<SensorFrame> {
        // A stop, or a command for another step than the one shown, moves nothing.
        if cmd.stop != 0 || cmd.seq != self.seq {
            return None;
        }
        let action = Action::from_index(cmd.action as usize)?;
        if let Some(p) = self.period {
            // Realtime: the body takes one period per step, however fast the decision came.
            let next = self.step_started + p;
            std::thread::sleep(next.saturating_duration_since(Instant::now()));
            self.step_started = next.max(Instant::now() - p);
        }
        self.collided = self.body.execute(action).collided;
        self.seq += 1;
        Some(self.frame())
    }

    fn idle(&mut self) -> Option<SensorFrame> {
        let (frame, at) = self.shown.as_mut()?;
        if at.elapsed() < RESEND_AFTER {
            return None;
        }
        *at = Instant::now();
        self.events.warn(
            frame.seq,
            &format!(
                "no command for {} ms: frame of step {} sent again",
                RESEND_AFTER.as_millis(),
                frame.seq
            ),
        );
        Some(*frame)
    }
}

fn main() -> ExitCode {
    process::run("sim", |args, node| {
        let keys: Keys = load(&args.config)?;
        let world = World::load(&resolve(&keys.world, &args.config))?;
        let seed = args.seed.unwrap_or(keys.seed);
        let body = Body::new(world, keys.robot, Stream::World.seed(seed))?;
        let mut sim = Sim {
            body,
            seq: args.start_seq.max(1),
            collided: false,
            shown: None,
            period: (keys.mode == Mode::Realtime)
                .then(|| Duration::from_secs_f64(1.0 / keys.rate_hz)),
            step_started: Instant::now(),
            events: node.events()?,
        };
        serve(node, &mut sim, Duration::from_millis(50), args.readers).map_err(ProcessError::from)
    })
}
