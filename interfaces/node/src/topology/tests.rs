//! The table and the join with declarations, on a graph of declarations made here (the
//! launcher's `declared` tests hold the real processes' graph).

use super::*;
use crate::payload::BodyKind;

const BODY: Declaration = Declaration {
    role: Role::Body,
    body: Some(BodyKind::SIM),
    keys: Vec::new,
    live: &[],
    reads: || vec![WheelCommand::TOPIC, LiveChange::TOPIC],
    writes: || vec![SensorFrame::TOPIC, LiveChange::TOPIC],
    place: Place::Loop,
};
const MAP: Declaration = Declaration {
    role: Role::SensoryMap,
    body: None,
    reads: || vec![SensorFrame::TOPIC],
    writes: || vec![Percept::TOPIC, MapSnapshot::TOPIC],
    ..BODY
};
const Q: Declaration = Declaration {
    role: Role::QLearner,
    body: None,
    reads: || vec![Percept::TOPIC],
    writes: || vec![ActionMsg::TOPIC],
    ..BODY
};
const MOTOR: Declaration = Declaration {
    role: Role::Motor,
    body: None,
    reads: || vec![ActionMsg::TOPIC],
    writes: || vec![WheelCommand::TOPIC],
    ..BODY
};
const WATCH: Declaration = Declaration {
    role: Role::Logger,
    body: None,
    reads: || vec![SensorFrame::TOPIC, ActionMsg::TOPIC],
    writes: Vec::new,
    place: Place::Observer(1),
    ..BODY
};
const TAPE: Declaration = Declaration {
    role: Role::Recorder,
    body: None,
    reads: pubsub,
    writes: Vec::new,
    place: Place::Observer(0),
    ..BODY
};

fn graph() -> Topology {
    // Out of order on purpose: the flow comes from the topics, not the list.
    Topology::of(&[&MOTOR, &WATCH, &BODY, &Q, &TAPE, &MAP])
}

#[test]
fn the_ring_flows_from_the_declared_topics_and_observers_start_by_rank() {
    let g = graph();
    assert_eq!(
        g.flow(),
        [Role::Body, Role::SensoryMap, Role::QLearner, Role::Motor]
    );
    assert_eq!(
        g.start_order(&[Role::Logger]),
        [
            Role::Logger,
            Role::Motor,
            Role::QLearner,
            Role::SensoryMap,
            Role::Body
        ]
    );
    assert_eq!(g.start_order(&[])[0], Role::Motor);
    assert_eq!(
        g.start_order(&[Role::Logger, Role::Recorder])[..3],
        [Role::Recorder, Role::Logger, Role::Motor]
    );
    assert_eq!(g.observers(), [Role::Recorder, Role::Logger]);
    assert!(g.observes(Role::Logger) && !g.observes(Role::Motor));
    assert_eq!(g.place(Role::Launcher), None);
    assert_eq!(
        g.input(Role::Motor).map(|l| l.topic),
        Some(ActionMsg::TOPIC)
    );
    assert_eq!(g.input(Role::Logger), None, "an observer has no input");
}

#[test]
fn reader_counts_join_the_declared_readers_and_the_tools_that_run() {
    let g = graph();
    let with_logger = [
        Role::Launcher,
        Role::Logger,
        Role::Motor,
        Role::QLearner,
        Role::SensoryMap,
        Role::Body,
    ];
    let bare: Vec<Role> = with_logger
        .iter()
        .copied()
        .filter(|r| *r != Role::Logger)
        .collect();
    // The body's frames: the sensory map, and the logger when it runs.
    assert_eq!(g.readers(Role::Body, &with_logger), 2);
    assert_eq!(g.readers(Role::Body, &bare), 1);
    // The actions: the motor, the launcher (the table's), the logger.
    assert_eq!(g.readers(Role::QLearner, &with_logger), 3);
    assert_eq!(g.readers(Role::QLearner, &bare), 2);
    assert_eq!(g.readers(Role::Motor, &with_logger), 1);
    assert_eq!(g.readers(Role::Logger, &with_logger), 0);
    let recorded: Vec<Role> = with_logger
        .iter()
        .copied()
        .chain([Role::Recorder])
        .collect();
    assert_eq!(g.readers(Role::Body, &recorded), 3);
    assert_eq!(g.readers(Role::SensoryMap, &recorded), 2);
    // A topic keeps the table's tools and gains its declared sides, each once.
    let change = g.link(LiveChange::TOPIC).unwrap();
    assert_eq!(
        change.writers,
        [Role::Body, Role::Launcher, Role::Client, Role::Node]
    );
    assert!(change.readers.contains(&Role::Recorder));
}

#[test]
fn the_table_lets_tools_open_their_topics_and_everyone_write_the_event_log() {
    assert!(tool_may(Role::Launcher, ActionMsg::TOPIC, true));
    assert!(tool_may(Role::Client, SwapRequest::TOPIC, false));
    assert!(!tool_may(Role::Client, SensorFrame::TOPIC, false));
    assert!(
        !tool_may(Role::Body, SensorFrame::TOPIC, false),
        "declared, not tabled"
    );
    assert!(Role::ALL.iter().all(|r| tool_may(*r, Event::TOPIC, false)));
    assert!(
        Role::ALL
            .iter()
            .all(|r| tool_may(*r, ProcStats::TOPIC, false))
    );
    // A topic outside the graph is not the table's business.
    assert!(tool_may(Role::Client, "bench_ping", true));
    for t in TOPICS {
        assert!(
            !t.readers.is_empty(),
            "{}: some tool reads every topic",
            t.topic
        );
    }
    assert_eq!(pubsub().len(), TOPICS.len() - 1, "all but the swap request");
}
