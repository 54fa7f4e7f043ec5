//! The messages of one step, in the order they travel the ring: frame → percept → action →
//! wheel command, and the map snapshots the sensory map publishes for the logger. Each type's
//! topic and buffer depth sit beside it.

use super::{MAX_ROBOTS, Payload};
use iceoryx2::prelude::ZeroCopySend;
use somnav_interfaces::{Action, Input, MAX_SENSORS, N_ACTIONS, SENSOR_COUNTS};
use somnav_metrics::{Closed, Decision};

/// Most activations a percept carries: sized for a growing map of a few hundred neurons.
pub const MAX_ACTIVE: usize = 512;

/// Nanoseconds since the UNIX epoch, now: the one clock every stamp of the graph is read
/// from, shared by the processes of a machine and comparable across hosts that keep NTP time
/// (0 for a clock set before 1970, which no stamp reader takes for a time).
pub fn stamp_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// A body of the graph — the config's `body`, a swap's target, and the body a step's messages
/// come from (a change of body is a swap, and no Q update spans one) — as shared memory carries
/// it (`u32`), so a peer's unknown value is read, not undefined. The one body type of the
/// workspace, from the config to the payload to Python.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, ZeroCopySend)]
#[repr(C)]
pub struct BodyKind(pub u32);

impl BodyKind {
    /// `somnav-sim`: the simulator.
    pub const SIM: BodyKind = BodyKind(1);
    /// `somnav-khepera`: the real (or emulated) Khepera on a serial port.
    pub const KHEPERA: BodyKind = BodyKind(2);
    /// `somnav-replay`: a raw recording's frames fed in again (`body = "replay"`).
    pub const REPLAY: BodyKind = BodyKind(3);
    /// Every body, in the order the config and `--help` list them.
    pub const ALL: [BodyKind; 3] = [BodyKind::SIM, BodyKind::KHEPERA, BodyKind::REPLAY];
    /// The names a config may give, for an error that lists them.
    pub const NAMES: [&'static str; 3] = ["sim", "khepera", "replay"];

    /// Its name (the config's `body` and the process's `somnav-<name>`), or `"unknown"` for a
    /// value no peer sends ([`BodyKind::is_known`] tells them apart).
    pub fn name(self) -> &'static str {
        match self {
            BodyKind::SIM => "sim",
            BodyKind::KHEPERA => "khepera",
            BodyKind::REPLAY => "replay",
            _ => "unknown",
        }
    }

    /// Whether it is one of [`BodyKind::ALL`]: a damaged frame or a stranger's request may
    /// hold any other `u32`.
    pub fn is_known(self) -> bool {
        BodyKind::ALL.contains(&self)
    }

    /// The body of a name (a config's `body`, a process name), or `None`.
    pub fn from_name(name: &str) -> Option<BodyKind> {
        BodyKind::ALL.into_iter().find(|b| b.name() == name)
    }
}

impl std::fmt::Display for BodyKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_known() {
            f.write_str(self.name())
        } else {
            write!(f, "unknown body {}", self.0)
        }
    }
}

impl serde::Serialize for BodyKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for BodyKind {
    /// By name, refusing others as serde refuses an unknown variant (the same message).
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        BodyKind::from_name(&name)
            .ok_or_else(|| serde::de::Error::unknown_variant(&name, &BodyKind::NAMES))
    }
}

impl clap::ValueEnum for BodyKind {
    fn value_variants<'a>() -> &'a [Self] {
        &BodyKind::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        self.is_known()
            .then(|| clap::builder::PossibleValue::new(self.name()))
    }
}

/// A yes/no field as shared memory holds it: 0 or 1. Any other value is no answer a peer
/// sends; [`Flag::get`] refuses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, ZeroCopySend)]
#[repr(C)]
pub struct Flag(pub u32);

impl Flag {
    /// No.
    pub const NO: Flag = Flag(0);
    /// Yes.
    pub const YES: Flag = Flag(1);

    /// Yes or no; `None` for any other value.
    pub fn get(self) -> Option<bool> {
        match self {
            Flag::NO => Some(false),
            Flag::YES => Some(true),
            _ => None,
        }
    }

    /// Whether it says yes (a value that is neither reads as no).
    pub fn is_yes(self) -> bool {
        self == Flag::YES
    }
}

impl From<bool> for Flag {
    fn from(b: bool) -> Flag {
        if b { Flag::YES } else { Flag::NO }
    }
}

/// x(t) from the body, and whether the move that led here collided.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::SensorFrame@13")]
#[repr(C)]
pub struct SensorFrame {
    /// Step number t of this frame (the initial frame is 1).
    pub step: u64,
    /// When the body sensed it ([`stamp_now`]): the recording's time of the step, and the
    /// clock a step's duration and a message's latency are measured on.
    pub stamp_ns: u64,
    /// The body that sensed it.
    pub body: BodyKind,
    /// The robot of a fleet it belongs to (its index in `[[fleet]]`; 0 for a lone robot):
    /// the fleet's robots share the topic, each its own messages.
    pub robot: u32,
    /// Whether the move that produced this frame collided.
    pub collided: Flag,
    /// n, the readings of `ranges` in use: 3 (the paper's) or 8 (the Khepera's).
    pub sensors: u32,
    /// The normalised readings x(t): the paper's left, front, right, or the Khepera's ring
    /// (K-Team's order); zero past n.
    pub ranges: [f32; MAX_SENSORS],
    /// Raw proximity values (Khepera sensors 0-7; zeros from the simulator).
    pub raw: [u16; 8],
    /// The body's pose, x and y in cm and heading in radians (for the logger).
    pub pose: [f32; 3],
}

impl Payload for SensorFrame {
    const TOPIC: &'static str = "sensor_frame";
    /// Deep: the logger must not miss a step.
    const MAX_BUFFER: usize = 4096;
    /// A fleet's bodies, each its own (and a swap's two).
    const MAX_PUBLISHERS: usize = super::MAX_PUBLISHERS + MAX_ROBOTS;

    fn step(&self) -> Option<u64> {
        Some(self.step)
    }

    fn stamp(&self) -> Option<u64> {
        Some(self.stamp_ns)
    }
}

impl SensorFrame {
    /// x(t) as the maps take it: the n readings in use.
    pub fn input(&self) -> Input {
        Input::from_slice(self.readings()).unwrap_or(Input::zeros(0))
    }

    /// The n readings in use (all of `ranges` if n is past them: a frame [`Self::fault`]
    /// refuses).
    pub fn readings(&self) -> &[f32] {
        &self.ranges[..(self.sensors as usize).min(MAX_SENSORS)]
    }

    /// Sets x(t): n and the readings, zero past them; more than [`MAX_SENSORS`] are cut.
    pub fn set_input(&mut self, x: &Input) {
        let v = x.as_slice();
        self.sensors = v.len() as u32;
        self.ranges = [0.0; MAX_SENSORS];
        self.ranges[..v.len()].copy_from_slice(v);
    }

    /// Why this frame is none a sound body sends — a body or flag of no known value, a
    /// reading outside [0, 1] or not a number, a pose not finite — or `None`. A damaged
    /// recording or a program of the user's may hold such a frame; fed in, it would learn
    /// nothing and be answered by nothing.
    pub fn fault(&self) -> Option<String> {
        if !self.body.is_known() {
            return Some(format!(
                "body {} is none of 1 sim, 2 khepera, 3 replay",
                self.body.0
            ));
        }
        if self.collided.get().is_none() {
            return Some(format!("collided = {} is neither 0 nor 1", self.collided.0));
        }
        if !SENSOR_COUNTS.contains(&(self.sensors as usize)) {
            return Some(format!(
                "sensors = {}: a frame holds 3 or 8 readings",
                self.sensors
            ));
        }
        if let Some((k, r)) = self
            .readings()
            .iter()
            .enumerate()
            .find(|(_, r)| !(0.0..=1.0).contains(*r))
        {
            return Some(format!("ranges[{k}] is {r}, not a reading in [0, 1]"));
        }
        self.pose
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite())
            .map(|(k, v)| format!("pose[{k}] is {v}, not a finite number"))
    }
}

/// Readings written out, zero past them: the `ranges` of a frame of N sensors.
pub const fn padded<const N: usize>(r: [f32; N]) -> [f32; MAX_SENSORS] {
    let mut out = [0.0; MAX_SENSORS];
    let mut k = 0;
    while k < N && k < MAX_SENSORS {
        out[k] = r[k];
        k += 1;
    }
    out
}

/// One (neuron, activation y) pair of a percept.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("somnav::Activation@13")]
#[repr(C)]
pub struct Activation {
    /// Neuron id (the index in a fixed map, a stable id in a growing one).
    pub neuron: u32,
    /// y_{r,r'} of eq. 2.
    pub y: f32,
}

/// Most structural changes one percept carries; a step that makes more (rare: a unit removed
/// per old edge of the winner) passes the rest on in the next percepts, in order.
pub const MAX_CHANGES: usize = 8;

/// What a [`MapChange`] did to the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, ZeroCopySend)]
#[repr(C)]
pub struct MapChangeKind(pub u32);

impl MapChangeKind {
    /// A neuron was inserted.
    pub const INSERTED: MapChangeKind = MapChangeKind(1);
    /// A neuron was removed.
    pub const REMOVED: MapChangeKind = MapChangeKind(2);
}

/// A map change ([`somnav_interfaces::MapChange`]) as laid out in shared memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("somnav::MapChange@13")]
#[repr(C)]
pub struct MapChange {
    /// Insertion or removal.
    pub kind: MapChangeKind,
    /// The neuron inserted or removed.
    pub id: u32,
    /// An inserted neuron's parents (unused for a removal).
    pub parents: [u32; 2],
}

impl From<somnav_interfaces::MapChange> for MapChange {
    fn from(c: somnav_interfaces::MapChange) -> MapChange {
        match c {
            somnav_interfaces::MapChange::Inserted { id, parents } => MapChange {
                kind: MapChangeKind::INSERTED,
                id,
                parents,
            },
            somnav_interfaces::MapChange::Removed { id } => MapChange {
                kind: MapChangeKind::REMOVED,
                id,
                parents: [0; 2],
            },
        }
    }
}

impl MapChange {
    /// The change, or `None` for an unknown kind (which a peer never sends).
    pub fn get(&self) -> Option<somnav_interfaces::MapChange> {
        match self.kind {
            MapChangeKind::INSERTED => Some(somnav_interfaces::MapChange::Inserted {
                id: self.id,
                parents: self.parents,
            }),
            MapChangeKind::REMOVED => Some(somnav_interfaces::MapChange::Removed { id: self.id }),
            _ => None,
        }
    }
}

/// What the sensory map made of a frame: the winner and its neighbourhood.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::Percept@13")]
#[repr(C)]
pub struct Percept {
    /// The frame's step number.
    pub step: u64,
    /// When the sensory map sent it ([`stamp_now`]): less the frame's stamp, its hop.
    pub stamp_ns: u64,
    /// The body the frame came from.
    pub body: BodyKind,
    /// The robot of a fleet it belongs to (its index in `[[fleet]]`; 0 for a lone robot):
    /// the fleet's robots share the topic, each its own messages.
    pub robot: u32,
    /// The frame's collision flag (the previous move's outcome).
    pub collided: Flag,
    /// The best-matching neuron r' (eq. 1).
    pub winner: u32,
    /// |x(t) − w_{r'}(t)| before learning.
    pub quantization_error: f32,
    /// Neurons in the map after this step.
    pub map_len: u32,
    /// How many entries of `active` are used.
    pub n_active: u32,
    /// How many entries of `changes` are used.
    pub n_changes: u32,
    /// Activations at or above the map's floor, the winner first.
    pub active: [Activation; MAX_ACTIVE],
    /// Structural changes of a growing map since the previous percept, in order.
    pub changes: [MapChange; MAX_CHANGES],
    /// The pose of the robot at the frame of this step, x and y in cm and heading in
    /// radians (the frame's): a fleet's simulators sharing a world see each other here.
    pub pose: [f32; 3],
}

impl Payload for Percept {
    const TOPIC: &'static str = "percept";
    /// The recorder polls it: a few tens of milliseconds of a lockstep graph (each slot is
    /// 4 KB of shared memory per subscriber).
    const MAX_BUFFER: usize = 256;

    fn step(&self) -> Option<u64> {
        Some(self.step)
    }

    fn stamp(&self) -> Option<u64> {
        Some(self.stamp_ns)
    }

    fn set_stamp(&mut self, ns: u64) {
        self.stamp_ns = ns;
    }
}

impl Percept {
    /// The percept of frame `frame` with no activation and no change yet (the sensory map
    /// fills them in).
    pub fn new(frame: &SensorFrame, winner: u32, quantization_error: f32, map_len: u32) -> Self {
        Percept {
            step: frame.step,
            stamp_ns: stamp_now(),
            body: frame.body,
            robot: frame.robot,
            collided: frame.collided,
            winner,
            quantization_error,
            map_len,
            n_active: 0,
            n_changes: 0,
            active: [Activation::default(); MAX_ACTIVE],
            changes: [MapChange::default(); MAX_CHANGES],
            pose: frame.pose,
        }
    }

    /// Appends an activation (those past [`MAX_ACTIVE`] are not carried).
    pub fn push_activation(&mut self, neuron: u32, y: f32) {
        if let Some(slot) = self.active.get_mut(self.n_active as usize) {
            *slot = Activation { neuron, y };
            self.n_active += 1;
        }
    }

    /// The used activations.
    pub fn activations(&self) -> &[Activation] {
        &self.active[..(self.n_active as usize).min(MAX_ACTIVE)]
    }

    /// The structural changes it carries, in order.
    pub fn changes(&self) -> impl Iterator<Item = somnav_interfaces::MapChange> + '_ {
        self.changes[..(self.n_changes as usize).min(MAX_CHANGES)]
            .iter()
            .filter_map(MapChange::get)
    }
}

/// The Motor Map's decision for a percept, and the outcome of the transition it closed.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::ActionMsg@13")]
#[repr(C)]
pub struct ActionMsg {
    /// The percept's step number t.
    pub step: u64,
    /// When the choice was made ([`stamp_now`]); less the frame's stamp, the time from
    /// sensing to deciding.
    pub stamp_ns: u64,
    /// The body the percept's frame came from.
    pub body: BodyKind,
    /// The robot of a fleet it belongs to (its index in `[[fleet]]`; 0 for a lone robot):
    /// the fleet's robots share the topic, each its own messages.
    pub robot: u32,
    /// `Action::index()` of a(t).
    pub action: u32,
    /// The winner r' the choice was made in.
    pub winner: u32,
    /// Its Q-values.
    pub q_values: [f32; N_ACTIONS],
    /// The temperature T(t).
    pub temperature: f32,
    /// The percept's quantization error (for the metrics of step t).
    pub quantization_error: f32,
    /// The percept's map size (neurons after step t).
    pub map_len: u32,
    /// Whether this percept closed the transition of step t−1.
    pub closed: Flag,
    /// R(t−1) of that transition (eq. 5).
    pub closed_reward: f32,
    /// Whether a(t−1) collided.
    pub closed_collided: Flag,
    /// The pose of the robot at the frame of this step, x and y in cm and heading in
    /// radians (the frame's): a fleet's simulators sharing a world see each other here.
    pub pose: [f32; 3],
}

impl Payload for ActionMsg {
    const TOPIC: &'static str = "action";
    /// Deep: the launcher and the logger must not miss a step.
    const MAX_BUFFER: usize = 4096;
    /// A fleet's motors beside the launcher, the logger and the tools.
    const MAX_SUBSCRIBERS: usize = super::MAX_SUBSCRIBERS + MAX_ROBOTS;

    fn step(&self) -> Option<u64> {
        Some(self.step)
    }

    fn stamp(&self) -> Option<u64> {
        Some(self.stamp_ns)
    }

    fn set_stamp(&mut self, ns: u64) {
        self.stamp_ns = ns;
    }
}

impl ActionMsg {
    /// Why this message is no decision a sound Q-learner sends — an index past the four
    /// moves, a body or flag of no known value, a number that is not finite — or `None`.
    /// A program of the user's may send such garbage; the motor drops it (and says so), and
    /// the launcher and the logger do not count it as a step.
    pub fn fault(&self) -> Option<String> {
        if Action::from_index(self.action as usize).is_none() {
            return Some(format!(
                "action {} is none of the {N_ACTIONS} moves (0-{})",
                self.action,
                N_ACTIONS - 1
            ));
        }
        if !self.body.is_known() {
            return Some(format!(
                "body {} is none of 1 sim, 2 khepera, 3 replay",
                self.body.0
            ));
        }
        for (name, f) in [
            ("closed", self.closed),
            ("closed_collided", self.closed_collided),
        ] {
            if f.get().is_none() {
                return Some(format!("{name} = {} is neither 0 nor 1", f.0));
            }
        }
        let numbers = [
            ("closed_reward", self.closed_reward),
            ("temperature", self.temperature),
            ("quantization_error", self.quantization_error),
        ];
        let q = self.q_values.iter().map(|v| ("q_values", *v));
        numbers
            .into_iter()
            .chain(q)
            .find(|(_, v)| !v.is_finite())
            .map(|(name, v)| format!("{name} is {v}, not a finite number"))
    }

    /// The chosen action (straight ahead for a corrupt index, which a peer never sends).
    pub fn action(&self) -> Action {
        Action::from_index(self.action as usize).unwrap_or(Action::Forward)
    }

    /// The decision as the metrics take it.
    pub fn decision(&self) -> Decision {
        Decision {
            step: self.step,
            body: self.body.0,
            action: self.action(),
            quantization_error: self.quantization_error,
            map_len: self.map_len,
            closed: self.closed.is_yes().then_some(Closed {
                reward: self.closed_reward,
                collided: self.closed_collided.is_yes(),
            }),
        }
    }
}

/// The command for the body: the action as wheel speeds for a time.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::WheelCommand@13")]
#[repr(C)]
pub struct WheelCommand {
    /// The action's step number t (a stop from the watchdog repeats the last one).
    pub step: u64,
    /// When the motor sent it ([`stamp_now`]): less the action's stamp, the motor's hop.
    pub stamp_ns: u64,
    /// The body the action was chosen for.
    pub body: BodyKind,
    /// The robot of a fleet it belongs to (its index in `[[fleet]]`; 0 for a lone robot):
    /// the fleet's robots share the topic, each its own messages.
    pub robot: u32,
    /// `Action::index()`: the simulator executes the move itself, exactly.
    pub action: u32,
    /// A stop (watchdog, shutdown): wheels at 0, nothing to execute.
    pub stop: Flag,
    /// Left wheel speed, cm/s.
    pub left: f32,
    /// Right wheel speed, cm/s.
    pub right: f32,
    /// How long to drive, ms.
    pub duration_ms: u32,
    /// The pose of the robot at the frame of this step, x and y in cm and heading in
    /// radians (the frame's): a fleet's simulators sharing a world see each other here.
    pub pose: [f32; 3],
}

impl Payload for WheelCommand {
    const TOPIC: &'static str = "wheel_command";
    /// A fleet's motors, each its own.
    const MAX_PUBLISHERS: usize = super::MAX_PUBLISHERS + MAX_ROBOTS;
    /// A fleet's bodies: each reads every robot's commands (those of the others sharing its
    /// world say where they stood).
    const MAX_SUBSCRIBERS: usize = super::MAX_SUBSCRIBERS + MAX_ROBOTS;
    /// Each motor's last two commands, each with the watchdog's stop after it: a fleet's
    /// simulator restarted at step t finds the others' commands of t, sent while it was down
    /// (each says where its robot stood; without them it would wait for good). In lockstep
    /// the others are at most one step past it, so their command of t is among these.
    const HISTORY: usize = 4;

    fn step(&self) -> Option<u64> {
        Some(self.step)
    }

    fn stamp(&self) -> Option<u64> {
        Some(self.stamp_ns)
    }

    fn set_stamp(&mut self, ns: u64) {
        self.stamp_ns = ns;
    }
}

/// Most neurons a map snapshot holds (a growing map stops growing well before).
pub const MAX_NEURONS: usize = 512;
/// Most topology edges a map snapshot holds.
pub const MAX_EDGES: usize = 1536;

/// The kind of sensory map a snapshot shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, ZeroCopySend)]
#[repr(C)]
pub struct MapKindTag(pub u32);

impl MapKindTag {
    /// A Kohonen feature map.
    pub const KOHONEN: MapKindTag = MapKindTag(1);
    /// A Neural Gas.
    pub const NEURAL_GAS: MapKindTag = MapKindTag(2);
    /// A Growing Neural Gas.
    pub const GNG: MapKindTag = MapKindTag(3);
}

/// The sensory map's reference vectors and topology, published periodically for the logger
/// (the paper's Fig. 3).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::MapSnapshot@13")]
#[repr(C)]
pub struct MapSnapshot {
    /// The step it was taken at.
    pub step: u64,
    /// The map's learning steps (the t of η(t), b(t)).
    pub learning_steps: u64,
    /// The map's kind.
    pub kind: MapKindTag,
    /// Used entries of `refs`.
    pub n_neurons: u32,
    /// Used entries of `edges`.
    pub n_edges: u32,
    /// n, the components in use of each reference vector (the robot's sensor count).
    pub dim: u32,
    /// Reference vectors w_r in Rⁿ, zero past n.
    pub refs: [[f32; MAX_SENSORS]; MAX_NEURONS],
    /// Topology edges (pairs of positions in `refs`): the grid of a Kohonen map, none for
    /// Neural Gas, the learnt graph of a Growing Neural Gas.
    pub edges: [[u32; 2]; MAX_EDGES],
}

impl Payload for MapSnapshot {
    const TOPIC: &'static str = "map_snapshot";
    /// Big and rare: a few.
    const MAX_BUFFER: usize = 4;

    fn step(&self) -> Option<u64> {
        Some(self.step)
    }
}

impl MapSnapshot {
    /// The used reference vectors, each of [`Self::dims`] components.
    pub fn neurons(&self) -> impl ExactSizeIterator<Item = &[f32]> {
        let n = self.dims();
        self.refs[..(self.n_neurons as usize).min(MAX_NEURONS)]
            .iter()
            .map(move |w| &w[..n])
    }

    /// n, the components in use of a reference vector.
    pub fn dims(&self) -> usize {
        (self.dim as usize).min(MAX_SENSORS)
    }

    /// The used edges.
    pub fn topology(&self) -> &[[u32; 2]] {
        &self.edges[..(self.n_edges as usize).min(MAX_EDGES)]
    }
}
