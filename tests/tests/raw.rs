//! Raw recordings end to end: `somnav run --raw` records every message of the real graph in
//! the stock iceoryx2 record format; the stock reader and the stock `iox2 service replay`
//! read it; `somnav raw info` / `export` describe it; `somnav replay` re-simulates a run that
//! cannot be repeated (the emulated Khepera on the wall clock, faults, a live swap) to the same
//! decisions and the same final checkpoints; a killed recorder loses nothing it wrote; bad
//! recordings are refused by name.

use somnav_node::payload::{GraphStatus, SensorFrame};
use somnav_node::raw::{self, RawReader};
use somnav_tests::raw_cli::{info_line, raw_info, record_sim, text};
use somnav_tests::{
    Robot, bin_dir, config_text, graph_name, pids_of, replay_to as replay, scratch, signal, somnav,
    start_robot, wait_for_step, wait_until,
};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn same_files(a: &Path, b: &Path, names: &[&str]) {
    for n in names {
        let (x, y) = (
            std::fs::read(a.join(n)).unwrap(),
            std::fs::read(b.join(n)).unwrap(),
        );
        assert!(
            x == y,
            "{n} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

/// Replays `raw` into `dir/again` (with `extra` options) and checks it re-simulated the run
/// of `dir` exactly: the same decision at every step, the same final checkpoints; the
/// replay's stderr.
fn replay_exactly(raw: &Path, dir: &Path, graph: &str, extra: &[&str]) -> String {
    let again = dir.join("again");
    let (ok, err) = replay(raw, &again, graph, extra);
    assert!(ok, "{err}");
    assert!(
        err.contains("the graph's action equals the recorded one at all"),
        "{err}"
    );
    assert!(
        err.contains("the final checkpoints equal the recorded run's byte for byte"),
        "{err}"
    );
    same_files(
        &dir.join("state"),
        &again.join("state"),
        &["q_learner.json", "sensory_map.json"],
    );
    err
}

#[test]
fn a_lockstep_run_is_recorded_whole_and_replays_to_the_same_decisions_and_checkpoints() {
    let dir = scratch("raw-sim");
    let graph = graph_name("raw-sim");
    record_sim(&dir, &graph, 2000, &[]);
    let rawdir = dir.join("raw");
    // Every per-step service holds every step; nothing is torn.
    let (code, info) = raw_info(&rawdir);
    assert_eq!(code, Some(0), "{info}");
    for topic in ["sensor_frame", "percept", "action", "wheel_command"] {
        let l = info_line(&info, topic);
        assert!(l.contains("steps 1..=2001"), "{l}");
        assert!(!l.contains("missed") && !l.contains("torn"), "{l}");
    }
    assert!(info.contains("steps 1..=2001: 2001 steps\n"), "{info}");
    assert!(info_line(&info, "event").contains("0 never came"), "{info}");
    // The stock reader reads each file whole, with the service name of the graph (not the
    // percepts: it takes a read call per byte).
    for topic in ["sensor_frame", "action", "event", "map_snapshot", "status"] {
        let path = raw::path(&rawdir, topic);
        let (header, records) = raw::file::read_stock(&path).unwrap();
        assert_eq!(
            header.service_name.as_str(),
            format!("somnav/{graph}/{topic}")
        );
        let ours = RawReader::open(&path).unwrap();
        assert_eq!(records.len(), ours.records.len(), "{topic}");
        assert!(!records.is_empty(), "{topic}");
    }
    // The launcher's last status, sent as the run ends, says where it stopped (a run shorter
    // than the status period still has one).
    let statuses = RawReader::open(&raw::path(&rawdir, "status")).unwrap();
    let last = statuses.records.last().unwrap();
    let last = raw::decode::<GraphStatus>(&last.payload).unwrap();
    assert_eq!(last.step, 2000);
    // The CSV export: a row per record, the time first.
    let out = somnav()
        .args(["raw", "export"])
        .arg(&rawdir)
        .arg("--csv")
        .output()
        .unwrap();
    assert!(out.status.success(), "{:?}", text(&out));
    let csv = std::fs::read_to_string(rawdir.join("csv/sensor_frame.csv")).unwrap();
    let frames = RawReader::open(&raw::path(&rawdir, "sensor_frame")).unwrap();
    assert_eq!(csv.lines().count(), frames.records.len() + 1);
    assert!(csv.starts_with("time_ms,step,stamp_ns,body,collided,sensors,range_0"));
    // A FIFO planted at an output's name: refused at once, naming it (it blocked for good).
    let planted = dir.join("planted");
    std::fs::create_dir_all(&planted).unwrap();
    let fifo = planted.join("percept.csv");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap();
    assert!(made.success());
    let mut export = std::process::Command::new(somnav_tests::bin_dir().join("somnav"));
    export
        .args(["raw", "export"])
        .arg(&rawdir)
        .arg("--csv")
        .arg("--out")
        .arg(&planted);
    let out = somnav_tests::Launched::start(&mut export).wait_within(Duration::from_secs(30));
    assert!(!out.0.success(), "{}", out.1);
    assert!(out.1.contains("percept.csv"), "{}", out.1);
    // Re-simulated: the same decision at every step, the same checkpoints and metrics; and,
    // as the run was recorded without a viewer, its Rerun recording made from the replay.
    let rrd = dir.join("replay.rrd");
    replay_exactly(
        &rawdir,
        &dir,
        &graph_name("raw-sim-again"),
        &["--record", rrd.to_str().unwrap()],
    );
    let again = dir.join("again");
    // The stock rerun-sdk reads it: the robot at every step where the recorded frame had it.
    let poses: std::collections::BTreeMap<u64, (f64, f64)> =
        somnav_tests::rrd_script("rrd_poses.py", &rrd)
            .lines()
            .map(|l| {
                let f: Vec<&str> = l.split('\t').collect();
                (
                    f[0].parse().unwrap(),
                    (f[1].parse().unwrap(), f[2].parse().unwrap()),
                )
            })
            .collect();
    let recorded: Vec<SensorFrame> = RawReader::open(&raw::path(&rawdir, "sensor_frame"))
        .unwrap()
        .records
        .iter()
        .filter_map(|r| raw::decode::<SensorFrame>(&r.payload))
        .collect();
    assert!(
        poses.len() >= 2000,
        "{} poses in the replay's recording",
        poses.len()
    );
    for f in &recorded {
        let Some(&(x, y)) = poses.get(&f.step) else {
            panic!("step {} has no pose in {}", f.step, rrd.display())
        };
        assert!(
            (x - f.pose[0] as f64).abs() < 1e-5 && (y - f.pose[1] as f64).abs() < 1e-5,
            "step {}: ({x}, {y}) vs the recorded frame's {:?}",
            f.step,
            f.pose
        );
    }
    // The metrics too, but for the condition column, which names the body.
    let metrics = |d: &Path| std::fs::read_to_string(d.join("metrics.csv")).unwrap();
    assert_eq!(
        metrics(&again).replace(",replay,", ",sim,"),
        metrics(&dir),
        "metrics.csv of the replay"
    );
}

#[test]
fn a_run_on_the_emulated_khepera_with_faults_and_a_swap_is_re_simulated_exactly() {
    let dir = scratch("raw-khepera");
    let tty = dir.join("tty");
    let (mut emu, _, _) = {
        let r = start_robot(
            Robot::Emulator,
            &[
                "--link",
                tty.to_str().unwrap(),
                "--speedup",
                "20",
                "--seed",
                "5",
                "--garbage",
                "0.03",
                "--drop",
                "0.03",
            ],
        );
        (r.child, r.device, r.printed)
    };
    // The Khepera graph on the wall clock at 50 steps/s, recorded raw.
    let cfg = dir.join("khepera.toml");
    let text_cfg = somnav_tests::config_text("khepera.toml")
        .replace(
            "port = \"/tmp/somnav-khepera\"",
            &format!("port = {:?}", tty.display().to_string()),
        )
        .replace("mode = \"realtime\"", "mode = \"realtime\"\nrate_hz = 50.0");
    std::fs::write(&cfg, text_cfg).unwrap();
    let graph = graph_name("raw-khepera");
    let rawdir = dir.join("raw");
    let mut run = somnav()
        .arg("run")
        .arg(&cfg)
        .args(["--steps", "400", "--no-record", "--graph", &graph])
        .arg("--raw")
        .arg(&rawdir)
        .arg("--state-dir")
        .arg(dir.join("state"))
        .arg("--out")
        .arg(&dir)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_step(&graph, 200);
    // A live swap to the simulator: the frames' source changes, no transition spans it.
    let (said, _) = somnav_tests::swap_body(&graph, "sim", None);
    assert!(said.contains("swap: khepera → sim"), "{said}");
    let status = run.wait().unwrap();
    let err = std::io::read_to_string(run.stderr.take().unwrap()).unwrap();
    emu.kill().unwrap();
    emu.wait().unwrap();
    assert!(status.success(), "{err}");
    // The faults were real: the driver reported some.
    assert!(err.contains("attempt 1: "), "{err}");
    let (code, info) = raw_info(&rawdir);
    assert_eq!(code, Some(0), "{info}");
    // Re-simulated in lockstep: every decision as recorded, the same final checkpoints.
    let rerr = replay_exactly(&rawdir, &dir, &graph_name("raw-khepera-again"), &[]);
    // The launchers' own figures of each run: steps per second of the graph.
    let rate = |e: &str| -> f64 {
        let l = e
            .lines()
            .rev()
            .find(|l| l.contains("steps/s), "))
            .unwrap_or_else(|| panic!("no rate in {e}"));
        l.split(" s (")
            .nth(1)
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    // A figure, not a check (a loaded machine decides it): tools/bench/replay-speed.sh.
    let (then, now) = (rate(&err), rate(&rerr));
    eprintln!(
        "recorded run {then:.0} steps/s, its replay {now:.0} steps/s ({:.0}x)",
        now / then
    );
}

#[test]
fn a_recorder_killed_mid_run_is_restarted_and_every_file_stays_whole() {
    let dir = scratch("raw-kill");
    let graph = graph_name("raw-kill");
    // Paced at 1000 steps/s: the kill at step 3000 finds the run going (lockstep, an idle
    // machine once ran all 8000 steps before the test looked for the recorder).
    let cfg = dir.join("paced.toml");
    std::fs::write(
        &cfg,
        config_text("sim.toml").replace(
            "mode = \"lockstep\"",
            "mode = \"realtime\"\nrate_hz = 1000.0",
        ),
    )
    .unwrap();
    let mut run = somnav()
        .arg("run")
        .arg(&cfg)
        .args(["--no-record", "--graph", &graph])
        .args(["--steps", "8000"])
        .arg("--raw")
        .arg(dir.join("raw"))
        .arg("--state-dir")
        .arg(dir.join("state"))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_step(&graph, 3000);
    let first = pids_of(&graph, Some("recorder"));
    assert_eq!(first.len(), 1);
    signal(first[0], libc::SIGKILL);
    wait_until(
        "the recorder came back",
        Duration::from_secs(20),
        Duration::from_millis(20),
        || {
            let p = pids_of(&graph, Some("recorder"));
            p.len() == 1 && p != first
        },
    );
    let status = run.wait().unwrap();
    let err = std::io::read_to_string(run.stderr.take().unwrap()).unwrap();
    assert!(status.success(), "{err}");
    assert!(err.contains("recorder exited (signal: 9"), "{err}");
    // Every file is whole again for the stock reader (a torn end was cut on restart) and
    // holds the end of the run. (Not the percepts: the stock reader takes a read call per
    // byte, minutes for their 50 MB.)
    let rawdir = dir.join("raw");
    for topic in ["sensor_frame", "action", "wheel_command", "event"] {
        let path = raw::path(&rawdir, topic);
        let (_, stock) = raw::file::read_stock(&path).unwrap_or_else(|e| panic!("{e}"));
        assert!(!stock.is_empty());
    }
    let (code, info) = raw_info(&rawdir);
    assert_eq!(code, Some(0), "{info}");
    assert!(!info.contains("torn"), "{info}");
    let frames = info_line(&info, "sensor_frame");
    assert!(frames.contains("steps 1..=8001"), "{frames}");
    // What the dead recorder had not written yet is counted, never renumbered.
    let r = RawReader::open(&raw::path(&rawdir, "sensor_frame")).unwrap();
    let seqs: Vec<u64> = r
        .records
        .iter()
        .filter_map(|x| raw::decode::<SensorFrame>(&x.payload))
        .map(|f| f.step)
        .collect();
    assert!(seqs.windows(2).all(|w| w[1] >= w[0]), "steps in order");
}

/// The stock CLI `iox2` of iceoryx2 0.10.0: `$SOMNAV_IOX2`, else `target/iox2-cli/bin/iox2`,
/// installed there with cargo on first use (as CI does).
fn iox2() -> PathBuf {
    if let Some(p) = std::env::var_os("SOMNAV_IOX2") {
        return PathBuf::from(p);
    }
    let root = somnav_tests::root().join("target/iox2-cli");
    let bin = root.join("bin/iox2");
    if !bin.exists() {
        let ok = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
            .args([
                "install",
                "iceoryx2-cli",
                "--version",
                "=0.10.0",
                "--locked",
                "--quiet",
            ])
            .arg("--root")
            .arg(&root)
            .status()
            .is_ok_and(|s| s.success());
        assert!(
            ok,
            "cannot install iceoryx2-cli 0.10.0 into {}",
            root.display()
        );
    }
    bin
}

#[test]
fn the_stock_iox2_service_replay_plays_a_recorded_service_into_a_reader() {
    let dir = scratch("raw-iox2");
    let graph = graph_name("raw-iox2");
    record_sim(&dir, &graph, 200, &[]);
    let file = raw::path(&dir.join("raw"), "sensor_frame");
    let recorded: Vec<SensorFrame> = RawReader::open(&file)
        .unwrap()
        .records
        .iter()
        .filter_map(|r| raw::decode(&r.payload))
        .collect();
    let _ = bin_dir();
    // A reader of the graph's frames, as the sensory map opens them; then the stock replay.
    let node =
        somnav_node::Node::open(&graph, "reader", &somnav_sensory_map::task::DECLARATION).unwrap();
    let frames = node.reader::<SensorFrame>(4096).unwrap();
    let iox2 = iox2();
    let path = format!(
        "{}:{}",
        iox2.parent().unwrap().display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut child = Command::new(&iox2)
        .env("PATH", path)
        .args(["service", "replay", "-i"])
        .arg(&file)
        // Its own folder: iceoryx2 reads `config/iceoryx2.toml` of the working directory.
        .current_dir(&dir)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // Read while it plays (a sample goes with its publisher when that exits).
    let t0 = Instant::now();
    let mut got = Vec::new();
    let mut exited = None;
    while got.len() < recorded.len() && t0.elapsed() < Duration::from_secs(20) {
        match frames.try_recv().unwrap() {
            Some(f) => got.push(f),
            None => {
                if exited.is_none() {
                    exited = child.try_wait().unwrap();
                } else {
                    break;
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }
    }
    let status = match exited {
        Some(s) => s,
        None => child.wait().unwrap(),
    };
    assert!(status.success(), "iox2 service replay: {status}");
    assert_eq!(got.len(), recorded.len());
    assert!(
        got == recorded,
        "the replayed frames are the recorded ones, bit for bit"
    );
}

#[test]
fn a_graph_on_two_hosts_is_recorded_whole_on_the_learner_and_replays_on_one_machine() {
    use somnav_tests::two_hosts::{finish_both, free_port, launch, split};
    let dir = scratch("raw-hosts");
    let cfg = split(&dir, free_port(), "sim.toml", &config_text("sim.toml"));
    // The robot host does not run the logger: --raw there is refused, naming the learner.
    let out = somnav()
        .arg("run")
        .arg(&cfg)
        .args(["--host", "robot", "--raw"])
        .arg(dir.join("robot-raw"))
        .output()
        .unwrap();
    let (_, err) = text(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("is made on host 'learner': pass --raw there"),
        "{err}"
    );
    // Recorded on the learner: every topic of both hosts, the robot's wheel commands too.
    let raw_dir = dir.join("raw");
    let robot = launch(&cfg, "robot", &dir, &["--steps", "1000"]);
    let learner = launch(
        &cfg,
        "learner",
        &dir,
        &[
            "--steps",
            "1000",
            "--no-record",
            "--raw",
            raw_dir.to_str().unwrap(),
        ],
    );
    let (robot_err, learner_err) = finish_both(robot, learner);
    // No writer waited out a reader that never came (the bridge reads for the recorder).
    for err in [&robot_err, &learner_err] {
        assert!(!err.contains("came within"), "{err}");
    }
    let (code, info) = raw_info(&raw_dir);
    assert_eq!(code, Some(0), "{info}");
    for topic in ["sensor_frame", "percept", "action", "wheel_command"] {
        let l = info_line(&info, topic);
        assert!(l.contains("steps 1..=1001"), "{l}");
        assert!(!l.contains("missed") && !l.contains("torn"), "{l}");
    }
    // Replayed on one machine: the same decision at every step, the same final checkpoints
    // as the learner's.
    let learner_dir = dir.join("learner");
    replay_exactly(&raw_dir, &learner_dir, &graph_name("raw-hosts-again"), &[]);
}
