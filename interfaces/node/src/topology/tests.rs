//! The table and the join with declarations, on a graph of declarations made here (the
//! launcher's `declared` tests hold the real processes' graph).

use super::*;
use crate::payload::BodyKind;

const BODY: Declaration = Declaration {
    role: Role::BODY,
    body: Some(BodyKind::SIM),
    keys: Vec::new,
    live: &[],
    reads: || vec![WheelCommand::TOPIC, LiveChange::TOPIC],
    writes: || vec![SensorFrame::TOPIC, LiveChange::TOPIC],
    place: Place::Loop,
};
const MAP: Declaration = Declaration {
    role: Role::SENSORY_MAP,
    body: None,
    reads: || vec![SensorFrame::TOPIC],
    writes: || vec![Percept::TOPIC, MapSnapshot::TOPIC],
    ..BODY
};
const Q: Declaration = Declaration {
    role: Role::Q_LEARNER,
    body: None,
    reads: || vec![Percept::TOPIC],
    writes: || vec![ActionMsg::TOPIC],
    ..BODY
};
const MOTOR: Declaration = Declaration {
    role: Role::MOTOR,
    body: None,
    reads: || vec![ActionMsg::TOPIC],
    writes: || vec![WheelCommand::TOPIC],
    ..BODY
};
const WATCH: Declaration = Declaration {
    role: Role::LOGGER,
    body: None,
    reads: || vec![SensorFrame::TOPIC, ActionMsg::TOPIC],
    writes: Vec::new,
    place: Place::Observer(Watch {
        rank: 1,
        on: &["rrd"],
        beside: None,
        nice: 10,
    }),
    ..BODY
};
const TAPE: Declaration = Declaration {
    role: Role::RECORDER,
    body: None,
    reads: pubsub,
    writes: Vec::new,
    place: Place::Observer(Watch {
        rank: 0,
        on: &["raw_dir"],
        beside: Some(Role::LOGGER),
        nice: 0,
    }),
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
        [Role::BODY, Role::SENSORY_MAP, Role::Q_LEARNER, Role::MOTOR]
    );
    assert_eq!(
        g.start_order(&[Role::LOGGER]),
        [
            Role::LOGGER,
            Role::MOTOR,
            Role::Q_LEARNER,
            Role::SENSORY_MAP,
            Role::BODY
        ]
    );
    assert_eq!(g.start_order(&[])[0], Role::MOTOR);
    assert_eq!(
        g.start_order(&[Role::LOGGER, Role::RECORDER])[..3],
        [Role::RECORDER, Role::LOGGER, Role::MOTOR]
    );
    assert_eq!(g.observers(), [Role::RECORDER, Role::LOGGER]);
    assert!(g.observes(Role::LOGGER) && !g.observes(Role::MOTOR));
    assert_eq!(g.place(Role::LAUNCHER), None);
    assert_eq!(
        g.input(Role::MOTOR).map(|l| l.topic),
        Some(ActionMsg::TOPIC)
    );
    assert_eq!(g.input(Role::LOGGER), None, "an observer has no input");
}

#[test]
fn reader_counts_join_the_declared_readers_and_the_tools_that_run() {
    let g = graph();
    let with_logger = [
        Role::LAUNCHER,
        Role::LOGGER,
        Role::MOTOR,
        Role::Q_LEARNER,
        Role::SENSORY_MAP,
        Role::BODY,
    ];
    let bare: Vec<Role> = with_logger
        .iter()
        .copied()
        .filter(|r| *r != Role::LOGGER)
        .collect();
    // The body's frames: the sensory map, and the logger when it runs.
    assert_eq!(g.readers(Role::BODY, &with_logger), 2);
    assert_eq!(g.readers(Role::BODY, &bare), 1);
    // The actions: the motor, the launcher (the table's), the logger.
    assert_eq!(g.readers(Role::Q_LEARNER, &with_logger), 3);
    assert_eq!(g.readers(Role::Q_LEARNER, &bare), 2);
    assert_eq!(g.readers(Role::MOTOR, &with_logger), 1);
    assert_eq!(g.readers(Role::LOGGER, &with_logger), 0);
    let recorded: Vec<Role> = with_logger
        .iter()
        .copied()
        .chain([Role::RECORDER])
        .collect();
    assert_eq!(g.readers(Role::BODY, &recorded), 3);
    assert_eq!(g.readers(Role::SENSORY_MAP, &recorded), 2);
    // A topic keeps the table's tools and gains its declared sides, each once.
    let change = g.link(LiveChange::TOPIC).unwrap();
    assert_eq!(
        change.writers,
        [Role::BODY, Role::LAUNCHER, Role::CLIENT, Role::NODE]
    );
    assert!(change.readers.contains(&Role::RECORDER));
}

#[test]
fn the_table_lets_tools_open_their_topics_and_everyone_write_the_event_log() {
    assert!(tool_may(Role::LAUNCHER, ActionMsg::TOPIC, true));
    assert!(tool_may(Role::CLIENT, SwapRequest::TOPIC, false));
    assert!(!tool_may(Role::CLIENT, SensorFrame::TOPIC, false));
    assert!(
        !tool_may(Role::BODY, SensorFrame::TOPIC, false),
        "declared, not tabled"
    );
    let some = [Role::BODY, Role::LOGGER, Role::new("planner")];
    for r in some.into_iter().chain(Role::TOOLS) {
        assert!(tool_may(r, Event::TOPIC, false), "{r:?}");
        assert!(tool_may(r, ProcStats::TOPIC, false), "{r:?}");
    }
    // A topic outside the graph is not the table's business.
    assert!(tool_may(Role::CLIENT, "bench_ping", true));
    for t in TOPICS {
        assert!(
            !t.readers.is_empty(),
            "{}: some tool reads every topic",
            t.topic
        );
    }
    assert_eq!(pubsub().len(), TOPICS.len() - 1, "all but the swap request");
}

#[test]
fn a_crate_with_a_role_of_its_own_joins_the_graph_by_its_declaration_alone() {
    // A profiler that watches the percepts: nothing in the table names it.
    const PROFILER: Declaration = Declaration {
        role: Role::new("profiler"),
        body: None,
        reads: || vec![Percept::TOPIC],
        writes: Vec::new,
        place: Place::Observer(Watch {
            rank: 2,
            on: &["profile"],
            beside: None,
            nice: 5,
        }),
        ..BODY
    };
    let g = Topology::of(&[&BODY, &MAP, &Q, &MOTOR, &WATCH, &TAPE, &PROFILER]);
    let profiler = Role::new("profiler");
    assert!(profiler.is_process() && g.observes(profiler));
    assert_eq!(g.observers(), [Role::RECORDER, Role::LOGGER, profiler]);
    assert_eq!(g.start_order(&[profiler])[0], profiler);
    assert_eq!(g.watch(profiler).map(|w| w.nice), Some(5));
    // It is counted where it reads, and writes the event log like every role.
    let percepts = g.link(Percept::TOPIC).unwrap();
    assert!(percepts.readers.contains(&profiler));
    assert_eq!(
        g.readers(Role::SENSORY_MAP, &[Role::Q_LEARNER, profiler]),
        2
    );
    assert!(g.link(Event::TOPIC).unwrap().writers.contains(&profiler));
    assert_eq!(
        g.roles()[..7],
        [
            Role::BODY,
            Role::SENSORY_MAP,
            Role::Q_LEARNER,
            Role::MOTOR,
            Role::LOGGER,
            Role::RECORDER,
            profiler
        ]
    );
    assert_eq!(g.roles()[7..], Role::TOOLS);
}
