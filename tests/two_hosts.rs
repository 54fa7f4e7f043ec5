//! One graph on two hosts, tested on one machine as two: each host an iceoryx2 domain of its
//! own (config, root folder, prefix), its launcher started with `--host`, and what `somnav
//! status` says of each part read back.

use crate::{Launched, RUN_LIMIT, Table, finish_all, somnav};
use somnav_node::port::ICEORYX2_CONFIG_ENV;
use std::path::{Path, PathBuf};

/// A loopback TCP port free now for the robot host's Zenoh listener, below Linux's ephemeral
/// range (32768-60999): the OS's own pick (port 0) lies in that range, where any connection
/// made meanwhile (a bridge's, another test's) may take it as its source port before the
/// robot listens. Each call of this test binary gets a port of its own.
pub fn free_port() -> u16 {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let base = (std::process::id() % 600) * 20;
    loop {
        let port = 20_000 + (base + NEXT.fetch_add(1, Ordering::Relaxed)) % 12_000;
        if std::net::TcpListener::bind(("127.0.0.1", port as u16)).is_ok() {
            return port as u16;
        }
    }
}

/// The iceoryx2 domain of `host` in `dir`: its config file, and the root folder it keeps its
/// shared-memory bookkeeping in. Its prefix is the test's own too: the shared memory itself
/// is named by the prefix alone (in /dev/shm), so two tests running at once with the same
/// prefix would share the services every domain has under one name (iceoryx2's own).
pub fn domain(dir: &Path, host: &str) -> (PathBuf, PathBuf) {
    use std::hash::{Hash, Hasher};
    let root = dir.join(format!("iox-{host}"));
    let cfg = dir.join(format!("iceoryx2-{host}.toml"));
    let mut h = std::collections::hash_map::DefaultHasher::new();
    dir.hash(&mut h);
    let prefix = format!("{host}{:08x}_", h.finish() as u32);
    std::fs::write(
        &cfg,
        format!(
            "[global]\nroot-path = \"{}/\"\nprefix = \"{prefix}\"\n",
            root.display()
        ),
    )
    .unwrap();
    (cfg, root)
}

/// The graph config `text` (written to `dir/file`, so the metrics carry its condition) split
/// over two hosts: the robot runs the body and the motor and listens on `port`, the learner
/// the maps (and the logger) and connects to it; each host its own iceoryx2 domain.
pub fn split(dir: &Path, port: u16, file: &str, text: &str) -> PathBuf {
    let (robot, _) = domain(dir, "robot");
    let (learner, _) = domain(dir, "learner");
    let cfg = dir.join(file);
    std::fs::write(
        &cfg,
        format!(
            "name = \"{}\"\n{text}\n\
             [hosts.robot]\nruns = [\"body\", \"motor\"]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n\
             iceoryx2_config = {:?}\n\
             [hosts.learner]\nruns = [\"sensory-map\", \"q-learner\", \"logger\"]\n\
             connect = [\"tcp/127.0.0.1:{port}\"]\niceoryx2_config = {:?}\n",
            // The test's own name: two tests at once split the same file.
            crate::graph_name(&test_of(dir)),
            robot.display().to_string(),
            learner.display().to_string(),
        ),
    )
    .unwrap();
    cfg
}

/// The name of the test whose scratch folder is `dir` (`hosts-swap`).
pub fn test_of(dir: &Path) -> String {
    let name = dir.file_name().unwrap().to_string_lossy();
    let own = format!("somnav-e2e-{}-", std::process::id());
    name.strip_prefix(&own).unwrap_or(&name).to_string()
}

/// The graph name of a config [`split`] wrote.
pub fn graph_of(cfg: &Path) -> String {
    let text = std::fs::read_to_string(cfg).unwrap();
    let first = text.lines().next().unwrap();
    first
        .strip_prefix("name = \"")
        .and_then(|r| r.strip_suffix('"'))
        .unwrap()
        .to_string()
}

/// `somnav status --graph graph` as run on `host` (in its iceoryx2 domain).
pub fn status_on(dir: &Path, host: &str, graph: &str) -> String {
    let out = somnav()
        .env(
            ICEORYX2_CONFIG_ENV,
            dir.join(format!("iceoryx2-{host}.toml")),
        )
        .args(["status", "--graph", graph])
        .output()
        .expect("run somnav status");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The step host `host`'s part is at, in a status text (0 if it is not there).
pub fn step_in(status: &str, host: &str) -> u64 {
    part_in(status, host)
        .split("  step ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or(0)
}

/// The pid of `process` in host `host`'s part of a status text, if it runs.
pub fn pid_in(status: &str, host: &str, process: &str) -> Option<u32> {
    part_in(status, host)
        .lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .find(|w| w.first() == Some(&process) && w.last() == Some(&"up"))
        .and_then(|w| w.get(1)?.parse().ok())
}

/// Host `host`'s part of a status text: from its header line to the next header.
pub fn part_in<'a>(status: &'a str, host: &str) -> &'a str {
    let Some(at) = status.find(&format!("  host {host}  ")) else {
        return "";
    };
    let rest = &status[at..];
    let end = rest[1..].find("\ngraph ").map_or(rest.len(), |e| e + 1);
    &rest[..end]
}

/// Starts the launcher of `host` for `cfg`, its state (and `--out`) in `dir/<host>`.
pub fn launch(cfg: &Path, host: &str, dir: &Path, extra: &[&str]) -> Launched {
    let own = dir.join(host);
    Launched::start(
        somnav()
            .arg("run")
            .arg(cfg)
            .args(["--host", host, "--seed", "7", "--out"])
            .arg(&own)
            .arg("--state-dir")
            .arg(own.join("state"))
            .args(extra),
    )
}

/// Starts the robot host's launcher for `steps` steps, holding the graph at `pause` (the
/// robot runs the body, which the pause holds).
pub fn launch_paused(cfg: &Path, dir: &Path, steps: u64, pause: &crate::Pause) -> Launched {
    let mut args = vec!["--steps".to_string(), steps.to_string()];
    args.extend(
        pause
            .args()
            .iter()
            .map(|a| a.to_string_lossy().into_owned()),
    );
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    launch(cfg, "robot", dir, &args)
}

/// Starts both hosts' launchers for `steps` steps, the learner recording to `rrd`.
pub fn launch_both(cfg: &Path, dir: &Path, steps: u64, rrd: &Path) -> (Launched, Launched) {
    let n = steps.to_string();
    let robot = launch(cfg, "robot", dir, &["--steps", &n]);
    let learner = launch(
        cfg,
        "learner",
        dir,
        &["--steps", &n, "--record", rrd.to_str().unwrap()],
    );
    (robot, learner)
}

/// Waits for both hosts' launchers (at most [`RUN_LIMIT`]): the robot's stderr and the
/// learner's, after asserting both succeeded (else the test fails with both).
pub fn finish_both(robot: Launched, learner: Launched) -> (String, String) {
    let mut errs = finish_all(vec![("robot", robot), ("learner", learner)], RUN_LIMIT);
    let learner_err = errs.pop().expect("two");
    (errs.pop().expect("two"), learner_err)
}

/// Waits for both launchers, then stops the robot `emu`; both stderrs and the learner's
/// `metrics.csv`, asserted to cover steps 1..=`steps`.
pub fn finish_with_robot(
    (robot, learner): (Launched, Launched),
    emu: &mut crate::RobotProcess,
    dir: &Path,
    steps: u64,
) -> (String, String, String) {
    let (robot_err, learner_err) = finish_both(robot, learner);
    emu.child.kill().unwrap();
    emu.child.wait().unwrap();
    let csv = std::fs::read_to_string(dir.join("learner/metrics.csv")).unwrap();
    Table::parse(&csv).assert_covers(1, steps);
    (robot_err, learner_err, csv)
}

/// The files an iceoryx2 domain's root holds (none once its processes all ended cleanly).
pub fn files_under(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut todo = vec![root.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                todo.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out
}
