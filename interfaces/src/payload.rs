//! The messages of one step, as laid out in shared memory: `#[repr(C)]`, fixed size, plain
//! numbers only, so every process reads exactly what another wrote.
//!
//! The layout version is part of every type name iceoryx2 checks when a port opens: a binary
//! built against another layout fails to connect with a clear error instead of reading garbage.

use iceoryx2::prelude::ZeroCopySend;

use crate::{Action, Input, MapChange, N_ACTIONS, N_SENSORS};

/// Bump on any change to a payload below; it is part of each payload's iceoryx2 type name.
pub const LAYOUT_VERSION: u32 = 3;

/// Most activations a percept carries: sized for a growing map of a few hundred neurons.
pub const MAX_ACTIVE: usize = 512;

/// `source` of a message from the simulator.
pub const SOURCE_SIM: u32 = 1;
/// `source` of a message from the real (or emulated) Khepera.
pub const SOURCE_HARDWARE: u32 = 2;

/// x(t) from the body, and whether the move that led here collided.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::SensorFrame@3")]
#[repr(C)]
pub struct SensorFrame {
    /// Step number t of this frame (the initial frame is 1).
    pub seq: u64,
    /// `SOURCE_SIM` or `SOURCE_HARDWARE`.
    pub source: u32,
    /// 1 if the move that produced this frame collided.
    pub collided: u32,
    /// The normalised readings x(t), left, front, right.
    pub ranges: [f32; N_SENSORS],
    /// Raw proximity values (Khepera sensors 0-7; zeros from the simulator).
    pub raw: [u16; 8],
    /// The body's pose, x and y in cm and heading in radians (for the logger).
    pub pose: [f32; 3],
}

impl SensorFrame {
    /// x(t) as the maps take it.
    pub fn input(&self) -> Input {
        Input::from_column_slice(&self.ranges)
    }
}

/// One (neuron, activation y) pair of a percept.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("somnav::Activation@3")]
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

/// `kind` of a [`Change`]: a neuron was inserted.
pub const CHANGE_INSERTED: u32 = 1;
/// `kind` of a [`Change`]: a neuron was removed.
pub const CHANGE_REMOVED: u32 = 2;

/// A [`MapChange`] as laid out in shared memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("somnav::Change@3")]
#[repr(C)]
pub struct Change {
    /// `CHANGE_INSERTED` or `CHANGE_REMOVED`.
    pub kind: u32,
    /// The neuron inserted or removed.
    pub id: u32,
    /// An inserted neuron's parents (unused for a removal).
    pub parents: [u32; 2],
}

impl From<MapChange> for Change {
    fn from(c: MapChange) -> Change {
        match c {
            MapChange::Inserted { id, parents } => Change {
                kind: CHANGE_INSERTED,
                id,
                parents,
            },
            MapChange::Removed { id } => Change {
                kind: CHANGE_REMOVED,
                id,
                parents: [0; 2],
            },
        }
    }
}

impl Change {
    /// The change, or `None` for an unknown kind (which a peer never sends).
    pub fn get(&self) -> Option<MapChange> {
        match self.kind {
            CHANGE_INSERTED => Some(MapChange::Inserted {
                id: self.id,
                parents: self.parents,
            }),
            CHANGE_REMOVED => Some(MapChange::Removed { id: self.id }),
            _ => None,
        }
    }
}

/// What the sensory map made of a frame: the winner and its neighbourhood.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::Percept@3")]
#[repr(C)]
pub struct Percept {
    /// The frame's step number.
    pub seq: u64,
    /// The frame's source.
    pub source: u32,
    /// The frame's collision flag (the previous move's outcome).
    pub collided: u32,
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
    pub changes: [Change; MAX_CHANGES],
}

impl Percept {
    /// The used activations.
    pub fn activations(&self) -> &[Activation] {
        &self.active[..(self.n_active as usize).min(MAX_ACTIVE)]
    }

    /// The structural changes it carries, in order.
    pub fn changes(&self) -> impl Iterator<Item = MapChange> + '_ {
        self.changes[..(self.n_changes as usize).min(MAX_CHANGES)]
            .iter()
            .filter_map(Change::get)
    }
}

/// The Motor Map's decision for a percept, and the outcome of the transition it closed.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::ActionMsg@3")]
#[repr(C)]
pub struct ActionMsg {
    /// The percept's step number t.
    pub seq: u64,
    /// The percept's source.
    pub source: u32,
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
    /// 1 if this percept closed the transition of step t−1.
    pub closed: u32,
    /// R(t−1) of that transition (eq. 5).
    pub closed_reward: f32,
    /// Whether a(t−1) collided.
    pub closed_collided: u32,
}

impl ActionMsg {
    /// The chosen action (straight ahead for a corrupt index, which a peer never sends).
    pub fn action(&self) -> Action {
        Action::from_index(self.action as usize).unwrap_or(Action::Forward)
    }
}

/// The command for the body: the action as wheel speeds for a time.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::WheelCommand@3")]
#[repr(C)]
pub struct WheelCommand {
    /// The action's step number t (a stop from the watchdog repeats the last one).
    pub seq: u64,
    /// The source the action was chosen for.
    pub source: u32,
    /// `Action::index()`: the simulator executes the move itself, exactly.
    pub action: u32,
    /// 1 for a stop (watchdog, shutdown): wheels at 0, nothing to execute.
    pub stop: u32,
    /// Left wheel speed, cm/s.
    pub left: f32,
    /// Right wheel speed, cm/s.
    pub right: f32,
    /// How long to drive, ms.
    pub duration_ms: u32,
}

/// Most neurons a map snapshot holds (a growing map stops growing well before).
pub const MAX_NEURONS: usize = 512;
/// Most topology edges a map snapshot holds.
pub const MAX_EDGES: usize = 1536;

/// `kind` of a Kohonen map snapshot.
pub const MAP_KOHONEN: u32 = 1;
/// `kind` of a Neural Gas snapshot.
pub const MAP_NEURAL_GAS: u32 = 2;
/// `kind` of a Growing Neural Gas snapshot.
pub const MAP_GNG: u32 = 3;

/// The sensory map's reference vectors and topology, published periodically for the logger
/// (the paper's Fig. 3).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::MapSnapshot@3")]
#[repr(C)]
pub struct MapSnapshot {
    /// The step it was taken at.
    pub seq: u64,
    /// The map's learning steps (the t of η(t), b(t)).
    pub learning_steps: u64,
    /// `MAP_KOHONEN`, `MAP_NEURAL_GAS` or `MAP_GNG`.
    pub kind: u32,
    /// Used entries of `refs`.
    pub n_neurons: u32,
    /// Used entries of `edges`.
    pub n_edges: u32,
    /// Reference vectors w_r (left, front, right).
    pub refs: [[f32; 3]; MAX_NEURONS],
    /// Topology edges (pairs of positions in `refs`): the grid of a Kohonen map, none for
    /// Neural Gas, the learnt graph of a Growing Neural Gas.
    pub edges: [[u32; 2]; MAX_EDGES],
}

impl MapSnapshot {
    /// The used reference vectors.
    pub fn neurons(&self) -> &[[f32; 3]] {
        &self.refs[..(self.n_neurons as usize).min(MAX_NEURONS)]
    }

    /// The used edges.
    pub fn topology(&self) -> &[[u32; 2]] {
        &self.edges[..(self.n_edges as usize).min(MAX_EDGES)]
    }
}

/// Processes a status can describe.
pub const MAX_PROCS: usize = 8;

/// One process of the graph, as the launcher sees it.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("somnav::ProcStatus@3")]
#[repr(C)]
pub struct ProcStatus {
    /// Role name, NUL-padded UTF-8 (`sim`, `q-learner`, ...).
    pub name: [u8; 16],
    /// OS process id (0 while waiting for a restart).
    pub pid: u32,
    /// Restarts so far.
    pub restarts: u32,
    /// 1 if running.
    pub alive: u32,
}

impl ProcStatus {
    /// The role name.
    pub fn name(&self) -> &str {
        text_of(&self.name)
    }

    /// Sets the role name (cut to 16 bytes).
    pub fn set_name(&mut self, n: &str) {
        put_text(&mut self.name, n);
    }
}

/// The text of a NUL-padded UTF-8 field.
fn text_of(buf: &[u8]) -> &str {
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    match std::str::from_utf8(&buf[..end]) {
        Ok(s) => s,
        // A cut that fell inside a character: keep the whole ones.
        Err(e) => std::str::from_utf8(&buf[..e.valid_up_to()]).unwrap_or(""),
    }
}

/// Writes `s` into a NUL-padded field, cut at a character boundary to fit.
fn put_text(buf: &mut [u8], s: &str) {
    buf.fill(0);
    let mut n = s.len().min(buf.len());
    while !s.is_char_boundary(n) {
        n -= 1;
    }
    buf[..n].copy_from_slice(&s.as_bytes()[..n]);
}

/// The running graph as the launcher publishes it twice a second, for `somnav status`.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("somnav::GraphStatus@3")]
#[repr(C)]
pub struct GraphStatus {
    /// Launcher's pid.
    pub launcher_pid: u32,
    /// Number of used entries in `procs`.
    pub n_procs: u32,
    /// Completed steps.
    pub step: u64,
    /// Seconds since the start.
    pub uptime_s: f32,
    /// Steps per second since the start.
    pub steps_per_s: f32,
    /// Collisions per 100 steps over the last 100 steps.
    pub collisions_100: f32,
    /// Mean reward over the last 100 steps.
    pub reward_100: f32,
    /// Breaks in the step sequence seen by the launcher.
    pub gaps: u64,
    /// Steps the logger has recorded (0 without a logger).
    pub logger_steps: u64,
    /// Steps the logger missed (breaks in its frame sequence).
    pub logger_gaps: u64,
    /// The processes.
    pub procs: [ProcStatus; MAX_PROCS],
    /// Neurons of the sensory map at the last completed step (a growing map's size).
    pub map_size: u32,
}

/// How serious an [`Event`] is.
pub const LEVEL_INFO: u32 = 0;
/// Something went wrong and was handled (a restart, a retry, a resent frame).
pub const LEVEL_WARN: u32 = 1;
/// Something failed for good (a process given up, a checkpoint that cannot be written).
pub const LEVEL_ERROR: u32 = 2;

/// Longest event text, bytes.
pub const EVENT_TEXT: usize = 240;

/// A line of the graph's event log: starts, restarts, swaps, faults, checkpoints. Any process
/// may publish one; the logger records them as a text log on the step timeline.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("somnav::Event@3")]
#[repr(C)]
pub struct Event {
    /// The step it happened at (as far as the sender knows).
    pub seq: u64,
    /// `LEVEL_INFO`, `LEVEL_WARN` or `LEVEL_ERROR`.
    pub level: u32,
    /// The sender's role name, NUL-padded UTF-8.
    pub source: [u8; 16],
    /// What happened, NUL-padded UTF-8.
    pub text: [u8; EVENT_TEXT],
}

impl Event {
    /// An event of `source` at step `seq`; the text is cut to [`EVENT_TEXT`] bytes.
    pub fn new(seq: u64, level: u32, source: &str, text: &str) -> Event {
        let mut e = Event {
            seq,
            level,
            source: [0; 16],
            text: [0; EVENT_TEXT],
        };
        put_text(&mut e.source, source);
        put_text(&mut e.text, text);
        e
    }

    /// The sender's role name.
    pub fn source(&self) -> &str {
        text_of(&self.source)
    }

    /// What happened.
    pub fn text(&self) -> &str {
        text_of(&self.text)
    }

    /// The level as Rerun's text-log levels name it.
    pub fn level_name(&self) -> &'static str {
        match self.level {
            LEVEL_INFO => "INFO",
            LEVEL_WARN => "WARN",
            _ => "ERROR",
        }
    }
}

/// `body` of a [`SwapRequest`]: the simulator.
pub const BODY_SIM: u32 = 1;
/// `body` of a [`SwapRequest`]: the real (or emulated) Khepera.
pub const BODY_KHEPERA: u32 = 2;

/// `somnav swap` to the launcher of a running graph: replace the body with another.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("somnav::SwapRequest@3")]
#[repr(C)]
pub struct SwapRequest {
    /// `BODY_SIM` or `BODY_KHEPERA`.
    pub body: u32,
    /// The requester's pid (for the event log).
    pub from_pid: u32,
}

/// What the logger has recorded so far, published for the launcher's status.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("somnav::LoggerStats@3")]
#[repr(C)]
pub struct LoggerStats {
    /// Steps recorded.
    pub steps: u64,
    /// Steps missed: breaks in the frame sequence.
    pub gaps: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn payload_sizes_are_fixed() {
        assert_eq!(std::mem::size_of::<SensorFrame>(), 8 + 4 + 4 + 12 + 16 + 12);
        assert_eq!(std::mem::size_of::<Activation>(), 8);
        assert_eq!(
            std::mem::size_of::<Percept>(),
            // + 4: padding to the u64 alignment of `seq`.
            8 + 4 * 7 + 8 * MAX_ACTIVE + 16 * MAX_CHANGES + 4
        );
    }

    #[test]
    fn type_names_carry_the_layout_version() {
        let v = format!("@{LAYOUT_VERSION}");
        // SAFETY: type_name only returns the static name the derive stored.
        let names = unsafe {
            [
                SensorFrame::type_name(),
                Activation::type_name(),
                Change::type_name(),
                Percept::type_name(),
                ActionMsg::type_name(),
                WheelCommand::type_name(),
                ProcStatus::type_name(),
                MapSnapshot::type_name(),
                GraphStatus::type_name(),
                Event::type_name(),
                LoggerStats::type_name(),
                SwapRequest::type_name(),
            ]
        };
        for n in names {
            assert!(n.ends_with(&v), "{n} lacks {v}");
        }
    }

    #[test]
    fn proc_names_round_trip_and_are_cut() {
        let mut p = ProcStatus::default();
        p.set_name("sensory-map");
        assert_eq!(p.name(), "sensory-map");
        p.set_name("a-very-long-process-name");
        assert_eq!(p.name(), "a-very-long-proc");
    }

    #[test]
    fn event_texts_are_cut_at_a_character_boundary() {
        let e = Event::new(7, LEVEL_WARN, "q-learner", "checkpoint at step 500");
        assert_eq!(
            (e.seq, e.source(), e.text(), e.level_name()),
            (7, "q-learner", "checkpoint at step 500", "WARN")
        );
        // 239 ASCII bytes then a 2-byte 'é': the 'é' does not fit and goes whole.
        let long = format!("{}é", "a".repeat(EVENT_TEXT - 1));
        assert_eq!(
            Event::new(0, LEVEL_INFO, "x", &long).text().len(),
            EVENT_TEXT - 1
        );
        let mut raw = Event::new(0, LEVEL_ERROR, "x", "ok");
        raw.text[2] = 0xC3; // half a character written by someone else
        assert_eq!((raw.text(), raw.level_name()), ("ok", "ERROR"));
    }

    #[test]
    fn percept_activations_are_bounded_by_n_active() {
        let mut p = Percept {
            seq: 1,
            source: SOURCE_SIM,
            collided: 0,
            winner: 3,
            quantization_error: 0.1,
            map_len: 10,
            n_active: 2,
            n_changes: 2,
            active: [Activation::default(); MAX_ACTIVE],
            changes: [Change::default(); MAX_CHANGES],
        };
        p.active[0] = Activation { neuron: 3, y: 1.0 };
        assert_eq!(p.activations().len(), 2);
        p.n_active = u32::MAX;
        assert_eq!(p.activations().len(), MAX_ACTIVE);
        // Changes round trip; an unknown kind is skipped; the count is bounded.
        let ins = MapChange::Inserted {
            id: 7,
            parents: [2, 5],
        };
        p.changes[0] = ins.into();
        p.changes[1] = MapChange::Removed { id: 2 }.into();
        let got: Vec<MapChange> = p.changes().collect();
        assert_eq!(got, [ins, MapChange::Removed { id: 2 }]);
        p.changes[1].kind = 99;
        p.n_changes = u32::MAX;
        assert_eq!(p.changes().count(), 1);
    }
}
