//! Live parameters (issue 31): a `[[change]]` schedule applied by the processes that own its
//! keys, at their steps, exactly as the in-process runner applies it; kept through a kill;
//! and `somnav set` / `somnav get` on a running graph held at a step: each change checked as
//! the config is, applied exactly at the step asked for, recorded, and replayed exactly;
//! across a restart, and a Python node's own keys.

use somnav::GraphConfig;
use somnav_experiments::Agent;
use somnav_node::payload::{LiveChange, LiveKind};
use somnav_sim::World;
use somnav_tests::{
    Launched, Pause, RUN_LIMIT, Robot, Table, assert_same_csv, config_with, graph_name,
    in_process_csv, khepera_config, launch, pids_of, replay_to as replay, rrd_script,
    run_config_to, said_by, scratch, signal, somnav, start_robot, wait_for_step,
};
use std::ffi::OsString;
use std::path::Path;

/// Changes of every learner's kind: the temperature and the map's rate, a freeze and a thaw,
/// another evaluation and selector.
const SCHEDULE: &str = r#"
[[change]]
at = 400
set = { "q_learner.temperature" = 0.05, "sensory_map.neural_gas.eta" = 0.1 }

[[change]]
at = 900
set = { "learning.frozen" = true }

[[change]]
at = 1400
set = { "learning.frozen" = false, "q_learner.evaluation" = "min", "q_learner.selector" = "max" }
"#;

#[test]
fn a_lockstep_graph_with_a_change_schedule_gives_the_in_process_metrics_byte_for_byte() {
    let dir = scratch("live-schedule");
    let graph = graph_name("livesched");
    let cfg = config_with(&dir, "mode = \"lockstep\"", SCHEDULE);
    let err = run_config_to(&cfg, &dir, &graph, 2000, 7, &["--no-record".as_ref()]);
    // Each change announced by its owner at its step (the event log, and so the recording).
    for line in [
        "q_learner.temperature = 0.05 from step 400",
        "sensory_map.neural_gas.eta = 0.1 from step 400",
        "learning.frozen = true from step 900",
        "q_learner.selector = \"max\" from step 1400",
    ] {
        assert!(err.contains(line), "{line}: {err}");
    }
    // And in changes.csv, at the first step that ran with each.
    assert_eq!(
        std::fs::read_to_string(dir.join("changes.csv")).unwrap(),
        "step,key,value,due,source\n\
         400,q_learner.temperature,0.05,400,[[change]]\n\
         400,sensory_map.neural_gas.eta,0.1,400,[[change]]\n\
         900,learning.frozen,true,900,[[change]]\n\
         1400,learning.frozen,false,1400,[[change]]\n\
         1400,q_learner.evaluation,\"\"\"min\"\"\",1400,[[change]]\n\
         1400,q_learner.selector,\"\"\"max\"\"\",1400,[[change]]\n"
    );
    let got = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let cfg_s = cfg.to_str().unwrap();
    assert_same_csv(&got, &in_process_csv(cfg_s, 7, 2000));
    // And the schedule did something: the run without it is the same up to step 399 only.
    let plain = config_with(&scratch("live-plain"), "mode = \"lockstep\"", "");
    let without = Table::parse(&in_process_csv(plain.to_str().unwrap(), 7, 2000));
    let with = Table::parse(&got);
    let first_apart = with
        .rows
        .iter()
        .zip(&without.rows)
        .find(|(a, b)| a != b)
        .map(|(a, _)| a.0);
    assert!(first_apart.is_some_and(|s| s >= 400), "{first_apart:?}");
}

#[test]
fn a_q_learner_killed_after_a_freeze_comes_back_frozen() {
    let dir = scratch("live-kill");
    let graph = graph_name("livekill");
    let cfg = config_with(
        &dir,
        "mode = \"lockstep\"",
        "[[change]]\nat = 200\nset = { \"learning.frozen\" = true }\n",
    );
    // Held at step 600, after the checkpoint of step 500 (which holds the change), for the kill.
    let pause = Pause::new(&dir, 600);
    let mut args: Vec<OsString> = ["--steps", "1000", "--seed", "5", "--no-record"]
        .map(Into::into)
        .to_vec();
    args.extend(pause.args());
    let child = launch(&cfg, &graph, &dir, &args);
    pause.reached(&graph);
    let q = pids_of(&graph, Some("q-learner"));
    assert_eq!(q.len(), 1, "{q:?}");
    signal(q[0], libc::SIGKILL);
    pause.release();
    let (status, err) = child.wait_within(RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    assert!(err.contains("1 restarts"), "{err}");
    // Frozen from step 200 on, before and after the restart: the Q-values the run ends with
    // are those of the in-process run, which learnt steps 1-199 only. A learner that came back
    // with the config's values would have learnt again from step 600.
    let ckpt: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("state/q_learner.json")).unwrap())
            .unwrap();
    let rows: Vec<(u32, [f32; 4])> = serde_json::from_value(ckpt["state"]["rows"].clone()).unwrap();
    let run = GraphConfig::load(&cfg).unwrap().run_config();
    let mut agent = Agent::new(&run, World::load(&run.world).unwrap(), 5).unwrap();
    agent.run_scheme(&run, 1000, |_, _, _| {});
    assert_eq!(rows, agent.motor().q_rows());
    assert_eq!(ckpt["state"]["live"][0]["change"]["key"], "learning.frozen");
}

/// Every file of `dir` with its size and modification time.
fn listing(dir: &Path) -> Vec<(String, u64, std::time::SystemTime)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            let m = e.metadata().unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                m.len(),
                m.modified().unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn a_recorded_schedule_replays_exactly_and_a_what_if_reports_where_it_leaves_the_run() {
    let dir = scratch("live-replay");
    let cfg = config_with(&dir, "mode = \"lockstep\"", SCHEDULE);
    let raw = dir.join("raw");
    let graph = graph_name("livereplay");
    let rec = dir.join("recorded");
    run_config_to(
        &cfg,
        &rec,
        &graph,
        1600,
        3,
        &["--no-record".as_ref(), "--raw".as_ref(), raw.as_os_str()],
    );
    let before = listing(&raw);
    // The recorded config carries the schedule: the replay applies it at the same steps.
    let (ok, err) = replay(&raw, &dir.join("again"), &graph_name("liveagain"), &[]);
    assert!(ok, "{err}");
    assert!(
        err.contains("the graph's action equals the recorded one at all"),
        "{err}"
    );
    // What if the maps had been frozen at step 600 instead of 900?
    let (ok, err) = replay(
        &raw,
        &dir.join("what-if"),
        &graph_name("livewhatif"),
        &["--set", "learning.frozen=true@600"],
    );
    assert!(ok, "{err}");
    let what = "what-if (learning.frozen = true from step 600): ";
    let left = err
        .lines()
        .find_map(|l| {
            let i = l.find("the graph leaves the recorded run at step ")? + 42;
            l[i..].split(':').next()?.parse::<u64>().ok()
        })
        .unwrap_or_else(|| panic!("no step where it leaves the run: {err}"));
    assert!(left >= 600, "{left}: {err}");
    assert!(err.contains(what), "{err}");
    assert!(err.contains("decisions checked, first at step"), "{err}");
    assert_eq!(listing(&raw), before, "the recording is left as it was");
    // A what-if's value is checked with the recorded schedule, as a config's is.
    let (ok, err) = replay(
        &raw,
        &dir.join("bad"),
        &graph_name("livebad"),
        &["--set", "learning.frozen=true@900"],
    );
    assert!(!ok);
    assert!(
        err.contains("--set: two changes of learning.frozen at step 900; keep one"),
        "{err}"
    );
}

/// `somnav ARGS` on graph `graph`: (success, stdout and stderr).
fn ask(graph: &str, args: &[&str]) -> (bool, String) {
    said_by(somnav().args(args).args(["--graph", graph]))
}

#[test]
fn changes_asked_of_a_held_graph_apply_at_their_steps_are_recorded_and_replay_exactly() {
    let dir = scratch("live-set");
    let graph = graph_name("liveset");
    let cfg = config_with(&dir, "mode = \"lockstep\"", "");
    let raw = dir.join("raw");
    // Held at step 300 while the changes are asked.
    let pause = Pause::new(&dir, 300);
    let mut args: Vec<OsString> = ["--steps", "1200", "--seed", "4", "--no-record"]
        .map(Into::into)
        .to_vec();
    args.extend(["--raw".into(), raw.clone().into()]);
    args.extend(pause.args());
    let child = launch(&cfg, &graph, &dir, &args);
    pause.reached(&graph);
    let (ok, said) = ask(
        &graph,
        &["set", "q_learner.temperature", "0.01", "--at", "302"],
    );
    assert!(ok, "{said}");
    assert!(said.contains("queued: applies from step 302"), "{said}");
    let (ok, said) = ask(&graph, &["set", "learning.frozen", "true", "--at", "602"]);
    assert!(ok, "{said}");
    // Each refusal in the config's own words, and nothing applied.
    for (args, words) in [
        (
            &["set", "q_learner.alpha", "7"][..],
            "q_learner.alpha = 7 must be in (0, 1]",
        ),
        (
            &["set", "sensory_map.kind", "gng"],
            "sensory_map.kind cannot change live",
        ),
        (
            &["set", "q_learner.alpha", "nan"],
            "q_learner.alpha = nan or inf",
        ),
        (&["set", "q_learner.alfa", "0.2"], "q_learner.alfa"),
        (
            &["set", "learning.frozen", "false", "--at", "602"],
            "two changes of learning.frozen at step 602; keep one",
        ),
        (
            &["set", "q_learner.alpha", "0.2", "--at", "100"],
            "step 100 has passed: the graph is at step 301",
        ),
        // A value is the whole argument (the table after the newline was dropped).
        (
            &["set", "q_learner.alpha", "0.3\n[hosts.x]\nruns = []"],
            "holds a control character",
        ),
        (
            &[
                "set",
                "learning.frozen",
                "true",
                "--at",
                "18446744073709551615",
            ],
            "a step is at most 9223372036854775807",
        ),
    ] {
        let (ok, said) = ask(&graph, args);
        assert!(!ok, "{args:?} was taken: {said}");
        assert!(said.contains(words), "{args:?}: {said}");
    }
    let (ok, said) = ask(&graph, &["get", "q_learner"]);
    assert!(ok, "{said}");
    assert!(said.contains("q_learner.alpha"), "{said}");
    assert!(said.contains("config"), "{said}");
    assert!(!said.contains("learning.frozen"), "{said}");
    // Due after the run's end: taken, and said at the end.
    let (ok, said) = ask(
        &graph,
        &["set", "q_learner.temperature", "0.02", "--at", "5000"],
    );
    assert!(ok, "{said}");
    // An order a program of this user's writes onto the topic itself, not through the
    // launcher: its owner applies it, so the record must hold it (it held nothing).
    let stranger = somnav_node::Node::open(&graph, "stranger", somnav_node::Role::CLIENT).unwrap();
    let out = stranger.publisher::<LiveChange>().unwrap();
    let mut order = LiveChange::new(LiveKind::ORDER, 0x5eed_0001, "stranger", "");
    assert!(order.set_change("q_learner.alpha", "0.5"));
    order.at = 902;
    out.send(order).unwrap();
    pause.release();
    let (status, err) = child.wait_within(RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    assert!(
        err.contains("q_learner.temperature = 0.01 from step 302"),
        "{err}"
    );
    assert!(
        err.contains("learning.frozen = true from step 602"),
        "{err}"
    );
    assert!(
        err.contains("an order this launcher did not send") && err.contains("q_learner.alpha"),
        "{err}"
    );
    assert!(
        err.contains("the run ended before 1 of its scheduled changes: q_learner.temperature = 0.02 at step 5000 (somnav set"),
        "{err}"
    );
    drop(out);
    drop(stranger);
    // One row each, at the step asked for, with who asked — the stranger's order too.
    let rows: Vec<String> = std::fs::read_to_string(dir.join("changes.csv"))
        .unwrap()
        .lines()
        .map(|l| l.split(" (").next().unwrap_or(l).to_string())
        .collect();
    assert_eq!(
        rows,
        [
            "step,key,value,due,source",
            "302,q_learner.temperature,0.01,302,somnav set",
            "602,learning.frozen,true,602,somnav set",
            "902,q_learner.alpha,0.5,902,an order this launcher did not send",
        ]
    );
    // The graph ran as the same changes scheduled in the config run in one process.
    let scheduled = config_with(
        &scratch("live-set-schedule"),
        "mode = \"lockstep\"",
        "[[change]]\nat = 302\nset = { \"q_learner.temperature\" = 0.01 }\n\
         [[change]]\nat = 602\nset = { \"learning.frozen\" = true }\n\
         [[change]]\nat = 902\nset = { \"q_learner.alpha\" = 0.5 }\n",
    );
    let got = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_same_csv(&got, &in_process_csv(scheduled.to_str().unwrap(), 4, 1200));
    // The raw recording keeps the changes: its replay applies them at their steps.
    let (ok, err) = replay(&raw, &dir.join("again"), &graph_name("livesetagain"), &[]);
    assert!(ok, "{err}");
    assert!(
        err.contains("the final checkpoints equal the recorded run's byte for byte"),
        "{err}"
    );
    // A graph that has stopped takes no change.
    let (ok, said) = ask(&graph, &["set", "learning.frozen", "false"]);
    assert!(!ok);
    assert!(said.contains("not running"), "{said}");
}

/// The step of an answer "… applied from step N".
fn applied_from(said: &str) -> u64 {
    said.split("applied from step ")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no step in {said:?}"))
}

#[test]
fn a_realtime_run_on_the_emulated_khepera_is_steered_live_and_the_recording_shows_it() {
    let dir = scratch("live-khepera");
    let graph = graph_name("livekhepera");
    let tty = dir.join("tty");
    let mut emu = start_robot(
        Robot::Emulator,
        &["--link", tty.to_str().unwrap(), "--speedup", "20"],
    );
    // 100 steps a second: the changes are asked while it runs, once it passed steps 300 and
    // 600 (the answers say from which step each applies), and it is stopped 200 steps later.
    let cfg = khepera_config(&dir, &tty);
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(&cfg, text.replace("rate_hz = 500.0", "rate_hz = 100.0")).unwrap();
    let (rrd, raw) = (dir.join("run.rrd"), dir.join("raw"));
    let args: Vec<OsString> = vec![
        "--steps".into(),
        "5000".into(),
        "--record".into(),
        rrd.clone().into(),
        "--raw".into(),
        raw.clone().into(),
    ];
    let child = launch(&cfg, &graph, &dir, &args);
    wait_for_step(&graph, 300);
    let (ok, said) = ask(&graph, &["set", "q_learner.temperature", "0.01"]);
    assert!(ok, "{said}");
    let cooled = applied_from(&said);
    eprintln!("{said}");
    wait_for_step(&graph, 600);
    let (ok, said) = ask(&graph, &["set", "learning.frozen", "true"]);
    assert!(ok, "{said}");
    let frozen = applied_from(&said);
    eprintln!("{said}");
    // 200 frozen steps, then a stop (a frozen, nearly greedy robot may stall on a wall for
    // good, each step then slow: the steps after the freeze are counted, not timed).
    wait_for_step(&graph, frozen + 200);
    signal(child.id() as i32, libc::SIGINT);
    let (status, err) = child.wait_within(RUN_LIMIT);
    emu.child.kill().unwrap();
    emu.child.wait().unwrap();
    assert!(status.success(), "{status}: {err}");
    assert!(
        cooled > 300 && frozen > cooled.max(600),
        "{cooled} {frozen}"
    );
    // The recording, read by the stock rerun-sdk: both changes at their steps.
    let mut live = Vec::new();
    let mut choices: Vec<(u64, u32, f64, Vec<f64>)> = Vec::new();
    for l in rrd_script("rrd_live.py", &rrd).lines() {
        let f: Vec<&str> = l.split('\t').collect();
        match f[0] {
            "live" => live.push((
                f[1].to_string(),
                f[2].parse::<u64>().unwrap(),
                f[3].to_string(),
            )),
            _ => choices.push((
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
                f[3].parse().unwrap(),
                f[4..].iter().map(|v| v.parse().unwrap()).collect(),
            )),
        }
    }
    assert!(
        live.contains(&("learning.frozen".into(), 0, "0.0".into())),
        "{live:?}"
    );
    assert!(
        live.contains(&("learning.frozen".into(), frozen, "1.0".into())),
        "{live:?}"
    );
    assert!(
        live.contains(&("q_learner.temperature".into(), cooled, "0.01".into())),
        "{cooled}: {live:?}"
    );
    // The temperature is 0.01 from the step it was set, annealed before.
    for (step, _, t, _) in &choices {
        if *step >= cooled && *step < frozen {
            assert!(*t <= 0.0100001, "step {step}: T = {t}");
        } else if *step < cooled {
            assert!(*t > 0.0100001, "step {step}: T = {t}");
        }
    }
    // Frozen: every neuron's Q-values are the same each time it wins after the freeze; before
    // it, some changed.
    let rows_of = |from: u64, to: u64| {
        let mut seen: std::collections::BTreeMap<u32, Vec<Vec<f64>>> = Default::default();
        for (step, w, _, q) in choices.iter().filter(|c| c.0 >= from && c.0 < to) {
            let _ = step;
            seen.entry(*w).or_default().push(q.clone());
        }
        seen
    };
    let after = rows_of(frozen + 1, u64::MAX);
    assert!(
        after.values().map(Vec::len).sum::<usize>() >= 199,
        "{after:?}"
    );
    for (w, rows) in &after {
        assert!(
            rows.windows(2).all(|p| p[0] == p[1]),
            "neuron {w}: {rows:?}"
        );
    }
    let before = rows_of(1, cooled);
    assert!(
        before
            .values()
            .any(|rows| rows.windows(2).any(|p| p[0] != p[1]))
    );
    // Both in changes.csv at their steps, and the raw replay ends with the run's checkpoints.
    let csv = std::fs::read_to_string(dir.join("changes.csv")).unwrap();
    assert!(csv.contains(&format!(
        "\n{cooled},q_learner.temperature,0.01,{cooled},somnav set"
    )));
    assert!(csv.contains(&format!(
        "\n{frozen},learning.frozen,true,{frozen},somnav set"
    )));
    let (ok, err) = replay(
        &raw,
        &dir.join("again"),
        &graph_name("livekheperaagain"),
        &[],
    );
    assert!(ok, "{err}");
    assert!(
        err.contains("the final checkpoints equal the recorded run's byte for byte"),
        "{err}"
    );
}

#[test]
fn a_q_learner_killed_after_changes_were_asked_comes_back_with_them_applied_once() {
    let dir = scratch("live-set-kill");
    let graph = graph_name("livesetkill");
    let cfg = config_with(&dir, "mode = \"lockstep\"", "");
    // A freeze asked for step 302 while held at 300; then, held at 500 (after the checkpoint
    // of step 500, which holds the freeze), another α asked for step 502, and the kill.
    let (first, second) = (Pause::new(&dir, 300), Pause::new(&dir, 500));
    let mut args: Vec<OsString> = ["--steps", "1000", "--seed", "6", "--no-record"]
        .map(Into::into)
        .to_vec();
    args.extend(first.args());
    args.extend(second.args());
    let child = launch(&cfg, &graph, &dir, &args);
    first.reached(&graph);
    let (ok, said) = ask(&graph, &["set", "learning.frozen", "true", "--at", "302"]);
    assert!(ok, "{said}");
    first.release();
    second.reached(&graph);
    let (ok, said) = ask(&graph, &["set", "q_learner.alpha", "0.2", "--at", "502"]);
    assert!(ok, "{said}");
    let q = pids_of(&graph, Some("q-learner"));
    assert_eq!(q.len(), 1, "{q:?}");
    signal(q[0], libc::SIGKILL);
    // The launcher sends both orders again until the new q-learner has answered each: the
    // freeze it knows from its checkpoint, the α it queues again.
    let t0 = std::time::Instant::now();
    for took in [
        "the restarted q-learner took its live change learning.frozen = true again (applied)",
        "the restarted q-learner took its live change q_learner.alpha = 0.2 again (queued)",
    ] {
        while !child.stderr_so_far().contains(took) {
            assert!(
                t0.elapsed() < RUN_LIMIT,
                "{took}: {}",
                child.stderr_so_far()
            );
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
    }
    second.release();
    let (status, err) = child.wait_within(RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    assert!(err.contains("1 restarts"), "{err}");
    assert!(
        err.contains("somnav-q-learner: q_learner.alpha = 0.2 from step 502"),
        "{err}"
    );
    // Each applied once, in its checkpoint, and no row of changes.csv twice.
    let ckpt: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("state/q_learner.json")).unwrap())
            .unwrap();
    let live: Vec<(String, u64)> = ckpt["state"]["live"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| {
            let (k, s) = (&a["change"]["key"], &a["step"]);
            (k.as_str().unwrap().to_string(), s.as_u64().unwrap())
        })
        .collect();
    assert_eq!(
        live,
        [
            ("learning.frozen".into(), 302),
            ("q_learner.alpha".into(), 502)
        ]
    );
    let rows: Vec<String> = std::fs::read_to_string(dir.join("changes.csv"))
        .unwrap()
        .lines()
        .map(|l| l.split(",somnav set").next().unwrap_or(l).to_string())
        .collect();
    assert_eq!(
        rows,
        [
            "step,key,value,due,source",
            "302,learning.frozen,true,302",
            "502,q_learner.alpha,0.2,502"
        ]
    );
    // Frozen from step 302, as in one process with the freeze scheduled: the same Q-values
    // at the end — the restart lost nothing, and the q-learner did not learn again.
    let scheduled = config_with(
        &scratch("live-set-kill-schedule"),
        "mode = \"lockstep\"",
        "[[change]]\nat = 302\nset = { \"learning.frozen\" = true }\n",
    );
    let run = GraphConfig::load(&scheduled).unwrap().run_config();
    let mut agent = Agent::new(&run, World::load(&run.world).unwrap(), 6).unwrap();
    agent.run_scheme(&run, 1000, |_, _, _| {});
    let rows: Vec<(u32, [f32; 4])> = serde_json::from_value(ckpt["state"]["rows"].clone()).unwrap();
    assert_eq!(rows, agent.motor().q_rows());
}

/// A `[[node]]` with a live key of its own: it prints each change it takes.
const KEYED_NODE: &str = r#"
from somnav_ipc import Graph, Live
g = Graph()
live = Live(g)
print(f"gain {live.values['gain']}", flush=True)
frames = g.reader("sensor_frame")
last = 0
while not g.stopping:
    f = frames.recv(0.05)
    if f is not None:
        last = f.step
    for key, value in live.poll(last if f is not None else last + 1):
        print(f"{key} = {value} at step {last if f is not None else last + 1}", flush=True)
"#;

#[test]
fn a_python_nodes_own_key_is_changed_live_checked_by_its_declaration_and_recorded() {
    let dir = scratch("node-keys");
    let script = dir.join("keyed.py");
    std::fs::write(&script, KEYED_NODE).unwrap();
    let cfg = dir.join("keyed.toml");
    let config = format!(
        "{}\n[[node]]\nname = \"keyed\"\ncommand = [\"python3\", {:?}]\n\
         reads = [\"sensor_frame\"]\nkeys = {{ gain = 0.5 }}\n",
        somnav_tests::config_text("sim.toml"),
        script.display().to_string()
    );
    std::fs::write(&cfg, config).unwrap();
    let graph = graph_name("nodekeys");
    let pause = somnav_tests::Pause::new(&dir, 300);
    let child = Launched::start(
        somnav_tests::somnav_with_python()
            .arg("run")
            .arg(&cfg)
            .args(["--steps", "800", "--no-record", "--graph", &graph])
            .arg("--out")
            .arg(&dir)
            .arg("--state-dir")
            .arg(dir.join("state"))
            .args(pause.args()),
    );
    pause.reached(&graph);
    let ask = |args: &[&str]| {
        somnav_tests::said_by(
            somnav_tests::somnav_with_python()
                .args(args)
                .args(["--graph", &graph]),
        )
    };
    let (ok, said) = ask(&["set", "keyed.gain", "0.8", "--at", "400"]);
    assert!(
        ok && said.contains("queued: applies from step 400"),
        "{said}"
    );
    // Checked against the declaration: a key it has, a value of the same kind.
    let (ok, said) = ask(&["set", "keyed.gain", "fast"]);
    assert!(
        !ok && said.contains("keyed.gain = \"fast\": the node declared a number"),
        "{said}"
    );
    let (ok, said) = ask(&["set", "keyed.offset", "1"]);
    assert!(!ok && said.contains("keyed.offset: no such key"), "{said}");
    let (ok, said) = ask(&["get", "keyed"]);
    assert!(
        ok && said.contains("keyed.gain") && said.contains("config"),
        "{said}"
    );
    pause.release();
    let (status, err) = child.wait_within(somnav_tests::RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    let log = std::fs::read_to_string(dir.join("state/keyed.log")).unwrap();
    assert!(log.contains("gain 0.5"), "{log}");
    // At the first step it takes in from step 400 on: a Python reader of the frames may miss
    // some (its buffer overflows, nobody waits for it), and says so by the step it answers.
    let at: u64 = log
        .split("keyed.gain = 0.8 at step ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("{log}"));
    assert!((400..800).contains(&at), "{log}");
    let csv = std::fs::read_to_string(dir.join("changes.csv")).unwrap();
    assert!(
        csv.contains(&format!("\n{at},keyed.gain,0.8,400,somnav set")),
        "{csv}"
    );
}
