//! The paper's claims, checked on the full experiment definition `config/experiments/paper.toml`
//! (10 seeds x 5000 steps per condition), run in-process exactly as `somnav-experiments` runs it.

use somnav_experiments::summary::{ConditionSummary, median, summarise};
use somnav_experiments::{Experiment, Prepared, RunResult, run_all};
use std::path::Path;
use std::sync::OnceLock;

struct Results {
    prepared: Vec<Prepared>,
    runs: Vec<RunResult>,
    sums: Vec<ConditionSummary>,
}

/// The whole experiment, run once and shared by every test of this file.
fn results() -> &'static Results {
    static R: OnceLock<Results> = OnceLock::new();
    R.get_or_init(|| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/experiments/paper.toml");
        let exp = Experiment::load(&path).expect("paper.toml loads");
        let prepared: Vec<Prepared> = exp
            .conditions
            .iter()
            .map(|c| Prepared::new(c).expect("worlds load"))
            .collect();
        let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
        let runs = run_all(&exp, &prepared, jobs, &|_| {});
        let sums = summarise(&exp, &prepared, &runs);
        Results {
            prepared,
            runs,
            sums,
        }
    })
}

fn sum(name: &str) -> &'static ConditionSummary {
    results()
        .sums
        .iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("no condition {name}"))
}

/// The mean over seeds of a condition's 100-step clustering error curve.
fn mean_error_curve(name: &str) -> Vec<f64> {
    let r = results();
    let c = r
        .prepared
        .iter()
        .position(|p| p.condition.name == name)
        .expect("condition");
    let runs: Vec<&RunResult> = r.runs.iter().filter(|x| x.condition == c).collect();
    let n = runs[0].curves.clustering_error_100.len();
    (0..n)
        .map(|t| {
            runs.iter()
                .map(|x| x.curves.clustering_error_100[t])
                .sum::<f64>()
                / runs.len() as f64
        })
        .collect()
}

fn poor_phase(name: &str) -> f64 {
    // Seeds that never leave the poor phase count as the full run length.
    let mut v: Vec<usize> = sum(name)
        .rewarded_steps
        .iter()
        .map(|s| s.unwrap_or(5000))
        .collect();
    median(&mut v).expect("seeds")
}

#[test]
fn neural_gas_simultaneous_boltzmann_learns_the_task() {
    let s = sum("ng_sim_T0.5");
    assert_eq!(s.figures.len(), 10);
    let (coll, _) = s.stat(|f| f.last_collisions_100);
    let (reward, _) = s.stat(|f| f.last_reward);
    let (random, _) = sum("random_w1").stat(|f| f.last_collisions_100);
    assert!(coll <= 0.6, "collisions/100 in the last 1000 steps: {coll}");
    assert!(
        reward >= 0.06,
        "mean reward in the last 1000 steps: {reward}"
    );
    assert!(coll < random / 3.0, "learnt {coll} vs random {random}");
}

#[test]
fn neural_gas_has_the_smaller_and_steadier_clustering_error() {
    let ng = sum("ng_sim_T0.5");
    let ko = sum("kohonen_sim_T0.5");
    assert!(ng.stat(|f| f.all_error).0 < ko.stat(|f| f.all_error).0);
    assert!(ng.stat(|f| f.error_fluctuation).0 < ko.stat(|f| f.error_fluctuation).0);
}

#[test]
fn sequential_learning_shows_an_error_peak_after_the_switch() {
    for name in ["ng_seq", "kohonen_seq"] {
        let e = mean_error_curve(name);
        // Step 2000 is index 1999: the last step of the sensory-only phase.
        let at_switch = e[1999];
        let peak = e[2000..2800].iter().copied().fold(f64::MIN, f64::max);
        assert!(
            peak > 1.5 * at_switch,
            "{name}: error {at_switch:.4} at the switch, peak {peak:.4} after"
        );
    }
}

#[test]
fn larger_initial_temperature_means_a_longer_poor_phase() {
    let (t05, t5, t10) = (
        poor_phase("ng_sim_T0.5"),
        poor_phase("ng_T5"),
        poor_phase("ng_T10"),
    );
    assert!(
        t05 < t5 && t5 < t10,
        "poor phase T0=0.5: {t05}, 5: {t5}, 10: {t10}"
    );
}

#[test]
fn max_selection_learns_fastest() {
    let max = poor_phase("ng_max");
    for other in ["ng_sim_T0.5", "ng_T5", "ng_T10"] {
        assert!(max < poor_phase(other), "max {max} vs {other}");
    }
    let r = |n: &str| sum(n).stat(|f| f.all_reward).0;
    assert!(r("ng_max") > r("ng_sim_T0.5"));
}

#[test]
fn minimum_rule_is_the_most_cautious() {
    let coll = |n: &str| sum(n).stat(|f| f.last_collisions_100).0;
    let fwd = |n: &str| sum(n).stat(|f| f.last_forward).0;
    for other in ["ng_sim_T0.5", "ng_V_average"] {
        assert!(
            coll("ng_V_min") < coll(other),
            "collisions V=min vs {other}"
        );
        assert!(
            fwd("ng_V_min") < fwd(other),
            "forward share V=min vs {other}"
        );
    }
}

#[test]
fn maps_trained_in_world_1_beat_the_random_policy_in_unseen_worlds() {
    for w in 1..=4 {
        let random = sum(&format!("random_w{w}"));
        for mode in [
            "frozen",
            "motor_learning",
            "frozen_gng",
            "motor_learning_gng",
        ] {
            let g = sum(&format!("gen_w{w}_{mode}"));
            let (gc, rc) = (
                g.stat(|f| f.all_collisions_100).0,
                random.stat(|f| f.all_collisions_100).0,
            );
            let (gr, rr) = (g.stat(|f| f.all_reward).0, random.stat(|f| f.all_reward).0);
            assert!(
                gc < rc / 2.0,
                "world {w} {mode}: collisions {gc} vs random {rc}"
            );
            assert!(gr > rr, "world {w} {mode}: reward {gr} vs random {rr}");
        }
    }
}

#[test]
fn deployment_policy_never_gets_stuck_where_plain_greedy_does() {
    let greedy_stuck: usize = (1..=4)
        .map(|w| sum(&format!("gen_w{w}_frozen_greedy")).stuck)
        .sum();
    assert!(greedy_stuck > 0, "the plain greedy deadlock should show");
    for w in 1..=4 {
        for name in [format!("gen_w{w}_frozen"), format!("gen_w{w}_frozen_gng")] {
            let s = sum(&name);
            assert_eq!(s.stuck, 0, "{name}: stuck runs");
            assert_eq!(s.idle, 0, "{name}: idle runs");
        }
    }
}

/// The paper's next step (section 5): a Growing Neural Gas, starting from two units with no
/// preset size, learns at least as well as the Neural Gas of 100 neurons on the same seeds.
#[test]
fn growing_neural_gas_learns_at_least_as_well_as_neural_gas() {
    let (gng, ng) = (sum("gng_sim_T0.5"), sum("ng_sim_T0.5"));
    assert_eq!(gng.figures.len(), 10);
    let (gc, nc) = (
        gng.stat(|f| f.last_collisions_100).0,
        ng.stat(|f| f.last_collisions_100).0,
    );
    assert!(
        gc <= nc,
        "last-1000 collisions/100: GNG {gc:.3}, NG {nc:.3}"
    );
    // Reward: not worse than NG by more than the standard error of the per-seed difference
    // (the two are equal to three decimals: the reward is bounded by the forward share).
    let diff: Vec<f64> = gng
        .figures
        .iter()
        .zip(&ng.figures)
        .map(|(g, n)| g.last_reward - n.last_reward)
        .collect();
    let (d, sd) = somnav_experiments::summary::mean_std(&diff);
    let se = sd / (diff.len() as f64).sqrt();
    assert!(
        d >= -se,
        "last-1000 reward GNG − NG = {d:.4} (standard error {se:.4})"
    );
    // Its size was not preset: it grew from 2 units, within the configured bound.
    let r = results();
    let c = r
        .prepared
        .iter()
        .position(|p| p.condition.name == "gng_sim_T0.5")
        .expect("condition");
    for run in r.runs.iter().filter(|x| x.condition == c) {
        let size = &run.curves.map_size;
        assert!(size[0] <= 3.0, "seed {}: starts at {}", run.seed, size[0]);
        assert!(size.iter().all(|&n| n <= 100.0));
        assert!(size[size.len() - 1] >= 50.0, "seed {}: grew", run.seed);
    }
}
