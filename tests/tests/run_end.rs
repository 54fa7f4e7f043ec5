//! What the end of a run leaves (issue 29): no process outlives its launcher, whatever it is
//! blocked in, and a recording that lost its end is said so, exactly.

use somnav_tests::{
    Launched, Pause, RUN_LIMIT, Table, cmdline, graph_name, pids_of, residue, scratch, signal,
    somnav,
};
use std::time::Duration;

/// The end of a launcher's stderr (its progress line is long).
fn tail(err: &str) -> String {
    let lines: Vec<&str> = err.lines().collect();
    lines[lines.len().saturating_sub(15)..].join("\n")
}

/// Where each thread of process `pid` sleeps in the kernel (`/proc/<pid>/task/*/wchan`).
fn kernel_waits(pid: i32) -> Vec<String> {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return Vec::new();
    };
    tasks
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("wchan")).ok())
        .collect()
}

#[test]
fn processes_blocked_on_a_full_pipe_when_their_launcher_dies_exit_within_the_close_grace() {
    use std::os::fd::AsRawFd;
    const GRACE_S: u64 = 6;
    let dir = scratch("orphan-grace");
    let graph = graph_name("orphg");
    let pause = Pause::new(&dir, 2000);
    // The graph's stderr: a pipe the test stops reading, then fills, so every write blocks.
    let (read, write) = std::io::pipe().expect("a pipe");
    // SAFETY: fcntl on a pipe we own; a refused size leaves the default (64 KiB).
    let size = unsafe { libc::fcntl(write.as_raw_fd(), libc::F_SETPIPE_SZ, 1 << 18) };
    assert!(size > 0, "F_SETPIPE_SZ");
    let mut launcher = somnav()
        .args(["run", "config/sim.toml", "--seed", "7", "--graph", &graph])
        .args(["--steps", "20000", "--out"])
        .arg(&dir)
        .arg("--state-dir")
        .arg(dir.join("state"))
        .arg("--record")
        .arg(dir.join("run.rrd"))
        .args(pause.args())
        .env(somnav_node::port::CLOSE_GRACE_ENV, GRACE_S.to_string())
        .stderr(write.try_clone().expect("dup the pipe"))
        .spawn()
        .expect("start somnav run");
    pause.reached(&graph);
    let pids = pids_of(&graph, None);
    assert!(pids.len() >= 5, "{pids:?}");
    let probe = write.try_clone().expect("dup the pipe");
    let write_probe = probe.as_raw_fd();
    let filler = std::thread::spawn(move || {
        use std::io::Write;
        // Blocks once the pipe is full; ends when the test drains it.
        let _ = (&write).write_all(&vec![b'.'; 1 << 20]);
    });
    // Full: no room for another page (its last one the filler's, full).
    let full = || {
        let mut p = libc::pollfd {
            fd: write_probe,
            events: libc::POLLOUT,
            revents: 0,
        };
        // SAFETY: one pollfd, no wait.
        unsafe { libc::poll(&mut p, 1, 0) == 0 }
    };
    somnav_tests::wait_until(
        "the pipe filled",
        Duration::from_secs(10),
        Duration::from_millis(10),
        full,
    );
    signal(launcher.id() as i32, libc::SIGKILL);
    let _ = launcher.wait();
    let killed = std::time::Instant::now();
    // Stopped by their launcher's death, some say so on the full pipe and block there.
    let mut blocked = Vec::new();
    somnav_tests::wait_until(
        "a process of the graph blocked on its stderr",
        Duration::from_secs(GRACE_S - 2),
        Duration::from_millis(10),
        || {
            blocked = pids
                .iter()
                .filter(|&&p| kernel_waits(p).iter().any(|w| w.ends_with("pipe_write")))
                .map(|&p| cmdline(p).first().cloned().unwrap_or_default())
                .collect();
            !blocked.is_empty()
        },
    );
    somnav_tests::wait_until(
        "processes outlived their launcher past the close grace",
        Duration::from_secs(GRACE_S + 10),
        Duration::from_millis(50),
        || pids_of(&graph, None).is_empty(),
    );
    let took = killed.elapsed();
    assert!(
        took >= Duration::from_secs(GRACE_S - 1),
        "{blocked:?} were blocked, yet all were gone {took:?} after the kill"
    );
    eprintln!("{blocked:?} were blocked on stderr; all gone {took:?} after the kill");
    // What was learnt is kept: the stop's checkpoints were written before the blocked words.
    for kind in ["sensory_map", "q_learner"] {
        let text = std::fs::read_to_string(dir.join("state").join(format!("{kind}.json")))
            .unwrap_or_else(|e| panic!("{kind}: {e}"));
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let step = v["step"].as_u64().unwrap();
        assert!((2000..=2001).contains(&step), "{kind}: {step}");
    }
    // The pipe drained, the filler ends; the next run cleans what the forced exits left.
    drop(probe);
    std::io::copy(&mut &read, &mut std::io::sink()).expect("drain the pipe");
    let _ = filler.join();
    let next = scratch("orphan-grace-next");
    let (status, err) = Launched::start(
        somnav()
            .args([
                "run",
                "config/sim.toml",
                "--graph",
                &graph,
                "--steps",
                "500",
            ])
            .arg("--no-record")
            .arg("--state-dir")
            .arg(next.join("state")),
    )
    .wait_within(RUN_LIMIT);
    assert!(status.success(), "{}", tail(&err));
    let (nodes, services) = residue(&graph);
    assert!(
        nodes.is_empty() && services.is_empty(),
        "{nodes:?} {services:?}"
    );
}

#[test]
fn a_logger_stopped_to_the_end_is_said_to_leave_the_recordings_last_steps_out() {
    let dir = scratch("logger-stopped");
    let graph = graph_name("lstop");
    let pause = Pause::new(&dir, 1000);
    let rrd = dir.join("run.rrd");
    let mut args: Vec<std::ffi::OsString> = vec!["--record".into(), rrd.clone().into()];
    args.extend(pause.args());
    let mut cmd = somnav();
    cmd.args(["run", "config/sim.toml", "--seed", "7", "--graph", &graph])
        .args(["--steps", "3000", "--out"])
        .arg(&dir)
        .arg("--state-dir")
        .arg(dir.join("state"))
        .args(&args)
        // The logger gets 3 s to close: SIGSTOPped, it is killed then.
        .env(somnav_node::port::CLOSE_GRACE_ENV, "3");
    let run = Launched::start(&mut cmd);
    pause.reached(&graph);
    let logger = pids_of(&graph, Some("logger"));
    assert_eq!(logger.len(), 1, "{logger:?}");
    // Stopped at step 1000, and never let go: the run goes on to step 3000 without it.
    signal(logger[0], libc::SIGSTOP);
    pause.release();
    let (status, err) = run.wait_within(RUN_LIMIT);
    assert!(
        !status.success(),
        "a recording that lost its end is a failure: {err}"
    );
    // The logger's count stands at the step it was stopped at, and the warning names exactly
    // the frames the recording lacks: from the next step to the last frame, 3001.
    let last: u64 = err
        .split("the recording ends at step ")
        .nth(1)
        .and_then(|r| r.split(':').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no warning of the recording's end: {}", tail(&err)));
    assert!((1000..=1001).contains(&last), "{}", tail(&err));
    assert!(
        err.contains(&format!(
            "the frames of steps {}..=3001 are not in it",
            last + 1
        )),
        "{}",
        tail(&err)
    );
    assert!(
        err.contains("logger did not stop in time and was killed"),
        "{}",
        tail(&err)
    );
    // The learning was not the logger's: every step is in the metrics.
    let t = Table::parse(&std::fs::read_to_string(dir.join("metrics.csv")).unwrap());
    t.assert_covers(1, 3000);
}
