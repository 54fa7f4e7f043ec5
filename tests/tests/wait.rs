//! How a reader waits (`[ipc] wait`) changes when it sees a message, never which. Alone in
//! its binary: the `spin` graph holds both cores while it runs, and the other end-to-end
//! tests must not share the machine with it (cargo runs test binaries one after another).

use somnav_tests::{config_text, graph_name, in_process_csv, residue, run_config_to, scratch};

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
