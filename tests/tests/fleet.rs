//! Several robots, one learner (issue 44), end to end: a graph of four simulated robots in
//! world 1 — each its own simulator and motor, all four feeding one sensory map and one
//! Q-learner — run in lockstep gives the in-process run's `metrics.csv` byte for byte (a row
//! per robot and step, then the pooled row), learns, and is recorded robot by robot: four
//! trails in the one world view, read back by the stock rerun-sdk. Kheperas in a fleet: two
//! emulated ones and a simulator, one swapped while the others go on, and one that never
//! answers leaving the fleet.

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

/// An emulated Khepera started with `args` (its output collected by a thread).
fn emulator(args: &[&str]) -> std::process::Child {
    somnav_tests::start_robot(somnav_tests::Robot::Emulator, args).child
}

/// Robot `robot`'s line of `somnav status` for `graph`: name, body, step, ...
fn robot_line(graph: &str, robot: &str) -> String {
    let (ok, text) =
        somnav_tests::said_by(somnav_tests::somnav().args(["status", "--graph", graph]));
    assert!(ok, "{text}");
    text.lines()
        .find(|l| l.trim_start().starts_with(&format!("{robot} ")))
        .unwrap_or_else(|| panic!("no robot {robot} in {text}"))
        .to_string()
}

/// The steps of robot `robot`'s rows in a fleet's `metrics.csv`.
fn robot_steps(csv: &str, robot: &str) -> Vec<u64> {
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = head.iter().position(|h| *h == "robot").unwrap();
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[col] == robot)
        .filter_map(|f| f[0].parse().ok())
        .collect()
}

#[test]
fn two_emulated_kheperas_and_a_simulator_share_one_learner_and_one_khepera_swaps_to_a_simulator() {
    let dir = somnav_tests::scratch("kfleet");
    let tty = |r: &str| dir.join(format!("tty-{r}"));
    // Robots b and c, each an emulator of its own on its own port, at its fleet table's start.
    let robot = |r: &str, seed: &str, start: &str| {
        let link = tty(r);
        let args = ["--link", link.to_str().unwrap(), "--speedup", "20"];
        emulator(&[&args[..], &["--seed", seed, "--start", start]].concat())
    };
    let (mut emu_b, mut emu_c) = (robot("b", "5", "70,8,135"), robot("c", "6", "40,52,270"));
    // config/khepera-fleet.toml on these emulators' ports, faster than the real robot's 20 Hz
    // (the emulators' clocks run 20 times the wall clock).
    let text = somnav_tests::config_text("khepera-fleet.toml")
        .replace("rate_hz = 20.0", "rate_hz = 200.0");
    let text = ["a", "b", "c"].iter().fold(text, |t, r| {
        t.replace(
            &format!("port = \"/tmp/somnav-khepera-{r}\""),
            &format!("port = {:?}", tty(r).display().to_string()),
        )
    });
    let cfg = dir.join("khepera-fleet.toml");
    std::fs::write(&cfg, text).unwrap();
    let graph = somnav_tests::graph_name("kfleet");
    let run = somnav_tests::launch(&cfg, &graph, &dir, &["--no-record".into()]);
    somnav_tests::wait_for_step(&graph, 300);
    for (robot, body) in [("a", " sim "), ("b", " khepera "), ("c", " khepera ")] {
        let line = robot_line(&graph, robot);
        assert!(line.contains(body), "{line}");
    }
    // Robot b from its Khepera to a simulator, while a and c go on.
    let (ok, said) =
        somnav_tests::said_by(somnav_tests::somnav().args(["swap", "b", "sim", "--graph", &graph]));
    assert!(ok, "{said}");
    assert!(said.contains("swap: khepera-b → sim-b at step"), "{said}");
    // A lone robot's words are refused in a fleet, naming its robots.
    let (ok, refused) =
        somnav_tests::said_by(somnav_tests::somnav().args(["swap", "sim", "--graph", &graph]));
    assert!(!ok && refused.contains("robots: a, b, c"), "{refused}");
    // Each robot's step as the swap was done: each steps at its own pace (the simulator's
    // faster than the emulated robots').
    let step_of = |robot: &str| {
        robot_line(&graph, robot)
            .split_whitespace()
            .nth(2)
            .and_then(|s| s.parse::<u64>().ok())
            .unwrap()
    };
    let swapped_at: Vec<u64> = ["a", "b", "c"].iter().map(|r| step_of(r)).collect();
    let at = swapped_at[1];
    wait_until_robot(&graph, "b", at + 300);
    assert!(robot_line(&graph, "b").contains(" sim "));
    assert!(robot_line(&graph, "c").contains(" khepera "));
    // And back on its robot: `somnav swap ROBOT khepera`.
    let (ok, said) = somnav_tests::said_by(
        somnav_tests::somnav().args(["swap", "b", "khepera", "--graph", &graph]),
    );
    assert!(
        ok && said.contains("swap: sim-b → khepera-b at step"),
        "{said}"
    );
    wait_until_robot(&graph, "b", at + 600);
    assert!(robot_line(&graph, "b").contains(" khepera "));
    somnav_tests::signal(run.id() as i32, libc::SIGINT);
    let (status, err) = run.wait_within(somnav_tests::RUN_LIMIT);
    for e in [&mut emu_b, &mut emu_c] {
        e.kill().unwrap();
        e.wait().unwrap();
    }
    assert!(status.success(), "{err}");
    assert!(err.contains(" 0 restarts"), "{err}");
    // Every robot's rows, each robot's steps its own and in order; b's go on past the swap,
    // and a and c never stood still for it.
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    for (robot, from) in ["a", "b", "c"].into_iter().zip(swapped_at) {
        let steps = robot_steps(&csv, robot);
        assert!(steps.windows(2).all(|w| w[1] > w[0]), "robot {robot}");
        let last = steps.last().copied().unwrap_or(0);
        assert!(
            last >= from + 100,
            "robot {robot}: at {from} at the swap, {last} at the end"
        );
    }
}

/// Polls `somnav status` until robot `robot` of `graph` is at step `n` or more.
fn wait_until_robot(graph: &str, robot: &str, n: u64) {
    somnav_tests::wait_until(
        &format!("robot {robot} never reached step {n}"),
        Duration::from_secs(120),
        Duration::from_millis(100),
        || {
            robot_line(graph, robot)
                .split_whitespace()
                .nth(2)
                .and_then(|s| s.parse::<u64>().ok())
                .is_some_and(|s| s >= n)
        },
    );
}

#[test]
fn a_fleets_khepera_that_never_answers_leaves_the_fleet_and_the_others_go_on_learning() {
    let dir = somnav_tests::scratch("kfleetgone");
    let tty_c = dir.join("tty-c");
    let mut emu_c = emulator(&[
        "--link",
        tty_c.to_str().unwrap(),
        "--speedup",
        "20",
        "--start",
        "40,52,270",
    ]);
    // Robot b's port has no robot behind it: its driver gives up after 1 s.
    let text = somnav_tests::config_text("khepera-fleet.toml")
        .replace("rate_hz = 20.0", "rate_hz = 200.0")
        .replace("[khepera]\n", "[khepera]\nconnect_timeout_s = 1.0\n")
        .replace(
            "\"/tmp/somnav-khepera-b\"",
            &format!("{:?}", dir.join("no-such-tty").display().to_string()),
        )
        .replace(
            "\"/tmp/somnav-khepera-c\"",
            &format!("{:?}", tty_c.display().to_string()),
        );
    let cfg = dir.join("khepera-fleet.toml");
    std::fs::write(&cfg, text).unwrap();
    let graph = somnav_tests::graph_name("kfleetgone");
    let run = somnav_tests::launch(&cfg, &graph, &dir, &["--no-record".into()]);
    // b is gone, a and c step on: the graph's (pooled) step goes past 300.
    somnav_tests::wait_for_step(&graph, 300);
    assert!(robot_line(&graph, "b").contains(" gone "));
    // Gone for the run: not swapped back in.
    let (ok, said) =
        somnav_tests::said_by(somnav_tests::somnav().args(["swap", "b", "sim", "--graph", &graph]));
    assert!(!ok && said.contains("it left the fleet"), "{said}");
    somnav_tests::signal(run.id() as i32, libc::SIGINT);
    let (status, err) = run.wait_within(somnav_tests::RUN_LIMIT);
    emu_c.kill().unwrap();
    emu_c.wait().unwrap();
    assert!(status.success(), "{err}");
    assert!(
        err.contains("robot b leaves the fleet at step") && err.contains("no Khepera answered"),
        "{err}"
    );
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    // a and c have their rows and the pooled ones go on without b; b has none but the gap
    // row of its steps, from its first to the run's last.
    for robot in ["a", "c", "all"] {
        assert!(robot_steps(&csv, robot).len() >= 300, "{robot}");
    }
    let b: Vec<&str> = csv.lines().filter(|l| l.contains(",b,")).collect();
    let last = robot_steps(&csv, "all").last().copied().unwrap();
    assert_eq!(b.len(), 1, "{b:?}");
    assert!(
        b[0].starts_with("1,") && b[0].ends_with(&format!(",b,{last}")),
        "{b:?}"
    );
}

#[test]
fn a_robot_in_a_world_of_its_own_is_drawn_there_and_stays_there_when_the_shared_world_changes() {
    let dir = scratch("fleet-own");
    let graph = graph_name("fleet-own");
    let rrd = dir.join("run.rrd");
    // config/sim-fleet.toml's four robots and a fifth, e, alone in world 2; the shared world
    // rearranged at step 150.
    let abs = |p: &str| root().join(p).display().to_string();
    let text = somnav_tests::config_text("sim-fleet.toml").replacen(
        "\nworld = ",
        &format!(
            "\nchange = [{{ at = 150, set = {{ world = {:?} }} }}]\nworld = ",
            abs("config/worlds/world1-rearranged.toml")
        ),
        1,
    ) + &format!(
        "\n[[fleet]]\nname = \"e\"\nworld = {:?}\n",
        abs("config/worlds/world2.toml")
    );
    let cfg = dir.join("fleet-own.toml");
    std::fs::write(&cfg, text).unwrap();
    let mut args: Vec<std::ffi::OsString> = ["--steps", "300", "--seed", "3", "--record"]
        .map(Into::into)
        .to_vec();
    args.push(rrd.clone().into());
    // Held at step 200, `somnav get` says which robots each value holds for.
    let pause = Pause::new(&dir, 200);
    args.extend(pause.args());
    let run = launch(&cfg, &graph, &dir, &args);
    pause.reached(&graph);
    let get = |key: &str| {
        let (ok, text) = said_by(somnav().args(["get", key, "--graph", &graph]));
        assert!(ok, "{text}");
        text
    };
    let world = get("world");
    assert!(
        world.contains("world1-rearranged.toml")
            && world
                .contains("[[change]] at step 150; robots a, b, c, d; not e (a world of its own)"),
        "{world}"
    );
    let speed = get("motor.speed_cm_s");
    assert!(
        speed.contains("config; each robot: a, b, c, d, e"),
        "{speed}"
    );
    assert!(!get("q_learner.alpha").contains("robot"));
    pause.release();
    let (status, err) = run.wait_within(RUN_LIMIT);
    assert!(status.success(), "{err}");
    // As in process: the change of world moved the four, not e.
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_same_csv(&csv, &in_process_csv(cfg.to_str().unwrap(), 3, 300));
    // e's frames in its own world's view (world 2's start), read by the stock rerun-sdk; the
    // shared world's robots where they were.
    let e = rrd_poses(&rrd, "/worlds/e/robot");
    assert_eq!(
        e.iter().map(|p| p.0).collect::<Vec<u64>>(),
        (1..=301).collect::<Vec<u64>>()
    );
    assert!(
        (e[0].1 - 10.0).abs() < 1e-4 && (e[0].2 - 10.0).abs() < 1e-4,
        "{:?}",
        e[0]
    );
    assert_eq!(rrd_poses(&rrd, "/world/robots/a").len(), 301);
    assert!(rrd_poses(&rrd, "/world/robots/e").is_empty());
}
