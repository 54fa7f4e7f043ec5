//! The real process graph: `somnav run` starts the four processes, which talk over iceoryx2.

use somnav_node::Role;
use somnav_tests::{
    Launched, RUN_LIMIT, Table, assert_same_csv, collisions_per_100, config_with, graph_name,
    in_process_csv, pids_of, random_policy_collisions, residue, run_config_to, scratch, signal,
    somnav, wait_until,
};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::time::{Duration, Instant};

fn secs(n: u64) -> Duration {
    Duration::from_secs(n)
}

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

/// Runs the simulator graph `graph` for `steps` with `seed` to completion, metrics into `dir`,
/// plus `extra` arguments; panics with the launcher's stderr if it fails.
fn run_to(dir: &Path, graph: &str, steps: u64, seed: u64, extra: &[&std::ffi::OsStr]) -> String {
    run_config_to("config/sim.toml", dir, graph, steps, seed, extra)
}

#[test]
fn lockstep_graph_reproduces_the_in_process_run_exactly() {
    let dir = scratch("determinism");
    let graph = graph_name("det");
    run_to(&dir, &graph, 3000, 7, &[]);
    let graph_csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_eq!(graph_csv.lines().count(), 3001);
    assert_same_csv(&graph_csv, &in_process_csv("config/sim.toml", 7, 3000));
    let (nodes, services) = residue(&graph);
    assert!(
        nodes.is_empty() && services.is_empty(),
        "left: {nodes:?} {services:?}"
    );
}

#[test]
fn a_5000_step_lockstep_run_learns() {
    let dir = scratch("learns");
    let graph = graph_name("learn");
    run_to(&dir, &graph, 5000, 2, &[]);
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    // Collisions per 100 steps over the last 1000: the mean of the 100-step windows ending at
    // steps 4100, 4200, ..., 5000 (they tile steps 4001-5000).
    let coll: Vec<f64> = csv
        .lines()
        .skip(1)
        .filter_map(|l| {
            let mut f = l.split(',');
            let step: u64 = f.next()?.parse().ok()?;
            (step > 4000 && step.is_multiple_of(100)).then(|| f.next()?.parse().ok())?
        })
        .collect();
    assert_eq!(coll.len(), 10);
    let learnt = coll.iter().sum::<f64>() / 10.0;

    let random = random_policy_collisions(2);
    assert!(
        learnt <= random / 2.0,
        "graph: {learnt:.2} collisions/100 in the last 1000 steps vs random {random:.2}"
    );
}

#[test]
fn sigint_stops_every_process_within_2_s_and_leaves_no_shared_memory() {
    let graph = graph_name("sigint");
    // Its own process group, as a shell gives a foreground job: Ctrl-C reaches the launcher
    // (its children have groups of their own, so it stops them itself, in order).
    let mut child = Launched::start(
        somnav()
            .args(["run", "config/sim.toml", "--graph", &graph])
            .process_group(0),
    );
    // Let it run: all five nodes up.
    wait_until("graph did not come up", secs(20), ms(20), || {
        residue(&graph).0.len() >= 5
    });
    std::thread::sleep(Duration::from_millis(300));
    // What Ctrl-C in a terminal does: SIGINT to the whole foreground process group.
    signal(-(child.id() as i32), libc::SIGINT);
    let t1 = Instant::now();
    let status = child.exited_within(Duration::from_secs(5));
    let took = t1.elapsed();
    let (_, err) = child.wait_within(Duration::from_secs(5));
    assert!(status.success(), "{status}: {err}");
    assert!(took < Duration::from_secs(2), "stop took {took:?}");
    assert!(!err.contains("killed"), "a process had to be killed: {err}");
    assert!(
        !err.contains("exited with"),
        "a process did not exit 0: {err}"
    );
    let (nodes, services) = residue(&graph);
    assert!(
        nodes.is_empty() && services.is_empty(),
        "left: {nodes:?} {services:?}"
    );
}

#[test]
fn broken_graph_configs_exit_2_with_the_place_and_the_fix() {
    let dir = scratch("broken");
    let open_world = dir.join("open.toml");
    std::fs::write(
        &open_world,
        "name = \"open\"\nouter = [[0, 0], [10, 0], [10, 10], [0, 10]]\n[start]\nx = 5.0\ny = 5.0\nheading_deg = 0.0\n",
    )
    .unwrap();
    let w1 = "world = \"config/worlds/world1.toml\"\n";
    let bad_world = format!("world = {:?}\n", open_world.display().to_string());
    let cases: Vec<(String, &str)> = vec![
        (format!("{w1}mood = \"lockstep\"\n"), "unknown field `mood`"),
        (
            "world = \"config/worlds/nowhere.toml\"\n".into(),
            "nowhere.toml",
        ),
        (format!("{w1}[q_learner]\nalpha = 7.0\n"), "q_learner.alpha"),
        (format!("{w1}mode = \"fast\"\n"), "fast"),
        (format!("{w1}[q_learner\n"), ":2:"),
        (format!("{w1}[robot]\nradius = -1.0\n"), "robot.radius"),
        (format!("{w1}[processes.logr]\n"), "no such process"),
        (format!("{w1}rate_hz = 0\n"), "rate_hz"),
        (format!("{w1}stall_warn_s = -1\n"), "stall_warn_s"),
        (format!("{w1}[sensory_map]\nkind = \"som\"\n"), "som"),
        (
            format!("{w1}[motor]\nwatchdog_ms = 0\n"),
            "motor.watchdog_ms",
        ),
        (bad_world, "open.toml:2: the outer boundary is not closed"),
        ("mode = \"lockstep\"\n".into(), "missing field `world`"),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        let f = dir.join(format!("bad{i}.toml"));
        std::fs::write(&f, text).unwrap();
        for sub in ["check", "run"] {
            let out = somnav().arg(sub).arg(&f).output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{sub} {text:?}: {err}");
            assert!(err.contains(*needle), "{sub} {text:?}: {err}");
            assert!(err.contains(&format!("bad{i}.toml")), "{err}");
        }
    }
    let out = somnav()
        .args(["check", "config/sim.toml"])
        .output()
        .unwrap();
    assert!(out.status.success());
}

#[test]
fn a_killed_q_learner_is_restarted_from_its_checkpoint_and_the_run_completes() {
    let dir = scratch("kill-q");
    let graph = graph_name("killq");
    // Held at step 2100, after the checkpoint of step 2000, for the kill.
    let pause = somnav_tests::Pause::new(&dir, 2100);
    let child = Launched::start(
        somnav()
            .args(["run", "config/sim.toml", "--steps", "5000", "--seed", "4"])
            .args(["--graph", &graph, "--out"])
            .arg(&dir)
            .arg("--state-dir")
            .arg(dir.join("state"))
            .args(pause.args()),
    );
    // Kill -9 the Q-learner once its checkpoint of step 2000 is on disk.
    let ckpt = dir.join("state/q_learner.json");
    let t0 = Instant::now();
    loop {
        let step = std::fs::read_to_string(&ckpt).ok().and_then(|t| {
            let i = t.find("\"step\":")? + 7;
            t[i..].split(',').next()?.parse::<u64>().ok()
        });
        if step.is_some_and(|s| s >= 2000) {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no checkpoint at step 2000"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let pids = pids_of(&graph, Some("q-learner"));
    assert_eq!(pids.len(), 1, "{pids:?}");
    signal(pids[0], libc::SIGKILL);
    pause.release();
    let (status, err) = child.wait_within(RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    assert!(err.contains("q-learner exited"), "{err}");
    assert!(err.contains("1 restarts"), "{err}");
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    // Every step once, as a row or (the transition the kill cut) in a gap row.
    Table::parse(&csv).assert_covers(1, 5000);
    // Learning survived: in the 1000 steps after the restart the robot avoids walls far
    // better than the random policy does (it would be back there had the Q-table been lost).
    let restart_step: u64 = err
        .split("at step ")
        .nth(1)
        .and_then(|r| r.split(';').next())
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no restart step in: {err}"));
    let from = (restart_step + 1).min(4000);
    let after = collisions_per_100(&csv, from, from + 999);
    let random = random_policy_collisions(4);
    assert!(
        after < 0.6 * random,
        "collisions/100 in the 1000 steps after the restart at {restart_step}: {after:.2}, random policy {random:.2}"
    );
    let (nodes, services) = residue(&graph);
    assert!(
        nodes.is_empty() && services.is_empty(),
        "left: {nodes:?} {services:?}"
    );
}

#[test]
fn a_killed_launcher_leaves_no_orphans_and_the_next_run_cleans_up() {
    let graph = graph_name("killl");
    let mut child = Launched::start(somnav().args(["run", "config/sim.toml", "--graph", &graph]));
    wait_until("graph did not come up", secs(20), ms(10), || {
        pids_of(&graph, None).len() >= 4
    });
    std::thread::sleep(Duration::from_millis(200));
    signal(child.id() as i32, libc::SIGKILL);
    child.exited_within(Duration::from_secs(10));
    let t1 = Instant::now();
    while !pids_of(&graph, None).is_empty() {
        assert!(
            t1.elapsed() < Duration::from_secs(3),
            "orphans live on: {:?}",
            pids_of(&graph, None)
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // The launcher's node died with it; the next run on the same graph cleans it up.
    let out = somnav()
        .args([
            "run",
            "config/sim.toml",
            "--graph",
            &graph,
            "--steps",
            "200",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (nodes, services) = residue(&graph);
    assert!(
        nodes.is_empty() && services.is_empty(),
        "left: {nodes:?} {services:?}"
    );
}

#[test]
fn status_from_another_terminal_shows_the_running_graph() {
    let graph = graph_name("status");
    let child = Launched::start(somnav().args(["run", "config/sim.toml", "--graph", &graph]));
    let t0 = Instant::now();
    let text = loop {
        let out = somnav()
            .args(["status", "--graph", &graph])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        if out.status.success() {
            break text;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "no status: {text}");
    };
    // The reader counts the processes were started with are the topology table's (this run
    // records, so the logger reads frames and actions too).
    let running = [
        Role::LAUNCHER,
        Role::LOGGER,
        Role::BODY,
        Role::SENSORY_MAP,
        Role::Q_LEARNER,
        Role::MOTOR,
    ];
    // What each process received is its node of the plan `somnav graph --json` prints.
    let out = somnav()
        .args(["graph", "config/sim.toml", "--json"])
        .output()
        .unwrap();
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let planned = |name: &str| -> somnav_node::args::NodePlan {
        let n = plan["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|n| n["name"] == name)
            .unwrap_or_else(|| panic!("no node {name} in {plan}"));
        // The launcher's side of the node (how it starts and supervises the process) is in
        // the plan only; the process gets the rest.
        let mut n = n.as_object().unwrap().clone();
        for launcher_only in ["program", "host", "cpus", "restart"] {
            assert!(n.remove(launcher_only).is_some(), "{name}: {launcher_only}");
        }
        serde_json::from_value(serde_json::Value::Object(n)).unwrap()
    };
    for (name, role) in [
        ("sim", Role::BODY),
        ("sensory-map", Role::SENSORY_MAP),
        ("q-learner", Role::Q_LEARNER),
        ("motor", Role::MOTOR),
        ("logger", Role::LOGGER),
    ] {
        let pid = pids_of(&graph, Some(name))[0];
        let mut got = somnav_tests::plan_of(pid).unwrap_or_else(|| panic!("{name}: no plan"));
        let mut want = planned(name);
        // The run's own values (where this run records) are this run's options, not those
        // `somnav graph` was given.
        for k in somnav_node::declare::run_keys::ALL {
            got.params.remove(k);
            want.params.remove(k);
        }
        // And the launcher's progress watch, which reads every per-step topic.
        let watch = usize::from(somnav::declared::topology().output(role).is_some());
        assert_eq!(
            got.readers,
            (somnav::declared::topology().readers(role, &running) + watch).max(1),
            "{name}"
        );
        assert_eq!(
            (
                &got.role,
                &got.readers,
                &got.inputs,
                &got.outputs,
                &got.params
            ),
            (
                &want.role,
                &want.readers,
                &want.inputs,
                &want.outputs,
                &want.params
            ),
            "{name}"
        );
        assert_eq!((got.graph.as_str(), got.seed), (graph.as_str(), Some(1)));
    }
    signal(child.id() as i32, libc::SIGINT);
    assert!(child.wait_within(RUN_LIMIT).0.success());
    assert!(text.contains(&format!("graph {graph}")), "{text}");
    for p in ["sim", "sensory-map", "q-learner", "motor"] {
        let line = text
            .lines()
            .find(|l| l.split_whitespace().next() == Some(p))
            .unwrap_or_else(|| panic!("no line for {p}: {text}"));
        assert!(line.ends_with("up"), "{line}");
    }
    let step: u64 = text
        .split("step ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    assert!(step > 0, "{text}");
    assert!(
        text.contains("  map 100  "),
        "the Neural Gas's size: {text}"
    );
}

#[test]
fn somnav_graph_prints_the_table_as_text_and_dot() {
    let out = somnav()
        .args(["graph", "config/sim.toml"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let order: Vec<&str> = text
        .lines()
        .skip(2)
        .take(5)
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert_eq!(
        order,
        ["logger", "motor", "q-learner", "sensory-map", "sim"],
        "{text}"
    );
    let line = |p: &str| {
        text.lines()
            .find(|l| l.trim_start().starts_with(p))
            .unwrap()
    };
    // The map and the logger, and the launcher's progress watch.
    assert!(line("sim ").ends_with("waits for 3 reader(s)"), "{text}");
    assert!(
        line("q-learner ").ends_with("waits for 4 reader(s)"),
        "{text}"
    );
    let frames = line("somnav/<graph>/sensor_frame");
    assert!(
        frames.contains("every step") && frames.ends_with("sim -> sensory-map, logger, client"),
        "{frames}"
    );
    assert!(
        line("somnav/<graph>/swap").contains("request-response"),
        "{text}"
    );
    // Without a logger, only the map (and the progress watch) reads the frames.
    let out = somnav()
        .args(["graph", "config/khepera.toml", "--no-record"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(!text.contains("  logger "), "{text}");
    assert!(
        line_of(&text, "khepera ").ends_with("waits for 2 reader(s)"),
        "{text}"
    );
    let out = somnav()
        .args(["graph", "config/sim.toml", "--dot"])
        .output()
        .unwrap();
    let dot = String::from_utf8_lossy(&out.stdout);
    assert!(
        dot.starts_with("digraph") && dot.trim_end().ends_with('}'),
        "{dot}"
    );
    for edge in [
        "\"sim\" -> \"sensory-map\" [label=\"sensor_frame\", style=bold]",
        "\"q-learner\" -> \"launcher\" [label=\"action\", style=bold]",
        "\"motor\" -> \"sim\" [label=\"wheel_command\", style=bold]",
    ] {
        assert!(dot.contains(edge), "{edge} in {dot}");
    }
    // A broken config is refused like `somnav check` refuses it.
    let out = somnav().args(["graph", "no/such.toml"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

fn line_of<'a>(text: &'a str, start: &str) -> &'a str {
    text.lines()
        .find(|l| l.trim_start().starts_with(start))
        .unwrap_or_else(|| panic!("no line {start:?} in {text}"))
}

#[test]
fn realtime_mode_runs_at_the_configured_rate() {
    let graph = graph_name("rt");
    let t0 = Instant::now();
    let out = somnav()
        .args([
            "run",
            "config/sim-realtime.toml",
            "--steps",
            "30",
            "--graph",
            &graph,
        ])
        .output()
        .unwrap();
    let took = t0.elapsed();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // 30 steps at 20 per second: at least 1.45 s (the first step starts at once).
    assert!(took >= Duration::from_millis(1450), "took {took:?}");
    assert!(
        took < Duration::from_secs(10),
        "took {took:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_graph_whose_config_file_is_deleted_runs_on_and_restarts_a_process_from_its_plan() {
    let dir = scratch("no-file");
    let graph = graph_name("nofile");
    let cfg = dir.join("sim.toml");
    std::fs::write(&cfg, somnav_tests::config_text("sim.toml")).unwrap();
    let pause = somnav_tests::Pause::new(&dir, 300);
    let child = Launched::start(
        somnav()
            .arg("run")
            .arg(&cfg)
            .args(["--graph", &graph, "--steps", "2000", "--no-record", "--out"])
            .arg(&dir)
            .arg("--state-dir")
            .arg(dir.join("state"))
            .args(pause.args()),
    );
    pause.reached(&graph);
    // As a `git checkout` of another branch would: the file is gone, then a process dies.
    std::fs::remove_file(&cfg).unwrap();
    let q = pids_of(&graph, Some("q-learner"));
    signal(q[0], libc::SIGKILL);
    pause.release();
    let (status, err) = child.wait_within(RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    assert!(err.contains("1 restarts"), "{err}");
    let t = Table::parse(&std::fs::read_to_string(dir.join("metrics.csv")).unwrap());
    t.assert_covers(1, 2000);
}

#[test]
fn a_pause_the_graph_cannot_hold_is_refused_before_anything_starts() {
    for (config, extra, said) in [
        (
            "config/sim.toml",
            "20",
            "step 20 is past the run's last (--steps 10)",
        ),
        ("config/sim.toml", "0", "steps count from 1"),
        ("config/khepera.toml", "5", "the pause holds the simulator"),
    ] {
        let out = somnav()
            .args(["run", config, "--steps", "10", "--no-record"])
            .args(["--pause-at", extra, "--pause-until", "/nonexistent/go"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{config}: {err}");
        let at = format!("--pause-at {extra}: ");
        assert!(err.contains(&at) && err.contains(said), "{err}");
    }
    // One without the other is a usage error too.
    let out = somnav()
        .args(["run", "config/sim.toml", "--pause-at", "5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn a_graph_that_stops_stepping_is_reported_and_its_recovery_too() {
    let dir = scratch("stall");
    let graph = graph_name("stall");
    let cfg = config_with(&dir, "stall_warn_s = 1.0", "");
    // Held at step 500 (a pause is no stall), so the Q-learner is stopped mid-run.
    let pause = somnav_tests::Pause::new(&dir, 500);
    let child = Launched::start(
        somnav()
            .arg("run")
            .arg(&cfg)
            .args(["--graph", &graph, "--steps", "30000", "--no-record"])
            .arg("--state-dir")
            .arg(dir.join("state"))
            .args(pause.args()),
    );
    // Once it steps, stop the Q-learner (SIGSTOP: alive, but it answers nothing) for 2.5 s.
    pause.reached(&graph);
    let q = pids_of(&graph, Some("q-learner"));
    assert_eq!(q.len(), 1, "{q:?}");
    signal(q[0], libc::SIGSTOP);
    pause.release();
    std::thread::sleep(Duration::from_millis(2500));
    signal(q[0], libc::SIGCONT);
    let (status, err) = child.wait_within(RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    // Named: the process that has the step's input and has not answered it.
    assert!(
        err.contains("launcher: no step for 1.0 s (last step")
            && err.contains(&format!(
                "the q-learner (pid {}) has the percept of step",
                q[0]
            )),
        "{err}"
    );
    let again: f64 = err
        .split("steps again after ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no recovery in: {err}"));
    assert!((2.0..10.0).contains(&again), "stalled {again} s");
    // Reported once, and the run still completed every step.
    assert_eq!(err.matches("no step for").count(), 1, "{err}");
    assert!(err.contains("graph step 30000 after"), "{err}");
}

#[test]
fn a_process_refuses_a_node_that_is_not_its_own() {
    // The plan of a realtime graph, as the launcher would hand it over.
    let out = somnav()
        .args([
            "graph",
            "config/sim-realtime.toml",
            "--json",
            "--graph",
            "refusing",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // A plan's node less what only the launcher reads (its program, CPUs, restart, and the
    // host it places it on).
    let node = |name: &str| {
        let mut n = plan["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|n| n["name"] == name)
            .unwrap_or_else(|| panic!("no {name} in {plan}"))
            .clone();
        for launcher_only in ["program", "cpus", "restart", "host"] {
            n.as_object_mut().unwrap().remove(launcher_only);
        }
        n
    };
    let sim_with = |n: &serde_json::Value| {
        std::process::Command::new(somnav_tests::bin_dir().join("somnav-sim"))
            .arg("--plan")
            .arg(n.to_string())
            .output()
            .unwrap()
    };
    let mut cases = vec![(node("q-learner"), "of role 'q-learner', not 'body'")];
    for graph in ["", "../../x/y"] {
        let mut n = node("sim");
        n["graph"] = graph.into();
        cases.push((n, "no graph name"));
    }
    // A pace no config may have (it panicked turning it into a period).
    for rate in [1e-300, -20.0] {
        let mut n = node("sim");
        n["params"]["rate_hz"] = rate.into();
        cases.push((n, "rate_hz"));
    }
    for (n, words) in cases {
        let out = sim_with(&n);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{words}: {err}");
        assert!(
            err.contains(words) && !err.contains("panicked"),
            "{words}: {err}"
        );
    }
}
