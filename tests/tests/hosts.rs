//! One graph on two hosts, tested on one machine as two: two iceoryx2 domains (each
//! host's processes with an iceoryx2 config of their own root path and prefix, so neither
//! sees the other's shared memory), joined over loopback TCP by the bridge (`somnav-bridge`,
//! iceoryx2's link over Zenoh) each host's launcher starts.

use somnav_tests::two_hosts::{
    files_under, finish_both, finish_with_robot, free_port, graph_of, launch, launch_both,
    launch_paused, pid_in, split, status_on, step_in,
};
use somnav_tests::{
    Robot, Table, collisions_per_100, config_text, in_process_csv, root, rrd_script, scratch,
    somnav, start_robot, wait_until,
};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[test]
fn a_lockstep_graph_split_over_two_hosts_computes_what_the_one_machine_graph_does() {
    let dir = scratch("hosts-lockstep");
    let cfg = split(&dir, free_port(), "sim.toml", &config_text("sim.toml"));
    let graph = graph_of(&cfg);
    let steps = 1000;
    let n = steps.to_string();
    let robot = launch(&cfg, "robot", &dir, &["--steps", &n]);
    let learner = launch(&cfg, "learner", &dir, &["--steps", &n, "--no-record"]);
    // Either host's status shows the whole graph: both parts, both ends of the link.
    for (on, other) in [("robot", "learner"), ("learner", "robot")] {
        let mut last = String::new();
        wait_until(
            &format!("the status on {on} never showed the whole graph"),
            Duration::from_secs(60),
            Duration::from_millis(100),
            || {
                last = status_on(&dir, on, &graph);
                step_in(&last, "robot") > 0
                    && step_in(&last, "learner") > 0
                    && pid_in(&last, on, "bridge").is_some()
                    && last.contains(&format!("link {on} -> {other}: up"))
                    && last.contains(&format!("link {other} -> {on}: up"))
            },
        );
        assert!(pid_in(&last, "robot", "sim").is_some(), "{last}");
        assert!(pid_in(&last, "learner", "q-learner").is_some(), "{last}");
        eprintln!("status on {on}:\n{last}");
    }
    let (robot_err, learner_err) = finish_both(robot, learner);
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

#[test]
fn a_peer_unreachable_for_12_s_with_both_bridges_alive_is_a_pause_that_changes_nothing_learnt() {
    let dir = scratch("hosts-pause");
    let cfg = split(&dir, free_port(), "sim.toml", &config_text("sim.toml"));
    let graph = graph_of(&cfg);
    let steps = 1000;
    let n = steps.to_string();
    // The robot host holds the graph at step 300 until the bridge is stopped, whatever the
    // link's speed.
    let pause = somnav_tests::Pause::new(&dir, 300);
    let robot = launch_paused(&cfg, &dir, steps, &pause);
    let learner = launch(&cfg, "learner", &dir, &["--steps", &n, "--no-record"]);
    let mut st = String::new();
    wait_until(
        "the graph never reached step 300",
        Duration::from_secs(120),
        Duration::from_millis(100),
        || {
            st = status_on(&dir, "learner", &graph);
            step_in(&st, "learner") >= pause.at
        },
    );
    // The learner's bridge stops answering (as a cable pulled or a firewall would: its
    // process lives, nothing reaches it), past Zenoh's 10 s lease, then comes back; the
    // graph goes on from its pause the moment the bridge is stopped.
    let bridge = pid_in(&st, "learner", "bridge").unwrap_or_else(|| panic!("no bridge: {st}"));
    assert!(unsafe { libc::kill(bridge as i32, libc::SIGSTOP) } == 0);
    pause.release();
    std::thread::sleep(Duration::from_secs(12));
    assert!(unsafe { libc::kill(bridge as i32, libc::SIGCONT) } == 0);
    let (robot_err, learner_err) = finish_both(robot, learner);
    // The robot's side saw the peer go and come back; the learner's launcher saw its bridge
    // fall silent; nothing was restarted, the bridges neither.
    for want in [
        "link from 'robot' to 'learner' down at step",
        "(no answer from it)",
        "link from 'robot' to 'learner' up again after",
    ] {
        assert!(robot_err.contains(want), "no '{want}': {robot_err}");
    }
    for want in [
        "its bridge reported nothing for 2.0 s: hung or stopped",
        "link from 'learner' to 'robot' up again after",
    ] {
        assert!(learner_err.contains(want), "no '{want}': {learner_err}");
    }
    for (host, err) in [("robot", &robot_err), ("learner", &learner_err)] {
        assert!(err.contains(" 0 restarts"), "{host}: {err}");
        assert!(!err.contains("bridge exited"), "{host}: {err}");
    }
    // Lockstep, the pause changes nothing computed: the one-machine metrics, byte for byte.
    let csv = std::fs::read_to_string(dir.join("learner/metrics.csv")).unwrap();
    Table::parse(&csv).assert_covers(1, steps);
    assert_eq!(csv, in_process_csv("config/sim.toml", 7, steps));
}

/// Collisions per 100 steps of the random policy over 400 steps on the emulated robot, the
/// whole graph on one host: the baseline of the learning test.
fn random_policy_on_one_host(dir: &Path, emu_args: &[&str]) -> f64 {
    let tty = dir.join("tty-random");
    let mut args = vec!["--link", tty.to_str().unwrap()];
    args.extend_from_slice(emu_args);
    let mut emu = start_robot(Robot::Emulator, &args);
    let cfg = dir.join("random.toml");
    std::fs::write(
        &cfg,
        khepera_text(&tty).replace("selector = \"boltzmann\"", "selector = \"random\""),
    )
    .unwrap();
    let out = somnav()
        .arg("run")
        .arg(&cfg)
        .args(["--steps", "400", "--no-record", "--graph"])
        .arg(somnav_tests::graph_name("hosts-random"))
        .arg("--out")
        .arg(dir.join("random"))
        .arg("--state-dir")
        .arg(dir.join("random/state"))
        .output()
        .unwrap();
    emu.child.kill().unwrap();
    emu.child.wait().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let csv = std::fs::read_to_string(dir.join("random/metrics.csv")).unwrap();
    collisions_per_100(&csv, 1, 400)
}

/// config/khepera.toml on the pty `tty`, in realtime at 50 steps a second.
fn khepera_text(tty: &Path) -> String {
    config_text("khepera.toml")
        .replace(
            "port = \"/tmp/somnav-khepera\"",
            &format!("port = {:?}", tty.display().to_string()),
        )
        .replace("mode = \"realtime\"", "mode = \"realtime\"\nrate_hz = 50.0")
}

/// When each line of a robot's trace that starts with `prefix` was read.
fn times_of(timed: &[(Instant, String)], prefix: &str) -> Vec<Instant> {
    timed
        .iter()
        .filter(|(_, l)| l.starts_with(prefix))
        .map(|(t, _)| *t)
        .collect()
}

#[test]
fn the_emulated_khepera_on_the_robot_host_learns_and_a_killed_bridge_stops_its_wheels_until_the_link_is_back()
 {
    let dir = scratch("hosts-khepera");
    // The emulator of the one-host learning test: its clock 20 times the wall clock.
    let emu_args = ["--speedup", "20", "--seed", "5"];
    let random = random_policy_on_one_host(&dir, &emu_args);
    let tty = dir.join("tty");
    let mut args = vec!["--link", tty.to_str().unwrap(), "--trace"];
    args.extend_from_slice(&emu_args);
    let mut emu = start_robot(Robot::Emulator, &args);
    let cfg = split(&dir, free_port(), "khepera.toml", &khepera_text(&tty));
    let graph = graph_of(&cfg);
    let rrd = dir.join("run.rrd");
    let steps = 1500;
    let (robot, learner) = launch_both(&cfg, &dir, steps, &rrd);
    // Mid-run, the robot host's bridge dies (the link gone, as if the network went).
    let mut st = String::new();
    wait_until(
        "the graph never reached step 500",
        Duration::from_secs(120),
        Duration::from_millis(100),
        || {
            st = status_on(&dir, "robot", &graph);
            step_in(&st, "robot") >= 500
        },
    );
    let bridge = pid_in(&st, "robot", "bridge").unwrap_or_else(|| panic!("no bridge: {st}"));
    let killed = Instant::now();
    assert!(unsafe { libc::kill(bridge as i32, libc::SIGKILL) } == 0);
    // The run completed, every step of it, and learnt as on one host.
    let (robot_err, learner_err, csv) = finish_with_robot((robot, learner), &mut emu, &dir, steps);
    let late = collisions_per_100(&csv, 1101, 1500);
    eprintln!(
        "emulated robot over the link: steps 1101-1500 {late:.2} collisions/100, random {random:.2}"
    );
    assert!(late < 0.4 * random, "late {late:.2}, random {random:.2}");
    // The bridge was restarted by its launcher; no process of the graph was.
    assert!(robot_err.contains("bridge exited"), "{robot_err}");
    assert!(robot_err.contains("restarted bridge"), "{robot_err}");
    for (host, err) in [("robot", &robot_err), ("learner", &learner_err)] {
        assert!(err.contains(" 0 restarts"), "{host}: {err}");
    }
    // Both ends saw the link go and come back.
    assert!(
        learner_err.contains("link from 'learner' to 'robot' down"),
        "{learner_err}"
    );
    assert!(
        learner_err.contains("link from 'learner' to 'robot' up again"),
        "{learner_err}"
    );
    // The robot side stopped the wheels: its watchdogs fired, and after the kill the robot
    // got its stop and no target to drive to until the link was back, longer than the
    // watchdog.
    assert!(robot_err.contains("watchdog: no"), "{robot_err}");
    let timed = emu.timed.lock().unwrap().clone();
    let targets = times_of(&timed, "khepera-emu: got C,");
    let stops = times_of(&timed, "khepera-emu: got D,0,0");
    let watchdog = Duration::from_millis(500);
    let stopped = stops
        .iter()
        .find(|t| **t >= killed)
        .expect("a stop after the kill");
    // The watchdog counts from the last command, which came before the kill; its check runs
    // every 50 ms, on a 2-core machine running both hosts: 250 ms of slack.
    assert!(
        *stopped - killed <= watchdog + Duration::from_millis(250),
        "stopped {:?} after the kill",
        *stopped - killed
    );
    let resumed = targets
        .iter()
        .find(|t| **t > *stopped)
        .expect("moves after the outage");
    let outage = *resumed - *stopped;
    eprintln!(
        "wheels stopped {:?} after the kill, still for {outage:?}",
        *stopped - killed
    );
    assert!(
        outage > watchdog,
        "the wheels were still for only {outage:?}"
    );
    // The learner's recording holds the robot host's frames and events like a one-machine run,
    // each sender named with its host, those of its start (before the learner's side was
    // there: kept by the robot's bridge, fetched by the learner's) included, each once. Those
    // sent while the robot's bridge was dead reached no reader: they are marked missing, by
    // their writer's numbers, not silently dropped.
    let events = rrd_script("rrd_layout.py", &rrd);
    for want in [
        "launcher@robot: started motor",
        "launcher@robot: link from 'robot' to 'learner' back: down",
        "launcher@learner: link from 'learner' to 'robot' down",
    ] {
        assert!(
            events.contains(want),
            "no '{want}' in the recording:\n{events}"
        );
    }
    let exits = events.matches("launcher@robot: bridge exited").count();
    let marked = events.contains("of launcher@robot (pid ");
    assert!(
        exits == 1 || (exits == 0 && marked),
        "the bridge's exit neither recorded once nor marked missing:\n{events}"
    );
    let frames = somnav_tests::frame_times(std::slice::from_ref(&rrd));
    assert_eq!(frames.len() as u64, steps + 1, "frames recorded");
}

#[test]
fn a_swap_asked_on_the_learner_host_starts_the_khepera_on_the_robot_host_and_back() {
    let dir = scratch("hosts-swap");
    let tty = dir.join("tty");
    let emu_args = [
        "--link",
        tty.to_str().unwrap(),
        "--trace",
        "--speedup",
        "20",
        "--seed",
        "5",
    ];
    let mut emu = start_robot(Robot::Emulator, &emu_args);
    // The simulator graph, with the robot's serial port on the robot host for the swap.
    let text = format!(
        "{}\n[khepera]\nport = {:?}\n",
        config_text("sim.toml"),
        tty.display().to_string()
    );
    let cfg = split(&dir, free_port(), "sim.toml", &text);
    let graph = graph_of(&cfg);
    let rrd = dir.join("run.rrd");
    let steps = 1200;
    // The robot host holds the graph at step 200 for the swap, whatever the link's speed.
    let pause = somnav_tests::Pause::new(&dir, 200);
    let n = steps.to_string();
    let robot = launch_paused(&cfg, &dir, steps, &pause);
    let learner = launch(
        &cfg,
        "learner",
        &dir,
        &["--steps", &n, "--record", rrd.to_str().unwrap()],
    );
    let reach = |step: u64| {
        wait_until(
            &format!("the graph never reached step {step}"),
            Duration::from_secs(120),
            Duration::from_millis(100),
            || step_in(&status_on(&dir, "robot", &graph), "robot") >= step,
        )
    };
    // Asked on the learner host, whose part has no body: the robot host's launcher swaps.
    let learner_domain = dir.join("iceoryx2-learner.toml");
    let swap = |body: &str| somnav_tests::swap_body(&graph, body, Some(&learner_domain));
    reach(pause.at);
    let (said, at) = swap("khepera");
    pause.release();
    assert!(said.contains("swap: sim → khepera at step"), "{said}");
    let at = at.unwrap();
    let swapped = Instant::now();
    reach(at + 200);
    let st = status_on(&dir, "learner", &graph);
    assert!(pid_in(&st, "robot", "khepera").is_some(), "{st}");
    assert!(swap("sim").0.contains("swap: khepera → sim"));
    // Every step is in the learner's metrics; no process restarted: the maps kept what they
    // learnt across both swaps.
    let (robot_err, learner_err, _) = finish_with_robot((robot, learner), &mut emu, &dir, steps);
    for (host, err) in [("robot", &robot_err), ("learner", &learner_err)] {
        assert!(err.contains(" 0 restarts"), "{host}: {err}");
    }
    // The robot drove between the swaps.
    let timed = emu.timed.lock().unwrap().clone();
    let moves = times_of(&timed, "khepera-emu: got C,")
        .into_iter()
        .filter(|t| *t >= swapped)
        .count();
    assert!(moves >= 150, "{moves} moves of the robot after the swap");
    // Both launchers' sides are in the learner's recording.
    let events = rrd_script("rrd_layout.py", &rrd);
    for want in [
        "launcher@learner: swap asked on host 'learner'",
        "launcher@robot: swap: sim → khepera at step",
        "launcher@robot: swap: khepera → sim at step",
    ] {
        assert!(
            events.contains(want),
            "no '{want}' in the recording:\n{events}"
        );
    }
}

/// A Zenoh config (json5) of `host` in `dir`: peer mode, `endpoints` (`listen: {…}` or
/// `connect: {…}`), no scouting, and `transport` (Zenoh's `transport` table, the security).
fn zenoh_file(dir: &Path, host: &str, endpoints: &str, transport: &str) -> PathBuf {
    let f = dir.join(format!("{host}.json5"));
    std::fs::write(
        &f,
        format!(
            "{{\n  mode: \"peer\",\n  {endpoints},\n  scouting: {{ multicast: {{ enabled: false }}, \
             gossip: {{ enabled: false }} }},\n  transport: {transport},\n}}\n"
        ),
    )
    .unwrap();
    f
}

/// Zenoh's user-password authentication of `host` (its `user` and `password`), admitting the
/// peers in `users` (lines `user:password`).
fn usrpwd(dir: &Path, host: &str, user: &str, password: &str, users: &str) -> String {
    let dict = dir.join(format!("{host}-users.txt"));
    std::fs::write(&dict, users).unwrap();
    format!(
        "{{ auth: {{ usrpwd: {{ user: {user:?}, password: {password:?}, dictionary_file: {:?} }} }} }}",
        dict.display().to_string()
    )
}

/// [`split`] over `scheme` (`tcp`, `tls`) with each host's own Zenoh config: the robot's
/// `transport` table and the learner's.
fn split_with_zenoh(dir: &Path, port: u16, scheme: &str, robot: &str, learner: &str) -> PathBuf {
    let robot = zenoh_file(
        dir,
        "robot",
        &format!("listen: {{ endpoints: [\"{scheme}/127.0.0.1:{port}\"] }}"),
        robot,
    );
    let learner = zenoh_file(
        dir,
        "learner",
        &format!("connect: {{ endpoints: [\"{scheme}/127.0.0.1:{port}\"] }}"),
        learner,
    );
    let cfg = split(dir, port, "sim.toml", &config_text("sim.toml"));
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace(
            &format!("listen = [\"tcp/127.0.0.1:{port}\"]\n"),
            &format!("zenoh_config = {:?}\n", robot.display().to_string()),
        )
        .replace(
            &format!("connect = [\"tcp/127.0.0.1:{port}\"]\n"),
            &format!("zenoh_config = {:?}\n", learner.display().to_string()),
        );
    std::fs::write(&cfg, text).unwrap();
    cfg
}

/// [`split_with_zenoh`] with user-password authentication; the learner logs in with
/// `password`.
fn split_with_auth(dir: &Path, port: u16, password: &str) -> PathBuf {
    let robot = usrpwd(dir, "robot", "robot", "r0bot-pw", "learner:s3cret-pw\n");
    let learner = usrpwd(dir, "learner", "learner", password, "robot:r0bot-pw\n");
    split_with_zenoh(dir, port, "tcp", &robot, &learner)
}

/// Runs a split for 200 steps: the learner's stderr, after asserting every step is in its
/// metrics and the link came up.
fn run_200(cfg: &Path, dir: &Path) -> String {
    let robot = launch(cfg, "robot", dir, &["--steps", "200"]);
    let learner = launch(cfg, "learner", dir, &["--steps", "200", "--no-record"]);
    let (_, learner_err) = finish_both(robot, learner);
    let csv = std::fs::read_to_string(dir.join("learner/metrics.csv")).unwrap();
    Table::parse(&csv).assert_covers(1, 200);
    assert!(
        learner_err.contains("link from 'learner' to 'robot' up"),
        "{learner_err}"
    );
    learner_err
}

/// Starts both launchers of a split whose hosts cannot join, and asserts that for 2 s after
/// the learner's bridge reported its link down no step was made and nothing of the robot's
/// crossed; stops both.
fn refused(cfg: &Path, dir: &Path) {
    let graph = graph_of(cfg);
    let robot = launch(cfg, "robot", dir, &["--steps", "200"]);
    let learner = launch(cfg, "learner", dir, &["--steps", "200", "--no-record"]);
    let mut st = String::new();
    wait_until(
        "the learner's bridge never reported its link",
        Duration::from_secs(60),
        Duration::from_millis(100),
        || {
            st = status_on(dir, "learner", &graph);
            st.contains("link learner -> (no peer yet): DOWN")
        },
    );
    std::thread::sleep(Duration::from_secs(2));
    let st = status_on(dir, "learner", &graph);
    assert!(st.contains("link learner -> (no peer yet): DOWN"), "{st}");
    assert_eq!(step_in(&st, "learner"), 0, "{st}");
    assert!(!st.contains("host robot"), "the robot's part crossed: {st}");
    for (child, host) in [(learner, "learner"), (robot, "robot")] {
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let (status, err) = child.wait_within(Duration::from_secs(30));
        assert!(!err.contains("panicked"), "{host}: {status}\n{err}");
        assert!(!err.contains(" up (round trip"), "{host}: {err}");
    }
}

#[test]
fn with_user_password_authentication_only_a_host_that_knows_the_password_joins_the_graph() {
    // The right password: the graph runs across the link.
    let dir = scratch("hosts-auth");
    run_200(&split_with_auth(&dir, free_port(), "s3cret-pw"), &dir);
    // A wrong one: Zenoh refuses the session, the link never comes up, no step is made.
    let dir = scratch("hosts-auth-wrong");
    refused(&split_with_auth(&dir, free_port(), "guessed"), &dir);
}

/// `somnav keys init DIR --hosts robot,learner`: the lab's keys in `dir/<name>`.
fn lab_keys(dir: &Path, name: &str) -> PathBuf {
    let keys = dir.join(name);
    let out = somnav()
        .args(["keys", "init"])
        .arg(&keys)
        .args(["--hosts", "robot,learner"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    keys
}

/// [`split`] over TLS with the lab's keys: the robot's in `robot`, the learner's in `learner`
/// (`[hosts.<name>] keys`, the bridges' mutual TLS made from them).
fn split_with_keys(dir: &Path, port: u16, robot: &Path, learner: &Path) -> PathBuf {
    let cfg = split(dir, port, "sim.toml", &config_text("sim.toml"));
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace(
            &format!("listen = [\"tcp/127.0.0.1:{port}\"]\n"),
            &format!(
                "listen = [\"tls/127.0.0.1:{port}\"]\nkeys = {:?}\n",
                robot.display().to_string()
            ),
        )
        .replace(
            &format!("connect = [\"tcp/127.0.0.1:{port}\"]\n"),
            &format!(
                "connect = [\"tls/127.0.0.1:{port}\"]\nkeys = {:?}\n",
                learner.display().to_string()
            ),
        );
    std::fs::write(&cfg, text).unwrap();
    cfg
}

#[test]
fn with_the_labs_keys_only_a_host_of_the_labs_ca_joins_the_graph() {
    // Both hosts' keys from one `somnav keys init`: the graph runs over mutual TLS.
    let dir = scratch("hosts-keys");
    let lab = lab_keys(&dir, "lab-keys");
    let err = run_200(&split_with_keys(&dir, free_port(), &lab, &lab), &dir);
    assert!(!err.contains("insecure"), "{err}");
    // The learner's keys are another lab's: the robot refuses its certificate (and it the
    // robot's), the link never comes up, no step.
    let dir = scratch("hosts-keys-other-lab");
    let lab = lab_keys(&dir, "lab-keys");
    let other = lab_keys(&dir, "other-keys");
    refused(&split_with_keys(&dir, free_port(), &lab, &other), &dir);
}

/// The stranger (`tests/zenoh_stranger.py`, PyPI's eclipse-zenoh) dialling `endpoint` for
/// `secs`, with `extra` arguments (a keys file, `--tls …`).
fn stranger(endpoint: &str, secs: u32, extra: &[&std::ffi::OsStr]) -> std::process::Child {
    std::process::Command::new(somnav_tests::zenoh_venv().join("bin/python"))
        .arg(root().join("tests/zenoh_stranger.py"))
        .args([endpoint, &secs.to_string()])
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap()
}

/// What a stranger saw: (peers, samples received, channel keys).
fn seen(child: std::process::Child) -> (u32, u32, Vec<String>) {
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "the stranger failed: {text}");
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split(' ').collect();
    assert_eq!(head.len(), 8, "{text}");
    let n = |i: usize| head[i].parse::<u32>().unwrap();
    (n(1), n(3), lines.map(String::from).collect())
}

/// Runs the split `cfg` for 200 lockstep steps held at step 100 while `strangers` (started
/// then) try the robot's endpoint for 4 s; what each saw, after asserting the run is the
/// one-machine run's byte for byte.
fn with_strangers(
    cfg: &Path,
    dir: &Path,
    strangers: impl FnOnce() -> Vec<std::process::Child>,
) -> Vec<(u32, u32, Vec<String>)> {
    let graph = graph_of(cfg);
    let pause = somnav_tests::Pause::new(dir, 100);
    let robot = launch_paused(cfg, dir, 200, &pause);
    let learner = launch(cfg, "learner", dir, &["--steps", "200", "--no-record"]);
    wait_until(
        "the graph never reached its pause",
        Duration::from_secs(120),
        Duration::from_millis(100),
        || step_in(&status_on(dir, "robot", &graph), "robot") >= pause.at,
    );
    let children = strangers();
    // They try while the graph stands, the link's reports crossing; then it runs to its end.
    std::thread::sleep(Duration::from_secs(3));
    pause.release();
    let (_, learner_err) = finish_both(robot, learner);
    let saw = children.into_iter().map(seen).collect();
    let csv = std::fs::read_to_string(dir.join("learner/metrics.csv")).unwrap();
    assert_eq!(
        csv,
        in_process_csv("config/sim.toml", 7, 200),
        "{learner_err}"
    );
    saw
}

#[test]
fn a_zenoh_peer_nobody_configured_reads_a_plain_link_and_gets_nothing_of_one_with_the_labs_keys() {
    // Plain TCP (loopback, where it is accepted): the stranger reads the graph's traffic,
    // which shows it would, and learns the keys its channels cross on.
    let dir = scratch("hosts-stranger");
    let port = free_port();
    let cfg = split(&dir, port, "sim.toml", &config_text("sim.toml"));
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let open = with_strangers(&cfg, &dir, || vec![stranger(&endpoint, 5, &[])]);
    let (peers, received, channels) = &open[0];
    assert!(
        *peers >= 1 && *received > 0 && !channels.is_empty(),
        "{open:?}"
    );
    let keys_file = dir.join("channels.txt");
    std::fs::write(&keys_file, channels.join("\n")).unwrap();
    // The same graph with the lab's keys: without a certificate (plain TCP, or TLS trusting
    // the lab's CA) and with another CA's, the stranger joins nobody, receives nothing and
    // writes on those channel keys in vain: the run is the one-machine run byte for byte.
    let dir = scratch("hosts-stranger-keys");
    std::fs::create_dir_all(&dir).unwrap();
    let lab = lab_keys(&dir, "lab-keys");
    let other = lab_keys(&dir, "other-keys");
    let port = free_port();
    let cfg = split_with_keys(&dir, port, &lab, &lab);
    let (tcp, tls) = (
        format!("tcp/127.0.0.1:{port}"),
        format!("tls/127.0.0.1:{port}"),
    );
    let ca = lab.join("robot/ca.pem");
    let (cert, key) = (
        other.join("learner/cert.pem"),
        other.join("learner/key.pem"),
    );
    let k = keys_file.as_os_str();
    let closed = with_strangers(&cfg, &dir, || {
        vec![
            stranger(&tcp, 4, &[k]),
            stranger(
                &tls,
                4,
                &[
                    k,
                    "--tls".as_ref(),
                    ca.as_os_str(),
                    "-".as_ref(),
                    "-".as_ref(),
                ],
            ),
            stranger(
                &tls,
                4,
                &[
                    k,
                    "--tls".as_ref(),
                    ca.as_os_str(),
                    cert.as_os_str(),
                    key.as_os_str(),
                ],
            ),
        ]
    });
    for (i, (peers, received, _)) in closed.iter().enumerate() {
        assert_eq!((*peers, *received), (0, 0), "stranger {i}: {closed:?}");
    }
}
