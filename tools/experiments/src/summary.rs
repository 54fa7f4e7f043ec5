//! `summary.md`: per condition, the figures over seeds, and the learning speed against the
//! random policy of the same world.

use crate::config::Experiment;
use crate::run::{Prepared, RunResult};
use somnav_metrics::{RunFigures, first_step_below, first_step_rewarded};
use std::fmt::Write;

/// Mean and sample standard deviation.
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (m, var.sqrt())
}

/// The aggregate of one condition over its seeds.
#[derive(Debug, Clone)]
pub struct ConditionSummary {
    /// Condition name.
    pub name: String,
    /// Per-seed figures, in seed order.
    pub figures: Vec<RunFigures>,
    /// The baseline condition used, if any.
    pub baseline: Option<String>,
    /// Half the baseline's collision rate per step.
    pub threshold: Option<f64>,
    /// Per seed, the first step from which 1000 steps stay at or below the threshold.
    pub first_steps: Vec<Option<usize>>,
    /// Per seed, the first step from which 1000 steps average at least the good reward.
    pub rewarded_steps: Vec<Option<usize>>,
    /// Runs with at least `stuck_after` collisions in a row.
    pub stuck: usize,
    /// Runs with at least `stuck_after` steps in a row without moving.
    pub idle: usize,
}

impl ConditionSummary {
    /// Mean ± std over seeds of one figure.
    pub fn stat(&self, f: impl Fn(&RunFigures) -> f64) -> (f64, f64) {
        mean_std(&self.figures.iter().map(f).collect::<Vec<_>>())
    }
}

/// Aggregates the runs per condition. `runs` are ordered by condition, then seed.
pub fn summarise(
    exp: &Experiment,
    prepared: &[Prepared],
    runs: &[RunResult],
) -> Vec<ConditionSummary> {
    let of = |c: usize| runs.iter().filter(move |r| r.condition == c);
    // The baseline: the named one, else a random-policy condition in the same world.
    let baseline_of = |c: usize| -> Option<usize> {
        let cond = &prepared[c].condition;
        if let Some(b) = &cond.baseline {
            return prepared.iter().position(|p| &p.condition.name == b);
        }
        prepared
            .iter()
            .position(|p| p.is_random_policy() && p.condition.run.world == cond.run.world)
    };
    (0..prepared.len())
        .map(|c| {
            let baseline = baseline_of(c);
            let threshold = baseline.map(|b| {
                let rates: Vec<f64> = of(b)
                    .map(|r| r.figures.all_collisions_100 / 100.0)
                    .collect();
                0.5 * mean_std(&rates).0
            });
            ConditionSummary {
                name: prepared[c].condition.name.clone(),
                figures: of(c).map(|r| r.figures).collect(),
                baseline: baseline.map(|b| prepared[b].condition.name.clone()),
                threshold,
                first_steps: of(c)
                    .map(|r| threshold.and_then(|t| first_step_below(&r.records, t)))
                    .collect(),
                rewarded_steps: of(c)
                    .map(|r| first_step_rewarded(&r.records, exp.good_reward))
                    .collect(),
                stuck: of(c)
                    .filter(|r| r.figures.max_collision_streak >= exp.stuck_after)
                    .count(),
                idle: of(c)
                    .filter(|r| r.figures.max_idle_streak >= exp.stuck_after)
                    .count(),
            }
        })
        .collect()
}

pub(crate) fn pm((m, s): (f64, f64), digits: usize) -> String {
    format!("{m:.digits$} ± {s:.digits$}")
}

/// "median (reached/runs)" of per-seed first steps.
pub(crate) fn first_cell(steps: &[Option<usize>]) -> String {
    let mut reached: Vec<usize> = steps.iter().flatten().copied().collect();
    let n = reached.len();
    match median(&mut reached) {
        None => format!("never (0/{})", steps.len()),
        Some(m) => format!("{m:.0} ({n}/{})", steps.len()),
    }
}

/// Median of the seeds that reached a first step (`None` if none did).
pub fn median(v: &mut [usize]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable();
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2] as f64
    } else {
        (v[n / 2 - 1] + v[n / 2]) as f64 / 2.0
    })
}

/// The Markdown summary.
pub fn markdown(exp: &Experiment, sums: &[ConditionSummary]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Summary of {}\n\n{} steps per run, seeds {}..={} ({} per condition). Mean ± std over seeds.\n",
        exp.path.display(),
        exp.steps,
        exp.seeds.first().copied().unwrap_or(0),
        exp.seeds.last().copied().unwrap_or(0),
        exp.seeds.len()
    );
    if exp.conditions.iter().any(|c| !c.run.fleet.is_empty()) {
        let _ = writeln!(
            s,
            "A fleet's robots share one sensory map and one Motor Map; each robot counts as a \
             run of its own (mean ± std over seeds × robots, the counts in brackets out of \
             seeds × robots), and its steps are those it has made itself.\n"
        );
    }
    let _ = writeln!(s, "## Last 1000 steps\n");
    let _ = writeln!(
        s,
        "| condition | collisions/100 | reward | clustering error | forward share |\n|---|---|---|---|---|"
    );
    for c in sums {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            c.name,
            pm(c.stat(|f| f.last_collisions_100), 2),
            pm(c.stat(|f| f.last_reward), 3),
            pm(c.stat(|f| f.last_error), 4),
            pm(c.stat(|f| f.last_forward), 3),
        );
    }
    let _ = writeln!(s, "\n## Whole run\n");
    let _ = writeln!(
        s,
        "| condition | collisions/100 | reward | clustering error | error fluctuation | first step ≤ ½ random | first step reward ≥ {r} | stuck runs (≥ {n} collisions in a row) | idle runs (≥ {n} steps without moving) |\n|---|---|---|---|---|---|---|---|---|",
        r = exp.good_reward,
        n = exp.stuck_after
    );
    for c in sums {
        let first = match (&c.baseline, c.threshold) {
            (Some(b), Some(_)) => format!("{} vs {b}", first_cell(&c.first_steps)),
            _ => "n/a (no baseline)".to_string(),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {}/{n} | {}/{n} |",
            c.name,
            pm(c.stat(|f| f.all_collisions_100), 2),
            pm(c.stat(|f| f.all_reward), 3),
            pm(c.stat(|f| f.all_error), 4),
            pm(c.stat(|f| f.error_fluctuation), 4),
            first,
            first_cell(&c.rewarded_steps),
            c.stuck,
            c.idle,
            n = c.figures.len()
        );
    }
    let _ = writeln!(
        s,
        "\nFirst steps are medians over the seeds that got there (how many in brackets): the first \
         step from which the next 1000 steps average at most half the baseline's collision rate, \
         or at least a reward of {}. Error fluctuation: the standard deviation over time of the \
         100-step clustering error after step 1000.",
        exp.good_reward
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_std_by_hand() {
        let (m, s) = mean_std(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(m, 5.0);
        // Sample variance: 32 / 7.
        assert!((s - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!(mean_std(&[3.0]), (3.0, 0.0));
    }

    #[test]
    fn median_odd_and_even() {
        assert_eq!(median(&mut [5, 1, 3]), Some(3.0));
        assert_eq!(median(&mut [4, 1, 3, 2]), Some(2.5));
        assert_eq!(median(&mut []), None);
    }
}
