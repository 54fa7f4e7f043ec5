//! Never-ending learning (the paper's section 5): a Growing Neural Gas that learns for 100 000
//! steps keeps a bounded size and does not degrade, on `config/experiments/never-ending.toml`.

use somnav_experiments::{Experiment, Prepared, run_all};
use std::path::Path;

#[test]
fn a_growing_neural_gas_learning_100k_steps_stays_bounded_and_does_not_degrade() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/experiments/never-ending.toml");
    let exp = Experiment::load(&path).expect("never-ending.toml loads");
    assert_eq!(exp.steps, 100_000);
    let prepared: Vec<Prepared> = exp
        .conditions
        .iter()
        .map(|c| Prepared::new(c).expect("worlds load"))
        .collect();
    let max_units = prepared[0].condition.run.sensory_map.gng.max_units as f64;
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let runs = run_all(&exp, &prepared, jobs, &|_| {});
    assert_eq!(runs.len(), 2);
    for run in &runs {
        let size = &run.curves.map_size;
        assert_eq!(size.len(), 100_000);
        let biggest = size.iter().copied().fold(0.0, f64::max);
        assert!(biggest <= max_units, "seed {}: {biggest} units", run.seed);
        assert!(
            size[99_999] >= 0.9 * max_units,
            "seed {}: it grew",
            run.seed
        );
        // Collisions per 100 steps, by quarter of the run: the last quarter is no worse than
        // the second (allowing for noise) and stays far below the random policy's ~2.3.
        let quarter = |q: usize| {
            let r = &run.records[q * 25_000..(q + 1) * 25_000];
            100.0 * r.iter().filter(|s| s.collided).count() as f64 / r.len() as f64
        };
        let (second, last) = (quarter(1), quarter(3));
        assert!(
            last <= 1.3 * second + 0.05,
            "seed {}: collisions/100 {second:.3} in steps 25k-50k, {last:.3} in 75k-100k",
            run.seed
        );
        assert!(last < 0.7, "seed {}: {last:.3} collisions/100", run.seed);
    }
}
