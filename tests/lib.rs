//! Support for the end-to-end tests: the real binaries, built once, and scratch folders.

mod in_process;
pub use in_process::{in_process_csv, random_policy_collisions, random_policy_collisions_of};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

mod launched;
pub use launched::{Launched, RUN_LIMIT, finish_all, launch};
mod waiting;
pub use waiting::{Pause, status_number, status_numbers, wait_for_step, wait_until};
pub mod raw_cli;
pub mod two_hosts;

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The folder of the workspace's binaries, after building them (once per test binary): an
/// end-to-end test must run the processes of the current source, never stale ones.
pub fn bin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        // This test binary lives in target/<profile>/deps/: the binaries are built in the same
        // profile (a release test run must not start stale release binaries).
        let exe = std::env::current_exe().expect("test binary path");
        let dir = exe
            .parent()
            .and_then(Path::parent)
            .expect("target/<profile>")
            .to_path_buf();
        let mut args = vec!["build", "--workspace", "--bins", "--quiet"];
        if dir.file_name().is_some_and(|n| n == "release") {
            args.push("--release");
        }
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let status = Command::new(cargo)
            .current_dir(root())
            .args(&args)
            .status()
            .expect("run cargo build");
        assert!(status.success(), "cargo build {args:?} failed");
        dir
    })
}

/// A fresh, empty folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("somnav-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch folder");
    d
}

/// A graph name no other test (or run) uses.
pub fn graph_name(test: &str) -> String {
    format!("t{}-{test}", std::process::id())
}

/// The `somnav` launcher, run from the repository root; what a run keeps by default (its
/// state, its recording) goes under this test binary's scratch folder, not the repo's `runs/`.
pub fn somnav() -> Command {
    let mut c = Command::new(bin_dir().join("somnav"));
    c.current_dir(root())
        .env("SOMNAV_RUNS_DIR", scratch_root().join("runs"));
    c
}

/// `somnav swap body --graph graph`, run with the iceoryx2 config `domain` (a host's, on a
/// graph over several) if given; asserts it succeeded. Its answer, and the step the new body
/// starts at when it names one.
pub fn swap_body(graph: &str, body: &str, domain: Option<&Path>) -> (String, Option<u64>) {
    let mut c = somnav();
    if let Some(d) = domain {
        c.env(somnav_node::port::ICEORYX2_CONFIG_ENV, d);
    }
    let out = c
        .args(["swap", body, "--graph", graph])
        .output()
        .expect("run somnav swap");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let at = text
        .split("at step ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok());
    (text, at)
}

/// The folder under which every scratch folder of this test binary lies.
pub fn scratch_root() -> PathBuf {
    std::env::temp_dir().join(format!("somnav-e2e-{}", std::process::id()))
}

/// Whether any node or service of `graph` is left in shared memory.
pub fn residue(graph: &str) -> (Vec<(String, bool)>, Vec<String>) {
    (
        somnav_node::discovery::graph_nodes(graph).expect("list nodes"),
        somnav_node::discovery::graph_services(graph).expect("list services"),
    )
}

/// Pids of the running processes `somnav-<name>` of graph `graph` (any name if `None`).
pub fn pids_of(graph: &str, name: Option<&str>) -> Vec<i32> {
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in dir.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<i32>().ok()) else {
            continue;
        };
        let args = cmdline(pid);
        let exe_ok = args.first().is_some_and(|a0| {
            let base = a0.rsplit('/').next().unwrap_or("");
            match name {
                Some(n) => base == format!("somnav-{n}"),
                None => base.starts_with("somnav-"),
            }
        });
        // Our processes carry the graph in their node of the plan; the bridge on its command
        // line. A zombie has an empty cmdline: it is gone for our purposes.
        let graph_ok = || {
            args.windows(2).any(|w| w[0] == "--graph" && w[1] == graph)
                || plan_of(pid).is_some_and(|p| p.graph == graph)
        };
        if exe_ok && graph_ok() {
            out.push(pid);
        }
    }
    out
}

/// The command line of process `pid` (empty if it is gone).
pub fn cmdline(pid: i32) -> Vec<String> {
    let Ok(raw) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
        return Vec::new();
    };
    raw.split(|&b| b == 0)
        .filter(|a| !a.is_empty())
        .map(|a| String::from_utf8_lossy(a).into_owned())
        .collect()
}

/// The node of the plan the process `pid` was started with: its `$SOMNAV_PLAN`, read from
/// `/proc/<pid>/environ`, names the memory file that holds it (`fd:N`), read through
/// `/proc/<pid>/fd/N`.
pub fn plan_of(pid: i32) -> Option<somnav_node::args::NodePlan> {
    let raw = std::fs::read(format!("/proc/{pid}/environ")).ok()?;
    let key = format!("{}=", somnav_node::args::PLAN_ENV);
    let value = raw
        .split(|&b| b == 0)
        .map(String::from_utf8_lossy)
        .find_map(|v| v.strip_prefix(&key).map(str::to_string))?;
    let json = match value.strip_prefix(somnav_node::args::PLAN_FD) {
        Some(fd) => std::fs::read_to_string(format!("/proc/{pid}/fd/{fd}")).ok()?,
        None => value,
    };
    somnav_node::args::NodePlan::from_json(&json).ok()
}

/// Sends `sig` to `pid`.
pub fn signal(pid: i32, sig: i32) {
    // SAFETY: kill(2) has no memory effects; a wrong pid is an error return, not UB.
    unsafe {
        libc::kill(pid, sig);
    }
}

/// The venv `$<var>`, else `target/<default>`, made there with `pip install <packages>` unless
/// `ready` already holds for it.
fn venv(var: &str, default: &str, ready: impl Fn(&Path) -> bool, packages: &[&str]) -> PathBuf {
    let venv = std::env::var_os(var)
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target").join(default));
    if !ready(&venv) {
        let ok = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .is_ok_and(|s| s.success())
            && Command::new(venv.join("bin/pip"))
                .current_dir(root())
                .args(["install", "--quiet"])
                .args(packages)
                .status()
                .is_ok_and(|s| s.success());
        assert!(ok, "cannot install {packages:?} into {}", venv.display());
    }
    venv
}

/// The Python venv with the stock rerun-sdk of the crate's version (its `rerun` CLI and its
/// reader): `$SOMNAV_RERUN_VENV`, else `target/rerun-venv`, made there on first use.
pub fn rerun_venv() -> &'static Path {
    static VENV: OnceLock<PathBuf> = OnceLock::new();
    VENV.get_or_init(|| {
        venv(
            "SOMNAV_RERUN_VENV",
            "rerun-venv",
            |v| v.join("bin/rerun").exists(),
            &["rerun-sdk[datafusion]==0.36.3"],
        )
    })
}

/// The Python venv for the graph's Python nodes: PyPI `iceoryx2` of the crate's version and
/// this repository's `somnav-ipc` with matplotlib (`pip install -e interfaces/python[plot]`):
/// `$SOMNAV_PY_VENV`, else `target/py-venv`, made there on first use.
pub fn py_venv() -> &'static Path {
    static VENV: OnceLock<PathBuf> = OnceLock::new();
    VENV.get_or_init(|| {
        venv(
            "SOMNAV_PY_VENV",
            "py-venv",
            |v| {
                Command::new(v.join("bin/python"))
                    .args(["-c", "import somnav_ipc, iceoryx2, matplotlib"])
                    .status()
                    .is_ok_and(|s| s.success())
            },
            &["iceoryx2==0.10.0", "-e", "interfaces/python[plot]"],
        )
    })
}

/// A venv with PyPI's Zenoh (`eclipse-zenoh` of the bridge's Zenoh version), for the
/// stranger of the two-host tests — a peer built apart from the project:
/// `$SOMNAV_ZENOH_VENV`, else `target/zenoh-venv`, made there on first use.
pub fn zenoh_venv() -> &'static Path {
    static VENV: OnceLock<PathBuf> = OnceLock::new();
    VENV.get_or_init(|| {
        venv(
            "SOMNAV_ZENOH_VENV",
            "zenoh-venv",
            |v| {
                Command::new(v.join("bin/python"))
                    .args(["-c", "import zenoh"])
                    .status()
                    .is_ok_and(|s| s.success())
            },
            &["eclipse-zenoh==1.10.2"],
        )
    })
}

/// The launcher with the Python venv's `python3` first on PATH, as a user who activated it
/// runs a graph whose roles name `python3` commands.
pub fn somnav_with_python() -> Command {
    let mut c = somnav();
    let path = std::env::var_os("PATH").unwrap_or_default();
    let mut dirs = vec![py_venv().join("bin")];
    dirs.extend(std::env::split_paths(&path));
    c.env("PATH", std::env::join_paths(dirs).expect("PATH"));
    c
}

/// The robot at the other end of a pty.
#[derive(Clone, Copy)]
pub enum Robot {
    /// This project's emulator (`somnav-khepera-emu`).
    Emulator,
    /// `tests/khepera_peer.py`: a Khepera II written apart from the project (its own room,
    /// sensors and position controller; no code shared with the driver).
    Peer,
}

/// A robot program running, and what it printed after its device line.
pub struct RobotProcess {
    /// The program.
    pub child: std::process::Child,
    /// The pty device it printed.
    pub device: String,
    /// Every line it printed since, as one text.
    pub printed: Arc<Mutex<String>>,
    /// The same lines, each with when it was read: a trace to time what the driver did.
    pub timed: Arc<Mutex<Vec<(Instant, String)>>>,
}

/// Starts `robot` with `args`; its output is collected by a thread, so its pipe never fills.
pub fn start_robot(robot: Robot, args: &[&str]) -> RobotProcess {
    let (mut cmd, prefix) = match robot {
        Robot::Emulator => (
            Command::new(bin_dir().join("somnav-khepera-emu")),
            "khepera-emu: device ",
        ),
        Robot::Peer => {
            let mut c = Command::new("python3");
            c.arg(root().join("tests/khepera_peer.py"));
            (c, "khepera-peer: device ")
        }
    };
    let mut child = cmd
        .current_dir(root())
        .args(args)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    out.read_line(&mut line).unwrap();
    let device = line
        .strip_prefix(prefix)
        .unwrap_or_else(|| panic!("no device line: {line:?}"))
        .trim()
        .to_string();
    let printed = Arc::new(Mutex::new(String::new()));
    let timed = Arc::new(Mutex::new(Vec::new()));
    let (p, t) = (printed.clone(), timed.clone());
    std::thread::spawn(move || {
        for l in out.lines().map_while(Result::ok) {
            let mut s = p.lock().unwrap();
            s.push_str(&l);
            s.push('\n');
            t.lock().unwrap().push((Instant::now(), l));
        }
    });
    RobotProcess {
        child,
        device,
        printed,
        timed,
    }
}

/// config/khepera.toml with the port `port` (and its world path absolute).
pub fn khepera_config(dir: &std::path::Path, port: &std::path::Path) -> std::path::PathBuf {
    // The emulator runs faster than the wall clock in these tests: so may the steps.
    let text = config_text("khepera.toml")
        .replace(
            "port = \"/tmp/somnav-khepera\"",
            &format!("port = {:?}", port.display().to_string()),
        )
        .replace(
            "mode = \"realtime\"",
            "mode = \"realtime\"\nrate_hz = 500.0",
        );
    let path = dir.join("khepera.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Collisions per 100 steps over steps `from..=to` of a metrics CSV (from the 100-step
/// windows that tile the span).
pub fn collisions_per_100(csv: &str, from: u64, to: u64) -> f64 {
    let w: Vec<f64> = csv
        .lines()
        .skip(1)
        .filter_map(|l| {
            let mut f = l.split(',');
            let step: u64 = f.next()?.parse().ok()?;
            (step >= from + 99 && step <= to && (step + 1 - from).is_multiple_of(100))
                .then(|| f.next()?.parse().ok())?
        })
        .collect();
    assert!(!w.is_empty());
    w.iter().sum::<f64>() / w.len() as f64
}

/// The text of `config/<name>` with its world path made absolute, so a copy runs anywhere.
pub fn config_text(name: &str) -> String {
    let world = root().join("config/worlds/world1.toml");
    std::fs::read_to_string(root().join("config").join(name))
        .expect("read the config")
        .replace(
            "world = \"config/worlds/world1.toml\"",
            &format!("world = {:?}", world.display().to_string()),
        )
}

/// A graph config in `dir`: config/sim.toml with the top-level keys `top` and the tables
/// `tables` added (its world path made absolute, so the copy runs from anywhere).
pub fn config_with(dir: &Path, top: &str, tables: &str) -> PathBuf {
    let text = config_text("sim.toml").replace("mode = \"lockstep\"", "");
    let path = dir.join("graph.toml");
    std::fs::write(&path, format!("{top}\n{text}\n{tables}\n")).unwrap();
    path
}

/// Runs the graph of `config` (a path, or relative to the repository) as `graph` for `steps`
/// with `seed` to completion, metrics into `dir`, plus `extra` arguments; its stderr. Panics
/// with the launcher's stderr if it fails.
pub fn run_config_to(
    config: impl AsRef<std::ffi::OsStr>,
    dir: &Path,
    graph: &str,
    steps: u64,
    seed: u64,
    extra: &[&std::ffi::OsStr],
) -> String {
    let out = somnav()
        .arg("run")
        .arg(config)
        .args(["--graph", graph])
        .arg("--steps")
        .arg(steps.to_string())
        .arg("--seed")
        .arg(seed.to_string())
        .arg("--out")
        .arg(dir)
        .args(extra)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{err}");
    err
}

/// Runs `cmd` (a `somnav` client: `set`, `get`, …) to its end: (success, stdout then stderr).
pub fn said_by(cmd: &mut Command) -> (bool, String) {
    let out = cmd.output().unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    (out.status.success(), text)
}

/// `somnav replay raw` into `dir` (state and metrics there; no Rerun recording unless
/// `extra` asks for one), plus `extra` arguments; (success, stderr).
pub fn replay_to(raw: &Path, dir: &Path, graph: &str, extra: &[&str]) -> (bool, String) {
    let mut c = somnav();
    c.arg("replay").arg(raw);
    if !extra.contains(&"--record") {
        c.arg("--no-record");
    }
    let out = c
        .args(["--graph", graph])
        .arg("--state-dir")
        .arg(dir.join("state"))
        .arg("--out")
        .arg(dir)
        .args(extra)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A `metrics.csv` read back: its step rows and its gap rows.
#[derive(Debug, Default)]
pub struct Table {
    /// Each step row: its step and its other fields.
    pub rows: Vec<(u64, Vec<String>)>,
    /// Each gap row: the first step absent and how many.
    pub gaps: Vec<(u64, u64)>,
}

impl Table {
    /// Parses a `metrics.csv` (with the csv crate, as a user's tool would).
    pub fn parse(text: &str) -> Table {
        let mut t = Table::default();
        let mut r = csv::Reader::from_reader(text.as_bytes());
        let header: Vec<String> = r
            .headers()
            .expect("header")
            .iter()
            .map(String::from)
            .collect();
        assert_eq!(
            header.last().map(String::as_str),
            Some("missing"),
            "{header:?}"
        );
        let mut last = 0;
        for (i, rec) in r.records().enumerate() {
            let rec = rec.expect("a well-formed row");
            let step: u64 = rec[0].parse().expect("a step number");
            assert!(step > last, "row {}: step {step} after step {last}", i + 2);
            last = step;
            let missing = &rec[rec.len() - 1];
            if missing.is_empty() {
                t.rows
                    .push((step, rec.iter().skip(1).map(String::from).collect()));
            } else {
                t.gaps.push((step, missing.parse().expect("a count")));
            }
        }
        t
    }

    /// Asserts the table holds each step of `first..=last` exactly once, in a row or a gap
    /// row, in order: nothing renumbered, nothing dropped unsaid.
    pub fn assert_covers(&self, first: u64, last: u64) {
        let mut spans: Vec<(u64, u64)> = self.rows.iter().map(|(s, _)| (*s, 1)).collect();
        spans.extend(self.gaps.iter().copied());
        spans.sort();
        let mut next = first;
        for (s, n) in spans {
            assert_eq!(
                s, next,
                "step {next} missing or counted twice (next entry: {s}, {n} steps)"
            );
            next = s + n;
        }
        assert_eq!(next, last + 1, "the table ends before step {last}");
    }

    /// The steps absent from the table.
    pub fn missing(&self) -> u64 {
        self.gaps.iter().map(|g| g.1).sum()
    }
}

/// Runs a stock rerun-sdk script of `tests/` on `rrd`; its stdout.
pub fn rrd_script(script: &str, rrd: &Path) -> String {
    rrd_script_on(script, &[rrd.to_path_buf()])
}

/// Runs a stock rerun-sdk script of `tests/` on the recordings `rrds`; its stdout.
pub fn rrd_script_on(script: &str, rrds: &[PathBuf]) -> String {
    rrd_script_with(script, rrds.iter().map(|p| p.as_os_str()))
}

/// The poses of the robot `entity` (`/world/robot`, a fleet's `/world/robots/<name>` or
/// `/worlds/<name>/robot`) in
/// the recording `rrd`, by the stock rerun-sdk: (step, x, y) in the order recorded.
pub fn rrd_poses(rrd: &Path, entity: &str) -> Vec<(u64, f64, f64)> {
    rrd_script_with("rrd_poses.py", [rrd.as_os_str(), entity.as_ref()])
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            (
                f[0].parse().unwrap(),
                f[1].parse().unwrap(),
                f[2].parse().unwrap(),
            )
        })
        .collect()
}

/// Runs a stock rerun-sdk script of `tests/` with `args`; its stdout.
fn rrd_script_with<'a>(
    script: &str,
    args: impl IntoIterator<Item = &'a std::ffi::OsStr>,
) -> String {
    let read = Command::new(rerun_venv().join("bin/python"))
        .arg(root().join("tests").join(script))
        .args(args)
        .output()
        .unwrap();
    assert!(
        read.status.success(),
        "{script}: {}",
        String::from_utf8_lossy(&read.stderr)
    );
    String::from_utf8(read.stdout).unwrap()
}

/// When the body sensed each step's frame, as the recordings `rrds` hold it (their `time`
/// timeline, read by the stock rerun-sdk): (step, ns since the epoch), in the order recorded.
pub fn frame_times(rrds: &[PathBuf]) -> Vec<(u64, u64)> {
    rrd_script_on("rrd_step_times.py", rrds)
        .lines()
        .map(|l| {
            let (s, t) = l.split_once('\t').unwrap();
            (s.parse().unwrap(), t.parse().unwrap())
        })
        .collect()
}

/// The step times of consecutive steps (k−1, k) in `times`: (k, duration). Steps not recorded
/// (a gap) end no step time.
pub fn step_times(times: &[(u64, u64)]) -> Vec<(u64, Duration)> {
    times
        .windows(2)
        .filter(|w| w[1].0 == w[0].0 + 1)
        .map(|w| (w[1].0, Duration::from_nanos(w[1].1.saturating_sub(w[0].1))))
        .collect()
}

/// The `q`-quantile (0..=1) of `sorted`, by the nearest rank.
pub fn quantile(sorted: &[Duration], q: f64) -> Duration {
    if sorted.is_empty() {
        return Duration::ZERO;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// `rerun rrd <args> <rrd>` of the stock CLI: (success, stdout and stderr).
pub fn rerun_rrd(args: &[&str], rrd: &Path) -> (bool, String) {
    let out = Command::new(rerun_venv().join("bin/rerun"))
        .arg("rrd")
        .args(args)
        .arg(rrd)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

/// Compares the metric series of the recording, read by the stock Python reader, with the
/// run's CSV, step by step, over the steps the recording holds; returns (steps compared, the
/// last step in the recording).
pub fn compare_metrics(rrd: &Path, csv: &Path) -> (usize, u64) {
    let rrd_rows: std::collections::HashMap<u64, Vec<f64>> = rrd_script("rrd_metrics.py", rrd)
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[0] as u64, v[1..].to_vec())
        })
        .collect();
    let last = rrd_rows.keys().copied().max().unwrap_or(0);
    let csv = std::fs::read_to_string(csv).unwrap();
    let mut compared = 0;
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let step: u64 = f[0].parse().unwrap();
        let Some(got) = rrd_rows.get(&step) else {
            assert!(step > last, "step {step} missing from the recording");
            continue;
        };
        let want: Vec<f64> = f[1..5].iter().map(|x| x.parse().unwrap()).collect();
        // The CSV rounds collisions and forward share to 4 decimals, the others to 6.
        for (k, (g, w)) in got.iter().zip(&want).enumerate() {
            let tol = if k == 0 || k == 3 { 6e-5 } else { 6e-7 };
            assert!(
                (g - w).abs() <= tol,
                "step {step} column {k}: rrd {g} csv {w}"
            );
        }
        compared += 1;
    }
    (compared, last)
}

/// Asserts two CSVs are equal, naming the first line that differs (not printing both).
pub fn assert_same_csv(got: &str, want: &str) {
    let first = got.lines().zip(want.lines()).position(|(a, b)| a != b);
    if let Some(i) = first {
        panic!(
            "line {}: graph '{}', in-process '{}'",
            i + 1,
            got.lines().nth(i).unwrap_or(""),
            want.lines().nth(i).unwrap_or("")
        );
    }
    assert_eq!(got.lines().count(), want.lines().count(), "line counts");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_times_skip_gaps_and_quantiles_take_the_nearest_rank() {
        // Steps 1, 2, 3 then 5 (4 unrecorded): two step times, none across the gap.
        let t = [(1, 1_000), (2, 3_000), (3, 3_500), (5, 9_000)];
        assert_eq!(
            step_times(&t),
            [
                (2, Duration::from_nanos(2000)),
                (3, Duration::from_nanos(500))
            ]
        );
        let d: Vec<Duration> = (1..=100).map(Duration::from_millis).collect();
        // Nearest rank: ⌈0.99 · 100⌉ = 99th value, ⌈0.5 · 100⌉ = 50th.
        assert_eq!(quantile(&d, 0.99), Duration::from_millis(99));
        assert_eq!(quantile(&d, 0.5), Duration::from_millis(50));
        assert_eq!(quantile(&d, 1.0), Duration::from_millis(100));
        assert_eq!(quantile(&d[..1], 0.0), Duration::from_millis(1));
        assert_eq!(quantile(&[], 0.5), Duration::ZERO);
    }
}
