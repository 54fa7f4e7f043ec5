//! One graph on two hosts, tested on one machine as two: two iceoryx2 domains (each
//! host's processes with an iceoryx2 config of their own root path and prefix, so neither
//! sees the other's shared memory), joined over loopback TCP by the bridge (`somnav-bridge`,
//! iceoryx2's link over Zenoh) each host's launcher starts.

use somnav_tests::two_hosts::{
    files_under, finish_both, finish_with_robot, free_port, graph_of, launch, launch_both,
    launch_paused, pid_in, split, status_on, step_in,
};
use somnav_tests::{
    Robot, Table, collisions_per_100, config_text, in_process_csv, rrd_script, scratch, somnav,
    start_robot, wait_until,
};
use std::path::Path;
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

/// `somnav ARGS` run on `host` (in its iceoryx2 domain): (success, stdout and stderr).
fn somnav_on(dir: &Path, host: &str, args: &[&str]) -> (bool, String) {
    let domain = dir.join(format!("iceoryx2-{host}.toml"));
    let env = (somnav_node::port::ICEORYX2_CONFIG_ENV, domain);
    somnav_tests::said_by(somnav().env(env.0, env.1).args(args))
}

#[test]
fn a_change_asked_on_either_host_reaches_the_process_that_owns_its_key_on_the_other() {
    let dir = scratch("hosts-set");
    let cfg = split(&dir, free_port(), "sim.toml", &config_text("sim.toml"));
    let graph = graph_of(&cfg);
    let steps = 600;
    // Held at step 200 by the robot host's body while the changes are asked.
    let pause = somnav_tests::Pause::new(&dir, 200);
    let robot = launch_paused(&cfg, &dir, steps, &pause);
    let learner = launch(&cfg, "learner", &dir, &["--steps", "600", "--no-record"]);
    wait_until(
        "the graph never reached step 200",
        Duration::from_secs(120),
        Duration::from_millis(100),
        || step_in(&status_on(&dir, "robot", &graph), "robot") >= 200,
    );
    // Asked on the robot host, owned by the q-learner on the learner host; and the other way.
    let temperature = [
        "set",
        "q_learner.temperature",
        "0.05",
        "--at",
        "250",
        "--graph",
    ];
    let (ok, said) = somnav_on(
        &dir,
        "robot",
        &[&temperature[..], &[graph.as_str()]].concat(),
    );
    assert!(
        ok && said.contains("queued: applies from step 250"),
        "{said}"
    );
    let cap = ["set", "motor.max_speed_cm_s", "3", "--at", "300", "--graph"];
    let (ok, said) = somnav_on(&dir, "learner", &[&cap[..], &[graph.as_str()]].concat());
    assert!(
        ok && said.contains("queued: applies from step 300"),
        "{said}"
    );
    // Checked on the host asked, with the config's own words.
    let bad = ["set", "q_learner.gamma", "3", "--graph", graph.as_str()];
    let (ok, said) = somnav_on(&dir, "robot", &bad);
    assert!(!ok && said.contains("q_learner.gamma = 3"), "{said}");
    // `somnav top` on the robot host sees both hosts' parts, their processes and the link:
    // the bridge carries the launchers' status and every process's report.
    let (ok, said) = somnav_on(
        &dir,
        "robot",
        &["top", "--once", "--json", "--graph", &graph],
    );
    assert!(ok, "{said}");
    let snap: serde_json::Value = serde_json::Deserializer::from_str(&said)
        .into_iter()
        .next()
        .unwrap()
        .unwrap();
    let snap = &snap["snapshot"];
    let hosts: Vec<&str> = snap["hosts"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|h| h["host"].as_str())
        .collect();
    assert_eq!(hosts, ["learner", "robot"], "{snap:#}");
    for (host, name) in [
        ("robot", "sim"),
        ("robot", "motor"),
        ("learner", "q-learner"),
    ] {
        let p = snap["processes"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["host"] == host && p["name"] == name)
            .unwrap_or_else(|| panic!("no {host}/{name} in {snap:#}"));
        assert!(p["cpu_pct"].is_number() && p["state"] == "up", "{p:#}");
    }
    assert!(
        snap["links"]
            .as_array()
            .unwrap()
            .iter()
            .any(|l| l["host"] == "robot" && l["peer"] == "learner" && l["up"] == true),
        "{snap:#}"
    );
    pause.release();
    let (robot_err, learner_err) = finish_both(robot, learner);
    assert!(
        learner_err.contains("somnav-q-learner: q_learner.temperature = 0.05 from step 250"),
        "{learner_err}"
    );
    assert!(
        robot_err.contains("somnav-motor: motor.max_speed_cm_s = 3 from step 300"),
        "{robot_err}"
    );
    // Each host's changes.csv has both, at their steps (the other host's named as such:
    // `somnav set (pid N, host learner)`); the learner's metrics are those of
    // one process with the temperature scheduled (the wheels' cap changes no decision).
    for host in ["robot", "learner"] {
        let csv = std::fs::read_to_string(dir.join(host).join("changes.csv")).unwrap();
        assert!(
            csv.contains("\n250,q_learner.temperature,0.05,250,"),
            "{host}: {csv}"
        );
        assert!(
            csv.contains("\n300,motor.max_speed_cm_s,3,300,"),
            "{host}: {csv}"
        );
    }
    // The same file name: the metrics' condition is the config's.
    std::fs::create_dir_all(dir.join("in-process")).unwrap();
    let scheduled = dir.join("in-process/sim.toml");
    std::fs::write(
        &scheduled,
        config_text("sim.toml")
            + "\n[[change]]\nat = 250\nset = { \"q_learner.temperature\" = 0.05 }\n",
    )
    .unwrap();
    let csv = std::fs::read_to_string(dir.join("learner/metrics.csv")).unwrap();
    let want = in_process_csv(scheduled.to_str().unwrap(), 7, steps);
    somnav_tests::assert_same_csv(&csv, &want);
}
