//! A graph does not depend on its files once it started (issue 41): every node of its plan
//! holds what its process needs — the world's text, the raw recording's description, the
//! Zenoh config — so a process restarted after its files went comes back as it was. And the
//! plan a run writes is the plan `somnav graph --json` prints for the same options.

use somnav_tests::{
    Launched, RUN_LIMIT, Table, config_text, graph_name, pids_of, root, scratch, signal, somnav,
    wait_for_step,
};
use std::path::{Path, PathBuf};

/// A realtime copy of config/sim.toml at `rate_hz` in `dir`, whose world is a copy of
/// world1 in `dir` too (the file the test deletes).
fn realtime_config(dir: &Path, rate_hz: u32) -> (PathBuf, PathBuf) {
    let world = dir.join("w.toml");
    std::fs::copy(root().join("config/worlds/world1.toml"), &world).unwrap();
    let shipped = root().join("config/worlds/world1.toml");
    let text = config_text("sim.toml")
        .replace(
            &format!("{:?}", shipped.display().to_string()),
            &format!("{:?}", world.display().to_string()),
        )
        .replace(
            "mode = \"lockstep\"",
            &format!("mode = \"realtime\"\nrate_hz = {rate_hz}"),
        );
    assert!(
        text.contains("w.toml") && text.contains("realtime"),
        "{text}"
    );
    let config = dir.join("graph.toml");
    std::fs::write(&config, text).unwrap();
    (config, world)
}

/// Kills each of `names` in graph `graph` with SIGKILL.
fn kill_each(graph: &str, names: &[&str]) {
    for name in names {
        let pids = pids_of(graph, Some(name));
        assert_eq!(pids.len(), 1, "{name}: {pids:?}");
        signal(pids[0], libc::SIGKILL);
    }
}

/// Every one of the `n` processes killed was restarted, by the launcher's count on stderr
/// `err` (a restart that failed would have ended the run).
fn restarted(err: &str, n: usize) {
    assert!(
        err.contains(&format!(", {n} restarts;")),
        "not {n} restarts: {err}"
    );
}

#[test]
fn a_realtime_run_and_its_replay_come_back_from_kills_with_their_files_deleted() {
    const STEPS: u64 = 1200;
    let dir = scratch("files-gone");
    let (config, world) = realtime_config(&dir, 100);
    let raw = dir.join("raw");
    let graph = graph_name("gone");
    let run = Launched::start(
        somnav()
            .arg("run")
            .arg(&config)
            .args([
                "--graph",
                &graph,
                "--seed",
                "4",
                "--steps",
                &STEPS.to_string(),
            ])
            .arg("--out")
            .arg(&dir)
            .arg("--state-dir")
            .arg(dir.join("state"))
            .arg("--record")
            .arg(dir.join("run.rrd"))
            .arg("--raw")
            .arg(&raw),
    );
    wait_for_step(&graph, 150);
    // As a `git checkout` of another branch would: the world file is gone, then every
    // process that read it, and the recorder, die.
    std::fs::remove_file(&world).unwrap();
    std::fs::remove_file(&config).unwrap();
    let victims = ["sim", "q-learner", "recorder", "logger"];
    kill_each(&graph, &victims);
    let (status, err) = run.wait_within(RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    restarted(&err, victims.len());
    let t = Table::parse(&std::fs::read_to_string(dir.join("metrics.csv")).unwrap());
    t.assert_covers(1, STEPS);

    // Its replay, at the recorded pace, following the log: the recording's description is
    // deleted, then the replayed body, the learner that follows the log and the recorder of
    // the replay die.
    // The world back in its place: a replay of a recording checks its world as its run did.
    std::fs::copy(root().join("config/worlds/world1.toml"), &world).unwrap();
    let again = dir.join("again");
    std::fs::create_dir_all(&again).unwrap();
    let replay_graph = graph_name("gone-replay");
    let replay = Launched::start(
        somnav()
            .arg("replay")
            .arg(&raw)
            .args(["--pace", "recorded", "--follow", "log", "--no-record"])
            .args(["--graph", &replay_graph])
            .arg("--state-dir")
            .arg(again.join("state"))
            .arg("--out")
            .arg(&again)
            .arg("--raw")
            .arg(again.join("raw")),
    );
    wait_for_step(&replay_graph, 150);
    std::fs::remove_file(raw.join(somnav_node::raw::META)).unwrap();
    let victims = ["replay", "q-learner", "recorder"];
    kill_each(&replay_graph, &victims);
    let (status, err) = replay.wait_within(RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    restarted(&err, victims.len());
    let t = Table::parse(&std::fs::read_to_string(again.join("metrics.csv")).unwrap());
    let last = t.rows.last().map_or(0, |r| r.0);
    assert!(last >= STEPS - 1, "the replay ended at step {last}");
    t.assert_covers(1, last);
    // The recording it made holds the replay's steps, its description written by the
    // recorder (its own file) and kept across its restart.
    let meta = somnav_node::raw::Meta::read(&again.join("raw"))
        .unwrap()
        .unwrap();
    assert_eq!(meta.graph, replay_graph);
}

#[test]
fn the_plan_a_run_writes_is_the_plan_somnav_graph_prints_for_the_same_options() {
    let dir = scratch("plan-json");
    let runs = dir.join("runs");
    let out = dir.join("out");
    let graph = graph_name("plan");
    let options = |c: &mut std::process::Command| {
        c.arg("config/sim.toml")
            .args(["--steps", "2000", "--graph", &graph, "--seed", "3"])
            .arg("--runs-dir")
            .arg(&runs)
            .arg("--out")
            .arg(&out)
            .arg("--no-record");
    };
    let mut run = somnav();
    run.arg("run");
    options(&mut run);
    let done = run.output().unwrap();
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    let written: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(runs.join(&graph).join("state/plan.json")).unwrap(),
    )
    .unwrap();
    let mut show = somnav();
    show.args(["graph", "--json"]);
    options(&mut show);
    let shown = show.output().unwrap();
    assert!(shown.status.success());
    let shown: serde_json::Value = serde_json::from_slice(&shown.stdout).unwrap();
    assert_eq!(written, shown);
    // What it says: the run's header, its nodes in start order, the body a swap starts.
    assert_eq!(
        (&written["graph"], &written["seed"], &written["steps"]),
        (&graph.as_str().into(), &3.into(), &2000.into())
    );
    let names: Vec<&str> = written["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["motor", "q-learner", "sensory-map", "sim"]);
    assert_eq!(written["swaps"][0]["name"], "khepera");
}

#[test]
fn a_schedule_of_ten_thousand_changes_reaches_every_process_whole() {
    // Each node carries the schedule: 10 000 changes are ~0.6 MB of config, past the
    // kernel's 128 KiB for one environment string, which once failed the spawn.
    let dir = scratch("big-plan");
    let mut tables = String::new();
    for i in 0..10_000u64 {
        let t = 0.05 + (i % 7) as f64 * 0.01;
        tables += &format!(
            "[[change]]\nat = {}\nset = {{ \"q_learner.temperature\" = {t:.2} }}\n",
            i + 2
        );
    }
    let config = somnav_tests::config_with(&dir, "mode = \"lockstep\"", &tables);
    let graph = graph_name("big-plan");
    let out = somnav()
        .arg("run")
        .arg(&config)
        .args(["--graph", &graph, "--steps", "300", "--no-record", "--out"])
        .arg(&dir)
        .arg("--state-dir")
        .arg(dir.join("state"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    // Applied at each step of the run, one row each; the rest said in one short line.
    let changes = std::fs::read_to_string(dir.join("changes.csv")).unwrap();
    assert_eq!(changes.lines().count(), 1 + 299, "{changes}");
    let said = err
        .lines()
        .find(|l| l.contains("the run ended before"))
        .unwrap_or_else(|| panic!("{err}"));
    assert!(
        said.contains("before 9701 of its scheduled changes"),
        "{said}"
    );
    assert!(
        said.ends_with("and 9696 more") && said.len() < 400,
        "{said}"
    );
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("state/plan.json")).unwrap())
            .unwrap();
    assert_eq!(plan["live"]["schedule"].as_array().unwrap().len(), 10_000);
}
