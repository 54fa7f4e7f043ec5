//! The paper's learning curves (Fig. 4-5): 100-step sliding means of collisions, reinforcement,
//! clustering error e_k and the share of forward moves, the sensory map's size (which a Growing
//! Neural Gas changes), plus per-run figures for the summary.

use crate::record::StepRecord;
use crate::table::{Label, MetricsCsv};
use crate::window::{Means, SlidingWindow};
use somnav_interfaces::Action;
use std::io::{self, Write};

/// Per-step sliding means of one run; index t−1 holds step t's window max(1, t−99)..t.
#[derive(Debug, Clone, PartialEq)]
pub struct Curves {
    /// Collisions per 100 steps.
    pub collisions_100: Vec<f64>,
    /// Mean reinforcement R.
    pub reward_mean_100: Vec<f64>,
    /// e_k = 1/100 Σ |x(k) − w_{r'}(k)|.
    pub clustering_error_100: Vec<f64>,
    /// Share of steps whose action was straight ahead.
    pub forward_frac_100: Vec<f64>,
    /// Neurons in the sensory map after the step (not a mean).
    pub map_size: Vec<f64>,
}

/// Prefix sums: p[t] = Σ_{k<t} v_k, so a window mean is (p[t] − p[s]) / (t − s).
fn prefix(values: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut p = vec![0.0];
    let mut acc = 0.0;
    for v in values {
        acc += v;
        p.push(acc);
    }
    p
}

impl Curves {
    /// The sliding means of a run's records.
    pub fn of(records: &[StepRecord]) -> Curves {
        let mut window = SlidingWindow::default();
        let mut c = Curves {
            collisions_100: Vec::with_capacity(records.len()),
            reward_mean_100: Vec::with_capacity(records.len()),
            clustering_error_100: Vec::with_capacity(records.len()),
            forward_frac_100: Vec::with_capacity(records.len()),
            map_size: Vec::with_capacity(records.len()),
        };
        for r in records {
            let m = window.push(r);
            c.collisions_100.push(m.collisions_100);
            c.reward_mean_100.push(m.reward_mean_100);
            c.clustering_error_100.push(m.clustering_error_100);
            c.forward_frac_100.push(m.forward_frac_100);
            c.map_size.push(m.map_size);
        }
        c
    }

    /// The pooled curves of a fleet's robots (each of the same steps): at each step the mean
    /// of the robots' means, i.e. the window of the last 100 steps of every robot; `map_size`
    /// is the shared map's. None for no robots.
    pub fn pooled(robots: &[&Curves]) -> Option<Curves> {
        let first = robots.first()?;
        let n = robots.len() as f64;
        let mean = |f: fn(&Curves) -> &Vec<f64>| -> Vec<f64> {
            (0..f(first).len())
                .map(|t| robots.iter().map(|c| f(c)[t]).sum::<f64>() / n)
                .collect()
        };
        Some(Curves {
            collisions_100: mean(|c| &c.collisions_100),
            reward_mean_100: mean(|c| &c.reward_mean_100),
            clustering_error_100: mean(|c| &c.clustering_error_100),
            forward_frac_100: mean(|c| &c.forward_frac_100),
            map_size: mean(|c| &c.map_size),
        })
    }

    /// The means of step `t` (1-based).
    pub fn at(&self, t: usize) -> Means {
        Means {
            collisions_100: self.collisions_100[t - 1],
            reward_mean_100: self.reward_mean_100[t - 1],
            clustering_error_100: self.clustering_error_100[t - 1],
            forward_frac_100: self.forward_frac_100[t - 1],
            map_size: self.map_size[t - 1],
        }
    }

    /// Writes one `metrics.csv` row per step.
    pub fn write_csv<W: Write>(&self, out: &mut MetricsCsv<W>, of: &Label) -> io::Result<()> {
        for t in 1..=self.collisions_100.len() {
            out.row(t as u64, &self.at(t), of)?;
        }
        Ok(())
    }
}

/// Writes the rows of one run of a fleet's robots (`robots`: each one's name and curves, in
/// the fleet's order): at each step each robot's row, then the pooled row of all
/// ([`Curves::pooled`], robot `pooled`) — the order the launcher writes a graph's.
pub fn write_fleet_csv<W: Write>(
    out: &mut MetricsCsv<W>,
    robots: &[(&str, &Curves)],
    (condition, seed): (&str, u64),
    pooled: &str,
) -> io::Result<()> {
    let curves: Vec<&Curves> = robots.iter().map(|(_, c)| *c).collect();
    let Some(all) = Curves::pooled(&curves) else {
        return Ok(());
    };
    for t in 1..=all.collisions_100.len() {
        for (name, c) in robots {
            let of = Label {
                condition,
                seed,
                robot: Some(name),
            };
            out.row(t as u64, &c.at(t), &of)?;
        }
        let of = Label {
            condition,
            seed,
            robot: Some(pooled),
        };
        out.row(t as u64, &all.at(t), &of)?;
    }
    Ok(())
}

/// The per-run figures the summary aggregates over seeds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunFigures {
    /// Collisions per 100 steps over the last 1000 steps.
    pub last_collisions_100: f64,
    /// Mean reward over the last 1000 steps.
    pub last_reward: f64,
    /// Mean clustering error over the last 1000 steps.
    pub last_error: f64,
    /// Share of forward moves over the last 1000 steps.
    pub last_forward: f64,
    /// Collisions per 100 steps over the whole run.
    pub all_collisions_100: f64,
    /// Mean reward over the whole run.
    pub all_reward: f64,
    /// Mean clustering error over the whole run.
    pub all_error: f64,
    /// Standard deviation over time of the 100-step clustering error after the first 1000
    /// steps: how steady the quantisation is.
    pub error_fluctuation: f64,
    /// The longest run of consecutive collisions.
    pub max_collision_streak: u32,
    /// The longest run of steps without a successful straight or backward move (turning on
    /// the spot or colliding): a livelock that collides nothing shows here.
    pub max_idle_streak: u32,
}

/// The last `n` (or all, if fewer) elements.
fn tail<T>(v: &[T], n: usize) -> &[T] {
    &v[v.len().saturating_sub(n)..]
}

fn mean(v: impl ExactSizeIterator<Item = f64>) -> f64 {
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    v.sum::<f64>() / n as f64
}

impl RunFigures {
    /// The figures of one run.
    pub fn of(records: &[StepRecord], curves: &Curves) -> RunFigures {
        let last = tail(records, 1000);
        let coll = |r: &[StepRecord]| 100.0 * mean(r.iter().map(|s| s.collided as u8 as f64));
        let rew = |r: &[StepRecord]| mean(r.iter().map(|s| s.reward as f64));
        let err = |r: &[StepRecord]| mean(r.iter().map(|s| s.quantization_error as f64));
        let settled = &curves.clustering_error_100[1000.min(curves.clustering_error_100.len())..];
        let m = mean(settled.iter().copied());
        let fluct = mean(settled.iter().map(|e| (e - m).powi(2))).sqrt();
        let longest = |hit: &dyn Fn(&StepRecord) -> bool| {
            let (mut run, mut max) = (0u32, 0u32);
            for r in records {
                run = if hit(r) { run + 1 } else { 0 };
                max = max.max(run);
            }
            max
        };
        RunFigures {
            last_collisions_100: coll(last),
            last_reward: rew(last),
            last_error: err(last),
            last_forward: mean(
                last.iter()
                    .map(|s| (s.action == Action::Forward) as u8 as f64),
            ),
            all_collisions_100: coll(records),
            all_reward: rew(records),
            all_error: err(records),
            error_fluctuation: fluct,
            max_collision_streak: longest(&|r| r.collided),
            max_idle_streak: longest(&|r| r.collided || !r.action.translates()),
        }
    }
}

/// Length of the span the learning-speed figures look ahead over.
const SPAN: usize = 1000;

/// The first step t (1-based) from which steps t..t+999 satisfy `ok` on their mean of `value`.
fn first_span(
    records: &[StepRecord],
    value: impl Fn(&StepRecord) -> f64,
    ok: impl Fn(f64) -> bool,
) -> Option<usize> {
    if records.len() < SPAN {
        return None;
    }
    let p = prefix(records.iter().map(value));
    (0..=records.len() - SPAN)
        .find(|&s| ok((p[s + SPAN] - p[s]) / SPAN as f64))
        .map(|s| s + 1)
}

/// The first step t (1-based) from which steps t..t+999 average at most `rate` collisions per
/// step, or `None` if the run never gets there.
pub fn first_step_below(records: &[StepRecord], rate: f64) -> Option<usize> {
    first_span(records, |r| r.collided as u8 as f64, |m| m <= rate)
}

/// The first step t (1-based) from which steps t..t+999 average a reward of at least `reward`:
/// the end of the poor phase.
pub fn first_step_rewarded(records: &[StepRecord], reward: f64) -> Option<usize> {
    first_span(records, |r| r.reward as f64, |m| m >= reward)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(collided: bool, action: Action, reward: f32, err: f32) -> StepRecord {
        StepRecord {
            action,
            collided,
            reward,
            quantization_error: err,
            map_size: 100,
        }
    }

    #[test]
    fn window_grows_to_100_then_slides() {
        // Collision at steps 1 and 101 only.
        let records: Vec<StepRecord> = (1..=200)
            .map(|t| rec(t == 1 || t == 101, Action::Forward, 0.1, t as f32))
            .collect();
        let c = Curves::of(&records);
        // Step 1: window 1..1, one collision in one step → 100 per 100 steps.
        assert_eq!(c.collisions_100[0], 100.0);
        // Step 2: 1 in 2 → 50.
        assert_eq!(c.collisions_100[1], 50.0);
        // Step 100: 1 in 100 → 1; step 101: window 2..101 still holds one (step 101).
        assert_eq!(c.collisions_100[99], 1.0);
        assert_eq!(c.collisions_100[100], 1.0);
        // Step 201 would drop it; step 200: window 101..200 → 1.
        assert_eq!(c.collisions_100[199], 1.0);
        // Clustering error at step 150: mean of 51..150 = 100.5.
        assert!((c.clustering_error_100[149] - 100.5).abs() < 1e-9);
        assert!((c.forward_frac_100[10] - 1.0).abs() < 1e-12);
        assert!((c.reward_mean_100[50] - 0.1).abs() < 1e-6);
    }

    #[test]
    fn csv_rows_are_one_based_and_labelled() {
        let records = vec![rec(true, Action::TurnLeft, -1.0, 0.5); 3];
        let mut out = MetricsCsv::new(Vec::new(), false).unwrap();
        let of = Label {
            condition: "c",
            seed: 7,
            robot: None,
        };
        Curves::of(&records).write_csv(&mut out, &of).unwrap();
        let s = String::from_utf8(out.into_inner().unwrap()).unwrap();
        let first = s.lines().nth(1).unwrap();
        assert_eq!(first, "1,100.0000,-1.000000,0.500000,0.0000,100,c,7,");
        assert_eq!(s.lines().count(), 4);
    }

    #[test]
    fn a_fleets_pooled_curve_is_the_mean_of_its_robots() {
        // Robot a collides every step, robot b never: pooled, 50 collisions per 100.
        let a = Curves::of(&[rec(true, Action::TurnLeft, -1.0, 0.5); 4]);
        let b = Curves::of(&[rec(false, Action::Forward, 0.1, 0.25); 4]);
        let p = Curves::pooled(&[&a, &b]).unwrap();
        assert_eq!(p.collisions_100, vec![50.0; 4]);
        assert!((p.reward_mean_100[3] - (-0.45)).abs() < 1e-6);
        assert_eq!(p.clustering_error_100, vec![0.375; 4]);
        assert_eq!(p.forward_frac_100, vec![0.5; 4]);
        assert_eq!(p.map_size, vec![100.0; 4]);
        assert_eq!(Curves::pooled(&[]), None);
    }

    #[test]
    fn figures_and_streaks() {
        let mut records = vec![rec(false, Action::Forward, 0.1, 0.0); 1500];
        for r in records.iter_mut().skip(100).take(60) {
            r.collided = true;
        }
        for r in records.iter_mut().skip(1000).take(70) {
            r.action = Action::TurnLeft;
        }
        let f = RunFigures::of(&records, &Curves::of(&records));
        assert_eq!(f.max_collision_streak, 60);
        assert_eq!(f.max_idle_streak, 70);
        assert_eq!(f.last_collisions_100, 0.0);
        assert!((f.all_collisions_100 - 4.0).abs() < 1e-9);
        assert!((f.last_forward - 0.93).abs() < 1e-12);
    }

    #[test]
    fn first_step_below_finds_the_start_of_a_quiet_span() {
        // Collide every step until step 300, never after.
        let records: Vec<StepRecord> = (1..=2000)
            .map(|t| rec(t <= 300, Action::Forward, 0.0, 0.0))
            .collect();
        // At most 0.01 per step = 10 in 1000: the span starting at 291 holds 10.
        assert_eq!(first_step_below(&records, 0.01), Some(291));
        assert_eq!(first_step_below(&records, 0.0), Some(301));
        assert_eq!(first_step_below(&records[..999], 1.0), None);
        // Reward 0.1 from step 1301 on, 0 before: a span from s holds s − 301 rewarded steps,
        // so its mean reaches 0.05 first for s = 801.
        let records: Vec<StepRecord> = (1..=2000)
            .map(|t| {
                rec(
                    false,
                    Action::Forward,
                    if t > 1300 { 0.1 } else { 0.0 },
                    0.0,
                )
            })
            .collect();
        assert_eq!(first_step_rewarded(&records, 0.05), Some(801));
    }
}
