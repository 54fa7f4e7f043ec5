//! The chaos run (issue 12): a lockstep graph with its logger, where a seeded schedule sends
//! `kill -9` to a random process every few thousand steps — body, maps, motor, logger, and once the
//! launcher itself, started again with `--resume`. The run must complete with every step in
//! `metrics.csv` once (a row or a gap row), at most a checkpoint interval of learning lost per
//! kill, every recording segment verified by the stock CLI, and nothing left in shared memory.
//! `tools/bench/chaos.sh` is the longer version, with the figures of docs/reliability.md.

use rand::{RngExt, SeedableRng};
use somnav_node::checkpoint::load;
use somnav_node::payload::stamp_now;
use somnav_tests::{
    Table, config_text, frame_times, graph_name, pids_of, quantile, rerun_venv, residue, root,
    scratch, signal, somnav, step_times, wait_until,
};
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

/// Steps of the run: 100 000, or `$SOMNAV_CHAOS_STEPS` (`tools/bench/chaos.sh` runs 200 000).
fn steps() -> u64 {
    std::env::var("SOMNAV_CHAOS_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000)
}
/// `[checkpoint] every` of config/sim.toml (the default).
const CHECKPOINT_EVERY: u64 = 500;

/// config/sim.toml with a restart budget for the schedule: it kills more often than the
/// default policy (5 restarts a minute) lets a process die before the graph gives up.
fn config(dir: &Path) -> std::path::PathBuf {
    let mut text = config_text("sim.toml");
    for p in ["sim", "sensory-map", "q-learner", "motor", "logger"] {
        text += &format!("\n[processes.{p}]\nmax_restarts = 100\n");
    }
    let path = dir.join("chaos.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// The graph's step as the launcher last wrote it: the step of the last whole row of
/// `metrics.csv` (a gap row's is the first step it lacks). Read from the file's end, cheaply:
/// a lockstep graph runs thousands of steps a second, and the schedule must keep up with it.
fn graph_step(dir: &Path) -> u64 {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(dir.join("metrics.csv")) else {
        return 0;
    };
    let len = f.metadata().map_or(0, |m| m.len());
    let _ = f.seek(SeekFrom::Start(len.saturating_sub(512)));
    let mut tail = String::new();
    let _ = f.read_to_string(&mut tail);
    let whole = &tail[..tail.rfind('\n').unwrap_or(0)];
    whole
        .rsplit('\n')
        .next()
        .and_then(|l| l.split(',').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or(0)
}

fn launch(graph: &str, dir: &Path, resume: bool) -> Child {
    let mut c = somnav();
    c.arg("run")
        .arg(config(dir))
        .args(["--seed", "7", "--graph", graph])
        .args(["--steps", &steps().to_string(), "--out"])
        .arg(dir)
        .arg("--state-dir")
        .arg(dir.join("state"))
        .arg("--record")
        .arg(dir.join("run.rrd"));
    // What the launcher and its processes said, kept for a failure's post-mortem.
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("launcher.log"))
        .expect("launcher.log");
    c.stderr(Stdio::from(log));
    if resume {
        c.arg("--resume");
    }
    c.spawn().expect("start somnav run")
}

#[test]
fn a_seeded_kill_schedule_over_every_process_and_the_launcher_loses_at_most_a_checkpoint_per_kill()
{
    const STEPS_AT_LEAST: u64 = 20_000;
    let steps = steps().max(STEPS_AT_LEAST);
    let dir = scratch("chaos");
    let graph = graph_name("chaos");
    let mut rng = rand_pcg::Pcg64::seed_from_u64(12);
    let mut launcher = launch(&graph, &dir, false);
    wait_until(
        "the graph never stepped",
        Duration::from_secs(60),
        Duration::from_millis(50),
        || graph_step(&dir) > 0,
    );
    let victims = ["sim", "sensory-map", "q-learner", "motor", "logger"];
    let launcher_kill_at = rng.random_range(3..6);
    let mut kills: Vec<(String, u64)> = Vec::new();
    // From each kill to its recovery, on the clock of the frames' stamps.
    let mut outages: Vec<(u64, u64)> = Vec::new();
    let mut recovery: Vec<Duration> = Vec::new();
    let t0 = Instant::now();
    // Kills every 2500-4500 graph steps (not seconds: the schedule is the same on any
    // machine), until 10 000 steps before the end: a kill in the graph's stop would be a
    // test of the stop, not of the run (a logger killed writing its footer fails the run).
    let last_kill = steps - 10_000;
    let mut next = 0;
    'schedule: loop {
        next += rng.random_range(2500..4500);
        if next > last_kill {
            break;
        }
        let mut step = 0;
        while step < next {
            assert!(
                t0.elapsed() < Duration::from_secs(900),
                "the chaos run takes too long"
            );
            // A fast graph may run to its end before the schedule does.
            if launcher
                .try_wait()
                .expect("the launcher's status")
                .is_some()
            {
                break 'schedule;
            }
            std::thread::sleep(Duration::from_millis(20));
            step = graph_step(&dir);
        }
        if step > last_kill {
            break;
        }
        if kills.len() == launcher_kill_at {
            let killed = stamp_now();
            signal(launcher.id() as i32, libc::SIGKILL);
            let _ = launcher.wait();
            wait_until(
                "orphans of the launcher",
                Duration::from_secs(10),
                Duration::from_millis(20),
                || pids_of(&graph, None).is_empty(),
            );
            kills.push(("launcher".into(), step));
            launcher = launch(&graph, &dir, true);
            wait_until(
                "the resumed graph never stepped",
                Duration::from_secs(60),
                Duration::from_millis(50),
                || graph_step(&dir) > step,
            );
            outages.push((killed, stamp_now()));
            continue;
        }
        let name = victims[rng.random_range(0..victims.len())];
        // The victim once it runs, alone (a restart may be under way); never two of it.
        let looked = Instant::now();
        let pid = loop {
            match pids_of(&graph, Some(name))[..] {
                [pid] => break pid,
                ref other => assert!(
                    looked.elapsed() < Duration::from_secs(30),
                    "{name} never ran alone: pids {other:?}"
                ),
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        {
            let killed = Instant::now();
            let killed_at = stamp_now();
            signal(pid, libc::SIGKILL);
            kills.push((name.into(), step));
            // Recovered: the graph steps on past the kill (the logger: its successor runs) —
            // unless the graph reached its end first (a logger restarts after the control
            // loop's last step only if its backoff ends before the stop).
            let mut ended = false;
            wait_until(
                &format!("no recovery from the kill of {name}"),
                Duration::from_secs(60),
                Duration::from_millis(10),
                || {
                    ended = launcher.try_wait().ok().flatten().is_some();
                    let now = pids_of(&graph, Some(name));
                    ended || now.len() == 1 && now[0] != pid && graph_step(&dir) > step + 50
                },
            );
            if ended {
                break 'schedule;
            }
            recovery.push(killed.elapsed());
            outages.push((killed_at, stamp_now()));
        }
    }
    let status = launcher.wait().expect("wait for the launcher");
    assert!(
        status.success(),
        "the run failed ({status}) after kills {kills:?}"
    );
    assert!(
        kills.len() as u64 >= steps / 5000,
        "only {} kills: {kills:?}",
        kills.len()
    );
    assert!(kills.iter().any(|(n, _)| n == "launcher"), "{kills:?}");

    // Every step once, in a row or a gap row.
    let t = Table::parse(&std::fs::read_to_string(dir.join("metrics.csv")).unwrap());
    t.assert_covers(1, steps);

    // Learning lost: at most one checkpoint interval per kill of a learner (or of the launcher,
    // which takes both with it), and a step or two per cut transition.
    let lost_budget = |names: &[&str]| {
        kills
            .iter()
            .filter(|(n, _)| names.contains(&n.as_str()))
            .count() as u64
            * (CHECKPOINT_EVERY + 10)
    };
    let state = dir.join("state");
    let (_, q) = load::<somnav_q_learner::QState>(&state, "q_learner")
        .unwrap()
        .expect("a q checkpoint");
    let (_, m) = load::<somnav_sensory_map::MapState>(&state, "sensory_map")
        .unwrap()
        .expect("a map checkpoint");
    for (what, learnt, who) in [
        ("Q-learner", q.learning_steps, ["q-learner", "launcher"]),
        ("sensory map", m.learning_steps, ["sensory-map", "launcher"]),
    ] {
        let lost = steps.saturating_sub(learnt);
        assert!(
            lost <= lost_budget(&who) + t.missing(),
            "the {what} learnt {learnt} of {steps} steps: {lost} lost, budget {} + {} missing; kills {kills:?}",
            lost_budget(&who),
            t.missing()
        );
    }

    // Every recording segment verifies with the stock CLI.
    let segments: Vec<_> = (0..)
        .map(|n| {
            if n == 0 {
                dir.join("run.rrd")
            } else {
                dir.join(format!("run.{n}.rrd"))
            }
        })
        .take_while(|p| p.exists())
        .collect();
    let logger_deaths = kills
        .iter()
        .filter(|(n, _)| n == "logger" || n == "launcher")
        .count();
    assert!(segments.len() > logger_deaths.min(1), "{segments:?}");
    for seg in &segments {
        let out = std::process::Command::new(rerun_venv().join("bin/rerun"))
            .args(["rrd", "verify"])
            .arg(seg)
            .current_dir(root())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "rerun rrd verify {}: {}",
            seg.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let (nodes, services) = residue(&graph);
    assert!(
        nodes.is_empty() && services.is_empty(),
        "left {nodes:?} {services:?}"
    );

    // Step times from the recording (the body's stamps): those that end during an outage (a
    // kill to its recovery) or span its start, and the rest.
    let mut times = frame_times(&segments);
    times.sort();
    times.dedup_by_key(|t| t.0);
    let at: std::collections::HashMap<u64, u64> = times.iter().copied().collect();
    let (around, steady): (Vec<_>, Vec<_>) = step_times(&times).into_iter().partition(|(k, _)| {
        let (from, to) = (at[&(k - 1)], at[k]);
        outages.iter().any(|&(a, b)| from < b && to >= a)
    });
    assert!(!steady.is_empty(), "no step times in the recording");
    let sorted = |v: &[(u64, Duration)]| {
        let mut d: Vec<Duration> = v.iter().map(|(_, d)| *d).collect();
        d.sort();
        d
    };
    let (all, around, steady) = (
        sorted(&[around.clone(), steady.clone()].concat()),
        sorted(&around),
        sorted(&steady),
    );
    let us = |d: &[Duration], q: f64| quantile(d, q).as_micros();
    let max_ms = |d: &[Duration]| d.last().map_or(0, |d| d.as_millis());
    eprintln!(
        "chaos step times: {} steps timed; all: median {} µs, p99 {} µs, p99.9 {} µs, max {} ms; \
         {} during the {} outages (kill to recovery): median {} µs, p99 {} µs, max {} ms; the \
         other {}: p99 {} µs, p99.9 {} µs, max {} ms",
        all.len(),
        us(&all, 0.5),
        us(&all, 0.99),
        us(&all, 0.999),
        max_ms(&all),
        around.len(),
        outages.len(),
        us(&around, 0.5),
        us(&around, 0.99),
        max_ms(&around),
        steady.len(),
        us(&steady, 0.99),
        us(&steady, 0.999),
        max_ms(&steady),
    );
    recovery.sort();
    let ms = |d: Duration| d.as_millis();
    eprintln!(
        "chaos: {steps} steps, {} kills ({kills:?}), {} steps missing in {} gap rows, {} \
         segments, {:.0} s; recovery (kill to a new process and 50 more steps) median {} ms, \
         max {} ms over {} process kills",
        kills.len(),
        t.missing(),
        t.gaps.len(),
        segments.len(),
        t0.elapsed().as_secs_f64(),
        recovery.get(recovery.len() / 2).map_or(0, |d| ms(*d)),
        recovery.last().map_or(0, |d| ms(*d)),
        recovery.len()
    );
}
