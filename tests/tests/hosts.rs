//! One graph on two hosts (issue 14), tested on one machine as two: two iceoryx2 domains (each
//! host's processes with an iceoryx2 config of their own root path and prefix, so neither
//! sees the other's shared memory), joined by iceoryx2's stock Zenoh tunnel over loopback TCP,
//! which each host's launcher starts as its bridge.

use somnav_tests::{Table, config_text, in_process_csv, scratch, somnav, zenoh_tunnel};
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};

/// A loopback TCP port free now (the OS's pick), for the robot host's Zenoh listener.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// The iceoryx2 domain of `host` in `dir`: its config file, and the root folder it keeps its
/// shared-memory bookkeeping in.
fn domain(dir: &Path, host: &str) -> (PathBuf, PathBuf) {
    let root = dir.join(format!("iox-{host}"));
    let cfg = dir.join(format!("iceoryx2-{host}.toml"));
    std::fs::write(
        &cfg,
        format!(
            "[global]\nroot-path = \"{}/\"\nprefix = \"{host}_\"\n",
            root.display()
        ),
    )
    .unwrap();
    (cfg, root)
}

/// config/sim.toml (named `sim.toml` in `dir`, so the metrics carry the same condition) split
/// over two hosts: the robot runs the body and the motor and listens on `port`, the learner
/// the maps (and the logger) and connects to it.
fn two_hosts(dir: &Path, port: u16) -> PathBuf {
    let (robot, _) = domain(dir, "robot");
    let (learner, _) = domain(dir, "learner");
    let text = config_text("sim.toml");
    let cfg = dir.join("sim.toml");
    std::fs::write(
        &cfg,
        format!(
            "name = \"{}\"\n{text}\n\
             [hosts.robot]\nruns = [\"body\", \"motor\"]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n\
             iceoryx2_config = {:?}\n\
             [hosts.learner]\nruns = [\"sensory-map\", \"q-learner\", \"logger\"]\n\
             connect = [\"tcp/127.0.0.1:{port}\"]\niceoryx2_config = {:?}\n\
             [zenoh]\ntunnel = {:?}\n",
            somnav_tests::graph_name("hosts"),
            robot.display().to_string(),
            learner.display().to_string(),
            zenoh_tunnel().display().to_string()
        ),
    )
    .unwrap();
    cfg
}

/// Starts the launcher of `host` for `cfg`, its state (and `--out`) in `dir/<host>`.
fn launch(cfg: &Path, host: &str, dir: &Path, extra: &[&str]) -> Child {
    let own = dir.join(host);
    somnav()
        .arg("run")
        .arg(cfg)
        .args(["--host", host, "--seed", "7", "--out"])
        .arg(&own)
        .arg("--state-dir")
        .arg(own.join("state"))
        .args(extra)
        .stderr(Stdio::piped())
        .spawn()
        .expect("start somnav run")
}

/// Waits for a launcher; its stderr (carriage returns as line ends), after asserting it
/// succeeded.
fn finish(mut child: Child, host: &str) -> String {
    let status = child.wait().expect("wait for somnav");
    let err = std::io::read_to_string(child.stderr.take().expect("stderr"))
        .unwrap_or_default()
        .replace('\r', "\n");
    assert!(status.success(), "host {host}: {status}\n{err}");
    err
}

/// The files an iceoryx2 domain's root holds (none once its processes all ended cleanly).
fn files_under(root: &Path) -> Vec<PathBuf> {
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

#[test]
fn a_lockstep_graph_split_over_two_hosts_computes_what_the_one_machine_graph_does() {
    let dir = scratch("hosts-lockstep");
    let cfg = two_hosts(&dir, free_port());
    let steps = 1000;
    let n = steps.to_string();
    let robot = launch(&cfg, "robot", &dir, &["--steps", &n]);
    let learner = launch(&cfg, "learner", &dir, &["--steps", &n, "--no-record"]);
    let learner_err = finish(learner, "learner");
    let robot_err = finish(robot, "robot");
    for (host, err) in [("robot", &robot_err), ("learner", &learner_err)] {
        assert!(err.contains("started bridge (pid"), "{host}: {err}");
        let rate = err.lines().find(|l| l.contains("somnav: graph step"));
        eprintln!("host {host}: {}", rate.unwrap_or("no summary"));
    }
    // The split changes where the processes run, not what they compute.
    let csv = std::fs::read_to_string(dir.join("learner/metrics.csv")).unwrap();
    let t = Table::parse(&csv);
    t.assert_covers(1, steps);
    assert_eq!(t.missing(), 0, "{learner_err}");
    assert_eq!(csv, in_process_csv("config/sim.toml", 7, steps));
    for host in ["robot", "learner"] {
        let left = files_under(&dir.join(format!("iox-{host}")));
        assert!(left.is_empty(), "host {host} left {left:?}");
    }
}
