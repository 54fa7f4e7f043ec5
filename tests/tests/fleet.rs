//! Several robots, one learner (issue 44), end to end: a graph of four simulated robots in
//! world 1 — each its own simulator and motor, all four feeding one sensory map and one
//! Q-learner — run in lockstep gives the in-process run's `metrics.csv` byte for byte (a row
//! per robot and step, then the pooled row), learns, and is recorded robot by robot: four
//! trails in the one world view, read back by the stock rerun-sdk.

use somnav_sim::RobotSpec;
use somnav_tests::{
    Pause, RUN_LIMIT, assert_same_csv, graph_name, in_process_csv, launch, pids_of, plan_of, root,
    rrd_poses, rrd_script, said_by, scratch, signal, somnav, wait_until,
};
use std::time::Duration;

/// The pid of robot `robot`'s simulator in graph `graph`, if one runs.
fn sim_of(graph: &str, robot: &str) -> Option<i32> {
    let name = format!("sim-{robot}");
    pids_of(graph, Some("sim"))
        .into_iter()
        .find(|&pid| plan_of(pid).is_some_and(|p| p.name == name))
}

/// The pooled rows' mean collisions per 100 steps at every 100th step of `from..=to`.
fn pooled_collisions(csv: &str, from: u64, to: u64) -> f64 {
    let w: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[8] == "all")
        .filter_map(|f| {
            let step: u64 = f[0].parse().ok()?;
            (step >= from + 99 && step <= to && (step + 1 - from).is_multiple_of(100))
                .then(|| f[1].parse().ok())?
        })
        .collect();
    assert!(!w.is_empty());
    w.iter().sum::<f64>() / w.len() as f64
}

#[test]
fn four_robots_sharing_one_learner_run_as_in_process_and_learn() {
    let dir = scratch("fleet");
    let graph = graph_name("fleet");
    let rrd = dir.join("run.rrd");
    // Held at step 700 while `somnav status` and `somnav top` are asked of it.
    let pause = Pause::new(&dir, 700);
    let mut args: Vec<std::ffi::OsString> = ["--steps", "2000", "--seed", "5", "--record"]
        .map(Into::into)
        .to_vec();
    args.push(rrd.clone().into());
    args.extend(pause.args());
    let run = launch(&root().join("config/sim-fleet.toml"), &graph, &dir, &args);
    pause.reached(&graph);
    let said = |args: &[&str]| {
        let (ok, text) = said_by(somnav().args(args).args(["--graph", &graph]));
        assert!(ok, "{text}");
        text
    };
    // Each robot in the status, at the graph's step, with its own figures.
    let status = said(&["status"]);
    let step_of = |line: &str| {
        line.split_whitespace()
            .nth(2)
            .and_then(|s| s.parse::<u64>().ok())
    };
    for name in ["a", "b", "c", "d"] {
        let line = status
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("{name} ")))
            .unwrap_or_else(|| panic!("no robot {name} in {status}"));
        assert!(line.contains(" sim "), "{line}");
        assert!(step_of(line).is_some_and(|s| s >= 699), "{line}");
    }
    let top: serde_json::Value = serde_json::from_str(&said(&["top", "--once", "--json"])).unwrap();
    let robots = top["snapshot"]["robots"].as_array().unwrap();
    let names: Vec<&str> = robots.iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["a", "b", "c", "d"], "{top:#}");
    for r in robots {
        assert_eq!(r["body"], "sim", "{r:#}");
        assert_eq!(r["missing"], 0, "{r:#}");
        assert!(
            r["collisions_100"]
                .as_f64()
                .is_some_and(|c| (0.0..=100.0).contains(&c)),
            "{r:#}"
        );
    }
    let processes = top["snapshot"]["processes"].as_array().unwrap();
    assert_eq!(
        processes.len(),
        1 + 4 + 4 + 3,
        "the launcher, 4 sims, 4 motors, the maps and the logger: {top:#}"
    );
    // A live change is answered once every robot's motor has taken it (each owns the key
    // by its own name, motor-a … motor-d): the same speed, so the run stays the in-process
    // one.
    let set = said(&["set", "motor.speed_cm_s", "4"]);
    let due: u64 = set
        .split("queued for step ")
        .nth(1)
        .and_then(|r| r.split(':').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{set}"));
    // Robot b's simulator killed while the graph is held at step 700: restarted from its
    // journal, it takes the others' commands of step 700 from the wheel commands' history
    // (sent while it was down; without them it waited for good) and the fleet goes on,
    // its run unchanged.
    let killed = sim_of(&graph, "b").expect("sim-b runs");
    signal(killed, libc::SIGKILL);
    wait_until(
        "sim-b restarted",
        Duration::from_secs(30),
        Duration::from_millis(20),
        || sim_of(&graph, "b").is_some_and(|pid| pid != killed),
    );
    pause.release();
    let (status, err) = run.wait_within(RUN_LIMIT);
    assert!(status.success(), "{err}");
    assert!(err.contains(", 1 restarts;"), "not one restart: {err}");
    for robot in ["sim-a", "sim-b", "sim-c", "sim-d", "motor-a", "motor-d"] {
        assert!(err.contains(robot), "{err}");
    }
    let changes = std::fs::read_to_string(dir.join("changes.csv")).unwrap();
    assert!(
        changes.contains(&format!("{due},motor.speed_cm_s,4,{due},")),
        "{changes}"
    );
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_same_csv(&csv, &in_process_csv("config/sim-fleet.toml", 5, 2000));
    // A row per robot and step, then the pooled one: 5 rows a step.
    assert_eq!(csv.lines().count(), 1 + 5 * 2000);
    assert!(
        csv.lines().next().unwrap().ends_with(",seed,robot,missing"),
        "{csv:.200}"
    );
    // Learnt: the last 1000 steps collide less than half as often as the first 300.
    let (early, late) = (
        pooled_collisions(&csv, 1, 300),
        pooled_collisions(&csv, 1001, 2000),
    );
    assert!(late < early / 2.0, "{early} → {late}");
    // The recording: every robot's frames, each of its steps once and in order, from its
    // start, never jumping; the lone robot's entity is not drawn.
    assert!(
        err.contains("the logger recorded the frames of 4 robots"),
        "{err}"
    );
    let reach = RobotSpec::default().max_move() + 1e-3;
    for (name, start) in [
        ("a", (10.0, 10.0)),
        ("b", (70.0, 8.0)),
        ("c", (40.0, 52.0)),
        ("d", (8.0, 32.0)),
    ] {
        let p = rrd_poses(&rrd, &format!("/world/robots/{name}"));
        let steps: Vec<u64> = p.iter().map(|q| q.0).collect();
        assert_eq!(steps, (1..=2001).collect::<Vec<u64>>(), "robot {name}");
        assert!(
            (p[0].1 - start.0).abs() < 1e-4 && (p[0].2 - start.1).abs() < 1e-4,
            "{name}: {:?}",
            p[0]
        );
        for w in p.windows(2) {
            let d = (w[1].1 - w[0].1).hypot(w[1].2 - w[0].2);
            assert!(
                d <= reach,
                "robot {name} jumped {d:.2} cm at step {}",
                w[1].0
            );
        }
    }
    let lone = rrd_script("rrd_poses.py", &rrd);
    assert!(lone.is_empty(), "{lone:.200}");
}
