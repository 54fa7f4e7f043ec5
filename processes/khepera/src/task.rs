//! The `khepera` process's task: the real robot as the graph's body, WheelCommand in,
//! SensorFrame out, over the serial port. Each command is a move watched on the odometry
//! counters; each frame the eight proximity readings turned into the paper's three inputs. A
//! fault is an event, a lost link is reconnected with backoff, and the wheels stop whenever the
//! commands stop coming (watchdog) or the process stops.

use crate::motion::Move;
use crate::{KheperaSpec, Moved, Robot};
use serde::{Deserialize, Serialize};
use somnav_interfaces::MAX_SENSORS;
use somnav_interfaces::config::{check_sensors, paper_sensors};
use somnav_motor::MotorSpec;
use somnav_node::config::{Mode, default_rate};
use somnav_node::declare::Declaration;
use somnav_node::fleet::{FleetRobot, Seat};
use somnav_node::journal::{self, Journal};
use somnav_node::live::{ChangeSpec, Live, flatten};
use somnav_node::pacing::{Pacer, Shown};
use somnav_node::payload::{BodyKind, Flag, SensorFrame, WheelCommand, stamp_now};
use somnav_node::schedule::RATE;
use somnav_node::{Context, Events, ProcessError, Role, Task};
use somnav_world::WorldText;
use std::time::{Duration, Instant};

/// The `[robot]` keys the driver reads: the sensing range the readings are normalised by, the
/// simulator's, so maps learnt there mean the same here; and how many inputs it makes of its
/// eight readings (3 or 8).
#[derive(Deserialize)]
struct Range {
    #[serde(default = "default_range")]
    range: f64,
    #[serde(default = "paper_sensors")]
    sensors: usize,
}

fn default_range() -> f64 {
    somnav_sim::RobotSpec::default().range
}

impl Default for Range {
    fn default() -> Self {
        Range {
            range: default_range(),
            sensors: paper_sensors(),
        }
    }
}

/// What the Khepera driver is to the launcher: its role, the config's tables it reads (its [`Keys`]),
/// the live tables it owns.
pub const DECLARATION: Declaration = Declaration {
    body: Some(somnav_node::payload::BodyKind::KHEPERA),
    keys: somnav_node::declare::fields::<Keys>,
    // The body's place, topics and live rate, as the simulator's: one swaps for the other.
    ..somnav_sim::task::DECLARATION
};

/// The keys of the graph config the driver reads.
#[derive(Deserialize)]
pub struct Keys {
    #[serde(default)]
    khepera: KheperaSpec,
    #[serde(default)]
    robot: Range,
    /// The motor's table: the driver's own watchdog is the motor's `watchdog_ms`, so both
    /// stop the wheels alike.
    #[serde(default)]
    motor: MotorSpec,
    /// The world the robot stands in (its start pose places the odometry for the logger).
    world: WorldText,
    #[serde(default)]
    mode: Mode,
    #[serde(default = "default_rate")]
    rate_hz: f64,
    #[serde(default)]
    change: Vec<ChangeSpec>,
    /// The fleet's robots (`[[fleet]]`): this one's serial port and start.
    #[serde(default)]
    fleet: Vec<FleetRobot>,
    /// Which robot of the fleet it drives ([`somnav_node::fleet::SEAT`]; none: the lone robot).
    #[serde(default)]
    seat: Option<Seat>,
}

/// The driver: the robot, the step it is at, its timers.
pub struct Driver {
    robot: Robot,
    events: Events,
    /// The step of the frame shown, and whether the move that led to it collided.
    step: u64,
    collided: bool,
    /// The frame of the current step, and when it last went out.
    shown: Option<Shown<SensorFrame>>,
    /// When the last command came, and whether the watchdog has stopped the wheels since.
    last_command: Option<Instant>,
    watchdog: Duration,
    watchdog_fired: bool,
    range_cm: f64,
    /// The inputs made of the eight readings: 3 or 8 (`[robot] sensors`).
    sensors: usize,
    /// The world's start pose: where the odometry's origin is.
    origin: [f64; 3],
    pacer: Pacer,
    /// The live changes of its pace (`rate_hz`).
    live: Live,
    /// Where each step's state is kept for a restart (none without a state folder).
    journal: Option<Journal>,
    /// Whether the robot's give-up is in the event log.
    gave_up_reported: bool,
    /// The run's last step (`--last-step`): no command after it moves the robot.
    last_step: Option<u64>,
    /// Which robot of a fleet it drives (0: the lone robot).
    index: u32,
}

/// What the journal keeps of the driver at a step: a restarted driver goes on from that step
/// with the pose it had (its odometry starts again from zero when it reconnects).
#[derive(Serialize, Deserialize)]
struct Kept {
    pose: [f64; 3],
    collided: bool,
}

impl Driver {
    /// Whether the run's last step is done: the robot stands, its last frame is not sent
    /// again.
    fn ended(&self) -> bool {
        self.last_step.is_some_and(|l| self.step > l)
    }

    /// Reports the robot's faults as events.
    fn report(&mut self) {
        for f in self.robot.take_faults() {
            self.events.warn(self.step, &f);
        }
    }

    /// Whether the link is up, trying to bring it up if not.
    fn link_up(&mut self) -> bool {
        if let Some(c) = self.robot.try_connect() {
            let arrival = if c.status {
                "a move ends when its controller reports the target (K)".to_string()
            } else {
                format!(
                    "it does not answer K: a move ends when the counters stand {} ms within {} \
                     pulses of the target",
                    self.robot.spec().settle_ms,
                    self.robot.spec().tolerance_pulses
                )
            };
            self.events.announce(
                self.step,
                &format!(
                    "connected to the Khepera on {} (version {}); {arrival}",
                    self.robot.spec().port,
                    c.version
                ),
            );
        }
        self.report();
        if !self.gave_up_reported
            && let Some(why) = self.robot.gave_up()
        {
            self.gave_up_reported = true;
            self.events.error(self.step, &why);
        }
        self.robot.connected()
    }

    /// A fresh frame of the current step, read from the robot now.
    fn sense(&mut self, now: Instant) -> Option<SensorFrame> {
        if !self.link_up() {
            return None;
        }
        let raw = self.robot.sense();
        self.report();
        let raw = raw?;
        let input = self
            .robot
            .spec()
            .calibration
            .inputs(&raw, self.range_cm, self.sensors);
        let [ox, oy, oh] = self.origin;
        let [x, y, h] = self.robot.pose();
        let pose = [
            ox + x * oh.cos() - y * oh.sin(),
            oy + x * oh.sin() + y * oh.cos(),
            oh + h,
        ];
        let kept = Kept {
            pose,
            collided: self.collided,
        };
        journal::keep(&mut self.journal, self.step, &kept, &self.events);
        let mut f = SensorFrame {
            step: self.step,
            stamp_ns: stamp_now(),
            body: BodyKind::KHEPERA,
            robot: self.index,
            collided: self.collided.into(),
            sensors: 0,
            ranges: [0.0; MAX_SENSORS],
            raw,
            pose: pose.map(|v| v as f32),
        };
        f.set_input(&input);
        self.shown = Some(Shown::new(f, now));
        Some(f)
    }
}

impl Task for Driver {
    type In = WheelCommand;
    type Out = SensorFrame;
    type Keys = Keys;
    type State = ();
    const DECLARATION: &'static Declaration = &DECLARATION;
    const NAME: &'static str = "khepera";

    fn new(keys: Keys, ctx: &Context, _: Option<(u64, ())>) -> Result<Driver, ProcessError> {
        let mut spec = keys.khepera;
        let seat = keys.seat.clone().unwrap_or_default();
        // A robot of a fleet: the [khepera] table's link on its own port, from its own start.
        let me = keys.fleet.get(seat.index as usize);
        if let Some(port) = me.and_then(|r| r.port.clone()) {
            spec.port = port;
        }
        spec.validate().map_err(|m| ctx.invalid(m))?;
        let world = keys.world.world()?;
        let s = me
            .and_then(|r| r.start)
            .map_or(world.start, |p| somnav_world::StartSpec {
                x: p.x,
                y: p.y,
                heading_deg: p.heading_deg,
            });
        // Its journal: the process's, or a fleet's robot's own.
        let journal_name = match &keys.seat {
            Some(seat) => format!("{}-{}", Driver::NAME, seat.name),
            None => Driver::NAME.to_string(),
        };
        let mut d = Driver {
            robot: Robot::new(spec),
            events: ctx.events()?,
            step: ctx.args.first_step.max(1),
            collided: false,
            shown: None,
            last_command: None,
            watchdog: Duration::from_millis(keys.motor.watchdog_ms),
            watchdog_fired: false,
            range_cm: keys.robot.range,
            sensors: check_sensors(keys.robot.sensors).map_err(|m| ctx.invalid(m))?,
            origin: [s.x, s.y, s.heading_deg.to_radians()],
            pacer: Pacer::new(keys.mode, keys.rate_hz)
                .map_err(|m| ProcessError::invalid(&ctx.args.config, m))?,
            live: Live::new(&flatten(&keys.change), &[RATE], Some(ctx.events()?)).asked_on(
                ctx.node,
                &[RATE],
                &somnav_node::fleet::owner_name(Role::BODY.name(), keys.seat.as_ref()),
            )?,
            journal: None,
            gave_up_reported: false,
            last_step: ctx.args.last_step,
            index: seat.index,
        };
        let Some(dir) = &ctx.args.state_dir else {
            return Ok(d);
        };
        // Restarted (or resumed): go on from the last step shown, where the robot was.
        if ctx.args.resume
            && let Some((step, kept)) = journal::read::<Kept>(dir, &journal_name)?
        {
            d.step = step;
            d.collided = kept.collided;
            d.origin = kept.pose;
            d.events.info(
                step,
                &format!("khepera goes on from step {step}, where its journal left it"),
            );
        }
        d.journal = Some(Journal::create(dir, &journal_name)?);
        Ok(d)
    }

    fn start(&mut self, now: Instant) -> Option<SensorFrame> {
        self.last_command = Some(now);
        self.pacer.begin(now);
        self.sense(now)
    }

    fn process(&mut self, cmd: &WheelCommand, now: Instant) -> Option<SensorFrame> {
        self.last_command = Some(now);
        self.watchdog_fired = false;
        if cmd.stop.is_yes() {
            self.robot.stop();
            self.report();
            return None;
        }
        // A command for another step than the one shown, or past the run's last step,
        // moves nothing; past the run, the decision for the last frame only says it arrived.
        if cmd.step == self.step
            && self.ended()
            && let Some(last) = &mut self.shown
        {
            last.answer();
        }
        if cmd.step != self.step || self.ended() || self.shown.is_none() || !self.link_up() {
            return None;
        }
        // The pace of the next frame is the one that holds from its step.
        self.live.pace(&mut self.pacer, cmd.step + 1);
        let wait = self.pacer.delay(now);
        if !wait.is_zero() {
            std::thread::sleep(wait);
        }
        let m = Move::of(cmd.left, cmd.right, cmd.duration_ms);
        let moved = self.robot.execute(m);
        self.report();
        // A link lost on the way: the step is not done; once it is back, the frame of this
        // step goes out again and its command comes again.
        let moved = moved?;
        self.step += 1;
        self.collided = moved == Moved::Stalled;
        // The move took real time on the robot: the frame is shown when it is read.
        let mut f = self.sense(Instant::now().max(now))?;
        if self.robot.bumped(&f.raw, &m) {
            f.collided = Flag::YES;
            self.collided = true;
            if let Some(s) = &mut self.shown {
                s.msg = f;
            }
        }
        Some(f)
    }

    fn idle(&mut self, now: Instant) -> Option<SensorFrame> {
        // A change asked of a held graph is answered while it waits.
        self.live.take_orders(self.step + 1);
        let since = *self.last_command.get_or_insert(now);
        if !self.watchdog_fired && now.saturating_duration_since(since) >= self.watchdog {
            self.watchdog_fired = true;
            if self.robot.connected() {
                self.robot.stop();
                self.events.warn(
                    self.step,
                    &format!(
                        "watchdog: no command for {} ms, wheels stopped",
                        self.watchdog.as_millis()
                    ),
                );
            }
        }
        if self.ended() {
            // Unanswered, the run's last frame goes out again, the same (lost between hosts,
            // it would hold both parts for good).
            let last = self.shown.as_mut()?.resend(now)?;
            self.events.warn(
                last.step,
                &format!(
                    "no decision for the run's last frame (step {}): sent again",
                    last.step
                ),
            );
            return Some(last);
        }
        if !self.robot.connected() {
            // Back after an outage: the frame of the current step, fresh.
            return self.sense(now);
        }
        if !self.shown.as_ref()?.stale(now) {
            return None;
        }
        self.sense(now)
    }

    fn gave_up(&self) -> Option<String> {
        self.robot.gave_up()
    }

    fn finish(&mut self, _now: Instant) -> Option<SensorFrame> {
        self.robot.stop();
        self.report();
        None
    }
}
