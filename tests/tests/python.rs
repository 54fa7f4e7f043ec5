//! The graph opened to programs in Python (`interfaces/python/`, `tools/python-examples/`):
//! the ctypes mirrors agree with the Rust payloads field by field, a Python policy takes the
//! Q-learner's place in a real lockstep graph and is recorded as any run, and a Python
//! watcher sees a running graph's steps as the run recorded them.

use somnav_tests::{
    Table, collisions_per_100, compare_metrics, config_text, graph_name, py_venv, rerun_rrd,
    residue, root, scratch, somnav, somnav_with_python,
};
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};

/// `somnav layout --json`.
fn contract_json() -> String {
    let out = somnav().args(["layout", "--json"]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// The Python layout check on `json`: (success, what it printed).
fn layout_check(json: &str) -> (bool, String) {
    let mut child = Command::new(py_venv().join("bin/python"))
        .args(["-m", "somnav_ipc.layout_check", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(json.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
    )
}

#[test]
fn the_python_package_unit_tests_pass() {
    let out = Command::new(py_venv().join("bin/python"))
        .args(["-m", "unittest", "discover", "-s"])
        .arg(root().join("interfaces/python/tests"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && text.contains("OK"), "{text}");
}

#[test]
fn the_python_mirrors_agree_with_the_rust_payloads_field_by_field() {
    let json = contract_json();
    let (ok, text) = layout_check(&json);
    assert!(ok, "{text}");
    assert!(
        text.contains("layouts agree: 22 payloads, layout version 13"),
        "{text}"
    );
}

#[test]
fn a_drifted_layout_fails_naming_the_field() {
    let json = contract_json();
    let mut c: serde_json::Value = serde_json::from_str(&json).unwrap();
    // What a change on the Rust side without its mirror looks like: the percept's winner
    // moved by 4 bytes, the action message's name at another layout version, a new field.
    let layouts = c["layouts"].as_array_mut().unwrap();
    let find = |ls: &mut Vec<serde_json::Value>, n: &str| {
        ls.iter_mut().position(|l| l["name"] == n).unwrap()
    };
    let p = find(layouts, "Percept");
    let winner = layouts[p]["fields"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|f| f["name"] == "winner")
        .unwrap();
    winner["offset"] = (winner["offset"].as_u64().unwrap() + 4).into();
    let a = find(layouts, "ActionMsg");
    layouts[a]["type_name"] = "somnav::ActionMsg@14".into();
    let w = find(layouts, "WheelCommand");
    layouts[w]["fields"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({"name": "brake", "offset": 28, "size": 4, "type": "u32"}));
    let (ok, text) = layout_check(&c.to_string());
    assert!(!ok, "{text}");
    for want in [
        "Percept.winner: offset 32 in Rust, 28 here",
        "ActionMsg: type name 'somnav::ActionMsg@14' in Rust, 'somnav::ActionMsg@13' here",
        "WheelCommand: fields",
        "fix interfaces/python/somnav_ipc/payloads.py",
    ] {
        assert!(text.contains(want), "no {want:?} in:\n{text}");
    }
}

/// Runs `somnav run CONFIG --steps N` (with the Python venv on PATH) into `dir`; its
/// metrics.csv.
fn run(dir: &Path, config_name: &str, config: &str, steps: u64, record: bool) -> String {
    let cfg = dir.join(config_name);
    std::fs::write(&cfg, config).unwrap();
    let out = dir.join(config_name.trim_end_matches(".toml"));
    let mut cmd = somnav_with_python();
    cmd.arg("run")
        .arg(&cfg)
        .args(["--steps", &steps.to_string(), "--graph"])
        .arg(graph_name(config_name.trim_end_matches(".toml")))
        .arg("--out")
        .arg(&out);
    if record {
        cmd.arg("--record").arg(out.join("run.rrd"));
    } else {
        cmd.arg("--no-record");
    }
    let done = cmd.output().unwrap();
    assert!(
        done.status.success(),
        "{config_name}: {}",
        String::from_utf8_lossy(&done.stderr)
    );
    std::fs::read_to_string(out.join("metrics.csv")).unwrap()
}

#[test]
fn a_python_policy_in_the_q_learners_place_avoids_walls_and_is_recorded_as_any_run() {
    let dir = scratch("braitenberg");
    let steps = 2000;
    let hand = run(
        &dir,
        "braitenberg.toml",
        &config_text("braitenberg.toml"),
        steps,
        true,
    );
    let random = run(
        &dir,
        "random.toml",
        &config_text("sim.toml").replace("selector = \"boltzmann\"", "selector = \"random\""),
        steps,
        false,
    );
    // Every step is in the run's table, none renumbered.
    Table::parse(&hand).assert_covers(1, steps);
    let (b, r) = (
        collisions_per_100(&hand, 1, steps),
        collisions_per_100(&random, 1, steps),
    );
    println!(
        "world 1, {steps} lockstep steps: braitenberg.py {b:.2} collisions/100, random {r:.2}"
    );
    assert!(r > 1.0, "the random policy collided {r}/100: no baseline");
    assert!(b < 0.25 * r, "braitenberg {b}/100 vs random {r}/100");
    // Recorded as any run: the stock tools read it, and its metrics are the CSV's.
    let rrd = dir.join("braitenberg/run.rrd");
    let (ok, text) = rerun_rrd(&["verify"], &rrd);
    assert!(ok, "{text}");
    let (compared, last) = compare_metrics(&rrd, &dir.join("braitenberg/metrics.csv"));
    assert_eq!(last, steps);
    assert!(
        compared >= (steps as usize) - 100,
        "{compared} steps compared"
    );
}

#[test]
fn a_python_watcher_sees_each_step_of_a_running_graph_as_the_run_recorded_it() {
    let dir = scratch("watch");
    let graph = graph_name("watch");
    let watch_to = 1500;
    let mut watch = Command::new(py_venv().join("bin/python"))
        .arg(root().join("tools/python-examples/watch.py"))
        .args(["--graph", &graph, "--steps", &watch_to.to_string()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Its header says it has subscribed: the graph's first frame finds it.
    let mut out = BufReader::new(watch.stdout.take().unwrap());
    let mut header = String::new();
    out.read_line(&mut header).unwrap();
    assert!(header.starts_with("step\tleft\tfront"), "{header:?}");
    let cfg = dir.join("sim.toml");
    std::fs::write(&cfg, config_text("sim.toml")).unwrap();
    let raw = dir.join("raw");
    let done = somnav()
        .arg("run")
        .arg(&cfg)
        .args(["--steps", "2000", "--no-record", "--graph", &graph, "--raw"])
        .arg(&raw)
        .output()
        .unwrap();
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    let lines: Vec<String> = out.lines().map_while(Result::ok).collect();
    let status = watch.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut watch.stderr.take().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{err}");
    check_watched(&lines, &raw, &dir.join("csv"), watch_to);
    assert!(
        err.contains("watched steps 1-1500: 1500 whole, 0 missed"),
        "{err}"
    );
    assert_eq!(residue(&graph).0, Vec::new());
}

/// Asserts that watch.py's `lines` hold each step 1..=`upto` once, in order, with the frame
/// and the action the run sent, as its raw recording `raw` holds them (exported into
/// `csv_dir`).
fn check_watched(lines: &[String], raw: &Path, csv_dir: &Path, upto: u64) {
    // What the run sent, from its raw recording (`somnav raw export`).
    let exported = somnav()
        .args(["raw", "export"])
        .arg(raw)
        .arg("--csv")
        .arg("--out")
        .arg(csv_dir)
        .output()
        .unwrap();
    assert!(
        exported.status.success(),
        "{}",
        String::from_utf8_lossy(&exported.stderr)
    );
    let column = |file: &str, name: &str| -> Vec<(u64, f64)> {
        let mut r = csv::Reader::from_path(csv_dir.join(file)).unwrap();
        let h = r.headers().unwrap().clone();
        let (seq, col) = (
            h.iter().position(|x| x == "step").unwrap(),
            h.iter().position(|x| x == name).unwrap(),
        );
        r.records()
            .map(|rec| {
                let rec = rec.unwrap();
                (rec[seq].parse().unwrap(), rec[col].parse().unwrap())
            })
            .collect()
    };
    // A frame the sim sent again (no command for 250 ms, as a loaded machine's first step
    // may take) is recorded twice under its step: the same reading, taken once here.
    let once = |rows: Vec<(u64, f64)>| -> Vec<(u64, f64)> {
        let mut out: Vec<(u64, f64)> = Vec::with_capacity(rows.len());
        for (seq, v) in rows {
            match out.last() {
                Some(&(s, w)) if s == seq => assert_eq!(w, v, "step {seq} sent again unlike"),
                _ => out.push((seq, v)),
            }
        }
        out
    };
    let actions = once(column("action.csv", "action"));
    let fronts = once(column("sensor_frame.csv", "range_1"));
    // Each step 1..=1500 once, in order, with the frame and the action the run sent.
    const NAMES: [&str; 4] = ["turn_left", "turn_right", "forward", "backward"];
    let seen: Vec<(u64, f64, String)> = lines
        .iter()
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            (
                f[0].parse().unwrap(),
                f[2].parse().unwrap(),
                f[5].to_string(),
            )
        })
        .collect();
    assert_eq!(
        seen.iter().map(|s| s.0).collect::<Vec<_>>(),
        (1..=upto).collect::<Vec<_>>()
    );
    for (step, front, action) in &seen {
        let i = (*step - 1) as usize;
        assert_eq!((actions[i].0, fronts[i].0), (*step, *step));
        assert_eq!(action, NAMES[actions[i].1 as usize], "step {step}");
        assert!(
            (front - fronts[i].1).abs() < 1e-4,
            "step {step}: {front} vs {}",
            fronts[i].1
        );
    }
}

/// What a run with `tests/faulty_policy.py --fault FAULT --at 500` in the Q-learner's place
/// left: whether it succeeded, its stderr, its metrics.csv and the sensory map's last
/// checkpointed step.
struct Faulty {
    ok: bool,
    stderr: String,
    csv: String,
    map_step: u64,
}

const STEPS: u64 = 2000;
const AT: u64 = 500;

fn faulty(fault: &str) -> Faulty {
    let dir = scratch(&format!("faulty-{fault}"));
    let config = config_text("braitenberg.toml")
        .replace(
            "command = [\"python3\", \"tools/python-examples/braitenberg.py\"]",
            &format!(
                "command = [\"python3\", \"tests/faulty_policy.py\", \"--fault\", \"{fault}\", \
                 \"--at\", \"{AT}\"]\nhang_s = 2.0\nmax_restarts = 3"
            ),
        )
        .replace("seed = 1\n", "seed = 1\nstall_warn_s = 1.0\n");
    assert!(config.contains("faulty_policy.py"), "{config}");
    let cfg = dir.join("faulty.toml");
    std::fs::write(&cfg, config).unwrap();
    let state = dir.join("state");
    let out = somnav_with_python()
        .arg("run")
        .arg(&cfg)
        .args(["--steps", &STEPS.to_string(), "--no-record", "--graph"])
        .arg(graph_name(&format!("faulty-{fault}")))
        .arg("--state-dir")
        .arg(&state)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let checkpoint: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(state.join("sensory_map.json")).unwrap())
            .unwrap();
    Faulty {
        ok: out.status.success(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        csv: std::fs::read_to_string(dir.join("out/metrics.csv")).unwrap_or_default(),
        map_step: checkpoint["step"].as_u64().unwrap(),
    }
}

/// The run went on to its last step with every step in its table and the map's learning
/// whole; `said` are in its stderr.
fn went_on(f: &Faulty, said: &[&str]) {
    assert!(f.ok, "{}", f.stderr);
    Table::parse(&f.csv).assert_covers(1, STEPS);
    // The body sends the frame after the last step's move too, and the map learns it.
    assert_eq!(f.map_step, STEPS + 1, "the sensory map's checkpoint");
    for s in said {
        assert!(f.stderr.contains(s), "no {s:?} in:\n{}", f.stderr);
    }
}

#[test]
fn a_python_node_that_dies_is_restarted_by_its_policy_and_the_run_goes_on() {
    let f = faulty("die");
    went_on(&f, &["q-learner exited (exit status: 1)"]);
}

#[test]
fn a_python_node_that_hangs_is_named_the_wheels_stop_and_it_is_killed_and_restarted() {
    let f = faulty("hang");
    went_on(
        &f,
        &[
            &format!("watchdog: no action for 500 ms after step {}", AT - 1),
            &format!("has the percept of step {AT} and has not answered it"),
            &format!("held the percept of step {AT} for 2."),
            "(hang_s): killed, to be restarted by its policy",
        ],
    );
}

#[test]
fn garbage_from_a_python_node_is_dropped_by_name_and_counted_not_recorded() {
    for (fault, said) in [
        (
            "garbage",
            format!("dropped the q-learner's action of step {AT}: action 7 is none of the 4 moves"),
        ),
        (
            "nan",
            format!("dropped the q-learner's action of step {AT}: closed_reward is NaN"),
        ),
        (
            "old-seq",
            format!(
                "dropped the q-learner's action of step {}: it is for step {} after one for \
                 step {}",
                AT - 5,
                AT - 5,
                AT - 1
            ),
        ),
    ] {
        let f = faulty(fault);
        went_on(&f, &[&said, "somnav: 1 actions were garbage"]);
    }
}

#[test]
fn a_python_node_restarted_with_a_stale_layout_is_refused_by_name_and_nothing_learnt_is_lost() {
    let f = faulty("stale-layout");
    assert!(!f.ok, "{}", f.stderr);
    for s in [
        "IncompatibleTypes",
        "somnav::ActionMsg@6",
        "update somnav-ipc",
        "q-learner exited",
        "max_restarts",
    ] {
        assert!(f.stderr.contains(s), "no {s:?} in:\n{}", f.stderr);
    }
    // What the map learnt up to the node's death is in its checkpoint at the stop.
    assert_eq!(f.map_step, AT);
    // The last step whose outcome came: the decision of step 499 closed step 498; the node
    // died before it decided step 500, which would have closed 499.
    let t = Table::parse(&f.csv);
    assert_eq!(t.rows.last().map(|r| r.0), Some(AT - 2));
}

#[test]
fn a_node_declared_in_the_config_is_started_beside_the_graph_and_misses_no_step() {
    let dir = scratch("node");
    let upto = 1500;
    let png = dir.join("watch.png").display().to_string();
    let config = format!(
        "{}\n[[node]]\nname = \"watch\"\ncommand = [\"python3\", \
         \"tools/python-examples/watch.py\", \"--steps\", \"{upto}\", \"--plot\", {png:?}]\n\
         reads = [\"sensor_frame\", \"action\"]\n",
        config_text("sim.toml")
    );
    let cfg = dir.join("sim-watched.toml");
    std::fs::write(&cfg, config).unwrap();
    let checked = somnav_with_python()
        .arg("check")
        .arg(&cfg)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&checked.stdout);
    // Its node of the plan: the role it plays, what it reads, the program.
    let line = said
        .lines()
        .find(|l| l.trim_start().starts_with("watch "))
        .unwrap_or_else(|| panic!("no node watch in the plan: {said}"));
    assert!(
        line.contains(" node ")
            && line.contains("reads sensor_frame,action")
            && line.contains("(python3 tools/python-examples/watch.py --steps 1500 --plot"),
        "{line}"
    );
    let shown = somnav_with_python()
        .arg("graph")
        .arg(&cfg)
        .output()
        .unwrap();
    let shown = String::from_utf8_lossy(&shown.stdout);
    for want in [
        "[[node]] watch is a program of yours: python3 tools/python-examples/watch.py",
        "; reads sensor_frame, action",
        "sim          somnav-sim          writes sensor_frame   waits for 4 reader(s)",
    ] {
        assert!(shown.contains(want), "no {want:?} in:\n{shown}");
    }
    let raw = dir.join("raw");
    let graph = graph_name("node");
    let state = dir.join("state");
    let done = somnav_with_python()
        .arg("run")
        .arg(&cfg)
        .args(["--steps", "2000", "--no-record", "--graph", &graph, "--raw"])
        .arg(&raw)
        .arg("--state-dir")
        .arg(&state)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&done.stderr);
    assert!(done.status.success(), "{err}");
    // Its output is in its log (and its first lines on the launcher's stderr, named); it was
    // counted among the readers, so it saw the first step too, without any wait of its own.
    assert!(err.contains("[watch] step\tleft\tfront"), "{err}");
    let log = std::fs::read_to_string(state.join("watch.log")).unwrap();
    let lines: Vec<String> = log
        .lines()
        .filter(|l| l.starts_with(|c: char| c.is_ascii_digit()))
        .map(String::from)
        .collect();
    check_watched(&lines, &raw, &dir.join("csv"), upto);
    assert!(
        log.contains("watched steps 1-1500: 1500 whole, 0 missed"),
        "{log}"
    );
    assert!(err.contains("graph step 2000"), "{err}");
    assert_eq!(residue(&graph).0, Vec::new());
    // And its plot (matplotlib, --plot FILE) of the last steps it watched.
    let image = std::fs::read(&png).unwrap();
    assert!(
        image.starts_with(b"\x89PNG") && image.len() > 10_000,
        "{} bytes",
        image.len()
    );
}

/// Starts `somnav run` of `config` (a realtime graph) for `steps` into `dir`, recording raw;
/// the launcher, whose stderr is piped.
fn start_realtime(dir: &Path, graph: &str, config: &str, steps: u64) -> std::process::Child {
    let cfg = dir.join("realtime.toml");
    std::fs::write(&cfg, config).unwrap();
    somnav_with_python()
        .arg("run")
        .arg(&cfg)
        .args([
            "--steps",
            &steps.to_string(),
            "--no-record",
            "--graph",
            graph,
            "--raw",
        ])
        .arg(dir.join("raw"))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// `remote.py --graph graph --script script`: (exit code, stderr).
fn remote(graph: &str, script: &str) -> (Option<i32>, String) {
    let out = Command::new(py_venv().join("bin/python"))
        .arg(root().join("tools/python-examples/remote.py"))
        .args(["--graph", graph, "--script", script])
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn teleoperation_is_refused_by_a_graph_whose_config_does_not_take_it() {
    let dir = scratch("remote-refused");
    let graph = graph_name("remote-refused");
    // Recorded raw: the recorder reads the teleop topic too, which is no consent.
    let mut run = start_realtime(&dir, &graph, &config_text("sim-realtime.toml"), 60);
    somnav_tests::wait_for_step(&graph, 5);
    let (code, err) = remote(&graph, "backward:0.3");
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("takes no teleoperation") && err.contains("[teleop] enabled = true"),
        "{err}"
    );
    assert!(run.wait().unwrap().success());
}

#[test]
fn an_operator_drives_a_graph_that_takes_teleoperation_and_the_learner_learns_from_it() {
    let dir = scratch("remote");
    let graph = graph_name("remote");
    let config = format!(
        "{}\n[teleop]\nenabled = true\n",
        config_text("sim-realtime.toml")
    );
    let mut run = start_realtime(&dir, &graph, &config, 100);
    somnav_tests::wait_for_step(&graph, 10);
    let (code, err) = remote(&graph, "backward:1.0");
    assert_eq!(code, Some(0), "{err}");
    let mut said = String::new();
    std::io::Read::read_to_string(&mut run.stderr.take().unwrap(), &mut said).unwrap();
    assert!(run.wait().unwrap().success(), "{said}");
    // The first number after `what` in the line that holds it.
    let number_after = |what: &str| -> u64 {
        let rest = said
            .lines()
            .find_map(|l| l.split(what).nth(1))
            .unwrap_or_else(|| panic!("no {what:?} in:\n{said}"));
        rest.split(|c: char| !c.is_ascii_digit())
            .find(|s| !s.is_empty())
            .unwrap()
            .parse()
            .unwrap()
    };
    let from = number_after(" from step ");
    let back = number_after("back to the learner at step ");
    let total: u64 = said
        .lines()
        .find(|l| l.contains("steps in all (0 commands refused)"))
        .and_then(|l| {
            l.split("teleoperated ")
                .nth(1)?
                .split(' ')
                .next()?
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("no total in:\n{said}"));
    // A second of commands at 20 steps/s, each holding 200 ms: about 20-24 steps.
    assert_eq!(total, back - from, "{said}");
    assert!(
        (15..=30).contains(&total),
        "{total} steps teleoperated:\n{said}"
    );
    // Every one of them executed the operator's move (the raw recording's actions).
    let csv_dir = dir.join("csv");
    let exported = somnav()
        .args(["raw", "export"])
        .arg(dir.join("raw"))
        .args(["--csv", "--out"])
        .arg(&csv_dir)
        .output()
        .unwrap();
    assert!(exported.status.success());
    let mut r = csv::Reader::from_path(csv_dir.join("action.csv")).unwrap();
    let h = r.headers().unwrap().clone();
    let (step, act) = (
        h.iter().position(|x| x == "step").unwrap(),
        h.iter().position(|x| x == "action").unwrap(),
    );
    let mut driven: Vec<(u64, u32)> = r
        .records()
        .map(|rec| {
            let rec = rec.unwrap();
            (rec[step].parse().unwrap(), rec[act].parse().unwrap())
        })
        .filter(|(s, _)| (from..back).contains(s))
        .collect();
    // An answer to a frame sent again is recorded again, the same: a step once.
    driven.dedup();
    assert_eq!(driven.len() as u64, total);
    assert!(driven.iter().all(|(_, a)| *a == 3), "{driven:?}");
}
