//! Seeing into a running graph (issue 32): `somnav top --once --json` on a lockstep run (every
//! process's CPU, memory and hops, the hops adding up to the step time, the topics' rates),
//! `somnav echo` and `somnav hz`; and `somnav top` itself in a real terminal (tmux) on a
//! realtime graph on the emulated Khepera: a killed learner restarting, a freeze, a change and
//! the checkpoints from the keys, a narrow terminal, a swap, `q`, and `Q` that stops the graph.

use somnav_tests::{
    Launched, RUN_LIMIT, Robot, config_with, graph_name, khepera_config, pids_of, scratch, signal,
    somnav, somnav_with_python, start_robot, wait_for_step,
};
use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// `somnav run cfg` as `graph` into `dir` with `args`, running (the Python venv on PATH, for
/// a `[[node]]`).
fn launch(cfg: &Path, graph: &str, dir: &Path, args: &[&str]) -> Launched {
    let mut c = somnav_with_python();
    c.arg("run")
        .arg(cfg)
        .args(["--graph", graph, "--no-record"])
        .arg("--out")
        .arg(dir)
        .arg("--state-dir")
        .arg(dir.join("state"))
        .args(args);
    Launched::start(&mut c)
}

/// `somnav ARGS` on `graph`: whether it succeeded, and its stdout (stderr after it).
fn somnav_on(graph: &str, args: &[&str]) -> (bool, String) {
    let out = somnav()
        .args(args)
        .args(["--graph", graph])
        .output()
        .unwrap();
    let mut text = String::from_utf8_lossy(&out.stdout).into_owned();
    text.push_str(&String::from_utf8_lossy(&out.stderr));
    (out.status.success(), text)
}

/// `somnav echo ARGS` on `graph` piped into `head -N`: what head printed (echo ends when its
/// pipe closes).
fn echo_into_head(graph: &str, args: &str, n: usize) -> String {
    let out = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "{:?} echo {args} --graph {graph} | head -{n}",
            somnav_tests::bin_dir().join("somnav")
        ))
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The process `name` of a `top --once --json` snapshot.
fn process<'a>(snap: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    snap["snapshot"]["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == name)
        .unwrap_or_else(|| panic!("no process {name} in {snap:#}"))
}

#[test]
fn top_once_echo_and_hz_see_a_lockstep_run_and_the_hops_add_up_to_its_step_time() {
    let dir = scratch("monitor-lockstep");
    let graph = graph_name("monlock");
    // A Python node beside the ring, reading the frames in a loop of its own.
    let cfg = config_with(
        &dir,
        "mode = \"lockstep\"",
        "[[node]]\nname = \"reader\"\ncommand = [\"python3\", \"tests/frame_reader.py\"]\n\
         reads = [\"sensor_frame\"]\n",
    );
    let child = launch(&cfg, &graph, &dir, &["--steps", "100000000", "--seed", "3"]);
    // A second and a half of steps, so every report covers a whole second of them.
    wait_for_step(&graph, 2000);
    std::thread::sleep(Duration::from_millis(1500));
    let (ok, said) = somnav_on(&graph, &["top", "--once", "--json"]);
    assert!(ok, "{said}");
    let snap: serde_json::Value = serde_json::from_str(&said).unwrap();
    let ring = ["sim", "sensory-map", "q-learner", "motor"];
    for name in ring.iter().chain(&["launcher", "reader"]) {
        let p = process(&snap, name);
        assert_eq!(p["state"], "up", "{p:#}");
        assert!(p["cpu_pct"].as_f64().is_some_and(|c| c >= 0.0), "{p:#}");
        assert!(p["rss_kib"].as_u64().is_some_and(|k| k > 1000), "{p:#}");
        assert!(p["pid"].as_u64().is_some_and(|pid| pid > 0), "{p:#}");
    }
    // Each process of the ring says how it waits and how long the step spends in it; the
    // medians add up to the step time (the median time between two frames) within 20 %.
    let mut sum = 0.0;
    for name in ring {
        let p = process(&snap, name);
        assert!(p["wait"].as_str().is_some_and(|w| !w.is_empty()), "{p:#}");
        let hop = &p["hop"];
        assert!(hop["count_1s"].as_u64().is_some_and(|n| n > 100), "{p:#}");
        let p50 = hop["p50_us"].as_f64().unwrap();
        assert!(p50 > 0.0 && hop["p99_us"].as_f64().unwrap() >= p50, "{p:#}");
        sum += p50;
    }
    let host = &snap["snapshot"]["hosts"][0];
    let step = host["step_time_us"].as_f64().unwrap();
    assert!(
        (sum - step).abs() <= 0.2 * step,
        "hops {sum} µs, step {step} µs: {snap:#}"
    );
    // The frames' topic: written by the body, read by the map and the Python node, at the
    // graph's rate.
    let topics = snap["snapshot"]["topics"].as_array().unwrap();
    let frames = topics
        .iter()
        .find(|t| t["topic"] == "sensor_frame")
        .unwrap();
    assert_eq!(frames["writers"], serde_json::json!(["sim"]), "{frames:#}");
    assert_eq!(
        frames["readers"],
        serde_json::json!(["reader", "sensory-map"]),
        "{frames:#}"
    );
    let rate = frames["msgs_per_s"].as_f64().unwrap();
    assert!(rate > 100.0, "{frames:#}");
    // Steps a reader missed are counted (the Python node may fall behind on a busy machine).
    assert!(frames["missed"].is_u64(), "{frames:#}");
    // Three frames, decoded, then `head` closes the pipe and echo ends.
    let text = echo_into_head(&graph, "sensor_frame --json", 3);
    let frames: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    assert_eq!(frames.len(), 3, "{text}");
    for f in &frames {
        for field in [
            "step", "stamp_ns", "sensors", "range_0", "range_1", "range_2", "x_cm",
        ] {
            assert!(f[field].is_number(), "{field}: {f}");
        }
    }
    assert!(
        frames[0]["step"].as_u64() < frames[2]["step"].as_u64(),
        "{text}"
    );
    // One decision in 1000: steps at least 1000 apart (exactly, unless echo's reader fell
    // behind its 4096 slots).
    let text = echo_into_head(&graph, "action --every 1000", 2);
    let steps: Vec<u64> = text
        .lines()
        .map(|l| {
            let step = l
                .split_whitespace()
                .next()
                .and_then(|w| w.strip_prefix("step="));
            step.and_then(|s| s.parse().ok())
                .unwrap_or_else(|| panic!("no step= first: {l}"))
        })
        .collect();
    assert_eq!(steps.len(), 2, "{text}");
    assert!(steps[1] - steps[0] >= 1000, "{text}");
    // A topic none has: the topics it has, named.
    let (ok, said) = somnav_on(&graph, &["echo", "frames"]);
    assert!(
        !ok && said.contains("no topic 'frames'") && said.contains("sensor_frame"),
        "{said}"
    );
    // The monitors' seats: as many `somnav echo action` as there are read on; one more is
    // refused, not the graph — the motor, killed, finds its port again when it comes back
    // (five echoes and a new one every 50 ms had taken its slot and stopped the run).
    let mut echoes: Vec<std::process::Child> = (0..somnav_node::payload::MONITOR_SEATS)
        .map(|_| {
            somnav()
                .args(["echo", "action", "--graph", &graph])
                .stdout(Stdio::piped())
                .stderr(Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut step = 0;
    for e in &mut echoes {
        let mut line = String::new();
        BufReader::new(e.stdout.as_mut().unwrap())
            .read_line(&mut line)
            .unwrap();
        let s = line
            .split_whitespace()
            .next()
            .and_then(|w| w.strip_prefix("step="));
        step = step.max(s.and_then(|s| s.parse().ok()).unwrap_or(0));
    }
    let (ok, said) = somnav_on(&graph, &["echo", "action"]);
    assert!(!ok, "{said}");
    assert!(
        said.contains(&format!(
            "has {} monitors on this host already",
            somnav_node::payload::MONITOR_SEATS
        )),
        "{said}"
    );
    let motor = pids_of(&graph, Some("motor"));
    assert_eq!(motor.len(), 1, "{motor:?}");
    signal(motor[0], libc::SIGKILL);
    wait_for_step(&graph, step + 3000);
    let again = pids_of(&graph, Some("motor"));
    assert!(again.len() == 1 && again != motor, "{again:?}");
    // Killed, the monitors leave their seats to the next one.
    for e in &mut echoes {
        e.kill().unwrap();
        e.wait().unwrap();
    }
    // Output closed before hz's first line: it ends quietly, as a Unix tool.
    let (status, err) = into_closed_pipe(&["hz", "action", "--graph", &graph]);
    assert!(quiet(status, &err), "{status}: {err}");
    // `hz` with no end of its own ends with the graph, its summary printed. It has printed
    // its first second before the graph is stopped.
    let mut hz = somnav()
        .args(["hz", "action", "--graph", &graph])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = BufReader::new(hz.stdout.take().unwrap());
    let mut first = String::new();
    out.read_line(&mut first).unwrap();
    assert!(first.contains("msgs/s"), "{first}");
    signal(child.id() as i32, libc::SIGINT);
    let (status, err) = child.wait_within(RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    let deadline = Instant::now() + Duration::from_secs(30);
    let status = loop {
        if let Some(s) = hz.try_wait().unwrap() {
            break s;
        }
        assert!(
            Instant::now() < deadline,
            "hz runs on 30 s after its graph ended"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let mut rest = String::new();
    out.read_to_string(&mut rest).unwrap();
    let mut said = String::new();
    hz.stderr.take().unwrap().read_to_string(&mut said).unwrap();
    assert!(status.success(), "{status}: {said}");
    assert!(said.contains(&format!("graph '{graph}' ended")), "{said}");
    assert!(rest.contains("msgs/s over"), "{rest}");
}

/// `somnav ARGS` with its output a pipe whose reader is gone: how it ended, and its stderr.
fn into_closed_pipe(args: &[&str]) -> (std::process::ExitStatus, String) {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = somnav()
        .args(args)
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    (
        out.status,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Whether a command whose output closed ended quietly: done, or ended by SIGPIPE, no panic.
fn quiet(status: std::process::ExitStatus, err: &str) -> bool {
    use std::os::unix::process::ExitStatusExt;
    (status.success() || status.signal() == Some(libc::SIGPIPE)) && !err.contains("panicked")
}

#[test]
fn every_command_ends_like_a_unix_tool() {
    // Its output closed early: quiet (was a panic, "failed printing to stdout").
    for args in [
        &["check", "config/sim.toml"][..],
        &["graph", "config/sim.toml", "--json"],
        &["layout", "--json"],
        &["version"],
    ] {
        let (status, err) = into_closed_pipe(args);
        assert!(quiet(status, &err), "{args:?}: {status}: {err}");
    }
    // A graph that does not run: said, exit 1 (echo waited for ever, hz counted nothing).
    let nosuch = graph_name("nosuch");
    for tap in ["echo", "hz"] {
        let (ok, said) = somnav_on(&nosuch, &[tap, "action"]);
        assert!(
            !ok && said.contains(&format!("no graph '{nosuch}' runs")),
            "{tap}: {said}"
        );
    }
    // No duration: refused at the command line (was a panic).
    for s in ["nan", "inf", "1e308", "-1"] {
        let out = somnav()
            .args([
                "hz",
                "action",
                &format!("--seconds={s}"),
                "--graph",
                &nosuch,
            ])
            .output()
            .unwrap();
        let said = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{s}: {said}");
        assert!(
            said.contains("--seconds") && !said.contains("panicked"),
            "{s}: {said}"
        );
    }
}

/// A tmux session running one program in a terminal of 160 × 50, killed when dropped.
struct Tmux(String);

impl Tmux {
    fn start(name: &str, cmd: &str) -> Tmux {
        let ok = Command::new("tmux")
            .args([
                "new-session",
                "-d",
                "-s",
                name,
                "-x",
                "160",
                "-y",
                "50",
                cmd,
            ])
            .status()
            .unwrap()
            .success();
        assert!(ok, "tmux new-session {cmd}");
        Tmux(name.to_string())
    }

    /// What the terminal shows now.
    fn screen(&self) -> String {
        let out = Command::new("tmux")
            .args(["capture-pane", "-p", "-t", &self.0])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    fn keys(&self, keys: &str) {
        Command::new("tmux")
            .args(["send-keys", "-t", &self.0, keys])
            .status()
            .unwrap();
    }

    /// Types `text` as it is (no key names).
    fn type_text(&self, text: &str) {
        Command::new("tmux")
            .args(["send-keys", "-t", &self.0, "-l", text])
            .status()
            .unwrap();
    }

    /// Makes the terminal `width` columns wide.
    fn width(&self, width: u16) {
        let ok = Command::new("tmux")
            .args(["resize-window", "-t", &self.0, "-x", &width.to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok, "tmux resize-window -x {width}");
    }

    /// Waits until the screen passes `test` (at most 60 s); the screen then.
    fn until(&self, what: &str, test: impl Fn(&str) -> bool) -> String {
        let t0 = Instant::now();
        loop {
            let s = self.screen();
            if test(&s) {
                return s;
            }
            assert!(t0.elapsed() < Duration::from_secs(60), "never {what}:\n{s}");
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Whether the session still runs.
    fn alive(&self) -> bool {
        Command::new("tmux")
            .args(["has-session", "-t", &self.0])
            .stderr(std::process::Stdio::null())
            .status()
            .unwrap()
            .success()
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["kill-session", "-t", &self.0])
            .stderr(std::process::Stdio::null())
            .status();
    }
}

/// The line of process `name` on the screen.
fn row<'a>(screen: &'a str, name: &str) -> Option<&'a str> {
    screen
        .lines()
        .find(|l| l.split_whitespace().any(|w| w == name))
}

#[test]
fn top_in_a_terminal_shows_a_restart_steers_swaps_and_quits_leaving_the_graph_running() {
    let dir = scratch("monitor-tui");
    let graph = graph_name("montui");
    let tty = dir.join("tty");
    let mut emu = start_robot(
        Robot::Emulator,
        &["--link", tty.to_str().unwrap(), "--speedup", "20"],
    );
    // 20 steps a second; the Q-learner waits 2 s before it restarts, so the screen (4 Hz)
    // shows it restarting; checkpoints only at the stop, or when asked.
    let cfg = khepera_config(&dir, &tty);
    let text = std::fs::read_to_string(&cfg).unwrap();
    let text = text.replace("rate_hz = 500.0", "rate_hz = 20.0")
        + "\n[processes.q-learner]\nbackoff_ms = 2000\n[checkpoint]\nevery = 1000000\n";
    std::fs::write(&cfg, text).unwrap();
    let child = launch(&cfg, &graph, &dir, &["--steps", "100000"]);
    wait_for_step(&graph, 20);
    // `hz` on the decisions: 20 a second.
    let (ok, said) = somnav_on(&graph, &["hz", "action", "--seconds", "3"]);
    assert!(ok, "{said}");
    let rate: f64 = said
        .lines()
        .last()
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|r| r.parse().ok())
        .unwrap_or_else(|| panic!("no rate in {said}"));
    assert!((rate - 20.0).abs() <= 1.0, "{said}");
    let top = Tmux::start(
        &graph,
        &format!(
            "{:?} top --graph {graph}",
            somnav_tests::bin_dir().join("somnav")
        ),
    );
    // Every process with a CPU figure, the ring's with their hops.
    let screen = top.until("every process with its figures", |s| {
        ["khepera", "sensory-map", "q-learner", "motor"]
            .iter()
            .all(|n| row(s, n).is_some_and(|r| r.contains(" up ") && r.matches('/').count() >= 2))
            && row(s, "launcher").is_some_and(|r| r.contains(" up "))
    });
    eprintln!("{screen}");
    let q = pids_of(&graph, Some("q-learner"));
    assert_eq!(q.len(), 1, "{q:?}");
    signal(q[0], libc::SIGKILL);
    top.until("the q-learner restarting", |s| {
        row(s, "q-learner").is_some_and(|r| r.contains("restarting in"))
    });
    top.until("the q-learner up again, restarted once", |s| {
        row(s, "q-learner").is_some_and(|r| {
            let w: Vec<&str> = r.split_whitespace().collect();
            w.windows(2).any(|p| p == ["up", "1"])
        })
    });
    // `f` freezes learning, `p` sets a parameter: each answered on the bottom line.
    top.keys("f");
    top.until("the freeze answered", |s| {
        s.contains("learning.frozen = true: applied from step")
            || s.contains("learning.frozen = true: queued: applies from step")
    });
    top.keys("p");
    top.type_text("q_learner.temperature 0.05");
    top.keys("Enter");
    top.until("the temperature answered", |s| {
        s.contains("q_learner.temperature = 0.05: applied from step")
            || s.contains("q_learner.temperature = 0.05: queued: applies from step")
    });
    // `c`: the processes that checkpoint write their state now.
    let ckpt = dir.join("state/q_learner.json");
    let before = std::fs::metadata(&ckpt).and_then(|m| m.modified()).ok();
    top.keys("c");
    top.until("the checkpoints asked", |s| {
        s.contains("checkpoints asked of") && s.contains("q-learner") && s.contains("motor")
    });
    let t0 = Instant::now();
    while std::fs::metadata(&ckpt).and_then(|m| m.modified()).ok() == before {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "no new {}",
            ckpt.display()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // Under 80 columns, one line per process.
    top.width(70);
    top.until("one line per process", |s| {
        s.lines().any(|l| l.starts_with("q-learner up "))
            && s.lines().any(|l| l.starts_with("khepera up "))
    });
    top.width(160);
    // `s`: the body becomes the simulator.
    top.keys("s");
    let screen = top.until("the simulator in the body's place", |s| {
        row(s, "sim").is_some_and(|r| r.contains(" up ")) && row(s, "khepera").is_none()
    });
    eprintln!("{screen}");
    // `q`: the monitor ends, the graph runs on.
    top.keys("q");
    let t0 = Instant::now();
    while top.alive() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(!top.alive(), "top did not quit on q");
    let (ok, said) = somnav_on(&graph, &["status"]);
    assert!(ok && said.contains("sim"), "{said}");
    // `Q` asks first (any key but y keeps the graph), then stops it in order.
    let again = Tmux::start(
        &format!("{graph}-2"),
        &format!(
            "{:?} top --graph {graph}",
            somnav_tests::bin_dir().join("somnav")
        ),
    );
    again.until("the processes", |s| row(s, "q-learner").is_some());
    again.keys("Q");
    again.until("the question", |s| {
        s.contains("stop the graph? y = stop it")
    });
    again.keys("n");
    again.until("the graph going on", |s| s.contains("the graph goes on"));
    again.keys("Q");
    again.until("the question again", |s| {
        s.contains("stop the graph? y = stop it")
    });
    again.keys("y");
    let (status, err) = child.wait_within(RUN_LIMIT);
    emu.child.kill().unwrap();
    emu.child.wait().unwrap();
    assert!(status.success(), "{status}: {err}");
}
