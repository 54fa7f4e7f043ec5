//! Several robots, one learner (issue 44), end to end: a graph of four simulated robots in
//! world 1 — each its own simulator and motor, all four feeding one sensory map and one
//! Q-learner — run in lockstep gives the in-process run's `metrics.csv` byte for byte (a row
//! per robot and step, then the pooled row), and learns.

use somnav_tests::{assert_same_csv, graph_name, in_process_csv, run_config_to, scratch};

/// The pooled rows' mean collisions per 100 steps at every 100th step of `from..=to`.
fn pooled_collisions(csv: &str, from: u64, to: u64) -> f64 {
    let w: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[8] == "all")
        .filter_map(|f| {
            let step: u64 = f[0].parse().ok()?;
            (step >= from + 99 && step <= to && (step + 1 - from).is_multiple_of(100))
                .then(|| f[1].parse().ok())?
        })
        .collect();
    assert!(!w.is_empty());
    w.iter().sum::<f64>() / w.len() as f64
}

#[test]
fn four_robots_sharing_one_learner_run_as_in_process_and_learn() {
    let dir = scratch("fleet");
    let graph = graph_name("fleet");
    let err = run_config_to("config/sim-fleet.toml", &dir, &graph, 2000, 5, &[]);
    for robot in ["sim-a", "sim-b", "sim-c", "sim-d", "motor-a", "motor-d"] {
        assert!(err.contains(robot), "{err}");
    }
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_same_csv(&csv, &in_process_csv("config/sim-fleet.toml", 5, 2000));
    // A row per robot and step, then the pooled one: 5 rows a step.
    assert_eq!(csv.lines().count(), 1 + 5 * 2000);
    assert!(
        csv.lines().next().unwrap().ends_with(",seed,robot,missing"),
        "{csv:.200}"
    );
    // Learnt: the last 1000 steps collide less than half as often as the first 300.
    let (early, late) = (
        pooled_collisions(&csv, 1, 300),
        pooled_collisions(&csv, 1001, 2000),
    );
    assert!(late < early / 2.0, "{early} → {late}");
}
