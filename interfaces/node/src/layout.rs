//! The payloads' layouts as data — size, alignment, every field's offset and type, the
//! iceoryx2 type name — and the constants a peer needs (array bounds, tag values, topics).
//! `somnav layout --json` prints it, and the Python mirrors in `interfaces/python/` are
//! checked against it, so a program in another language cannot drift from the Rust types
//! unnoticed.

use crate::payload::*;
use crate::topology::{Pattern, Topology};
use iceoryx2::prelude::ZeroCopySend;
use serde::Serialize;
use std::collections::BTreeMap;

/// A type as a field holds it, described the same way on both sides: `u64`, `f32`, a
/// struct's Rust name (`Activation`), an array as `elem[len]` (`f32[3]`, `f32[3][512]`: the
/// innermost length first, as a C array reads). A tag (`Flag`, `BodyKind` …) is its `u32`.
pub trait Described {
    /// The description.
    fn describe() -> String;
}

macro_rules! primitive {
    ($($t:ty => $n:literal),*) => {
        $(impl Described for $t {
            fn describe() -> String {
                $n.into()
            }
        })*
    };
}
primitive!(u8 => "u8", u16 => "u16", u32 => "u32", u64 => "u64", f32 => "f32");

impl<T: Described, const N: usize> Described for [T; N] {
    fn describe() -> String {
        format!("{}[{N}]", T::describe())
    }
}

/// Tags are plain `u32` in shared memory; their values are in [`Contract::tags`].
macro_rules! tag {
    ($($t:ty),*) => {
        $(impl Described for $t {
            fn describe() -> String {
                "u32".into()
            }
        })*
    };
}
tag!(Flag, BodyKind, MapChangeKind, MapKindTag, Level, LiveKind);

/// One field of a payload.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Field {
    /// Its Rust name.
    pub name: &'static str,
    /// Bytes from the start of the struct.
    pub offset: usize,
    /// Its size in bytes.
    pub size: usize,
    /// Its type ([`Described`]).
    #[serde(rename = "type")]
    pub ty: String,
}

/// One payload type (or a struct inside one).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Layout {
    /// The Rust name (`SensorFrame`).
    pub name: &'static str,
    /// The iceoryx2 type name a peer's type must carry exactly (`somnav::SensorFrame@7`).
    pub type_name: &'static str,
    /// The topic it travels on, for a message type (`None` for a struct inside one).
    pub topic: Option<&'static str>,
    /// Its service's largest subscriber buffer ([`Payload::MAX_BUFFER`]): a peer that
    /// creates the service must ask for the same, or the graph's processes cannot open it.
    pub max_buffer: Option<usize>,
    /// Its service's most publishers ([`Payload::MAX_PUBLISHERS`]).
    pub max_publishers: Option<usize>,
    /// Its service's history ([`Payload::HISTORY`]): a peer that creates the service with
    /// less would shut the graph's processes out of it.
    pub history: Option<usize>,
    /// `size_of`.
    pub size: usize,
    /// `align_of`.
    pub align: usize,
    /// Every field, in declaration order.
    pub fields: Vec<Field>,
}

/// The field `name` at `offset`, of the type the accessor returns.
fn field<S, T: Described>(name: &'static str, offset: usize, _: fn(&S) -> &T) -> Field {
    Field {
        name,
        offset,
        size: std::mem::size_of::<T>(),
        ty: T::describe(),
    }
}

/// The layout of struct `$t` with fields `$f…`. The destructuring pattern names every field
/// without `..`: a field added to the type and not listed here does not compile.
macro_rules! layout {
    ($t:ident { $($f:ident),* $(,)? }) => {{
        #[allow(dead_code)]
        fn every_field_is_listed(v: $t) {
            let $t { $($f: _),* } = v;
        }
        Layout {
            name: stringify!($t),
            // SAFETY: type_name only returns the static name the derive stored.
            type_name: unsafe { <$t as ZeroCopySend>::type_name() },
            topic: None,
            max_buffer: None,
            max_publishers: None,
            history: None,
            size: std::mem::size_of::<$t>(),
            align: std::mem::align_of::<$t>(),
            fields: vec![$(field(stringify!($f), std::mem::offset_of!($t, $f), |s: &$t| &s.$f)),*],
        }
    }};
}

impl Layout {
    /// A message type: its topic and its service's limits.
    fn of<T: Payload>(mut self) -> Layout {
        self.topic = Some(T::TOPIC);
        self.max_buffer = Some(T::MAX_BUFFER);
        self.max_publishers = Some(T::MAX_PUBLISHERS);
        self.history = Some(T::HISTORY);
        self
    }
}

impl Described for Activation {
    fn describe() -> String {
        "Activation".into()
    }
}
impl Described for MapChange {
    fn describe() -> String {
        "MapChange".into()
    }
}
impl Described for RobotStatus {
    fn describe() -> String {
        "RobotStatus".into()
    }
}
impl Described for ProcStatus {
    fn describe() -> String {
        "ProcStatus".into()
    }
}
impl Described for PortStats {
    fn describe() -> String {
        "PortStats".into()
    }
}
impl Described for SwapRequest {
    fn describe() -> String {
        "SwapRequest".into()
    }
}
impl Described for SwapReply {
    fn describe() -> String {
        "SwapReply".into()
    }
}

/// Every payload of the graph and every struct inside one, inner structs first.
pub fn layouts() -> Vec<Layout> {
    vec![
        layout!(SensorFrame {
            step,
            stamp_ns,
            body,
            robot,
            collided,
            sensors,
            ranges,
            raw,
            pose
        })
        .of::<SensorFrame>(),
        layout!(Activation { neuron, y }),
        layout!(MapChange { kind, id, parents }),
        layout!(Percept {
            step,
            stamp_ns,
            body,
            robot,
            collided,
            winner,
            quantization_error,
            map_len,
            n_active,
            n_changes,
            active,
            changes,
            pose
        })
        .of::<Percept>(),
        layout!(ActionMsg {
            step,
            stamp_ns,
            body,
            robot,
            action,
            winner,
            q_values,
            temperature,
            quantization_error,
            map_len,
            closed,
            closed_reward,
            closed_collided,
            pose
        })
        .of::<ActionMsg>(),
        layout!(WheelCommand {
            step,
            stamp_ns,
            body,
            robot,
            action,
            stop,
            left,
            right,
            duration_ms,
            pose
        })
        .of::<WheelCommand>(),
        layout!(MapSnapshot {
            step,
            learning_steps,
            kind,
            n_neurons,
            n_edges,
            dim,
            refs,
            edges
        })
        .of::<MapSnapshot>(),
        layout!(Event {
            step,
            level,
            process,
            host,
            pid,
            number,
            text
        })
        .of::<Event>(),
        layout!(ProcStatus {
            name,
            pid,
            restarts,
            alive,
            state,
            restart_in_ms
        }),
        layout!(RobotStatus {
            name,
            step,
            missing,
            collisions_100,
            reward_100,
            forward_100,
            body,
            gone
        }),
        layout!(GraphStatus {
            launcher_pid,
            n_procs,
            step,
            uptime_s,
            steps_per_s,
            collisions_100,
            reward_100,
            gaps,
            logger_steps,
            logger_gaps,
            procs,
            map_size,
            host,
            temperature,
            forward_100,
            n_robots,
            robots
        })
        .of::<GraphStatus>(),
        layout!(LinkStatus {
            host,
            peer,
            up,
            downs,
            rtt_us,
            rtt_median_us,
            probes,
            since_ms,
            rtt_p99_us
        })
        .of::<LinkStatus>(),
        layout!(LoggerStats {
            steps,
            gaps,
            last_step,
            decisions_missed
        })
        .of::<LoggerStats>(),
        Layout {
            topic: Some(SwapRequest::TOPIC),
            ..layout!(SwapRequest {
                body,
                from_pid,
                robot
            })
        },
        layout!(SwapReply { step, done, text }),
        layout!(SwapOrder {
            id,
            from_host,
            request
        })
        .of::<SwapOrder>(),
        layout!(SwapAnswer { id, reply }).of::<SwapAnswer>(),
        layout!(Teleop {
            number,
            stamp_ns,
            action,
            hold_ms,
            from_pid
        })
        .of::<Teleop>(),
        layout!(LiveChange {
            id,
            at,
            step,
            from,
            kind,
            done,
            from_pid,
            to_pid,
            count,
            host,
            who,
            key,
            value,
            text
        })
        .of::<LiveChange>(),
        layout!(PortStats {
            topic,
            writes,
            buffer,
            count,
            missed,
            deepest,
            readers
        }),
        layout!(ProcStats {
            number,
            step,
            uptime_ms,
            cpu_ns,
            rss_kib,
            hops,
            pid,
            cpu_pct,
            hop_p50_us,
            hop_p99_us,
            run_p50_us,
            run_p99_us,
            hops_1s,
            n_ports,
            period_p50_us,
            period_p99_us,
            host,
            name,
            wait,
            ports
        })
        .of::<ProcStats>(),
        layout!(LearningCurves {
            every,
            n,
            host,
            collisions_100,
            reward_100,
            map_size,
            temperature,
            forward_100
        })
        .of::<LearningCurves>(),
    ]
}

/// One topic as a peer opens it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TopicLink {
    /// The roles that write it.
    pub writers: Vec<&'static str>,
    /// The roles that read it.
    pub readers: Vec<&'static str>,
    /// Whether one message travels each step.
    pub per_step: bool,
    /// `pubsub` or `request_response`.
    pub pattern: &'static str,
}

/// What a program in another language needs to speak the graph's contract.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Contract {
    /// [`LAYOUT_VERSION`].
    pub layout_version: u32,
    /// `somnav/<graph>/<topic>`, the data's service; the wake-up event is `<that>/wake`.
    pub service_name: &'static str,
    /// The payloads.
    pub layouts: Vec<Layout>,
    /// Array bounds and limits, by their Rust name.
    pub constants: BTreeMap<&'static str, u64>,
    /// Each tag's values, by name.
    pub tags: BTreeMap<&'static str, BTreeMap<&'static str, u32>>,
    /// The topology table, by topic.
    pub topics: BTreeMap<&'static str, TopicLink>,
}

/// The whole contract of the graph `topology` (the declared processes' and the tools'), as
/// `somnav layout --json` prints it.
pub fn contract(topology: &Topology) -> Contract {
    let constants = BTreeMap::from([
        ("LAYOUT_VERSION", u64::from(LAYOUT_VERSION)),
        ("MAX_SENSORS", somnav_interfaces::MAX_SENSORS as u64),
        ("N_ACTIONS", somnav_interfaces::N_ACTIONS as u64),
        ("MAX_ACTIVE", MAX_ACTIVE as u64),
        ("MAX_CHANGES", MAX_CHANGES as u64),
        ("MAX_NEURONS", MAX_NEURONS as u64),
        ("MAX_EDGES", MAX_EDGES as u64),
        ("MAX_PROCS", MAX_PROCS as u64),
        ("MAX_PORTS", MAX_PORTS as u64),
        ("CURVE_POINTS", CURVE_POINTS as u64),
        ("EVENT_TEXT", EVENT_TEXT as u64),
        ("REPLY_TEXT", REPLY_TEXT as u64),
        ("LIVE_KEY", LIVE_KEY as u64),
        ("LIVE_VALUE", LIVE_VALUE as u64),
        ("LIVE_TEXT", LIVE_TEXT as u64),
        ("MAX_BUFFER", MAX_BUFFER as u64),
        ("MAX_PUBLISHERS", MAX_PUBLISHERS as u64),
        ("MAX_SUBSCRIBERS", MAX_SUBSCRIBERS as u64),
        ("MAX_NODES", MAX_NODES as u64),
        ("MAX_ROBOTS", crate::payload::MAX_ROBOTS as u64),
        ("MONITOR_SEATS", MONITOR_SEATS as u64),
        ("CLIENT_SEATS", CLIENT_SEATS as u64),
        ("SEATS", SEATS as u64),
        ("TELEOP_HOLD_MAX_MS", u64::from(TELEOP_HOLD_MAX_MS)),
    ]);
    let actions = somnav_interfaces::Action::ALL
        .iter()
        .map(|a| {
            let name = match a {
                somnav_interfaces::Action::TurnLeft => "TURN_LEFT",
                somnav_interfaces::Action::TurnRight => "TURN_RIGHT",
                somnav_interfaces::Action::Forward => "FORWARD",
                somnav_interfaces::Action::Backward => "BACKWARD",
            };
            (name, a.index() as u32)
        })
        .collect();
    let tags = BTreeMap::from([
        (
            "Flag",
            BTreeMap::from([("NO", Flag::NO.0), ("YES", Flag::YES.0)]),
        ),
        (
            "MapChangeKind",
            BTreeMap::from([
                ("INSERTED", MapChangeKind::INSERTED.0),
                ("REMOVED", MapChangeKind::REMOVED.0),
            ]),
        ),
        (
            "MapKindTag",
            BTreeMap::from([
                ("KOHONEN", MapKindTag::KOHONEN.0),
                ("NEURAL_GAS", MapKindTag::NEURAL_GAS.0),
                ("GNG", MapKindTag::GNG.0),
            ]),
        ),
        (
            "Level",
            BTreeMap::from([
                ("INFO", Level::INFO.0),
                ("WARN", Level::WARN.0),
                ("ERROR", Level::ERROR.0),
            ]),
        ),
        (
            "BodyKind",
            BTreeMap::from([
                ("SIM", BodyKind::SIM.0),
                ("KHEPERA", BodyKind::KHEPERA.0),
                ("REPLAY", BodyKind::REPLAY.0),
            ]),
        ),
        (
            "LiveKind",
            BTreeMap::from([
                ("SET", LiveKind::SET.0),
                ("GET", LiveKind::GET.0),
                ("ORDER", LiveKind::ORDER.0),
                ("QUEUED", LiveKind::QUEUED.0),
                ("APPLIED", LiveKind::APPLIED.0),
                ("REFUSED", LiveKind::REFUSED.0),
                ("VALUE", LiveKind::VALUE.0),
                ("ANSWER", LiveKind::ANSWER.0),
                ("CHECKPOINT", LiveKind::CHECKPOINT.0),
            ]),
        ),
        ("Action", actions),
    ]);
    let topics = topology
        .links
        .iter()
        .map(|l| {
            (
                l.topic,
                TopicLink {
                    writers: l.writers.iter().map(|r| r.name()).collect(),
                    readers: l.readers.iter().map(|r| r.name()).collect(),
                    per_step: l.per_step,
                    pattern: match l.pattern {
                        Pattern::PubSub => "pubsub",
                        Pattern::RequestResponse => "request_response",
                    },
                },
            )
        })
        .collect();
    Contract {
        layout_version: LAYOUT_VERSION,
        service_name: "somnav/<graph>/<topic>",
        layouts: layouts(),
        constants,
        tags,
        topics,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_frame_layout_reads_as_worked_by_hand() {
        let all = layouts();
        let f = all.iter().find(|l| l.name == "SensorFrame").unwrap();
        let at: Vec<(&str, usize, &str)> = f
            .fields
            .iter()
            .map(|x| (x.name, x.offset, x.ty.as_str()))
            .collect();
        // step 0..8, stamp_ns 8..16, body 16..20, robot 20..24, collided 24..28, sensors
        // 28..32, ranges 32..64, raw 64..80, pose 80..92: 96 bytes, aligned as its u64.
        assert_eq!(
            at,
            [
                ("step", 0, "u64"),
                ("stamp_ns", 8, "u64"),
                ("body", 16, "u32"),
                ("robot", 20, "u32"),
                ("collided", 24, "u32"),
                ("sensors", 28, "u32"),
                ("ranges", 32, "f32[8]"),
                ("raw", 64, "u16[8]"),
                ("pose", 80, "f32[3]"),
            ]
        );
        assert_eq!((f.size, f.align, f.topic), (96, 8, Some("sensor_frame")));
        assert_eq!(f.type_name, format!("somnav::SensorFrame@{LAYOUT_VERSION}"));
        let m = all.iter().find(|l| l.name == "MapSnapshot").unwrap();
        assert_eq!(
            (m.fields[5].name, m.fields[6].ty.as_str()),
            ("dim", "f32[8][512]")
        );
        let p = all.iter().find(|l| l.name == "Percept").unwrap();
        assert_eq!(p.fields[10].ty, format!("Activation[{MAX_ACTIVE}]"));
    }

    #[test]
    fn every_message_type_of_the_topology_has_a_layout_and_fields_tile_it() {
        let c = contract(&Topology::of(&[]));
        for topic in c.topics.keys() {
            assert!(
                c.layouts.iter().any(|l| l.topic == Some(*topic)),
                "{topic} has no layout"
            );
        }
        for l in &c.layouts {
            // Fields in order, none overlapping, none past the end.
            let mut end = 0;
            for f in &l.fields {
                assert!(f.offset >= end, "{}.{} overlaps", l.name, f.name);
                end = f.offset + f.size;
            }
            assert!(end <= l.size && l.size % l.align == 0, "{}", l.name);
        }
        let json = serde_json::to_string(&c).unwrap();
        assert!(json.contains("\"type_name\":\"somnav::Percept@"), "{json}");
    }
}
