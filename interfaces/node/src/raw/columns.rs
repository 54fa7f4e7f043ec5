//! Each payload as a row of plain columns (`somnav raw export --csv`), and the one place that
//! maps a topic name to its payload type ([`for_topic`]), so every tool that reads a raw
//! recording handles every topic the same way.

use crate::payload::{
    ActionMsg, Event, GraphStatus, LearningCurves, LinkStatus, LiveChange, LoggerStats,
    MapSnapshot, Payload, Percept, ProcStats, SensorFrame, SwapAnswer, SwapOrder, Teleop,
    WheelCommand, text_of,
};

/// A payload as named columns of numbers and text.
pub trait Columns: Payload {
    /// The column names.
    fn header() -> Vec<&'static str>;
    /// The values, as many as [`Columns::header`] names.
    fn row(&self) -> Vec<String>;
}

/// Something to do with the payload type of a topic (a generic closure, which Rust lacks).
pub trait ForTopic {
    /// What it gives back.
    type Out;
    /// Does it with `T`.
    fn run<T: Columns>(self) -> Self::Out;
}

/// Runs `f` with the payload type of `topic`; `None` for a topic that is none of the graph's
/// publish-subscribe topics (a test checks every one of the table's is here).
pub fn for_topic<F: ForTopic>(topic: &str, f: F) -> Option<F::Out> {
    Some(match topic {
        SensorFrame::TOPIC => f.run::<SensorFrame>(),
        Percept::TOPIC => f.run::<Percept>(),
        ActionMsg::TOPIC => f.run::<ActionMsg>(),
        WheelCommand::TOPIC => f.run::<WheelCommand>(),
        MapSnapshot::TOPIC => f.run::<MapSnapshot>(),
        Event::TOPIC => f.run::<Event>(),
        SwapOrder::TOPIC => f.run::<SwapOrder>(),
        SwapAnswer::TOPIC => f.run::<SwapAnswer>(),
        LoggerStats::TOPIC => f.run::<LoggerStats>(),
        LinkStatus::TOPIC => f.run::<LinkStatus>(),
        GraphStatus::TOPIC => f.run::<GraphStatus>(),
        Teleop::TOPIC => f.run::<Teleop>(),
        LiveChange::TOPIC => f.run::<LiveChange>(),
        ProcStats::TOPIC => f.run::<ProcStats>(),
        LearningCurves::TOPIC => f.run::<LearningCurves>(),
        _ => return None,
    })
}

fn s(v: impl ToString) -> String {
    v.to_string()
}

/// Pairs as `a:b` separated by spaces (a percept's activations, a map's edges): one column
/// that a reader splits, rather than hundreds mostly empty.
fn pairs<A: ToString, B: ToString>(it: impl Iterator<Item = (A, B)>) -> String {
    it.map(|(a, b)| format!("{}:{}", a.to_string(), b.to_string()))
        .collect::<Vec<_>>()
        .join(" ")
}

impl Columns for SensorFrame {
    fn header() -> Vec<&'static str> {
        let mut h = vec!["step", "stamp_ns", "body", "collided", "sensors"];
        h.extend([
            "range_0", "range_1", "range_2", "range_3", "range_4", "range_5", "range_6", "range_7",
        ]);
        h.extend([
            "raw_0", "raw_1", "raw_2", "raw_3", "raw_4", "raw_5", "raw_6", "raw_7",
        ]);
        h.extend(["x_cm", "y_cm", "heading_rad"]);
        h
    }
    fn row(&self) -> Vec<String> {
        let mut r = vec![
            s(self.step),
            s(self.stamp_ns),
            s(self.body.0),
            s(self.collided.0),
            s(self.sensors),
        ];
        r.extend(self.ranges.iter().map(s));
        r.extend(self.raw.iter().map(s));
        r.extend(self.pose.iter().map(s));
        r
    }
}

impl Columns for Percept {
    fn header() -> Vec<&'static str> {
        vec![
            "step",
            "stamp_ns",
            "body",
            "collided",
            "winner",
            "quantization_error",
            "map_len",
            "n_active",
            "n_changes",
            "activations",
            "changes",
        ]
    }
    fn row(&self) -> Vec<String> {
        let changes = self.changes[..(self.n_changes as usize).min(self.changes.len())]
            .iter()
            .map(|c| format!("{}:{}:{}:{}", c.kind.0, c.id, c.parents[0], c.parents[1]))
            .collect::<Vec<_>>()
            .join(" ");
        vec![
            s(self.step),
            s(self.stamp_ns),
            s(self.body.0),
            s(self.collided.0),
            s(self.winner),
            s(self.quantization_error),
            s(self.map_len),
            s(self.n_active),
            s(self.n_changes),
            pairs(self.activations().iter().map(|a| (a.neuron, a.y))),
            changes,
        ]
    }
}

impl Columns for ActionMsg {
    fn header() -> Vec<&'static str> {
        vec![
            "step",
            "stamp_ns",
            "body",
            "action",
            "winner",
            "q_0",
            "q_1",
            "q_2",
            "q_3",
            "temperature",
            "quantization_error",
            "map_len",
            "closed",
            "closed_reward",
            "closed_collided",
        ]
    }
    fn row(&self) -> Vec<String> {
        let mut r = vec![
            s(self.step),
            s(self.stamp_ns),
            s(self.body.0),
            s(self.action),
            s(self.winner),
        ];
        r.extend(self.q_values.iter().map(s));
        r.extend([
            s(self.temperature),
            s(self.quantization_error),
            s(self.map_len),
            s(self.closed.0),
            s(self.closed_reward),
            s(self.closed_collided.0),
        ]);
        r
    }
}

impl Columns for WheelCommand {
    fn header() -> Vec<&'static str> {
        vec![
            "step",
            "stamp_ns",
            "body",
            "action",
            "stop",
            "left",
            "right",
            "duration_ms",
        ]
    }
    fn row(&self) -> Vec<String> {
        vec![
            s(self.step),
            s(self.stamp_ns),
            s(self.body.0),
            s(self.action),
            s(self.stop.0),
            s(self.left),
            s(self.right),
            s(self.duration_ms),
        ]
    }
}

impl Columns for MapSnapshot {
    fn header() -> Vec<&'static str> {
        vec![
            "step",
            "learning_steps",
            "kind",
            "n_neurons",
            "n_edges",
            "dim",
            "refs",
            "edges",
        ]
    }
    fn row(&self) -> Vec<String> {
        let refs = self
            .neurons()
            .map(|w| w.iter().map(s).collect::<Vec<_>>().join(":"))
            .collect::<Vec<_>>()
            .join(" ");
        let e = (self.n_edges as usize).min(self.edges.len());
        vec![
            s(self.step),
            s(self.learning_steps),
            s(self.kind.0),
            s(self.n_neurons),
            s(self.n_edges),
            s(self.dim),
            refs,
            pairs(self.edges[..e].iter().map(|p| (p[0], p[1]))),
        ]
    }
}

impl Columns for Event {
    fn header() -> Vec<&'static str> {
        vec!["step", "level", "process", "host", "pid", "number", "text"]
    }
    fn row(&self) -> Vec<String> {
        vec![
            s(self.step),
            s(self.level_name()),
            s(self.process()),
            s(self.host()),
            s(self.pid),
            s(self.number),
            s(self.text()),
        ]
    }
}

impl Columns for SwapOrder {
    fn header() -> Vec<&'static str> {
        vec!["id", "from_host", "body", "from_pid"]
    }
    fn row(&self) -> Vec<String> {
        vec![
            s(self.id),
            s(text_of(&self.from_host)),
            s(self.request.body.0),
            s(self.request.from_pid),
        ]
    }
}

impl Columns for LiveChange {
    fn header() -> Vec<&'static str> {
        vec![
            "id", "kind", "at", "step", "from", "done", "from_pid", "to_pid", "count", "host",
            "who", "key", "value", "text",
        ]
    }
    fn row(&self) -> Vec<String> {
        vec![
            s(self.id),
            s(self.kind.name()),
            s(self.at),
            s(self.step),
            s(self.from),
            s(self.done.0),
            s(self.from_pid),
            s(self.to_pid),
            s(self.count),
            s(self.host()),
            s(self.who()),
            s(self.key()),
            s(self.value()),
            s(self.text()),
        ]
    }
}

impl Columns for SwapAnswer {
    fn header() -> Vec<&'static str> {
        vec!["id", "step", "done", "text"]
    }
    fn row(&self) -> Vec<String> {
        vec![
            s(self.id),
            s(self.reply.step),
            s(self.reply.done.0),
            s(self.reply.text()),
        ]
    }
}

impl Columns for Teleop {
    fn header() -> Vec<&'static str> {
        vec!["number", "stamp_ns", "action", "hold_ms", "from_pid"]
    }
    fn row(&self) -> Vec<String> {
        vec![
            s(self.number),
            s(self.stamp_ns),
            s(self.action),
            s(self.hold_ms),
            s(self.from_pid),
        ]
    }
}

impl Columns for LoggerStats {
    fn header() -> Vec<&'static str> {
        vec!["steps", "gaps", "last_step", "decisions_missed"]
    }
    fn row(&self) -> Vec<String> {
        vec![
            s(self.steps),
            s(self.gaps),
            s(self.last_step),
            s(self.decisions_missed),
        ]
    }
}

impl Columns for LinkStatus {
    fn header() -> Vec<&'static str> {
        vec![
            "host",
            "peer",
            "up",
            "downs",
            "rtt_us",
            "rtt_median_us",
            "probes",
            "since_ms",
            "rtt_p99_us",
        ]
    }
    fn row(&self) -> Vec<String> {
        vec![
            s(self.host()),
            s(self.peer()),
            s(self.up.0),
            s(self.downs),
            s(self.rtt_us),
            s(self.rtt_median_us),
            s(self.probes),
            s(self.since_ms),
            s(self.rtt_p99_us),
        ]
    }
}

impl Columns for GraphStatus {
    fn header() -> Vec<&'static str> {
        vec![
            "launcher_pid",
            "host",
            "step",
            "uptime_s",
            "steps_per_s",
            "collisions_100",
            "reward_100",
            "gaps",
            "logger_steps",
            "logger_gaps",
            "map_size",
            "temperature",
            "forward_100",
            "procs",
            "robots",
        ]
    }
    fn row(&self) -> Vec<String> {
        let n = (self.n_procs as usize).min(self.procs.len());
        let procs = self.procs[..n]
            .iter()
            .map(|p| {
                format!(
                    "{}:{}:{}:{}:{}:{}",
                    p.name(),
                    p.pid,
                    p.restarts,
                    p.alive.0,
                    p.state,
                    p.restart_in_ms
                )
            })
            .collect::<Vec<_>>()
            .join(" ");
        let robots = self
            .robots()
            .iter()
            .map(|r| {
                format!(
                    "{}:{}:{}:{}:{}:{}:{}",
                    r.name(),
                    r.step,
                    r.missing,
                    r.collisions_100,
                    r.reward_100,
                    r.forward_100,
                    r.body.0
                )
            })
            .collect::<Vec<_>>()
            .join(" ");
        vec![
            s(self.launcher_pid),
            s(self.host()),
            s(self.step),
            s(self.uptime_s),
            s(self.steps_per_s),
            s(self.collisions_100),
            s(self.reward_100),
            s(self.gaps),
            s(self.logger_steps),
            s(self.logger_gaps),
            s(self.map_size),
            s(self.temperature),
            s(self.forward_100),
            procs,
            robots,
        ]
    }
}

impl Columns for LearningCurves {
    fn header() -> Vec<&'static str> {
        vec![
            "host",
            "every",
            "n",
            "collisions_100",
            "reward_100",
            "map_size",
            "temperature",
            "forward_100",
        ]
    }
    /// Each curve as its points separated by spaces.
    fn row(&self) -> Vec<String> {
        let mut r = vec![s(self.host()), s(self.every), s(self.n)];
        r.extend(self.curves().iter().map(|c| {
            c.iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(" ")
        }));
        r
    }
}

impl Columns for ProcStats {
    fn header() -> Vec<&'static str> {
        vec![
            "number",
            "host",
            "name",
            "pid",
            "step",
            "uptime_ms",
            "cpu_ns",
            "cpu_pct",
            "rss_kib",
            "wait",
            "hops",
            "hops_1s",
            "hop_p50_us",
            "hop_p99_us",
            "run_p50_us",
            "run_p99_us",
            "period_p50_us",
            "period_p99_us",
            "ports",
        ]
    }
    /// Each port as `topic:in|out:count:missed:deepest:buffer:readers`.
    fn row(&self) -> Vec<String> {
        let ports = self
            .ports()
            .iter()
            .map(|p| {
                let way = if p.writes.is_yes() { "out" } else { "in" };
                format!(
                    "{}:{way}:{}:{}:{}:{}:{}",
                    p.topic(),
                    p.count,
                    p.missed,
                    p.deepest,
                    p.buffer,
                    p.readers
                )
            })
            .collect::<Vec<_>>()
            .join(" ");
        vec![
            s(self.number),
            s(self.host()),
            s(self.name()),
            s(self.pid),
            s(self.step),
            s(self.uptime_ms),
            s(self.cpu_ns),
            s(self.cpu_pct),
            s(self.rss_kib),
            s(self.wait()),
            s(self.hops),
            s(self.hops_1s),
            s(self.hop_p50_us),
            s(self.hop_p99_us),
            s(self.run_p50_us),
            s(self.run_p99_us),
            s(self.period_p50_us),
            s(self.period_p99_us),
            ports,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::payload::padded;
    use crate::topology::pubsub;

    struct Widths;
    impl ForTopic for Widths {
        type Out = (usize, usize);
        fn run<T: Columns>(self) -> (usize, usize) {
            // SAFETY: every payload is plain numbers; all zeros is a value of each.
            let zero: T = unsafe { std::mem::zeroed() };
            (T::header().len(), zero.row().len())
        }
    }

    #[test]
    fn every_topic_of_the_table_has_its_type_and_rows_as_wide_as_the_header() {
        for topic in pubsub() {
            let (h, r) = for_topic(topic, Widths).unwrap_or_else(|| panic!("{topic}"));
            assert_eq!(h, r, "{topic}");
        }
        assert!(for_topic("swap", Widths).is_none(), "request-response");
    }

    #[test]
    fn a_frame_and_a_percept_as_columns_by_hand() {
        let f = SensorFrame {
            step: 3,
            stamp_ns: 9,
            body: crate::payload::BodyKind::SIM,
            robot: 0,
            collided: crate::payload::Flag::YES,
            sensors: 3,
            ranges: padded([0.5, 1.0, 0.25]),
            raw: [1, 2, 3, 4, 5, 6, 7, 8],
            pose: [10.0, 20.5, -1.5],
        };
        assert_eq!(
            f.row().join(","),
            "3,9,1,1,3,0.5,1,0.25,0,0,0,0,0,1,2,3,4,5,6,7,8,10,20.5,-1.5"
        );
        let mut p = Percept::new(&f, 4, 0.125, 12);
        p.stamp_ns = 11;
        p.push_activation(4, 1.0);
        p.push_activation(7, 0.5);
        p.changes[0] = somnav_interfaces::MapChange::Removed { id: 2 }.into();
        p.n_changes = 1;
        assert_eq!(
            p.row().join(","),
            "3,11,1,1,4,0.125,12,2,1,4:1 7:0.5,2:2:0:0"
        );
    }
}
