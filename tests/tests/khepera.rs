//! The serial path against the emulator, a separate program speaking the Khepera protocol on
//! a real pseudo-terminal.

use somnav_khepera::protocol::{Command, ProtocolError, Reply};
use somnav_khepera::{Link, LinkError};
use somnav_tests::{Robot, Table, collisions_per_100, khepera_config, root, wait_for_step};
use std::process::{Child, Command as Process, Stdio};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

/// The emulator started with `args`, the device path it printed, and what it prints after
/// that (collected by a thread, so its pipe never fills).
fn emulator(args: &[&str]) -> (Child, String, Arc<Mutex<String>>) {
    start_robot(Robot::Emulator, args)
}

/// [`emulator`] for either robot.
fn start_robot(robot: Robot, args: &[&str]) -> (Child, String, Arc<Mutex<String>>) {
    let r = somnav_tests::start_robot(robot, args);
    (r.child, r.device, r.printed)
}

const T: Duration = Duration::from_millis(500);

#[test]
fn the_emulated_robot_answers_the_protocol_and_drives_into_a_wall() {
    let (mut child, device, _) = emulator(&["--seed", "3"]);
    assert!(device.starts_with("/dev/pts/"), "{device}");
    let mut link = Link::open(&device, 38_400).unwrap();
    let banner = link
        .drain(Duration::from_millis(100), Duration::from_secs(2))
        .unwrap();
    assert!(banner.contains("Khepera II"), "{banner:?}");
    let Reply::Version(v) = link.request(&Command::Version, T).unwrap() else {
        panic!("not a version reply")
    };
    assert!(v.contains("5.02"), "{v}");
    assert_eq!(
        link.request(&Command::SetPosition { left: 0, right: 0 }, T)
            .unwrap(),
        Reply::PositionSet
    );
    let Reply::Proximity(start) = link.request(&Command::ReadProximity, T).unwrap() else {
        panic!("not a proximity reply")
    };
    // Forward at 20 pulses / 10 ms (16 cm/s) until the wheels stall at a wall.
    link.request(
        &Command::SetSpeed {
            left: 20,
            right: 20,
        },
        T,
    )
    .unwrap();
    let mut last = [i32::MIN; 2];
    let mut stalled = false;
    for _ in 0..200 {
        std::thread::sleep(Duration::from_millis(50));
        let Reply::Position(p) = link.request(&Command::ReadPosition, T).unwrap() else {
            panic!("not a position reply")
        };
        if p == last {
            stalled = true;
            break;
        }
        last = p;
    }
    assert!(stalled, "the wheels never stalled: {last:?}");
    assert!(last[0] > 100 && last[0] == last[1], "{last:?}");
    let Reply::Proximity(at_wall) = link.request(&Command::ReadProximity, T).unwrap() else {
        panic!("not a proximity reply")
    };
    assert!(
        at_wall[2].max(at_wall[3]) > 450,
        "front at the wall {at_wall:?}, at the start {start:?}"
    );
    link.request(&Command::SetSpeed { left: 0, right: 0 }, T)
        .unwrap();
    // The wheels come to a stop through the controller's ramp (40 ms by default).
    std::thread::sleep(Duration::from_millis(100));
    assert!(matches!(
        link.request(&Command::ReadSpeed, T).unwrap(),
        Reply::Speed([0, 0])
    ));
    child.kill().unwrap();
    child.wait().unwrap();
}

#[test]
fn injected_garbage_and_dropped_replies_reach_the_driver_as_faults() {
    let (mut child, device, _) = emulator(&["--garbage", "1"]);
    let mut link = Link::open(&device, 9600).unwrap();
    link.drain(Duration::from_millis(100), Duration::from_secs(2))
        .unwrap();
    for _ in 0..5 {
        let e = link.request(&Command::ReadProximity, T).unwrap_err();
        assert!(
            matches!(e, LinkError::Protocol(ProtocolError::Garbled(_))),
            "{e}"
        );
        link.resync();
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let (mut child, device, _) = emulator(&["--drop", "1"]);
    let mut link = Link::open(&device, 9600).unwrap();
    link.drain(Duration::from_millis(100), Duration::from_secs(2))
        .unwrap();
    let e = link
        .request(&Command::ReadProximity, Duration::from_millis(200))
        .unwrap_err();
    assert!(matches!(e, LinkError::Timeout { command: 'N', .. }), "{e}");
    child.kill().unwrap();
    child.wait().unwrap();
    // A killed emulator is an unplugged robot.
    let e = link
        .request(&Command::ReadProximity, Duration::from_millis(200))
        .unwrap_err();
    assert!(e.is_lost(), "{e}");
}

/// A change to a config's text.
type ConfigEdit = dyn Fn(String) -> String;

/// Runs the graph of config/khepera.toml (edited by `edit`) on an emulator started with
/// `emu_args` for `steps`, learnt state in `state` (resumed from it if `resume`); (the
/// metrics CSV, the launcher's stderr, what the emulator printed).
fn run_on_emulator_with(
    name: &str,
    emu_args: &[&str],
    steps: u64,
    edit: &ConfigEdit,
    state: Option<&std::path::Path>,
    resume: bool,
) -> (String, String, String) {
    run_on(Robot::Emulator, name, emu_args, steps, edit, state, resume)
}

/// [`run_on_emulator_with`] on either robot.
fn run_on(
    robot: Robot,
    name: &str,
    emu_args: &[&str],
    steps: u64,
    edit: &ConfigEdit,
    state: Option<&std::path::Path>,
    resume: bool,
) -> (String, String, String) {
    let dir = somnav_tests::scratch(name);
    let tty = dir.join("tty");
    let mut args = vec!["--link", tty.to_str().unwrap()];
    args.extend_from_slice(emu_args);
    let (mut emu, _, emu_out) = start_robot(robot, &args);
    let cfg = khepera_config(&dir, &tty);
    std::fs::write(&cfg, edit(std::fs::read_to_string(&cfg).unwrap())).unwrap();
    let mut cmd = somnav_tests::somnav();
    cmd.arg("run")
        .arg(&cfg)
        .args(["--steps", &steps.to_string(), "--no-record"])
        .args(["--graph", &somnav_tests::graph_name(name)])
        .arg("--out")
        .arg(&dir)
        .arg("--state-dir")
        .arg(state.map_or_else(|| dir.join("state"), |s| s.to_path_buf()));
    if resume {
        cmd.arg("--resume");
    }
    let out = cmd.output().unwrap();
    emu.kill().unwrap();
    emu.wait().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{err}");
    let printed = emu_out.lock().unwrap().clone();
    (
        std::fs::read_to_string(dir.join("metrics.csv")).unwrap(),
        err,
        printed,
    )
}

/// [`run_on_emulator_with`] config/khepera.toml as it is, fresh.
fn run_on_emulator(name: &str, emu_args: &[&str], steps: u64) -> (String, String, String) {
    run_on_emulator_with(name, emu_args, steps, &|c| c, None, false)
}

/// The emulator of the learning tests: its clock 20 times the wall clock (the same protocol,
/// quicker moves).
const LEARNING_EMU: [&str; 4] = ["--speedup", "20", "--seed", "5"];

/// Collisions per 100 steps of the random policy over 400 steps on the emulated robot: the
/// baseline the learning tests compare with (measured once per test binary).
fn random_policy_on_the_emulator() -> f64 {
    static R: OnceLock<f64> = OnceLock::new();
    *R.get_or_init(|| {
        let random = |c: String| c.replace("selector = \"boltzmann\"", "selector = \"random\"");
        let (csv, _, _) = run_on_emulator_with("krandom", &LEARNING_EMU, 400, &random, None, false);
        collisions_per_100(&csv, 1, 400)
    })
}

#[test]
fn the_graph_learns_on_the_emulated_robot() {
    let (csv, err, _) = run_on_emulator("kgraph", &LEARNING_EMU, 1500);
    Table::parse(&csv).assert_covers(1, 1500);
    assert!(err.contains("khepera"), "{err}");
    let late = collisions_per_100(&csv, 1101, 1500);
    let random = random_policy_on_the_emulator();
    eprintln!(
        "emulated robot, fresh: steps 1101-1500 {late:.2} collisions/100, random {random:.2}"
    );
    assert!(
        late < 0.4 * random,
        "collisions/100 on the emulated robot, steps 1101-1500: {late:.1}; random policy {random:.1}"
    );
}

#[test]
fn with_eight_sensors_the_driver_gives_the_map_all_eight_readings() {
    // `[robot] sensors = 8`: no pair folded, the rear two too; the map quantises R⁸.
    let eight = |c: String| format!("{c}\n[robot]\nsensors = 8\n");
    let dir = somnav_tests::scratch("keight-state");
    let (csv, err, _) =
        run_on_emulator_with("keight", &LEARNING_EMU, 300, &eight, Some(&dir), false);
    Table::parse(&csv).assert_covers(1, 300);
    let (_, map) =
        somnav_node::checkpoint::load::<somnav_sensory_map::MapState>(&dir, "sensory_map")
            .unwrap()
            .unwrap_or_else(|| panic!("no map checkpoint: {err}"));
    assert!(
        map.refs.iter().all(|w| w.len() == 8),
        "{:?}",
        map.refs.first()
    );
    // It learnt from them (a step within d_min of its winner moves nothing, counts nothing).
    assert!(map.learning_steps > 150, "{} {err}", map.learning_steps);
}

#[test]
fn garbage_and_dropped_replies_during_a_run_are_faults_not_failures() {
    let (csv, err, _) = run_on_emulator(
        "kfaults",
        &["--speedup", "20", "--garbage", "0.03", "--drop", "0.03"],
        300,
    );
    Table::parse(&csv).assert_covers(1, 300);
    // Every fault was reported (warnings go to stderr as well as to the event log).
    assert!(
        err.contains("somnav-khepera: ") && err.contains("attempt 1: "),
        "{err}"
    );
    assert!(err.contains("garbled") || err.contains("no reply"), "{err}");
}

#[test]
fn an_unplug_for_2_s_is_reconnected_with_the_wheels_stopped_first_and_the_run_goes_on() {
    let (csv, err, printed) = run_on_emulator(
        "kunplug",
        &[
            "--speedup",
            "20",
            "--unplug-after-ms",
            "3000",
            "--unplug-for-ms",
            "2000",
            "--trace",
        ],
        500,
    );
    Table::parse(&csv).assert_covers(1, 500);
    // Nothing learnt was lost: no process of the graph was restarted.
    assert!(err.contains(" 0 restarts"), "{err}");
    // The outage was seen and reported: the link lost, the port missing while unplugged.
    assert!(err.contains("the serial link was lost"), "{err}");
    assert!(err.contains("connect failed"), "{err}");
    // Plugged in again on a new device; the driver's first commands there zero the counters
    // and stop the wheels before any move.
    let again = printed
        .split("khepera-emu: device ")
        .nth(1)
        .unwrap_or_else(|| panic!("never plugged in again: {printed}"));
    let first: Vec<&str> = again
        .lines()
        .filter_map(|l| l.strip_prefix("khepera-emu: got "))
        .take(3)
        .collect();
    assert_eq!(first, ["B", "G,0,0", "D,0,0"], "{again}");
    // The motors were stopped during the outage: each move is the robot's own position
    // control, which stops at its target whether or not the link is there.
    let still: u64 = printed
        .split("the wheels stood still for ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no outage report: {printed}"));
    assert!(
        still >= 1900,
        "the wheels turned during {} of 2000 ms of outage",
        2000 - still
    );
}

#[test]
fn maps_learnt_in_the_simulator_avoid_obstacles_on_the_emulated_robot_from_the_first_steps() {
    // The paper's section 4d: 5000 steps in the simulator (lockstep; checkpointed at the stop).
    let dir = somnav_tests::scratch("ktransfer");
    let state = dir.join("state");
    let out = somnav_tests::somnav()
        .args(["run", "config/sim.toml", "--steps", "5000", "--no-record"])
        .args(["--graph", &somnav_tests::graph_name("ktsim")])
        .arg("--state-dir")
        .arg(&state)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // A copy of the learnt state for each robot run (a run checkpoints into it at its stop).
    let copy = |name: &str| {
        let to = dir.join(name);
        std::fs::create_dir_all(&to).unwrap();
        for f in ["sensory_map.json", "q_learner.json"] {
            std::fs::copy(state.join(f), to.join(f)).unwrap();
        }
        to
    };
    let r = random_policy_on_the_emulator();
    // The same maps on the emulated robot from its first step: learning on, and frozen (with
    // the deployment escape rule, so a greedy frozen policy cannot stall in a dead-end).
    let frozen = |c: String| {
        c.replace(
            "scheme = \"simultaneous\"",
            "scheme = \"simultaneous\"\nsensory = false\nmotor = false",
        )
        .replace(
            "evaluation = \"max\"",
            "evaluation = \"max\"\nescape = true",
        )
    };
    let same = |c: String| c;
    // Frozen maps cannot adapt to the robot's differences: a looser bound.
    let runs: [(&str, &ConfigEdit, f64); 2] = [("learning", &same, 0.4), ("frozen", &frozen, 0.6)];
    for (how, edit, bound) in runs {
        let s = copy(how);
        let (csv, err, _) = run_on_emulator_with(
            &format!("kt{how}"),
            &LEARNING_EMU,
            400,
            edit,
            Some(&s),
            true,
        );
        assert!(!err.contains("error"), "{err}");
        let l = collisions_per_100(&csv, 1, 400);
        eprintln!(
            "emulated robot, sim-learnt maps, {how}: steps 1-400 {l:.2} collisions/100, random {r:.2}"
        );
        assert!(
            l < bound * r,
            "collisions/100 over the first 400 steps on the emulated robot: sim-learnt maps ({how}) {l:.1}, random policy {r:.1}"
        );
    }
}

/// Starts the simulator graph `graph` (config/sim.toml with a `[khepera]` table: `port` and
/// the lines `khepera`, so it can swap to the robot) in `dir`, with the run arguments `args`,
/// its stderr piped.
fn start_sim_with_robot_port(
    dir: &std::path::Path,
    graph: &str,
    port: &std::path::Path,
    khepera: &str,
    args: &[&std::ffi::OsStr],
) -> Child {
    let text = somnav_tests::config_text("sim.toml");
    let cfg = dir.join("sim.toml");
    std::fs::write(
        &cfg,
        format!(
            "{text}\n[khepera]\nport = {:?}\n{khepera}",
            port.display().to_string()
        ),
    )
    .unwrap();
    somnav_tests::somnav()
        .arg("run")
        .arg(&cfg)
        .args(["--graph", graph])
        .args(args)
        .arg("--out")
        .arg(dir)
        .arg("--state-dir")
        .arg(dir.join("state"))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn a_graph_that_learnt_in_the_simulator_is_swapped_to_the_emulated_robot_and_avoids_obstacles() {
    let dir = somnav_tests::scratch("kswap");
    let tty = dir.join("tty");
    let mut args = vec!["--link", tty.to_str().unwrap()];
    args.extend_from_slice(&LEARNING_EMU);
    let (mut emu, _, _) = emulator(&args);
    // The simulator graph, with the robot's port for the swap.
    let graph = somnav_tests::graph_name("kswap");
    let rrd = dir.join("run.rrd");
    let mut run = start_sim_with_robot_port(
        &dir,
        &graph,
        &tty,
        "",
        &["--record".as_ref(), rrd.as_os_str()],
    );
    wait_for_step(&graph, 5000);
    let swap = |body: &str| somnav_tests::swap_body(&graph, body, None);
    let (said, at) = swap("khepera");
    assert!(said.contains("swap: sim → khepera at step"), "{said}");
    let at = at.unwrap();
    wait_for_step(&graph, at + 410);
    // And back: the simulator takes over again.
    assert!(swap("sim").0.contains("swap: khepera → sim"));
    wait_for_step(&graph, at + 600);
    somnav_tests::signal(run.id() as i32, libc::SIGINT);
    let status = run.wait().unwrap();
    let err = std::io::read_to_string(run.stderr.take().unwrap()).unwrap();
    emu.kill().unwrap();
    emu.wait().unwrap();
    assert!(status.success(), "{err}");
    assert!(err.contains(" 0 restarts"), "{err}");
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let on_robot = collisions_per_100(&csv, at + 11, at + 410);
    let random = random_policy_on_the_emulator();
    eprintln!(
        "swapped at step {at}: {on_robot:.2} collisions/100 on the emulated robot over the next 400 steps, random {random:.2}"
    );
    assert!(
        on_robot < 0.4 * random,
        "after the swap at step {at}: {on_robot:.1} collisions/100 on the emulated robot, random policy {random:.1}"
    );
    // The swaps are events of the recording.
    let layout = Process::new(somnav_tests::rerun_venv().join("bin/python"))
        .arg(root().join("tests/rrd_layout.py"))
        .arg(&rrd)
        .output()
        .unwrap();
    let layout = String::from_utf8_lossy(&layout.stdout);
    assert!(
        layout.contains("launcher: swap: sim → khepera at step"),
        "{layout}"
    );
    assert!(
        layout.contains("launcher: swap: khepera → sim at step"),
        "{layout}"
    );
}

#[test]
fn in_realtime_mode_the_robot_steps_at_the_configured_rate() {
    let slow = |c: String| c.replace("rate_hz = 500.0", "rate_hz = 40.0");
    let t0 = std::time::Instant::now();
    let (csv, _, _) = run_on_emulator_with("krate", &["--speedup", "20"], 60, &slow, None, false);
    let took = t0.elapsed();
    Table::parse(&csv).assert_covers(1, 60);
    // 60 steps at 40 per second: at least 1.45 s (the first step starts at once).
    assert!(took >= Duration::from_millis(1450), "took {took:?}");
}

/// The peer's robot, its clock 20 times the wall clock.
const PEER: [&str; 4] = ["--speedup", "20", "--seed", "5"];

/// Random moves on the peer: collisions per 100 steps over the run, and the driver's stderr.
fn random_moves_on_the_peer(name: &str, peer_args: &[&str], steps: u64) -> (f64, String) {
    let random = |c: String| c.replace("selector = \"boltzmann\"", "selector = \"random\"");
    let mut args = PEER.to_vec();
    args.extend_from_slice(peer_args);
    let (csv, err, _) = run_on(Robot::Peer, name, &args, steps, &random, None, false);
    Table::parse(&csv).assert_covers(1, steps);
    (collisions_per_100(&csv, 1, steps), err)
}

#[test]
fn a_controller_that_settles_short_of_the_target_gives_no_false_collisions() {
    // The peer's position controller stops `--deadband` pulses short of each target; with
    // `--no-status` it does not answer K, so arrival is told by the counters alone. Before
    // the tolerance every move of such a robot was a stall: 100 collisions per 100 steps.
    for (name, args, says) in [
        (
            "kpeer1",
            &["--deadband", "1", "--no-status"][..],
            "does not answer K",
        ),
        (
            "kpeer3",
            &["--deadband", "3"][..],
            "controller reports the target",
        ),
    ] {
        let (rate, err) = random_moves_on_the_peer(name, args, 300);
        eprintln!("peer {args:?}: random moves, {rate:.2} collisions/100 over 300 steps");
        assert!(err.contains(says), "{err}");
        // Random moves in a room bump into its walls now and then (15-20 per 100 steps on
        // the emulator), never at every step.
        assert!(
            rate < 40.0,
            "peer {args:?}: {rate:.1} collisions/100 with random moves"
        );
    }
}

#[test]
fn the_graph_learns_on_a_khepera_that_is_not_our_emulator() {
    let (random, _) = random_moves_on_the_peer("kpeerrandom", &[], 400);
    let (csv, err, _) = run_on(Robot::Peer, "kpeerlearn", &PEER, 1500, &|c| c, None, false);
    Table::parse(&csv).assert_covers(1, 1500);
    assert!(err.contains("version 5.02,peer"), "{err}");
    let late = collisions_per_100(&csv, 1101, 1500);
    eprintln!("peer robot, fresh: steps 1101-1500 {late:.2} collisions/100, random {random:.2}");
    assert!(
        late < 0.4 * random,
        "collisions/100 on the peer robot, steps 1101-1500: {late:.1}; random policy {random:.1}"
    );
}

#[test]
fn a_robot_that_never_answers_ends_the_run_after_connect_timeout_s_with_the_reason() {
    let dir = somnav_tests::scratch("kabsent");
    let cfg = khepera_config(&dir, &dir.join("no-such-tty"));
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(
        &cfg,
        text.replace("[khepera]\n", "[khepera]\nconnect_timeout_s = 2.0\n"),
    )
    .unwrap();
    let t0 = std::time::Instant::now();
    let out = somnav_tests::somnav()
        .arg("run")
        .arg(&cfg)
        .args(["--steps", "100", "--no-record"])
        .args(["--graph", &somnav_tests::graph_name("kabsent")])
        .arg("--out")
        .arg(&dir)
        .arg("--state-dir")
        .arg(dir.join("state"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("no Khepera answered on") && err.contains("connect_timeout_s"),
        "{err}"
    );
    // Given up on, not restarted: once, after its 2 s.
    assert!(err.contains("gave up"), "{err}");
    assert!(!err.contains("restart 1 in"), "{err}");
    assert!(t0.elapsed() < Duration::from_secs(20), "{:?}", t0.elapsed());
}

#[test]
fn a_swap_to_a_robot_that_never_answers_goes_back_to_the_simulator_and_the_run_completes() {
    let dir = somnav_tests::scratch("kswapdead");
    let graph = somnav_tests::graph_name("kswapdead");
    // Held at step 1000 for the swap: the request finds the run going on any machine.
    let steps = 4000u64;
    let pause = somnav_tests::Pause::new(&dir, 1000);
    let mut args: Vec<std::ffi::OsString> = vec![
        "--no-record".into(),
        "--steps".into(),
        steps.to_string().into(),
    ];
    args.extend(pause.args());
    let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
    let run = start_sim_with_robot_port(
        &dir,
        &graph,
        &dir.join("no-such-tty"),
        "connect_timeout_s = 2.0\n",
        &args,
    );
    pause.reached(&graph);
    let out = somnav_tests::somnav()
        .args(["swap", "khepera", "--graph", &graph])
        .output()
        .unwrap();
    pause.release();
    assert!(out.status.success(), "{out:?}");
    let out = run.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).replace('\r', "\n");
    // The run goes on after the robot gave up, on the simulator, to its last step.
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("no Khepera answered on") && err.contains("connect_timeout_s"),
        "{err}"
    );
    let back = err
        .lines()
        .find(|l| {
            l.contains("gave up")
                && l.contains("after the swap: its reason is above; back to sim from step")
        })
        .unwrap_or_else(|| panic!("no hand-back in:\n{err}"));
    let first: u64 = back
        .split("back to sim from step ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    assert!(
        back.contains(&format!("(step {} never happened)", first - 1)),
        "{back}"
    );
    // One gap row: the simulator's last step before the swap, whose transition the swap cut,
    // and the robot's step that never happened; the simulator goes on after it and no Q
    // update spans the failed swap.
    let t = Table::parse(&std::fs::read_to_string(dir.join("metrics.csv")).unwrap());
    t.assert_covers(1, steps);
    assert_eq!(t.gaps, [(first - 2, 2)], "{back}");
    assert!(t.rows.iter().any(|(s, _)| *s == first));
}

#[test]
fn the_emulator_takes_its_link_away_when_it_is_stopped() {
    let dir = somnav_tests::scratch("klink");
    let link = dir.join("tty");
    let (mut emu, device, _) = emulator(&["--link", link.to_str().unwrap()]);
    assert_eq!(
        std::fs::read_link(&link).unwrap().to_str(),
        Some(device.as_str())
    );
    somnav_tests::signal(emu.id() as i32, libc::SIGTERM);
    assert!(emu.wait().unwrap().success());
    assert!(std::fs::symlink_metadata(&link).is_err(), "the link stayed");
}
