//! The record must not lie (issue 12): under load, stops and kills the graph writes each step
//! once under its own number or says it is missing, a restarted body goes on where the graph
//! is, and a graph's name, state, recording and output belong to one launcher.

use somnav_sim::RobotSpec;
use somnav_tests::{
    Pause, Table, graph_name, in_process_csv, pids_of, residue, scratch, signal, somnav,
};
use std::path::Path;
use std::process::{Child, Stdio};
use std::sync::OnceLock;
use std::time::Duration;

/// The deterministic run of `config/sim.toml` with seed 7: what every row must equal.
fn reference() -> &'static Table {
    static T: OnceLock<Table> = OnceLock::new();
    T.get_or_init(|| Table::parse(&in_process_csv("config/sim.toml", 7, 20_000)))
}

/// Starts `somnav run config/sim.toml --seed 7` of graph `graph` to `steps`, metrics into
/// `dir`, plus `extra`.
fn launch(graph: &str, dir: &Path, steps: u64, extra: &[impl AsRef<std::ffi::OsStr>]) -> Child {
    somnav()
        .args(["run", "config/sim.toml", "--seed", "7", "--graph", graph])
        .args(["--steps", &steps.to_string(), "--out"])
        .arg(dir)
        .arg("--state-dir")
        .arg(dir.join("state"))
        .args(extra)
        .stderr(Stdio::piped())
        .spawn()
        .expect("start somnav run")
}

/// The launcher arguments `extra` and those of `pause`.
fn with(extra: &[&str], pause: &Pause) -> Vec<std::ffi::OsString> {
    let mut v: Vec<std::ffi::OsString> = extra.iter().map(Into::into).collect();
    v.extend(pause.args());
    v
}

/// Waits for the launcher; its stderr, after asserting it succeeded.
fn finish(mut child: Child) -> String {
    let status = child.wait().expect("wait for somnav");
    let err = std::io::read_to_string(child.stderr.take().expect("stderr")).unwrap_or_default();
    assert!(status.success(), "{status}: {}", tail(&err));
    err
}

/// The end of a launcher's stderr (its progress line is long).
fn tail(err: &str) -> String {
    let lines: Vec<&str> = err.lines().collect();
    lines[lines.len().saturating_sub(15)..].join("\n")
}

/// Asserts every row of `got` equals the deterministic run's row of the same step, where its
/// 100-step window spans no gap; returns how many rows were compared.
fn assert_rows_true(got: &Table) -> usize {
    let want: std::collections::HashMap<u64, &Vec<String>> =
        reference().rows.iter().map(|(s, f)| (*s, f)).collect();
    let clear = |k: u64| got.gaps.iter().all(|&(g, n)| g > k || g + n - 1 + 99 < k);
    let mut compared = 0;
    for (step, fields) in got.rows.iter().filter(|(s, _)| clear(*s)) {
        let w = want
            .get(step)
            .unwrap_or_else(|| panic!("no reference row {step}"));
        assert_eq!(&fields, w, "row of step {step}");
        compared += 1;
    }
    compared
}

#[test]
fn a_stopped_launcher_writes_gap_rows_and_never_renumbers() {
    let dir = scratch("stopped-launcher");
    let graph = graph_name("stopl");
    let pause = Pause::new(&dir, 2000);
    let child = launch(&graph, &dir, 20_000, &with(&["--no-record"], &pause));
    pause.reached(&graph);
    // Stopped for 3 s while the graph goes on: its reader of the decisions overflows.
    signal(child.id() as i32, libc::SIGSTOP);
    pause.release();
    std::thread::sleep(Duration::from_secs(3));
    signal(child.id() as i32, libc::SIGCONT);
    let err = finish(child);
    let t = Table::parse(&std::fs::read_to_string(dir.join("metrics.csv")).unwrap());
    t.assert_covers(1, 20_000);
    assert!(
        !t.gaps.is_empty(),
        "a 3 s stop missed nothing? {}",
        tail(&err)
    );
    let compared = assert_rows_true(&t);
    assert!(compared > 2000, "{compared} rows compared");
    // The summary's counts add up to the table's.
    assert!(
        err.contains(&format!(
            "saw {} steps, missed {} in {} gaps",
            t.rows.len(),
            t.missing(),
            t.gaps.len()
        )),
        "{}",
        tail(&err)
    );
}

#[test]
fn two_graphs_at_once_each_write_every_step_under_its_own_number() {
    let (da, db) = (scratch("twice-a"), scratch("twice-b"));
    let (ga, gb) = (graph_name("twa"), graph_name("twb"));
    let a = launch(&ga, &da, 8000, &["--no-record"]);
    let b = launch(&gb, &db, 8000, &["--no-record"]);
    finish(a);
    finish(b);
    for dir in [da, db] {
        let t = Table::parse(&std::fs::read_to_string(dir.join("metrics.csv")).unwrap());
        t.assert_covers(1, 8000);
        assert_rows_true(&t);
    }
}

#[test]
fn a_second_launch_with_the_graph_recording_or_output_of_a_running_one_is_refused() {
    let dir = scratch("owned");
    let graph = graph_name("owned");
    let rrd = dir.join("run.rrd");
    // Held at step 100 for as long as the test needs it; stopped by the test.
    let pause = Pause::new(&dir, 100);
    let first = launch(
        &graph,
        &dir,
        1_000_000,
        &with(&["--record", rrd.to_str().unwrap()], &pause),
    );
    pause.reached(&graph);
    let pid = first.id();
    let refused = |args: &[&str], what: &str| {
        let out = somnav()
            .args(["run", "config/sim.toml", "--steps", "10"])
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(what), "{args:?}: {err}");
        assert!(
            err.contains(&format!("pid {pid}")) && err.contains(&format!("kill -INT {pid}")),
            "names the running launcher and how to stop it: {err}"
        );
    };
    let other = scratch("owned-other");
    refused(
        &["--graph", &graph, "--no-record"],
        &format!("graph '{graph}'"),
    );
    refused(
        &[
            "--record",
            rrd.to_str().unwrap(),
            "--out",
            other.to_str().unwrap(),
        ],
        "the recording",
    );
    refused(
        &["--no-record", "--out", dir.to_str().unwrap()],
        "the --out folder",
    );
    refused(
        &[
            "--no-record",
            "--state-dir",
            dir.join("state").to_str().unwrap(),
        ],
        "the state folder",
    );
    // Nothing of the refused launches reached the first graph: it runs on undisturbed.
    assert_eq!(
        pids_of(&graph, None).len(),
        5,
        "{:?}",
        pids_of(&graph, None)
    );
    signal(pid as i32, libc::SIGINT);
    let err = finish(first);
    assert!(err.contains(" 0 restarts"), "{}", tail(&err));
    // Once it has ended, the name is free again.
    let again = somnav()
        .args([
            "run",
            "config/sim.toml",
            "--steps",
            "20",
            "--no-record",
            "--graph",
            &graph,
        ])
        .output()
        .unwrap();
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    let (nodes, services) = residue(&graph);
    assert!(
        nodes.is_empty() && services.is_empty(),
        "{nodes:?} {services:?}"
    );
}

#[test]
fn a_body_killed_mid_run_goes_on_from_its_step_and_pose() {
    const STEPS: u64 = 20_000;
    let dir = scratch("kill-body");
    let graph = graph_name("killb");
    let rrd = dir.join("run.rrd");
    // Held at step 2000 for the kill, which then falls mid-run on any machine.
    let pause = Pause::new(&dir, 2000);
    let child = launch(
        &graph,
        &dir,
        STEPS,
        &with(&["--record", rrd.to_str().unwrap()], &pause),
    );
    pause.reached(&graph);
    let pids = pids_of(&graph, Some("sim"));
    assert_eq!(pids.len(), 1, "{pids:?}");
    signal(pids[0], libc::SIGKILL);
    pause.release();
    let err = finish(child);
    assert!(err.contains("sim exited"), "{}", tail(&err));
    // The run is the deterministic one, step for step: nothing lost, nothing repeated.
    let t = Table::parse(&std::fs::read_to_string(dir.join("metrics.csv")).unwrap());
    t.assert_covers(1, STEPS);
    assert!(t.gaps.is_empty(), "{:?}", t.gaps);
    assert_eq!(assert_rows_true(&t) as u64, STEPS);
    // The recording's steps only go forward, and the robot never jumps.
    let poses = somnav_tests::rrd_poses(&rrd, "/world/robot");
    assert!(poses.len() as u64 >= STEPS, "{} poses", poses.len());
    let reach = RobotSpec::default().max_move() + 1e-3;
    for w in poses.windows(2) {
        let ((s0, x0, y0), (s1, x1, y1)) = (w[0], w[1]);
        assert_eq!(s1, s0 + 1, "step {s1} recorded after step {s0}");
        let d = (x1 - x0).hypot(y1 - y0);
        assert!(
            d <= reach,
            "the robot jumped {d:.2} cm from step {s0} to {s1}"
        );
    }
}

#[test]
fn a_killed_launcher_started_again_with_resume_writes_every_step_once() {
    let dir = scratch("kill-launcher");
    let graph = graph_name("killl");
    let pause = Pause::new(&dir, 4000);
    let mut first = launch(&graph, &dir, 12_000, &with(&["--no-record"], &pause));
    pause.reached(&graph);
    signal(first.id() as i32, libc::SIGKILL);
    let _ = first.wait();
    // Its processes go with it (PR_SET_PDEATHSIG).
    somnav_tests::wait_until(
        "the graph's processes outlived their launcher",
        Duration::from_secs(10),
        Duration::from_millis(20),
        || pids_of(&graph, None).is_empty(),
    );
    let err = finish(launch(&graph, &dir, 12_000, &["--no-record", "--resume"]));
    assert!(err.contains("goes on after step"), "{}", tail(&err));
    let t = Table::parse(&std::fs::read_to_string(dir.join("metrics.csv")).unwrap());
    t.assert_covers(1, 12_000);
    // The body went on from its journal, the learners from their checkpoints: the restart
    // costs at most the steps between the last row written and the body's journal.
    assert!(
        t.missing() < 1000,
        "{} steps missing: {:?}",
        t.missing(),
        t.gaps
    );
    let (nodes, services) = residue(&graph);
    assert!(
        nodes.is_empty() && services.is_empty(),
        "{nodes:?} {services:?}"
    );
}

#[test]
fn a_node_that_floods_its_output_fills_neither_the_terminal_nor_the_disk() {
    // 20 MB of lines at once (a node printing 10 MB per start had grown the launcher's log
    // to 6.5 GB in 30 s); `exec sleep`: the node itself then waits to be stopped.
    let dir = scratch("loud-node");
    let cfg = dir.join("loud.toml");
    let text = somnav_tests::config_text("sim-realtime.toml");
    std::fs::write(
        &cfg,
        format!(
            "{text}\n[[node]]\nname = \"loud\"\ncommand = [\"sh\", \"-c\", \"yes 'spam spam \
             spam' | head -c 20000000; exec sleep 1000\"]\n"
        ),
    )
    .unwrap();
    let state = dir.join("state");
    // Long enough (realtime, 3 s) for the node to have printed all of it.
    let run = somnav_tests::Launched::start(
        somnav()
            .arg("run")
            .arg(&cfg)
            .args(["--steps", "60", "--seed", "7", "--no-record"])
            .arg("--state-dir")
            .arg(&state),
    );
    let (status, err) = run.wait_within(somnav_tests::RUN_LIMIT);
    assert!(status.success(), "{err}");
    assert!(
        err.len() < 64 << 10,
        "{} bytes on the launcher's stderr",
        err.len()
    );
    let shown = err.matches("[loud] spam spam spam").count();
    assert!((1..=100).contains(&shown), "{shown} lines shown");
    let log = state.join("loud.log");
    let sizes: Vec<u64> = [log.clone(), log.with_extension("log.1")]
        .iter()
        .map(|p| std::fs::metadata(p).map_or(0, |m| m.len()))
        .collect();
    assert!(sizes.iter().sum::<u64>() <= 2 << 20, "{sizes:?}");
    assert!(sizes[1] > 0, "never rotated: {sizes:?}");
    let said = err
        .lines()
        .find(|l| l.contains("[[node]] loud printed "))
        .unwrap_or_else(|| panic!("no count of the node's lines: {err}"));
    assert!(
        said.contains("not shown here: its output is in") && said.contains("loud.log"),
        "{said}"
    );
}

#[test]
fn a_node_that_dies_before_it_subscribes_is_counted_out_and_the_run_completes() {
    // Its writer (the Q-learner, for `action`) waits for it as for any reader: once it is
    // gone, it waits no longer than READERS_WINDOW, before the launcher reports a stall.
    let dir = scratch("dead-node");
    let cfg = dir.join("dead-node.toml");
    let text = somnav_tests::config_text("sim.toml");
    std::fs::write(
        &cfg,
        format!("{text}\n[[node]]\nname = \"dead\"\ncommand = [\"false\"]\nreads = [\"action\"]\n"),
    )
    .unwrap();
    let run = somnav_tests::Launched::start(
        somnav()
            .arg("run")
            .arg(&cfg)
            .args(["--steps", "300", "--seed", "7", "--no-record", "--out"])
            .arg(&dir)
            .arg("--state-dir")
            .arg(dir.join("state")),
    );
    let (status, err) = run.wait_within(somnav_tests::RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    assert!(
        err.contains("[[node]] dead exited (exit status: 1); the run goes on without it"),
        "{err}"
    );
    assert!(
        err.contains("somnav-q-learner: 3 of the 4 readers of 'action' came within 5 s"),
        "{err}"
    );
    // Counted out before the stall window (10 s): no process is blamed for it.
    assert!(!err.contains("no step for"), "{err}");
    let t = Table::parse(&std::fs::read_to_string(dir.join("metrics.csv")).unwrap());
    t.assert_covers(1, 300);
    assert_eq!(t.missing(), 0);
}

#[test]
fn a_program_in_a_roles_place_that_ends_or_hangs_is_named_and_fails_the_run() {
    let dir = scratch("role-program");
    let text = somnav_tests::config_text("sim.toml");
    let run = |name: &str, table: &str| {
        let cfg = dir.join(format!("{name}.toml"));
        std::fs::write(&cfg, format!("{text}\n[processes.q-learner]\n{table}\n")).unwrap();
        let out = dir.join(name);
        let run = somnav_tests::Launched::start(
            somnav()
                .arg("run")
                .arg(&cfg)
                .args(["--steps", "300", "--no-record", "--out"])
                .arg(&out)
                .arg("--state-dir")
                .arg(out.join("state")),
        );
        run.wait_within(somnav_tests::RUN_LIMIT)
    };
    // One that ends at once, though with success: the run of 300 steps ends short, exit 1.
    let (status, err) = run("ends", "command = [\"true\"]");
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("error: q-learner exited (exit status: 0) at step 0 of 300"),
        "{err}"
    );
    // One that never answers, with hang_s: named as the holder of the step, killed each
    // time, until its restarts are used up.
    let (status, err) = run("hangs", "command = [\"sleep\", \"1000\"]\nhang_s = 1");
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("the q-learner (pid ") && err.contains("held the percept of step 1"),
        "{err}"
    );
    assert!(err.contains("(max_restarts)"), "{err}");
    assert!(
        !err.contains("sensory-map ("),
        "the sensory map was blamed: {err}"
    );
}
