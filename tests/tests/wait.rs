//! How a reader waits (`[ipc] wait`) changes when it sees a message, never which. Alone in
//! its binary: the `spin` graph holds both cores while it runs, and the other end-to-end
//! tests must not share the machine with it (cargo runs test binaries one after another).

use somnav_tests::{
    config_text, graph_name, in_process_csv, pids_of, residue, run_config_to, scratch, signal,
    somnav, wait_until,
};
use std::time::Duration;

#[test]
fn every_wait_strategy_reproduces_the_in_process_run_exactly() {
    // How a reader waits changes when it sees a message, never which: with each strategy
    // (the default, adaptive 200 µs, is graph.rs's determinism test) the same metrics, byte
    // for byte.
    // The spin-loop hint starves the process with the work on 2 cores (~120 steps/s): a
    // shorter run.
    for (label, ipc, steps) in [
        ("block", "wait = \"block\"", 2000),
        ("spin", "wait = \"spin\"", 2000),
        ("spin-hint", "wait = \"spin\"\nrelax = \"hint\"", 300),
        ("adaptive-20", "wait = \"adaptive\"\nspin_us = 20", 2000),
        // The loop on one core, the logger on the other: placed elsewhere, the same steps.
        ("split", "affinity = \"split\"", 2000),
    ] {
        let want = in_process_csv("config/sim.toml", 7, steps);
        let dir = scratch(&format!("wait-{label}"));
        let cfg = dir.join("sim.toml");
        std::fs::write(&cfg, format!("{}\n[ipc]\n{ipc}\n", config_text("sim.toml"))).unwrap();
        let graph = graph_name(&format!("wait{label}"));
        run_config_to(&cfg, &dir, &graph, steps, 7, &[]);
        let got = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
        assert_eq!(got.lines().count() as u64, steps + 1, "{label}");
        assert_eq!(
            got, want,
            "{label}: the metrics differ from the in-process run's"
        );
        assert!(residue(&graph).0.is_empty(), "{label}");
    }
}

/// The CPUs in a `Cpus_allowed_list` of `/proc/<pid>/status` ("0-1", "0,2-3").
fn cpu_list(text: &str) -> Vec<usize> {
    let mut cpus = Vec::new();
    for part in text.trim().split(',').filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => cpus.extend(a.parse::<usize>().unwrap()..=b.parse().unwrap()),
            None => cpus.push(part.parse().unwrap()),
        }
    }
    cpus
}

/// The CPUs each thread of process `pid` may run on.
fn thread_cpus(pid: i32) -> Vec<Vec<usize>> {
    let mut all = Vec::new();
    for t in std::fs::read_dir(format!("/proc/{pid}/task"))
        .unwrap()
        .flatten()
    {
        let Ok(status) = std::fs::read_to_string(t.path().join("status")) else {
            continue; // a thread that just ended
        };
        let line = status
            .lines()
            .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
            .unwrap();
        all.push(cpu_list(line));
    }
    all
}

#[test]
fn a_split_graph_runs_its_loop_on_one_cpu_and_everything_else_on_the_others() {
    let dir = scratch("wait-split-cpus");
    let cfg = dir.join("sim.toml");
    std::fs::write(
        &cfg,
        format!("{}\n[ipc]\naffinity = \"split\"\n", config_text("sim.toml")),
    )
    .unwrap();
    let graph = graph_name("waitsplitcpus");
    let mut run = somnav()
        .arg("run")
        .arg(&cfg)
        .args(["--graph", &graph, "--record"])
        .arg(dir.join("split.rrd"))
        .arg("--out")
        .arg(&dir)
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let names = ["sim", "sensory-map", "q-learner", "motor", "logger"];
    wait_until(
        "the graph did not come up",
        Duration::from_secs(30),
        Duration::from_millis(20),
        || names.iter().all(|n| pids_of(&graph, Some(n)).len() == 1),
    );
    // Every thread the process started, the logger's Rerun threads too, is where its role goes.
    let mine = thread_cpus(std::process::id() as i32).remove(0);
    for name in names {
        let pid = pids_of(&graph, Some(name))[0];
        let want = match (mine.as_slice(), name) {
            ([] | [_], _) => mine.clone(),
            ([first, ..], n) if n != "logger" => vec![*first],
            ([_, rest @ ..], _) => rest.to_vec(),
        };
        for cpus in thread_cpus(pid) {
            assert_eq!(
                cpus, want,
                "{name} (pid {pid}) on CPUs {cpus:?}, not {want:?}"
            );
        }
    }
    signal(run.id() as i32, libc::SIGINT);
    assert!(run.wait().unwrap().success());
    assert!(residue(&graph).0.is_empty());
}
