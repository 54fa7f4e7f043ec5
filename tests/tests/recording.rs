//! The recording of a real graph: what the logger writes is what the stock Rerun tools read
//! (the CLI and the Python SDK), through a logger killed twice and beside a spawned viewer.

use somnav_node::payload::stamp_now;
use somnav_tests::{
    Launched, Pause, RUN_LIMIT, compare_metrics, config_with, frame_times, graph_name, pids_of,
    quantile, rerun_rrd, rerun_venv, root, rrd_script, run_config_to, scratch, signal, somnav,
    step_times, wait_until,
};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn secs(n: u64) -> Duration {
    Duration::from_secs(n)
}

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

/// Runs the simulator graph `graph` for `steps` with `seed` to completion, metrics into `dir`,
/// plus `extra` arguments; panics with the launcher's stderr if it fails.
fn run_to(dir: &Path, graph: &str, steps: u64, seed: u64, extra: &[&std::ffi::OsStr]) -> String {
    run_config_to("config/sim.toml", dir, graph, steps, seed, extra)
}

#[test]
fn the_sensory_map_publishes_snapshots_for_the_logger() {
    use somnav_node::payload::{MapKindTag, MapSnapshot};
    use somnav_node::{Node, Role};
    let graph = graph_name("snap");
    // A reader in the graph before it starts, as the logger will be.
    let node = Node::open(&graph, "reader", Role::CLIENT).unwrap();
    let inbox = node.subscriber::<MapSnapshot>(2).unwrap();
    let child = Launched::start(somnav().args([
        "run",
        "config/sim.toml",
        "--graph",
        &graph,
        "--steps",
        "2000",
    ]));
    let snap = inbox
        .recv_timeout(Duration::from_secs(20))
        .unwrap()
        .expect("a snapshot within 20 s");
    assert!(child.wait_within(RUN_LIMIT).0.success());
    // What a run keeps by default went under SOMNAV_RUNS_DIR (set by the test helper), not
    // into the repository's runs/.
    let kept = somnav_tests::scratch_root().join("runs").join(&graph);
    assert!(kept.join("run.rrd").is_file() && kept.join("state").is_dir());
    assert!(!root().join("runs").join(&graph).exists());
    assert_eq!(snap.kind, MapKindTag::NEURAL_GAS);
    assert_eq!(snap.neurons().len(), 100);
    assert!(snap.topology().is_empty(), "a neural gas has no edges");
    assert!(snap.step.is_multiple_of(100) && snap.step > 0);
    assert_eq!(snap.learning_steps, snap.step);
    assert!(snap.neurons().flatten().all(|v| (0.0..=1.0).contains(v)));
}

#[test]
fn the_recording_passes_the_stock_rerun_tools_and_holds_the_csv_metrics() {
    let dir = scratch("record");
    let rrd = dir.join("run.rrd");
    let graph = graph_name("rec");
    let started = stamp_now();
    let err = run_to(
        &dir,
        &graph,
        3000,
        5,
        &["--record".as_ref(), rrd.as_os_str()],
    );
    let ended = stamp_now();
    // 3000 steps fit the logger's buffers: whatever its speed, it misses nothing.
    assert!(err.contains("missed 0"), "{err}");
    let (ok, text) = rerun_rrd(&["verify"], &rrd);
    assert!(ok, "rerun rrd verify: {text}");
    // Every step of the CSV is in the recording (which may go on a step or two: the graph
    // runs until it is stopped).
    let (compared, last) = compare_metrics(&rrd, &dir.join("metrics.csv"));
    assert!(
        compared == 3000 && last >= 3000,
        "{compared} steps, last {last}"
    );
    // The `time` timeline is when the body sensed each step: increasing with the step, inside
    // the run, and a lockstep step takes well under a second.
    let times = frame_times(std::slice::from_ref(&rrd));
    assert!(times.len() >= 3000, "{} frame times", times.len());
    assert!(times.windows(2).all(|w| w[1].0 > w[0].0 && w[1].1 > w[0].1));
    let (first, last) = (times[0].1, times[times.len() - 1].1);
    assert!(
        started <= first && last <= ended,
        "{started} {first} {last} {ended}"
    );
    let mut durations: Vec<_> = step_times(&times).into_iter().map(|(_, d)| d).collect();
    durations.sort();
    assert_eq!(durations.len(), times.len() - 1);
    assert!(quantile(&durations, 0.5) < ms(100), "{durations:?}");
    // The event log and the default blueprint, as the stock reader sees them.
    let layout = rrd_script("rrd_layout.py", &rrd);
    for want in [
        "event\t0\tINFO\tlauncher: started sim",
        "event\t0\tINFO\tlogger: logger started",
        "event\t500\tINFO\tq-learner: checkpoint of step 500 written",
        "event\t2500\tINFO\tsensory-map: checkpoint of step 2500 written",
        "INFO\tlauncher: the graph stops after 3000 steps",
        "logger: logger stopped at step",
        "view\tworld: robot, trail, collisions (Fig. 2)",
        "view\tcollisions per 100 steps (Fig. 4)",
        "view\tsensory map: left × front (Fig. 3)",
        "view\tevents",
    ] {
        assert!(layout.contains(want), "no '{want}' in:\n{layout}");
    }
}

/// The last step the logger got to, recorded or missed, as `somnav status` reports it (0
/// before the first report).
fn logger_last(graph: &str) -> u64 {
    somnav_tests::status_numbers(graph, &["logger: ", "recorded, "])
        .iter()
        .sum()
}

/// The steps of the robot poses a recording segment holds, in recorded order.
fn pose_steps(rrd: &Path) -> Vec<u64> {
    rrd_script("rrd_poses.py", rrd)
        .lines()
        .map(|l| l.split('\t').next().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn a_logger_killed_twice_goes_on_in_segments_that_hold_every_step_but_the_gaps() {
    let dir = scratch("kill-logger");
    let rrd = dir.join("run.rrd");
    let graph = graph_name("killlog");
    // Realtime at 400 steps/s, so the logger keeps up; held at each kill until the next
    // logger reads the graph, so each segment gets its frames however slow its start.
    let cfg = config_with(&dir, "mode = \"realtime\"\nrate_hz = 400.0", "");
    let pauses = [Pause::new(&dir, 1000), Pause::new(&dir, 2500)];
    let child = Launched::start(
        somnav()
            .arg("run")
            .arg(&cfg)
            .args(["--steps", "3500", "--seed", "6", "--graph", &graph])
            .args(pauses.iter().flat_map(Pause::args))
            .arg("--out")
            .arg(&dir)
            .arg("--record")
            .arg(&rrd)
            .arg("--state-dir")
            .arg(dir.join("state")),
    );
    for (n, pause) in pauses.iter().enumerate() {
        pause.reached(&graph);
        wait_until(
            "the logger never got to the pause",
            secs(60),
            ms(20),
            || logger_last(&graph) >= pause.at,
        );
        let pids = pids_of(&graph, Some("logger"));
        assert_eq!(pids.len(), 1, "{pids:?}");
        signal(pids[0], libc::SIGKILL);
        // The restarted logger reads the graph before it goes on.
        wait_until("no new logger", secs(60), ms(20), || {
            let said = child.stderr_so_far();
            said.matches("somnav-logger: restarted: recording into")
                .count()
                > n
        });
        pause.release();
    }
    let (status, err) = child.wait_within(RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    assert!(err.contains("it was restarted 2 times"), "{err}");
    let segments = [rrd.clone(), dir.join("run.1.rrd"), dir.join("run.2.rrd")];
    assert!(!dir.join("run.3.rrd").exists());
    // Each part verifies with the stock CLI: the killed ones were given their footer again.
    for seg in &segments {
        let (ok, text) = rerun_rrd(&["verify"], seg);
        assert!(ok, "rerun rrd verify {}: {text}", seg.display());
    }
    // Every step is in exactly one segment or in one of the gaps the restarts recorded.
    let mut covered: Vec<(u64, u64)> = Vec::new();
    let mut last_of_previous = 0;
    let mut frames = 0;
    for seg in &segments {
        let steps = pose_steps(seg);
        frames += steps.len() as u64;
        assert!(!steps.is_empty(), "{}", seg.display());
        assert!(steps[0] > last_of_previous, "{} goes back", seg.display());
        assert!(
            steps.windows(2).all(|w| w[1] == w[0] + 1),
            "{} has a hole",
            seg.display()
        );
        last_of_previous = *steps.last().unwrap();
        covered.push((steps[0], last_of_previous));
    }
    for seg in &segments[1..] {
        let layout = rrd_script("rrd_layout.py", seg);
        let gap = layout
            .lines()
            .find_map(|l| l.split("logger: the logger restarted: steps ").nth(1))
            .and_then(|r| r.split(" are in no recording").next())
            .and_then(|r| r.split_once("..="))
            .map(|(a, b)| (a.parse::<u64>().unwrap(), b.parse::<u64>().unwrap()));
        let resumed = layout.contains("logger: the logger restarted: ");
        assert!(resumed, "no restart event in {}", seg.display());
        covered.extend(gap);
    }
    covered.sort();
    let mut next = 1;
    for (a, b) in covered {
        assert_eq!(a, next, "step {next} is in no segment and no gap");
        next = b + 1;
    }
    assert!(next > 3500, "the segments end at step {}", next - 1);
    // The launcher's counts are the files': frames recorded plus missed are every step.
    let counts = err
        .split("the logger recorded the frames of ")
        .nth(1)
        .unwrap_or_else(|| panic!("no logger counts in {err}"));
    let nums: Vec<u64> = counts
        .split(|c: char| !c.is_ascii_digit())
        .filter(|w| !w.is_empty())
        .take(3)
        .map(|w| w.parse().unwrap())
        .collect();
    let (recorded, missed, last) = (nums[0], nums[1], nums[2]);
    assert_eq!(recorded, frames, "{counts}");
    assert_eq!(recorded + missed, last, "{counts}");
    assert_eq!(last, next - 1, "{counts}");
    // The segments are also one file, for the viewer: it verifies and holds their frames in
    // their order.
    let whole = dir.join("run.whole.rrd");
    assert!(err.contains("run.whole.rrd"), "{err}");
    let (ok, text) = rerun_rrd(&["verify"], &whole);
    assert!(ok, "rerun rrd verify {}: {text}", whole.display());
    let all: Vec<u64> = segments.iter().flat_map(|s| pose_steps(s)).collect();
    assert_eq!(pose_steps(&whole), all);
}

/// The native viewer of the wheel (its `bin/rerun` is a Python wrapper that leaves the
/// viewer behind when killed).
fn native_viewer() -> PathBuf {
    let lib = rerun_venv().join("lib");
    std::fs::read_dir(&lib)
        .unwrap()
        .flatten()
        .map(|d| d.path().join("site-packages/rerun_sdk/rerun_cli/rerun"))
        .find(|p| p.exists())
        .unwrap_or_else(|| panic!("no native rerun viewer under {}", lib.display()))
}

/// Whether something listens on TCP `port`, and on which addresses (from /proc/net/tcp).
fn listeners(port: u16) -> Vec<String> {
    let tcp = std::fs::read_to_string("/proc/net/tcp").unwrap_or_default();
    let tcp6 = std::fs::read_to_string("/proc/net/tcp6").unwrap_or_default();
    tcp.lines()
        .chain(tcp6.lines())
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let (addr, p) = f.get(1)?.split_once(':')?;
            (u16::from_str_radix(p, 16).ok()? == port && f.get(3) == Some(&"0A"))
                .then(|| addr.to_string())
        })
        .collect()
}

#[test]
fn spawn_starts_its_own_loopback_viewer_beside_a_squatter_and_closes_it_with_the_run() {
    let dir = scratch("spawn");
    let bin = dir.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    std::os::unix::fs::symlink(native_viewer(), bin.join("rerun")).unwrap();
    // Another program already listens on the configured port: it must receive nothing.
    let squatter = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    squatter.set_nonblocking(true).unwrap();
    let held = squatter.local_addr().unwrap().port();
    let cfg = config_with(
        &dir,
        "mode = \"realtime\"\nrate_hz = 200.0",
        &format!("[logger]\nviewer_port = {held}\nviewer_headless = true"),
    );
    let graph = graph_name("spawn");
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let state = dir.join("state");
    let mut child = Launched::start(
        somnav()
            .arg("run")
            .arg(&cfg)
            .args([
                "--steps",
                "3000",
                "--graph",
                &graph,
                "--no-record",
                "--spawn",
            ])
            .arg("--state-dir")
            .arg(&state)
            .env("PATH", path)
            .env("XDG_RUNTIME_DIR", &dir),
    );
    wait_until("no logger steps", secs(60), ms(50), || {
        logger_last(&graph) >= 500
    });
    let viewer = somnav_node::viewer::SpawnedViewer::load(&state).expect("the viewer's record");
    let port: u16 = viewer
        .url
        .rsplit(':')
        .next()
        .and_then(|p| p.split('/').next())
        .and_then(|p| p.parse().ok())
        .unwrap();
    assert_ne!(port, held, "{}", viewer.url);
    // Loopback only: 127.0.0.1 is 0100007F in /proc/net/tcp.
    assert_eq!(listeners(port), ["0100007F"], "the viewer's port {port}");
    let shot = dir.join("shot.png");
    let py = format!(
        "from rerun.experimental import ViewerClient\nViewerClient.connect('{}').save_screenshot({:?})",
        viewer.url,
        shot.display().to_string()
    );
    let out = Command::new(rerun_venv().join("bin/python"))
        .args(["-c", &py])
        .output()
        .unwrap();
    signal(child.id() as i32, libc::SIGINT);
    let status = child.exited_within(RUN_LIMIT);
    // The viewer ended with the run (it holds the launcher's stderr while it lives).
    assert!(
        !viewer.alive(),
        "the viewer (group {}) outlived the run: {}",
        viewer.pgid,
        child.stderr_so_far()
    );
    assert!(pids_with(&format!("--port={port}")).is_empty());
    let (_, err) = child.wait_within(Duration::from_secs(10));
    assert!(
        out.status.success(),
        "screenshot: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(status.success(), "{status}: {err}");
    assert!(
        err.contains(&format!("port {held} is held by another program")),
        "{err}"
    );
    let png = std::fs::read(&shot).unwrap();
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 20_000,
        "{} bytes",
        png.len()
    );
    // Rerun's probe of the port may have connected; not a byte of the run went there.
    while let Ok((mut conn, _)) = squatter.accept() {
        conn.set_nonblocking(true).unwrap();
        let mut buf = [0u8; 4096];
        let got = std::io::Read::read(&mut conn, &mut buf).unwrap_or(0);
        assert_eq!(got, 0, "the squatter received {got} bytes");
    }
}

/// Pids of the processes whose command line has the argument `arg`.
fn pids_with(arg: &str) -> Vec<i32> {
    std::fs::read_dir("/proc")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let pid = e.file_name().to_str()?.parse::<i32>().ok()?;
            let raw = std::fs::read(e.path().join("cmdline")).ok()?;
            raw.split(|&b| b == 0)
                .any(|a| a == arg.as_bytes())
                .then_some(pid)
        })
        .collect()
}
