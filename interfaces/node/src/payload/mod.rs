//! The messages of the graph, as laid out in shared memory: `#[repr(C)]`, fixed size, plain
//! numbers only, so every process reads exactly what another wrote. Per-step messages are in
//! [`step`], control messages in [`control`].
//!
//! The layout version is part of every type name iceoryx2 checks when a port opens: a binary
//! built against another layout fails to connect with a clear error instead of reading garbage.

pub mod control;
pub mod live;
pub mod stats;
pub mod step;

pub use control::*;
pub use live::*;
pub use stats::*;
pub use step::*;

use iceoryx2::prelude::ZeroCopySend;
use std::fmt::Debug;

/// Bump on any change to a payload; it is part of each payload's iceoryx2 type name.
pub const LAYOUT_VERSION: u32 = 13;

/// Default largest buffer a subscriber may ask for; small messages that a logger must not
/// miss (frames, actions: one a step) allow more, see [`Payload::MAX_BUFFER`].
pub const MAX_BUFFER: usize = 256;
/// Publishers per topic: two, so a swap can start the new body before the old one is gone.
pub const MAX_PUBLISHERS: usize = 4;
/// Subscribers per topic: the control loop's reader, the launcher, a logger, `somnav status`.
pub const MAX_SUBSCRIBERS: usize = 8;
/// Most robots a fleet may have (`[[fleet]]`): the topics of a step hold a publisher (a body,
/// a motor) and a reader (a body, a motor) per robot beside the graph's own, each service
/// sized for them.
pub const MAX_ROBOTS: usize = 8;
/// Nodes per service: a fleet's robots have two processes each (a body, a motor) beside the
/// learners, the observers and the launcher.
pub const MAX_NODES: usize = 32;
/// Monitors of a graph at once on a host (`somnav echo`, `hz`, `top`), each with a seat
/// (`port::Seat`): every service holds their ports beyond the graph's own, so a
/// monitor never takes a slot a process of the graph needs at its restart.
pub const MONITOR_SEATS: usize = 4;
/// Clients asking a graph at once on a host (`somnav set`, `get`, `swap`, `status`); more
/// wait for a seat.
pub const CLIENT_SEATS: usize = 4;
/// The tools' seats: every service holds this many more nodes, subscribers and wake-up
/// ports than the graph's own, and the clients' topics as many more publishers.
pub const SEATS: usize = MONITOR_SEATS + CLIENT_SEATS;

/// A message type of the graph and the topic it travels on.
pub trait Payload: ZeroCopySend + Copy + Debug + 'static {
    /// Topic name under the graph's prefix.
    const TOPIC: &'static str;
    /// Largest subscriber buffer of the topic: shared memory is reserved for every slot, so
    /// big, rare messages get few.
    const MAX_BUFFER: usize = MAX_BUFFER;
    /// Most publishers of the topic.
    const MAX_PUBLISHERS: usize = MAX_PUBLISHERS;
    /// Most subscribers of the topic.
    const MAX_SUBSCRIBERS: usize = MAX_SUBSCRIBERS;
    /// How many of each writer's last messages the service keeps for a reader that comes
    /// later (iceoryx2's history): a loop's reader restarted mid-step takes what was sent
    /// while it was down ([`crate::Node::subscriber_with_history`]); other readers take none.
    const HISTORY: usize = 0;

    /// The graph step the message belongs to, for a message of a step (a raw recording's
    /// step range and gaps are counted on it).
    fn step(&self) -> Option<u64> {
        None
    }

    /// When its writer sent it ([`stamp_now`], ns since the epoch), for a message of the
    /// step's ring: the serve loop of its reader measures the hop into itself from it.
    fn stamp(&self) -> Option<u64> {
        None
    }

    /// Stamps a message of the ring as sent at `ns`: the serve loop does it just before it
    /// sends, so the next hop begins where this one ended. (A frame keeps its body's stamp:
    /// the time it sensed, or a replayed frame's recorded time.)
    fn set_stamp(&mut self, _ns: u64) {}
}

/// The text of a NUL-padded UTF-8 field.
pub(crate) fn text_of(buf: &[u8]) -> &str {
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    match std::str::from_utf8(&buf[..end]) {
        Ok(s) => s,
        // A cut that fell inside a character: keep the whole ones.
        Err(e) => std::str::from_utf8(&buf[..e.valid_up_to()]).unwrap_or(""),
    }
}

/// Writes `s` into a NUL-padded field, cut at a character boundary to fit.
pub(crate) fn put_text(buf: &mut [u8], s: &str) {
    buf.fill(0);
    let mut n = s.len().min(buf.len());
    while !s.is_char_boundary(n) {
        n -= 1;
    }
    buf[..n].copy_from_slice(&s.as_bytes()[..n]);
}

#[cfg(test)]
mod tests {
    use super::padded;
    use super::*;
    use somnav_interfaces::MapChange;

    #[test]
    fn a_frame_no_sound_body_sends_is_named_by_its_fault() {
        let good = SensorFrame {
            step: 1,
            stamp_ns: 1,
            body: BodyKind::KHEPERA,
            robot: 0,
            collided: Flag::NO,
            sensors: 3,
            ranges: padded([0.0, 0.5, 1.0]),
            raw: [0; 8],
            pose: [1.0, 2.0, 3.0],
        };
        assert_eq!(good.fault(), None);
        let with = |f: fn(&mut SensorFrame)| {
            let mut b = good;
            f(&mut b);
            b.fault().unwrap()
        };
        assert_eq!(
            with(|b| b.body = BodyKind(7)),
            "body 7 is none of 1 sim, 2 khepera, 3 replay"
        );
        assert_eq!(
            with(|b| b.collided = Flag(2)),
            "collided = 2 is neither 0 nor 1"
        );
        assert_eq!(
            with(|b| b.ranges[2] = 1.5),
            "ranges[2] is 1.5, not a reading in [0, 1]"
        );
        assert_eq!(
            with(|b| b.ranges[0] = f32::NAN),
            "ranges[0] is NaN, not a reading in [0, 1]"
        );
        assert_eq!(
            with(|b| b.pose[1] = f32::INFINITY),
            "pose[1] is inf, not a finite number"
        );
    }

    #[test]
    fn payload_sizes_are_fixed() {
        assert_eq!(
            std::mem::size_of::<SensorFrame>(),
            // + 4: padding to the u64 alignment of `step`.
            8 + 8 + 4 + 4 + 4 + 4 + 32 + 16 + 12 + 4
        );
        assert_eq!(std::mem::size_of::<Activation>(), 8);
        assert_eq!(std::mem::size_of::<WheelCommand>(), 8 + 8 + 4 * 7 + 12);
        assert_eq!(std::mem::size_of::<PortStats>(), 24 + 4 + 4 + 8 + 8 + 4 + 4);
        assert_eq!(
            std::mem::size_of::<ProcStats>(),
            8 * 6 + 4 * 10 + 16 + 24 + 24 + 56 * MAX_PORTS
        );
        // + 4: padding to the u64 alignment of `every`.
        assert_eq!(
            std::mem::size_of::<LearningCurves>(),
            8 + 4 + 16 + 5 * 4 * CURVE_POINTS + 4
        );
        assert_eq!(
            std::mem::size_of::<Percept>(),
            // + 4: padding to the u64 alignment of `step`.
            8 + 8 + 4 * 8 + 8 * MAX_ACTIVE + 16 * MAX_CHANGES + 12 + 4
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
                step::MapChange::type_name(),
                Percept::type_name(),
                ActionMsg::type_name(),
                WheelCommand::type_name(),
                ProcStatus::type_name(),
                RobotStatus::type_name(),
                MapSnapshot::type_name(),
                GraphStatus::type_name(),
                Event::type_name(),
                LoggerStats::type_name(),
                SwapRequest::type_name(),
                SwapOrder::type_name(),
                SwapAnswer::type_name(),
                LiveChange::type_name(),
                PortStats::type_name(),
                ProcStats::type_name(),
                LearningCurves::type_name(),
            ]
        };
        for n in names {
            assert!(n.ends_with(&v), "{n} lacks {v}");
        }
    }

    #[test]
    fn tags_name_their_values_and_refuse_others() {
        assert_eq!(Flag::from(true), Flag::YES);
        assert_eq!(
            (Flag::YES.get(), Flag::NO.get(), Flag(7).get()),
            (Some(true), Some(false), None)
        );
        assert!(!Flag(7).is_yes());
        assert_eq!(BodyKind::SIM.name(), "sim");
        assert_eq!(BodyKind::KHEPERA.name(), "khepera");
        assert_eq!(BodyKind::REPLAY.name(), "replay");
        assert_eq!(
            (BodyKind(9).name(), BodyKind(9).is_known()),
            ("unknown", false)
        );
        assert_eq!(BodyKind(0).to_string(), "unknown body 0");
        assert!(
            BodyKind::ALL
                .iter()
                .all(|b| BodyKind::from_name(b.name()) == Some(*b))
        );
        assert_eq!(Level(5).name(), "ERROR");
        // Tags are plain u32 in shared memory.
        assert_eq!(std::mem::size_of::<Flag>(), 4);
        assert_eq!(std::mem::align_of::<BodyKind>(), 4);
    }

    #[test]
    fn a_decision_carries_the_closed_outcome() {
        let a = ActionMsg {
            step: 5,
            stamp_ns: 0,
            body: BodyKind::KHEPERA,
            robot: 0,
            pose: [0.0; 3],
            action: 2,
            winner: 1,
            q_values: [0.0; 4],
            temperature: 0.5,
            quantization_error: 0.25,
            map_len: 9,
            closed: Flag::YES,
            closed_reward: -0.5,
            closed_collided: Flag::YES,
        };
        let d = a.decision();
        assert_eq!(
            (d.step, d.body, d.action, d.map_len),
            (5, 2, somnav_interfaces::Action::Forward, 9)
        );
        assert_eq!(
            d.closed,
            Some(somnav_metrics::Closed {
                reward: -0.5,
                collided: true
            })
        );
        assert_eq!(
            ActionMsg {
                closed: Flag::NO,
                ..a
            }
            .decision()
            .closed,
            None
        );
    }

    #[test]
    fn garbage_in_an_action_is_named() {
        let good = ActionMsg {
            step: 5,
            stamp_ns: 0,
            body: BodyKind::SIM,
            robot: 0,
            pose: [0.0; 3],
            action: 3,
            winner: 1,
            q_values: [0.0, -1.0, 0.5, 0.0],
            temperature: 0.5,
            quantization_error: 0.25,
            map_len: 9,
            closed: Flag::YES,
            closed_reward: -0.9,
            closed_collided: Flag::NO,
        };
        assert_eq!(good.fault(), None);
        let fault = |a: ActionMsg| a.fault().unwrap();
        assert_eq!(
            fault(ActionMsg { action: 4, ..good }),
            "action 4 is none of the 4 moves (0-3)"
        );
        assert!(
            fault(ActionMsg {
                body: BodyKind(0),
                ..good
            })
            .contains("body 0 is none of")
        );
        assert_eq!(
            fault(ActionMsg {
                closed: Flag(2),
                ..good
            }),
            "closed = 2 is neither 0 nor 1"
        );
        assert_eq!(
            fault(ActionMsg {
                closed_reward: f32::NAN,
                ..good
            }),
            "closed_reward is NaN, not a finite number"
        );
        let mut q = good;
        q.q_values[2] = f32::INFINITY;
        assert_eq!(fault(q), "q_values is inf, not a finite number");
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
        let e = Event::new(7, Level::WARN, "q-learner", "checkpoint at step 500");
        assert_eq!(
            (e.step, e.process(), e.text(), e.level_name()),
            (7, "q-learner", "checkpoint at step 500", "WARN")
        );
        // 239 ASCII bytes then a 2-byte 'é': the 'é' does not fit and goes whole.
        let long = format!("{}é", "a".repeat(EVENT_TEXT - 1));
        assert_eq!(
            Event::new(0, Level::INFO, "x", &long).text().len(),
            EVENT_TEXT - 1
        );
        let mut raw = Event::new(0, Level::ERROR, "x", "ok");
        raw.text[2] = 0xC3; // half a character written by someone else
        assert_eq!((raw.text(), raw.level_name()), ("ok", "ERROR"));
    }

    #[test]
    fn percept_activations_are_bounded_by_n_active() {
        let frame = SensorFrame {
            step: 1,
            stamp_ns: 0,
            body: BodyKind::SIM,
            robot: 0,
            collided: Flag::YES,
            sensors: 3,
            ranges: padded([1.0; 3]),
            raw: [0; 8],
            pose: [0.0; 3],
        };
        let mut p = Percept::new(&frame, 3, 0.1, 10);
        assert_eq!(
            (p.step, p.body, p.collided, p.n_active),
            (1, BodyKind::SIM, Flag::YES, 0)
        );
        p.push_activation(3, 1.0);
        p.push_activation(4, 0.5);
        assert_eq!(
            p.activations(),
            &[
                Activation { neuron: 3, y: 1.0 },
                Activation { neuron: 4, y: 0.5 }
            ]
        );
        p.n_changes = 2;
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
        p.changes[1].kind = MapChangeKind(99);
        p.n_changes = u32::MAX;
        assert_eq!(p.changes().count(), 1);
    }
}
