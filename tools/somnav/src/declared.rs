//! Every process the launcher starts, as its crate declares it ([`Declaration`]): one line
//! each. What each node of the plan is given and which process a live change goes to are
//! built from these, not from lists written again here.

use somnav_node::Role;
use somnav_node::declare::{Declaration, LiveTable};
use somnav_node::observers;
use somnav_node::payload::BodyKind;
use somnav_node::topology::Topology;
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// The processes, each declared in its own crate (the logger's and the recorder's in
/// `somnav_node::observers`: the launcher compiles neither the Rerun SDK nor the recorder's taps).
pub const PROCESSES: &[&Declaration] = &[
    &somnav_sim::task::DECLARATION,
    &somnav_khepera::task::DECLARATION,
    &somnav_replay::DECLARATION,
    &somnav_sensory_map::task::DECLARATION,
    &somnav_q_learner::task::DECLARATION,
    &somnav_motor::task::DECLARATION,
    &observers::LOGGER,
    &observers::RECORDER,
];

/// The graph the declared processes and the topology table's tools make
/// ([`Topology::of`]): the topics each role reads and writes, the loop's flow, the start and
/// stop order.
pub fn topology() -> &'static Topology {
    static GRAPH: OnceLock<Topology> = OnceLock::new();
    GRAPH.get_or_init(|| Topology::of(PROCESSES))
}

/// The declaration of the process that plays `role` (a body: of kind `body`), if one of
/// ours does.
pub fn of(role: Role, body: BodyKind) -> Option<&'static Declaration> {
    PROCESSES.iter().copied().find(|d| d.plays(role, body))
}

/// The config's top-level keys the process of `role` reads (none for a role no process of
/// ours plays).
pub fn keys(role: Role, body: BodyKind) -> Vec<&'static str> {
    of(role, body).map(|d| (d.keys)()).unwrap_or_default()
}

/// The live tables the processes declare, each once (a table two processes own, such as
/// `learning`, has one set of rules), in the order of [`PROCESSES`].
pub fn live_tables() -> Vec<LiveTable> {
    let mut tables: Vec<LiveTable> = Vec::new();
    for t in PROCESSES.iter().flat_map(|d| d.live) {
        if !tables.iter().any(|x| x.name == t.name) {
            tables.push(*t);
        }
    }
    tables
}

/// Each live table (or top-level key) and the roles that own it, in the order of
/// [`PROCESSES`] (the bodies are one role: whichever runs owns the body's keys).
pub fn live_owners() -> BTreeMap<&'static str, Vec<Role>> {
    let mut owners: BTreeMap<&'static str, Vec<Role>> = BTreeMap::new();
    for d in PROCESSES {
        for table in d.live {
            let roles = owners.entry(table.name).or_default();
            if !roles.contains(&d.role) {
                roles.push(d.role);
            }
        }
    }
    owners
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_process_reads_the_tables_its_keys_type_names() {
        let sorted = |role, body| {
            let mut k = keys(role, body);
            k.sort_unstable();
            k
        };
        assert_eq!(
            sorted(Role::BODY, BodyKind::SIM),
            [
                "change",
                "fleet",
                "mode",
                "pauses",
                "rate_hz",
                "robot",
                "seat",
                "seed",
                "world",
                "world_texts"
            ]
        );
        assert_eq!(
            sorted(Role::BODY, BodyKind::REPLAY),
            ["raw_index", "replay", "seed"]
        );
        assert_eq!(
            sorted(Role::MOTOR, BodyKind::SIM),
            ["change", "motor", "seat"]
        );
        assert_eq!(
            sorted(Role::LOGGER, BodyKind::KHEPERA),
            [
                "fleet",
                "learning",
                "logger",
                "motor",
                "rrd",
                "viewer",
                "world",
                "world_texts"
            ]
        );
        assert_eq!(
            sorted(Role::RECORDER, BodyKind::SIM),
            ["config_text", "raw_dir", "seed"]
        );
        assert!(keys(Role::NODE, BodyKind::SIM).is_empty());
    }

    #[test]
    fn the_declared_graph_flows_body_map_q_motor_with_the_observers_around_it() {
        let g = topology();
        assert_eq!(
            g.flow(),
            [Role::BODY, Role::SENSORY_MAP, Role::Q_LEARNER, Role::MOTOR]
        );
        assert_eq!(
            g.start_order(&g.observers()),
            [
                Role::RECORDER,
                Role::LOGGER,
                Role::MOTOR,
                Role::Q_LEARNER,
                Role::SENSORY_MAP,
                Role::BODY
            ]
        );
        // The by-hand reader counts: frames to the map (+ logger, + recorder), actions to
        // the motor and the launcher (+ logger, + recorder).
        let all = [
            Role::LAUNCHER,
            Role::RECORDER,
            Role::LOGGER,
            Role::MOTOR,
            Role::Q_LEARNER,
            Role::SENSORY_MAP,
            Role::BODY,
        ];
        assert_eq!(g.readers(Role::BODY, &all), 3);
        assert_eq!(g.readers(Role::BODY, &all[3..]), 1);
        assert_eq!(g.readers(Role::Q_LEARNER, &all), 4);
        assert_eq!(
            g.readers(Role::Q_LEARNER, &[Role::LAUNCHER, Role::MOTOR]),
            2
        );
        assert_eq!(g.readers(Role::SENSORY_MAP, &all), 2);
        assert_eq!(g.readers(Role::MOTOR, &all), 2);
        assert_eq!(g.readers(Role::LOGGER, &all), 0);
    }

    #[test]
    fn every_declared_topic_is_the_graphs_and_each_step_topic_has_one_writer() {
        use somnav_node::topology::{Pattern, TOPICS, topic};
        for d in PROCESSES {
            for t in (d.reads)().into_iter().chain((d.writes)()) {
                assert!(topic(t).is_some(), "{:?} declares '{t}', no topic", d.role);
            }
        }
        let g = topology();
        for t in TOPICS.iter().filter(|t| t.per_step) {
            let l = g.link(t.topic).unwrap();
            assert_eq!(l.writers.len(), 1, "{}: {:?}", t.topic, l.writers);
            assert!(l.readers.len() >= 2, "{}", t.topic);
        }
        // Each hop of the loop writes one per-step topic; an observer none.
        for d in PROCESSES {
            let wrote = g.output(d.role).is_some();
            assert_eq!(wrote, !g.observes(d.role), "{:?}", d.role);
        }
        // The recorder reads every published topic, and only those.
        for l in &g.links {
            assert_eq!(
                l.readers.contains(&Role::RECORDER),
                l.pattern == Pattern::PubSub,
                "{}",
                l.topic
            );
        }
    }

    #[test]
    fn the_live_tables_go_to_the_processes_that_declare_them() {
        let owners = live_owners();
        let of = |t: &str| owners.get(t).cloned().unwrap_or_default();
        assert_eq!(of("learning"), [Role::SENSORY_MAP, Role::Q_LEARNER]);
        assert_eq!(of("q_learner"), [Role::Q_LEARNER]);
        assert_eq!(of("sensory_map"), [Role::SENSORY_MAP]);
        assert_eq!(of("motor"), [Role::MOTOR]);
        assert_eq!(of("rate_hz"), [Role::BODY]);
        assert_eq!(of("world"), [Role::BODY]);
        assert_eq!(owners.len(), 6, "{owners:?}");
    }
}
