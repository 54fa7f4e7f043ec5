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
        text.contains("layouts agree: 16 payloads, layout version 7"),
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
    layouts[a]["type_name"] = "somnav::ActionMsg@8".into();
    let w = find(layouts, "WheelCommand");
    layouts[w]["fields"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({"name": "brake", "offset": 28, "size": 4, "type": "u32"}));
    let (ok, text) = layout_check(&c.to_string());
    assert!(!ok, "{text}");
    for want in [
        "Percept.winner: offset 20 in Rust, 16 here",
        "ActionMsg: type name 'somnav::ActionMsg@8' in Rust, 'somnav::ActionMsg@7' here",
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
    // What the run sent, from its raw recording (`somnav raw export`).
    let csv_dir = dir.join("csv");
    let exported = somnav()
        .args(["raw", "export"])
        .arg(&raw)
        .arg("--csv")
        .arg("--out")
        .arg(&csv_dir)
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
            h.iter().position(|x| x == "seq").unwrap(),
            h.iter().position(|x| x == name).unwrap(),
        );
        r.records()
            .map(|rec| {
                let rec = rec.unwrap();
                (rec[seq].parse().unwrap(), rec[col].parse().unwrap())
            })
            .collect()
    };
    let actions = column("action.csv", "action");
    let fronts = column("sensor_frame.csv", "range_front");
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
        (1..=watch_to).collect::<Vec<_>>()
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
    assert!(
        err.contains("watched steps 1-1500: 1500 whole, 0 missed"),
        "{err}"
    );
    assert_eq!(residue(&graph).0, Vec::new());
}
