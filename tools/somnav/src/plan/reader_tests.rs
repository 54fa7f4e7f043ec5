//! The readers each node of a plan waits for, and what a program of the user's is told.

use super::*;
use crate::graph_config::External;
use crate::hosts::HostPart;
use somnav_node::payload::BodyKind;
use somnav_node::wait::Affinity;
use std::collections::BTreeMap;
use std::path::Path;

fn args(logger: bool) -> LaunchArgs {
    LaunchArgs {
        config: "config/sim.toml".into(),
        graph: "g".into(),
        seed: 3,
        state_dir: "runs/g/state".into(),
        record: logger.then(|| "runs/g/run.rrd".into()),
        viewer: None,
        raw: None,
        last_step: None,
        pause: Vec::new(),
        part: None,
        externals: BTreeMap::new(),
        affinity: Affinity::Any,
        progress: false,
        tables: serde_json::Map::new(),
        source: String::new(),
        iceoryx2: None,
        close_grace_s: None,
        resume: false,
        out: None,
    }
}

#[test]
fn each_process_is_started_with_the_reader_count_of_the_table() {
    for (logger, raw) in [(false, false), (true, false), (true, true), (false, true)] {
        let a = LaunchArgs {
            raw: raw.then(|| "runs/g/raw".into()),
            ..args(logger)
        };
        let running = a.running();
        assert_eq!(running.contains(&Role::RECORDER), raw);
        for role in topology().start_order(&a.observers()) {
            let p = a.node(role, BodyKind::SIM, false, 1);
            assert_eq!(
                p.readers,
                topology().readers(role, &running).max(1),
                "{role:?}"
            );
        }
    }
    // By hand: frames to the map (+ logger), actions to motor, launcher (+ logger).
    assert_eq!(
        args(true).node(Role::BODY, BodyKind::SIM, false, 1).readers,
        2
    );
    assert_eq!(
        args(false)
            .node(Role::Q_LEARNER, BodyKind::SIM, false, 1)
            .readers,
        2
    );
    assert_eq!(
        args(true)
            .node(Role::Q_LEARNER, BodyKind::SIM, false, 1)
            .readers,
        3
    );
    let swapped = args(true).node(Role::BODY, BodyKind::SIM, false, 6400);
    assert_eq!((swapped.first_step, swapped.seed), (6400, Some(3)));
}

#[test]
fn a_program_of_the_users_is_counted_as_a_reader_of_what_it_reads_and_told_the_graph() {
    let e = External {
        command: vec!["python3".into(), "policy.py".into()],
        reads: vec!["sensor_frame"],
        writes: Vec::new(),
        node: false,
        keys: Default::default(),
    };
    let a = LaunchArgs {
        externals: BTreeMap::from([("q-learner".to_string(), e.clone())]),
        ..args(true)
    };
    // Frames: the map, the logger, and the policy that reads them too.
    assert_eq!(a.readers(Role::BODY), 3);
    assert_eq!(args(true).readers(Role::BODY), 2);
    // Its own output's readers are those of the table.
    assert_eq!(a.readers(Role::Q_LEARNER), 3);
    // Its node of the plan: who it is, what it reads (its role's input first) and writes.
    let p = a.node(Role::Q_LEARNER, BodyKind::SIM, false, 1);
    assert_eq!(
        (p.name.as_str(), p.role.as_str(), p.graph.as_str()),
        ("q-learner", "q-learner", "g")
    );
    assert_eq!((p.readers, p.seed, p.resume), (3, Some(3), false));
    assert_eq!(p.inputs, ["percept", "sensor_frame"]);
    assert_eq!(p.outputs, ["action"]);
    assert_eq!(p.state_dir.as_deref(), Some(Path::new("runs/g/state")));
    // A [[node]] that reads the frames and the actions is one more reader of each.
    let mut with_node = a.clone();
    with_node.externals.insert(
        "watch".into(),
        External {
            command: vec!["w".into()],
            reads: vec!["sensor_frame", "action"],
            writes: vec!["marks".into()],
            node: true,
            keys: Default::default(),
        },
    );
    assert_eq!(with_node.readers(Role::BODY), 4);
    assert_eq!(with_node.readers(Role::Q_LEARNER), 4);
    assert_eq!(with_node.readers(Role::MOTOR), 1);
    let p = with_node.user_node("watch", &with_node.externals["watch"]);
    assert_eq!((p.role.as_str(), p.readers), ("node", 1));
    assert_eq!(p.inputs, ["sensor_frame", "action"]);
    assert_eq!(p.outputs, ["marks"]);
    // The launcher's progress watch reads each per-step topic: one more reader each.
    let watched = LaunchArgs {
        progress: true,
        ..args(true)
    };
    assert_eq!(watched.readers(Role::BODY), 3);
    assert_eq!(watched.readers(Role::MOTOR), 2);
    assert_eq!(watched.readers(Role::LOGGER), 0);
}

#[test]
fn a_host_starts_its_own_processes_and_counts_the_bridge_for_readers_elsewhere() {
    let hosts = crate::hosts::two_hosts();
    let on = |host: &str| LaunchArgs {
        part: Some(HostPart::of(&hosts, host).unwrap()),
        ..args(true)
    };
    let (robot, learner) = (on("robot"), on("learner"));
    // Start order kept, the other host's processes left out.
    assert_eq!(robot.processes(), [Role::MOTOR, Role::BODY]);
    assert_eq!(
        learner.processes(),
        [Role::LOGGER, Role::Q_LEARNER, Role::SENSORY_MAP]
    );
    // By hand. Robot: frames go to the map and the logger, both on the learner: the
    // bridge alone; wheel commands to the body here, and through the bridge to the
    // recorder of a raw recording, which runs beside the logger. Learner: actions to its
    // launcher and logger here, and to the motor and the robot's launcher through the
    // bridge; percepts to the Q-learner here.
    assert_eq!(robot.readers(Role::BODY), 1);
    assert_eq!(robot.readers(Role::MOTOR), 2);
    assert_eq!(learner.readers(Role::Q_LEARNER), 3);
    assert_eq!(learner.readers(Role::SENSORY_MAP), 1);
    assert!(
        HostPart::of(&hosts, "lab")
            .unwrap_err()
            .contains("learner, robot")
    );
}
