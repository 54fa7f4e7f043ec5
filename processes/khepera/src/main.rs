//! `somnav-khepera`: the real robot as the graph's body: WheelCommand in, SensorFrame out,
//! over the serial port. Each command is a timed move watched on the odometry counters;
//! each frame the eight proximity readings turned into the paper's three inputs. A fault is
//! an event, a lost link is reconnected with backoff, and the wheels stop whenever the
//! commands stop coming (watchdog) or the process stops.

use serde::Deserialize;
use somnav_interfaces::config::{Mode, load, resolve};
use somnav_interfaces::ipc::{Events, Task, serve};
use somnav_interfaces::payload::{SOURCE_HARDWARE, SensorFrame, WheelCommand};
use somnav_interfaces::process::{self, ProcessError};
use somnav_khepera::motion::Move;
use somnav_khepera::{KheperaSpec, Moved, Robot};
use somnav_sim::World;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The `[robot]` key this process reads: the sensing range the readings are normalised by,
/// the simulator's, so maps learnt there mean the same here.
#[derive(Deserialize)]
struct Range {
    #[serde(default = "default_range")]
    range: f64,
}

fn default_range() -> f64 {
    somnav_sim::RobotSpec::default().range
}

impl Default for Range {
    fn default() -> Self {
        Range {
            range: default_range(),
        }
    }
}

/// The `[motor]` key this process reads.
#[derive(Deserialize, Default)]
struct Watchdog {
    #[serde(default)]
    watchdog_ms: Option<u64>,
}

/// The keys of the graph config this process reads.
#[derive(Deserialize)]
struct Keys {
    #[serde(default)]
    khepera: KheperaSpec,
    #[serde(default)]
    robot: Range,
    #[serde(default)]
    motor: Watchdog,
    /// The world the robot stands in (its start pose places the odometry for the logger).
    world: PathBuf,
    #[serde(default)]
    mode: Mode,
    #[serde(default = "somnav_interfaces::config::default_rate")]
    rate_hz: f64,
}

/// With no command for this long, the current frame is sent again: a restarted peer lost it.
const RESEND_AFTER: Duration = Duration::from_millis(250);

struct Driver {
    robot: Robot,
    events: Events,
    /// The step of the frame shown, and whether the move that led to it collided.
    seq: u64,
    collided: bool,
    /// The frame of the current step, and when it was last sent.
    shown: Option<(SensorFrame, Instant)>,
    /// When the last command came, and whether the watchdog has stopped the wheels since.
    last_command: Instant,
    watchdog: Duration,
    watchdog_fired: bool,
    range_cm: f64,
    /// The world's start pose: where the odometry's origin is.
    origin: [f64; 3],
    /// Realtime: a step takes at least this long (`rate_hz`); lockstep: as long as the move.
    period: Option<Duration>,
    /// When the current step started (realtime pacing).
    step_started: Instant,
}

impl Driver {
    /// Reports the robot's faults as events.
    fn report(&mut self) {
        for f in self.robot.take_faults() {
            self.events.warn(self.seq, &f);
        }
    }

    /// Whether the link is up, trying to bring it up if not.
    fn link_up(&mut self) -> bool {
        if let Some(version) = self.robot.try_connect() {
            self.events.info(
                self.seq,
                &format!(
                    "connected to the Khepera on {} (version {version})",
                    self.robot.spec().port
                ),
            );
        }
        self.report();
        self.robot.connected()
    }

    /// A fresh frame of the current step, read from the robot now.
    fn sense(&mut self) -> Option<SensorFrame> {
        if !self.link_up() {
            return None;
        }
        let raw = self.robot.sense();
        self.report();
        let raw = raw?;
        let ranges = self.robot.spec().calibration.inputs(&raw, self.range_cm);
        let [ox, oy, oh] = self.origin;
        let [x, y, h] = self.robot.pose();
        let pose = [
            ox + x * oh.cos() - y * oh.sin(),
            oy + x * oh.sin() + y * oh.cos(),
            oh + h,
        ];
        let f = SensorFrame {
            seq: self.seq,
            source: SOURCE_HARDWARE,
            collided: self.collided as u32,
            ranges,
            raw,
            pose: pose.map(|v| v as f32),
        };
        self.shown = Some((f, Instant::now()));
        Some(f)
    }
}

impl Task for Driver {
    type In = WheelCommand;
    type Out = SensorFrame;

    fn start(&mut self) -> Option<SensorFrame> {
        self.sense()
    }

    fn process(&mut self, cmd: &WheelCommand) -> Option<SensorFrame> {
        self.last_command = Instant::now();
        self.watchdog_fired = false;
        if cmd.stop != 0 {
            self.robot.stop();
            self.report();
            return None;
        }
        // A command for another step than the one shown moves nothing.
        if cmd.seq != self.seq || self.shown.is_none() || !self.link_up() {
            return None;
        }
        if let Some(p) = self.period {
            let next = self.step_started + p;
            std::thread::sleep(next.saturating_duration_since(Instant::now()));
            self.step_started = next.max(Instant::now() - p);
        }
        let m = Move::of(cmd.left, cmd.right, cmd.duration_ms);
        let moved = self.robot.execute(m);
        self.report();
        // A link lost on the way: the step is not done; once it is back, the frame of this
        // step goes out again and its command comes again.
        let moved = moved?;
        self.seq += 1;
        self.collided = moved == Moved::Stalled;
        let mut f = self.sense()?;
        if self.robot.bumped(&f.raw, &m) {
            f.collided = 1;
            self.collided = true;
        }
        self.shown = Some((f, Instant::now()));
        Some(f)
    }

    fn idle(&mut self) -> Option<SensorFrame> {
        if !self.watchdog_fired && self.last_command.elapsed() >= self.watchdog {
            self.watchdog_fired = true;
            if self.robot.connected() {
                self.robot.stop();
                self.events.warn(
                    self.seq,
                    &format!(
                        "watchdog: no command for {} ms, wheels stopped",
                        self.watchdog.as_millis()
                    ),
                );
            }
        }
        if !self.robot.connected() {
            // Back after an outage: the frame of the current step, fresh.
            return self.sense();
        }
        let (_, at) = self.shown.as_ref()?;
        if at.elapsed() < RESEND_AFTER {
            return None;
        }
        self.sense()
    }

    fn finish(&mut self) -> Option<SensorFrame> {
        self.robot.stop();
        self.report();
        None
    }
}

fn main() -> ExitCode {
    process::run("khepera", |args, node| {
        let keys: Keys = load(&args.config)?;
        keys.khepera
            .validate()
            .map_err(|m| ProcessError::invalid(&args.config, m))?;
        let world = World::load(&resolve(&keys.world, &args.config))?;
        let s = world.start;
        let mut driver = Driver {
            robot: Robot::new(keys.khepera),
            events: node.events()?,
            seq: args.start_seq.max(1),
            collided: false,
            shown: None,
            last_command: Instant::now(),
            watchdog: Duration::from_millis(keys.motor.watchdog_ms.unwrap_or(500)),
            watchdog_fired: false,
            range_cm: keys.robot.range,
            origin: [s.x, s.y, s.heading_deg.to_radians()],
            period: (keys.mode == Mode::Realtime)
                .then(|| Duration::from_secs_f64(1.0 / keys.rate_hz)),
            step_started: Instant::now(),
        };
        serve(node, &mut driver, Duration::from_millis(50), args.readers)
            .map_err(ProcessError::from)
    })
}
