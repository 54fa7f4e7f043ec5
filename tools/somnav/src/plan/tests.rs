use super::*;
use crate::GraphConfig;
use somnav_world::World;
use std::path::PathBuf;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The launch arguments of the repository's `config/<name>` with the logger and the
/// recorder, as `somnav run --raw` would make them.
fn args(name: &str, extra: &str) -> (GraphConfig, LaunchArgs) {
    let path = root().join("config").join(name);
    let src = std::fs::read_to_string(&path).unwrap() + extra;
    let cfg = GraphConfig::from_text(&src, &path).unwrap();
    let a = LaunchArgs {
        config: path.clone(),
        graph: "g".into(),
        seed: 9,
        state_dir: "runs/g/state".into(),
        record: Some("runs/g/run.rrd".into()),
        viewer: None,
        raw: Some("runs/g/raw".into()),
        last_step: Some(500),
        pause: vec![(100, "go".into())],
        part: None,
        externals: cfg.externals(),
        progress: true,
        affinity: cfg.ipc.affinity,
        tables: tables(&cfg.source, &path).unwrap(),
        source: cfg.source.clone(),
        iceoryx2: None,
        close_grace_s: None,
        resume: false,
        out: None,
    };
    (cfg, a)
}

fn params(n: &NodePlan) -> Vec<&str> {
    n.params.keys().map(String::as_str).collect()
}

#[test]
fn each_node_gets_the_config_keys_it_reads_and_no_others() {
    let (cfg, a) = args("sim.toml", "");
    let plan: Vec<NodePlan> = a.plan(&cfg).nodes.into_iter().map(|p| p.node).collect();
    let names: Vec<&str> = plan.iter().map(|n| n.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "recorder",
            "logger",
            "motor",
            "q-learner",
            "sensory-map",
            "sim"
        ]
    );
    let node = |name: &str| plan.iter().find(|n| n.name == name).unwrap();
    // The keys config/sim.toml has, each where it is read (serde_json's maps are sorted),
    // and the run's pause where it is taken.
    assert_eq!(params(node("sim")), ["mode", "pauses", "seed", "world"]);
    assert_eq!(
        params(node("sensory-map")),
        ["learning", "mode", "seed", "sensory_map"]
    );
    assert_eq!(
        params(node("q-learner")),
        ["learning", "mode", "q_learner", "seed"]
    );
    assert_eq!(params(node("motor")), ["mode", "motor", "seed"]);
    // The world travels whole, its text with its file's name: the plan depends neither on
    // where a process runs nor on the file staying there.
    let world: somnav_world::WorldText =
        serde_json::from_value(node("sim").params["world"].clone()).unwrap();
    assert!(world.file.is_absolute(), "{}", world.file.display());
    assert_eq!(
        world.toml,
        std::fs::read_to_string(root().join("config/worlds/world1.toml")).unwrap()
    );
    assert_eq!(
        world.world().unwrap().name,
        World::load(&world.file).unwrap().name
    );
    assert_eq!(node("logger").params["world"], node("sim").params["world"]);
    // Only the body gets the run's end and pause; only the recorder the config's text: each
    // what its Keys type names of the run's values.
    let sim = node("sim");
    assert_eq!(
        (sim.last_step, &sim.params["pauses"]),
        (Some(500), &serde_json::json!([[100, "go"]]))
    );
    let given = |n: &NodePlan| {
        let mut k: Vec<&str> = run_keys::ALL
            .into_iter()
            .filter(|k| n.params.contains_key(*k))
            .collect();
        k.sort_unstable();
        k
    };
    for n in &plan {
        let want: &[&str] = match n.name.as_str() {
            "sim" => &["pauses"],
            "logger" => &["rrd"],
            "recorder" => &["config_text", "raw_dir"],
            _ => &[],
        };
        assert_eq!(given(n), want, "{}", n.name);
    }
    assert!(
        plan.iter()
            .filter(|n| n.name != "sim")
            .all(|n| n.last_step.is_none())
    );
    assert_eq!(
        node("recorder").params["config_text"].as_str(),
        Some(cfg.source.as_str())
    );
    // Where each records: the logger its .rrd, the recorder its raw folder.
    assert_eq!(node("recorder").params["raw_dir"], "runs/g/raw");
    assert_eq!(node("logger").params["rrd"], "runs/g/run.rrd");
    // The topology table's topics and reader counts, the launcher's watch included.
    assert_eq!(
        (sim.inputs.as_slice(), sim.outputs.as_slice()),
        (
            &["wheel_command".to_string()][..],
            &["sensor_frame".to_string()][..]
        )
    );
    assert_eq!(
        sim.readers, 4,
        "sensory map, logger, recorder, launcher's watch"
    );
    assert!(plan.iter().all(|n| n.graph == "g" && n.seed == Some(9)));
}

#[test]
fn a_node_of_the_users_is_in_the_plan_with_what_it_reads_and_writes() {
    let node = "\n[[node]]\nname = \"watch\"\ncommand = [\"true\"]\nreads = [\"action\"]\nwrites = [\"marks\"]\n";
    let (cfg, a) = args("sim.toml", node);
    let planned = a.plan(&cfg);
    // Started after the observers, before the control loop: its readers are counted.
    let names: Vec<&str> = planned.nodes.iter().map(|p| p.node.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "recorder",
            "logger",
            "watch",
            "motor",
            "q-learner",
            "sensory-map",
            "sim"
        ]
    );
    let watch = planned.node("watch").unwrap();
    assert_eq!(watch.program, ["true"]);
    assert_eq!(watch.restart, cfg.node_spec("watch"));
    let plan: Vec<NodePlan> = planned.nodes.into_iter().map(|p| p.node).collect();
    let w = plan.iter().find(|n| n.name == "watch").unwrap();
    assert_eq!((w.name.as_str(), w.role.as_str()), ("watch", "node"));
    assert_eq!(
        (w.inputs.as_slice(), w.outputs.as_slice()),
        (&["action".to_string()][..], &["marks".to_string()][..])
    );
    assert!(w.params.is_empty());
    // Counted among the readers of what it reads.
    let q = plan.iter().find(|n| n.name == "q-learner").unwrap();
    assert_eq!(
        q.readers, 6,
        "motor, launcher, logger, recorder, watch, the launcher's watch"
    );
}

#[test]
fn a_replay_body_gets_its_recording_and_the_khepera_its_port() {
    let (_, a) = args("khepera.toml", "");
    let k = a.node(Role::BODY, BodyKind::KHEPERA, false, 1);
    assert_eq!(k.name, "khepera");
    assert!(params(&k).contains(&"khepera"), "{:?}", params(&k));
    let r = a.node(Role::BODY, BodyKind::REPLAY, false, 1);
    assert_eq!(r.name, "replay");
    assert!(!params(&r).contains(&"world"));
    // A path in a replay table is resolved against the config's folder.
    let t = tables(
        "[replay]\nraw = \"config\"\n",
        &root().join("config/sim.toml"),
    )
    .unwrap();
    let raw = t["replay"]["raw"].as_str().unwrap();
    assert!(Path::new(raw).is_absolute(), "{raw}");
}

#[test]
fn on_two_hosts_the_bridge_is_a_node_with_the_topics_that_cross_and_each_node_its_host() {
    let (cfg, one) = args("two-hosts.toml", "");
    let robot = HostPart::of(&cfg.hosts, "robot").unwrap();
    let a = LaunchArgs {
        part: Some(robot),
        raw: None,
        ..one
    };
    let plan = a.plan(&cfg);
    // The bridge first, then the host's own processes only.
    let names: Vec<&str> = plan.nodes.iter().map(|p| p.node.name.as_str()).collect();
    assert_eq!(names, ["bridge", "motor", "khepera"]);
    assert!(
        plan.nodes
            .iter()
            .all(|p| p.host.as_deref() == Some("robot"))
    );
    let b = &plan.nodes[0];
    assert_eq!(b.node.role, "bridge");
    // What leaves the robot (the wheel commands for the raw recording beside the logger)
    // and what arrives there.
    assert_eq!(
        (b.node.inputs.as_slice(), b.node.outputs.as_slice()),
        (
            &["sensor_frame".to_string(), "wheel_command".to_string()][..],
            &["action".to_string()][..]
        )
    );
    // The Zenoh config it opens, whole: the one made from the host's table.
    let z = &b.node.params["zenoh_config"];
    assert_eq!(z["from"], "[hosts.robot] listen / connect");
    assert_eq!(
        z["json5"].as_str(),
        Some(zenoh_json5(&HostPart::of(&cfg.hosts, "robot").unwrap()).as_str())
    );
    assert!(b.program[0].ends_with("somnav-bridge"), "{:?}", b.program);
    assert_eq!(b.restart, cfg.process("bridge"));
    // Its parameters as the bridge reads them.
    let keys: Vec<&str> = b.node.params.keys().map(String::as_str).collect();
    assert!(
        keys.iter().all(|k| ["zenoh", "zenoh_config"].contains(k)),
        "{keys:?}"
    );
}

#[test]
fn each_node_names_its_program_and_its_restart_policy() {
    let extra = "\n[processes.q-learner]\nrestart = \"always\"\nmax_restarts = 2\n";
    let (cfg, a) = args("sim.toml", extra);
    let plan = a.plan(&cfg);
    let q = plan.node("q-learner").unwrap();
    assert!(
        q.program[0].ends_with("somnav-q-learner"),
        "{:?}",
        q.program
    );
    assert_eq!(q.restart.max_restarts, 2);
    assert_eq!(q.restart, cfg.process("q-learner"));
    assert_eq!(q.host, None);
    // One line of `somnav check` per node.
    let line = q.line();
    assert!(
        line.starts_with("q-learner")
            && line.contains("reads percept")
            && line.contains("writes action"),
        "{line}"
    );
    // The launcher's side is in the plan, not in what the process receives.
    let json = serde_json::to_value(q).unwrap();
    assert!(json.get("program").is_some() && json.get("restart").is_some());
    assert!(!q.node.to_json().contains("\"program\""));
}

#[test]
fn the_plan_heads_its_nodes_with_the_run_and_holds_the_body_a_swap_starts() {
    let (cfg, a) = args("sim.toml", "");
    let plan = a.plan(&cfg);
    assert_eq!(
        (
            plan.graph.as_str(),
            plan.seed,
            plan.steps,
            plan.mode,
            plan.resume
        ),
        ("g", 9, Some(500), Mode::Lockstep, false)
    );
    assert_eq!(plan.state_dir, Path::new("runs/g/state"));
    // A swap starts the Khepera driver in the simulator's place: its node is in the plan,
    // beside those that start.
    let k = plan.body(BodyKind::KHEPERA).unwrap();
    assert_eq!((k.node.name.as_str(), k.kind.role), ("khepera", Role::BODY));
    assert!(k.program[0].ends_with("somnav-khepera"), "{:?}", k.program);
    assert!(plan.nodes.iter().all(|n| n.node.name != "khepera"));
    assert_eq!(plan.body(BodyKind::SIM).unwrap().node.name, "sim");
    assert!(plan.body(BodyKind::REPLAY).is_none());
    // Who owns each live table: the learning table both learners.
    assert_eq!(plan.live.owners["learning"], ["sensory-map", "q-learner"]);
    assert_eq!(plan.live.owners["rate_hz"], ["body"]);
    assert_eq!(plan.live.schedule, Value::Array(Vec::new()));
    // The document: the header, then the nodes and the swaps, each as its process gets it.
    let doc: Value = serde_json::from_str(&plan.to_json()).unwrap();
    assert_eq!(doc["graph"], "g");
    assert_eq!(doc["steps"], 500);
    assert_eq!(doc["mode"], "lockstep");
    assert_eq!(doc["nodes"].as_array().unwrap().len(), 6);
    assert_eq!(doc["swaps"][0]["name"], "khepera");
    assert_eq!(doc["nodes"][5]["name"], "sim");
    assert!(doc["nodes"][5].get("kind").is_none());
}

#[test]
fn a_fleet_has_a_body_and_a_motor_per_robot_each_told_its_seat_and_reading_all() {
    let (cfg, a) = args("sim-fleet.toml", "");
    let plan = a.plan(&cfg);
    let names: Vec<&str> = plan.nodes.iter().map(|p| p.node.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "recorder",
            "logger",
            "motor-a",
            "motor-b",
            "motor-c",
            "motor-d",
            "q-learner",
            "sensory-map",
            "sim-a",
            "sim-b",
            "sim-c",
            "sim-d"
        ]
    );
    let node = |name: &str| plan.nodes.iter().find(|n| n.node.name == name).unwrap();
    // Each robot's processes run our programs, told which robot they are.
    let sim_c = node("sim-c");
    assert!(
        sim_c.program[0].ends_with("somnav-sim"),
        "{:?}",
        sim_c.program
    );
    assert!(node("motor-c").program[0].ends_with("somnav-motor"));
    assert_eq!(
        sim_c.node.params["seat"],
        serde_json::json!({ "index": 2, "name": "c" })
    );
    // Every body reads every motor's commands, every motor every action: the writers wait
    // for four of them beside the launcher's watch, the logger and the recorder.
    let single = {
        let (cfg, a) = args("sim.toml", "");
        let p = a.plan(&cfg);
        let r = |n: &str| {
            p.nodes
                .iter()
                .find(|x| x.node.name == n)
                .unwrap()
                .node
                .readers
        };
        (r("motor"), r("q-learner"), r("sim"))
    };
    assert_eq!(node("motor-a").node.readers, single.0 + 3);
    assert_eq!(node("q-learner").node.readers, single.1 + 3);
    assert_eq!(node("sim-a").node.readers, single.2);
    // Each robot's body and motor own their live keys by their own names: a change waits
    // for every robot's answer.
    assert_eq!(
        plan.live.owners["motor"],
        ["motor-a", "motor-b", "motor-c", "motor-d"]
    );
    assert_eq!(plan.live.owners["world"][3], "body-d");
    assert_eq!(plan.live.owners["learning"], ["sensory-map", "q-learner"]);
    // A fifth robot in a world of its own takes no change of world (the shared one changes).
    let (cfg5, a5) = args(
        "sim-fleet.toml",
        "\n[[fleet]]\nname = \"e\"\nworld = \"worlds/world2.toml\"\n",
    );
    let owners5 = &a5.plan(&cfg5).live.owners;
    assert_eq!(owners5["world"], ["body-a", "body-b", "body-c", "body-d"]);
    assert_eq!(
        owners5["rate_hz"].last().map(String::as_str),
        Some("body-e")
    );
    // No robot has a port: none may be swapped to a Khepera, and the plan says why.
    assert!(plan.swaps.is_empty());
    assert!(plan.unswappable["khepera-a"].contains("robot \"a\" has no serial port"));
    assert_eq!(plan.unswappable.len(), 4);
}

#[test]
fn a_fleets_kheperas_run_on_their_ports_and_each_robot_swaps_to_its_other_body() {
    let (cfg, a) = args("khepera-fleet.toml", "");
    let plan = a.plan(&cfg);
    let bodies: Vec<&str> = plan
        .nodes
        .iter()
        .filter(|n| n.kind.role == Role::BODY)
        .map(|n| n.node.name.as_str())
        .collect();
    assert_eq!(bodies, ["sim-a", "khepera-b", "khepera-c"]);
    let b = plan.body_of(Some("b"), BodyKind::KHEPERA).unwrap();
    assert!(b.program[0].ends_with("somnav-khepera"), "{:?}", b.program);
    assert_eq!(b.robot().as_deref(), Some("b"));
    assert_eq!(
        b.node.params["seat"],
        serde_json::json!({ "index": 1, "name": "b" })
    );
    // The driver reads the fleet's tables (its port, its start) beside [khepera].
    assert!(b.node.params.contains_key("fleet") && b.node.params.contains_key("khepera"));
    // Each robot's other body, for a swap: a's Khepera (it has a port), b's and c's
    // simulators; none is left without one.
    let swaps: Vec<&str> = plan.swaps.iter().map(|n| n.node.name.as_str()).collect();
    assert_eq!(swaps, ["khepera-a", "sim-b", "sim-c"]);
    assert!(plan.unswappable.is_empty());
    assert_eq!(
        plan.body_of(Some("b"), BodyKind::SIM).unwrap().node.params["seat"]["index"],
        1
    );
    assert!(plan.body_of(None, BodyKind::SIM).is_none(), "no lone robot");
}
