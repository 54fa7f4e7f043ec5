//! Broken inputs (issue 12): every file of `tests/corpus/` (graph configs, worlds, experiment
//! files, written by `tests/corpus/make.py`), plus the ones git cannot hold (a FIFO, a folder,
//! a 2 MB file, a missing path). For each, `somnav check` and `somnav run` (or
//! `somnav-experiments run`) exit with the config error code 2 within a deadline, name the
//! file (and its line, where it has one) and what is wrong, never panic, and leave nothing in
//! iceoryx2's shared memory.

use somnav_tests::{bin_dir, residue, root, scratch, somnav};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// How long a broken input may take to be refused.
const DEADLINE: Duration = Duration::from_secs(20);

/// What a corpus file says its error must be.
struct Expect {
    text: String,
    line: Option<usize>,
}

fn expect_of(path: &Path) -> Expect {
    let bytes = std::fs::read(path).unwrap();
    let head = String::from_utf8_lossy(&bytes);
    let mut lines = head.lines();
    let text = lines
        .next()
        .and_then(|l| l.strip_prefix("# expect: "))
        .unwrap_or_else(|| panic!("{}: no `# expect:` line", path.display()))
        .to_string();
    let line = lines
        .next()
        .and_then(|l| l.strip_prefix("# line: "))
        .and_then(|n| n.parse().ok());
    Expect { text, line }
}

fn files(kind: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("tests/corpus").join(kind))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

/// Runs `cmd` to its end within [`DEADLINE`]: (exit code, stderr).
fn run(mut cmd: Command, what: &str) -> (Option<i32>, String) {
    let mut child = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let err = std::io::read_to_string(child.stderr.take().unwrap()).unwrap_or_default();
            return (status.code(), err);
        }
        if t0.elapsed() > DEADLINE {
            let _ = child.kill();
            panic!("{what}: still running after {DEADLINE:?} (a hang)");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Checks a refusal: exit 2, no panic, the file named (with its line) and the expected text;
/// what is wrong, if anything.
fn refused(
    what: &str,
    (code, err): (Option<i32>, String),
    named: &Path,
    want: &Expect,
) -> Option<String> {
    let name = named.display().to_string();
    let place = match want.line {
        Some(l) => format!("{name}:{l}: "),
        None => name,
    };
    if code != Some(2) {
        Some(format!("{what}: exit {code:?}: {err}"))
    } else if err.contains("panicked") {
        Some(format!("{what}: a panic: {err}"))
    } else if !err.contains(&place) {
        Some(format!("{what}: does not name {place}: {err}"))
    } else if !err.contains(&want.text) {
        Some(format!("{what}: does not say '{}': {err}", want.text))
    } else {
        None
    }
}

/// `somnav check` and `somnav run` on the graph config `cfg`, each refused as `want` says,
/// leaving nothing in shared memory; what is wrong.
#[must_use]
fn check_and_run(cfg: &Path, named: &Path, want: &Expect, graph: &str) -> Vec<String> {
    let mut check = somnav();
    check.arg("check").arg(cfg);
    let mut wrong: Vec<String> = refused(
        &format!("check {}", cfg.display()),
        run(check, "check"),
        named,
        want,
    )
    .into_iter()
    .collect();
    let mut launch = somnav();
    launch
        .arg("run")
        .arg(cfg)
        .args(["--steps", "5", "--no-record", "--graph", graph]);
    wrong.extend(refused(
        &format!("run {}", cfg.display()),
        run(launch, "run"),
        named,
        want,
    ));
    let (nodes, services) = residue(graph);
    if !(nodes.is_empty() && services.is_empty()) {
        wrong.push(format!("{}: left {nodes:?} {services:?}", cfg.display()));
    }
    wrong
}

/// Fails with every problem found, one per line.
fn assert_none(wrong: Vec<String>) {
    assert!(
        wrong.is_empty(),
        "{} problems:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}

fn graph_of(path: &Path) -> String {
    format!(
        "c{}-{}",
        std::process::id(),
        path.file_stem().unwrap().to_string_lossy()
    )
}

#[test]
fn every_broken_graph_config_is_refused_with_its_place_and_no_panic_hang_or_residue() {
    let all = files("graph");
    assert!(all.len() >= 45, "{} graph configs", all.len());
    let wrong = all
        .iter()
        .flat_map(|cfg| check_and_run(cfg, cfg, &expect_of(cfg), &graph_of(cfg)))
        .collect();
    assert_none(wrong);
}

#[test]
fn a_config_at_every_limit_that_check_accepts_runs_with_its_parameters() {
    // What `somnav check` says ok to, `somnav run` runs (`--steps 1`): configs at the
    // limits of their keys, each valid. A change at the largest step had made check print a
    // plan without parameters and run exit 2; 10 000 changes had made every spawn fail
    // ("Argument list too long") after check said ok.
    let dir = scratch("corpus-valid");
    let world = root().join("config/worlds/world1.toml");
    let many: String = (0..10_000)
        .map(|i| {
            format!(
                "[[change]]\nat = {}\nset = {{ \"q_learner.alpha\" = {} }}\n",
                i + 2,
                0.1 + f64::from(i % 800) * 0.001
            )
        })
        .collect();
    // Each with where its plan must hold it: a node's parameter, or the header's (no node).
    let cases = [
        (
            "change-at-the-last-step",
            "[[change]]\nat = 9223372036854775807\nset = { \"learning.frozen\" = true }\n"
                .to_string(),
            Some("q-learner"),
            "change",
        ),
        ("ten-thousand-changes", many, Some("q-learner"), "change"),
        (
            "watchdog-a-day",
            "[motor]\nwatchdog_ms = 86400000\n".into(),
            Some("motor"),
            "motor",
        ),
        (
            "stall-a-day",
            "stall_warn_s = 86400.0\n".into(),
            None,
            "stall_warn_s",
        ),
        (
            "rate-fastest",
            "mode = \"realtime\"\nrate_hz = 1000.0\n".into(),
            Some("sim"),
            "rate_hz",
        ),
        // The largest input space: the map is told n by the robot's table.
        (
            "eight-sensors",
            "[robot]\nsensors = 8\n".into(),
            Some("sensory-map"),
            "robot",
        ),
    ];
    let mut wrong = Vec::new();
    for (name, text, node, key) in cases {
        let cfg = dir.join(format!("{name}.toml"));
        std::fs::write(
            &cfg,
            format!("world = {:?}\n{text}", world.display().to_string()),
        )
        .unwrap();
        let mut check = somnav();
        check.arg("check").arg(&cfg);
        let (code, err) = run(check, "check");
        if code != Some(0) {
            wrong.push(format!("check {name}: exit {code:?}: {err}"));
            continue;
        }
        let out = somnav()
            .args(["graph", "--json"])
            .arg(&cfg)
            .output()
            .unwrap();
        let plan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
        let held = match node {
            Some(n) => plan["nodes"]
                .as_array()
                .into_iter()
                .flatten()
                .find(|x| x["name"] == n)
                .is_some_and(|x| !x["params"][key].is_null()),
            None => !plan[key].is_null(),
        };
        if !out.status.success() || !held {
            wrong.push(format!("graph --json {name}: {node:?} lost `{key}`"));
        }
        let graph = graph_of(&cfg);
        let mut launch = somnav();
        launch
            .arg("run")
            .arg(&cfg)
            .args(["--steps", "1", "--no-record", "--graph", &graph])
            .arg("--state-dir")
            .arg(dir.join(name));
        let (code, err) = run(launch, "run");
        if code != Some(0) || err.contains("panicked") {
            wrong.push(format!("run {name}: exit {code:?}: {err}"));
        }
    }
    assert_none(wrong);
}

#[test]
fn every_broken_world_is_refused_naming_the_world_file() {
    let dir = scratch("corpus-worlds");
    let all = files("world");
    assert!(all.len() >= 15, "{} worlds", all.len());
    let mut wrong = Vec::new();
    for world in &all {
        let cfg = dir.join(format!(
            "{}.toml",
            world.file_stem().unwrap().to_string_lossy()
        ));
        std::fs::write(&cfg, format!("world = {:?}\n", world.display().to_string())).unwrap();
        wrong.extend(check_and_run(
            &cfg,
            world,
            &expect_of(world),
            &graph_of(world),
        ));
    }
    assert_none(wrong);
}

#[test]
fn every_broken_experiment_file_is_refused_with_its_place_and_no_panic() {
    let out = scratch("corpus-experiments");
    let all = files("experiment");
    assert!(all.len() >= 10, "{} experiment files", all.len());
    let mut wrong = Vec::new();
    for file in &all {
        let mut cmd = Command::new(bin_dir().join("somnav-experiments"));
        cmd.current_dir(root())
            .arg("run")
            .arg(file)
            .arg("--out")
            .arg(&out);
        wrong.extend(refused(
            &format!("experiments {}", file.display()),
            run(cmd, "somnav-experiments"),
            file,
            &expect_of(file),
        ));
    }
    assert_none(wrong);
}

#[test]
fn a_fifo_a_folder_a_huge_file_and_a_missing_path_are_refused_without_reading_them() {
    let dir = scratch("corpus-special");
    let fifo = dir.join("fifo.toml");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let huge = dir.join("huge.toml");
    std::fs::write(&huge, vec![b'#'; 2 << 20]).unwrap();
    let folder = dir.join("folder.toml");
    std::fs::create_dir_all(&folder).unwrap();
    let missing = dir.join("missing.toml");
    let cases = [
        (&fifo, "not a regular file"),
        (&huge, "bytes, more than the"),
        (&folder, "is a folder"),
        (&missing, "cannot read the graph config"),
    ];
    let mut wrong = Vec::new();
    for (path, text) in cases {
        let want = Expect {
            text: text.into(),
            line: None,
        };
        wrong.extend(check_and_run(path, path, &want, &graph_of(path)));
    }
    // The same as a world file, and as an experiment file.
    for (path, text) in cases {
        let cfg = dir.join("with-world.toml");
        std::fs::write(&cfg, format!("world = {:?}\n", path.display().to_string())).unwrap();
        let want = Expect {
            text: text.replace("graph config", "world file"),
            line: None,
        };
        wrong.extend(check_and_run(&cfg, path, &want, &graph_of(path)));
        let mut cmd = Command::new(bin_dir().join("somnav-experiments"));
        cmd.arg("run").arg(path).arg("--out").arg(dir.join("out"));
        let want = Expect {
            text: text.replace("graph config", "experiment file"),
            line: None,
        };
        wrong.extend(refused(
            "experiments",
            run(cmd, "somnav-experiments"),
            path,
            &want,
        ));
    }
    // A FIFO or a folder as the recording (a FIFO held the logger in its open for good).
    for path in [&fifo, &folder] {
        let mut cmd = somnav();
        cmd.args(["run", "config/sim.toml", "--steps", "10", "--record"])
            .arg(path)
            .arg("--state-dir")
            .arg(dir.join("state"));
        let want = Expect {
            text: "it is not a regular file".into(),
            line: None,
        };
        wrong.extend(refused("run --record", run(cmd, "somnav run"), path, &want));
    }
    assert_none(wrong);
}
