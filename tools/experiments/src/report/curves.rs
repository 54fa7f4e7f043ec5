//! Learning curves over steps (the paper's Fig. 4 and 5): per condition the mean over seeds of
//! a 100-step sliding metric, with a band of ±1 standard deviation over seeds.

use super::canvas::{Area, SANS, color, plot_err};
use crate::config::FigureSpec;
use crate::run::{Prepared, RunResult};
use plotters::prelude::*;
use somnav_metrics::{Curves, WINDOW};

/// Points drawn per curve at most: enough for 5000-step runs to look smooth.
const POINTS: usize = 600;

/// A metric's series of one run.
pub fn series<'a>(c: &'a Curves, metric: &str) -> &'a [f64] {
    match metric {
        "collisions" => &c.collisions_100,
        "reward" => &c.reward_mean_100,
        "clustering_error" => &c.clustering_error_100,
        "forward_share" => &c.forward_frac_100,
        _ => &c.map_size,
    }
}

/// The axis label of a metric.
fn label(metric: &str) -> &'static str {
    match metric {
        "collisions" => "collisions / 100 steps",
        "reward" => "mean reinforcement",
        "clustering_error" => "clustering error e_k",
        "forward_share" => "share of forward moves",
        _ => "map size (neurons)",
    }
}

/// An axis label: rounded to 4 decimals, shortest form, never "-0".
fn tick(v: f64) -> String {
    let r = (v * 1e4).round() / 1e4;
    format!("{}", if r == 0.0 { 0.0 } else { r })
}

/// Mean and standard deviation over seeds, step by step (index t−1 is step t).
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Mean over seeds.
    pub mean: Vec<f64>,
    /// Sample standard deviation over seeds (0 for a single seed).
    pub std: Vec<f64>,
}

impl Band {
    /// The band of `metric` over the runs of condition `c`.
    pub fn of(runs: &[RunResult], c: usize, metric: &str) -> Band {
        let of: Vec<&[f64]> = runs
            .iter()
            .filter(|r| r.condition == c)
            .map(|r| series(&r.curves, metric))
            .collect();
        let n = of.iter().map(|s| s.len()).min().unwrap_or(0);
        let (mean, std) = (0..n)
            .map(|t| crate::summary::mean_std(&of.iter().map(|s| s[t]).collect::<Vec<_>>()))
            .map(|(m, s)| (m, if s.is_finite() { s } else { 0.0 }))
            .unzip();
        Band { mean, std }
    }

    fn lo(&self, t: usize) -> f64 {
        self.mean[t] - self.std[t]
    }

    fn hi(&self, t: usize) -> f64 {
        self.mean[t] + self.std[t]
    }
}

/// Pixel size of a figure of `rows` × `cols` panels (a single column is drawn twice as wide).
pub fn size(rows: usize, cols: usize) -> (u32, u32) {
    (60 + 560 * cols.max(2) as u32, 70 + 260 * rows as u32)
}

/// The first step drawn (0-based): a sliding metric from its first full window on, so the
/// 1-step "means" of the first steps do not set the scale.
fn first_step(metric: &str) -> usize {
    if metric == "map_size" { 0 } else { WINDOW - 1 }
}

/// Draws `fig`: a column per panel, a row per metric, every condition's band and mean.
pub fn draw(
    root: &Area,
    fig: &FigureSpec,
    prepared: &[Prepared],
    runs: &[RunResult],
) -> anyhow::Result<()> {
    let index = |name: &str| {
        prepared
            .iter()
            .position(|p| p.condition.name == name)
            .ok_or_else(|| anyhow::anyhow!("no condition {name}"))
    };
    let area = root.titled(&fig.title, (SANS, 24)).map_err(plot_err)?;
    let cells = area.split_evenly((fig.metrics.len(), fig.panels.len()));
    for (row, metric) in fig.metrics.iter().enumerate() {
        // One y range per row, so the columns compare at a glance.
        let mut bands = Vec::new();
        for panel in &fig.panels {
            let b: Vec<(String, Band)> = panel
                .conditions
                .iter()
                .map(|n| Ok((n.clone(), Band::of(runs, index(n)?, metric))))
                .collect::<anyhow::Result<_>>()?;
            bands.push(b);
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut steps = 1;
        let from = first_step(metric);
        for (_, b) in bands.iter().flatten() {
            steps = steps.max(b.mean.len());
            for t in from..b.mean.len() {
                lo = lo.min(b.lo(t));
                hi = hi.max(b.hi(t));
            }
        }
        if metric != "reward" {
            lo = lo.max(0.0);
        }
        if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
            (lo, hi) = (lo.min(0.0), lo.max(0.0) + 1.0);
        }
        let pad = 0.04 * (hi - lo);
        for (col, panel) in fig.panels.iter().enumerate() {
            let cell = &cells[row * fig.panels.len() + col];
            let caption = if row == 0 { panel.title.as_str() } else { "" };
            let mut chart = ChartBuilder::on(cell)
                .caption(caption, (SANS, 18))
                .margin(8)
                .margin_right(26)
                .x_label_area_size(32)
                .y_label_area_size(64)
                .build_cartesian_2d(0f64..steps as f64, (lo - pad)..(hi + pad))
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .light_line_style(WHITE)
                .bold_line_style(RGBColor(225, 225, 225))
                .x_label_formatter(&|v| format!("{v:.0}"))
                .y_label_formatter(&|v| tick(*v))
                .x_desc(if row + 1 == fig.metrics.len() {
                    "step"
                } else {
                    ""
                })
                .y_desc(label(metric))
                .label_style((SANS, 13))
                .axis_desc_style((SANS, 14))
                .draw()
                .map_err(plot_err)?;
            for (k, (name, b)) in bands[col].iter().enumerate() {
                let c = color(k);
                let stride = (b.mean.len() / POINTS).max(1);
                let ts: Vec<usize> = (from..b.mean.len()).step_by(stride).collect();
                let x = |t: usize| (t + 1) as f64;
                let mut outline: Vec<(f64, f64)> = ts.iter().map(|&t| (x(t), b.hi(t))).collect();
                outline.extend(ts.iter().rev().map(|&t| (x(t), b.lo(t).max(lo - pad))));
                chart
                    .draw_series(std::iter::once(Polygon::new(outline, c.mix(0.18).filled())))
                    .map_err(plot_err)?;
                chart
                    .draw_series(LineSeries::new(
                        ts.iter().map(|&t| (x(t), b.mean[t])),
                        c.stroke_width(2),
                    ))
                    .map_err(plot_err)?
                    .label(name.as_str())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(3))
                    });
            }
            if row == 0 {
                chart
                    .configure_series_labels()
                    .label_font((SANS, 13))
                    .background_style(WHITE.mix(0.85))
                    .border_style(RGBColor(180, 180, 180))
                    .position(SeriesLabelPosition::UpperRight)
                    .draw()
                    .map_err(plot_err)?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use somnav_interfaces::Action;
    use somnav_metrics::RunFigures;
    use somnav_metrics::StepRecord;

    fn run(condition: usize, collided_every: usize) -> RunResult {
        let records: Vec<StepRecord> = (1..=200)
            .map(|t| StepRecord {
                action: Action::Forward,
                collided: t % collided_every == 0,
                reward: 0.1,
                quantization_error: 0.1,
                map_size: t as u32,
            })
            .collect();
        let curves = Curves::of(&records);
        let figures = RunFigures::of(&records, &curves);
        RunResult {
            robot: None,
            condition,
            seed: 1,
            records,
            curves,
            figures,
        }
    }

    #[test]
    fn ticks_are_short_and_never_negative_zero() {
        assert_eq!(tick(-0.00001), "0");
        assert_eq!(tick(0.05), "0.05");
        assert_eq!(tick(12.0), "12");
        assert_eq!(tick(-0.15000001), "-0.15");
    }

    #[test]
    fn the_band_is_mean_and_std_over_the_seeds_of_one_condition() {
        // Step 200 of each run: 100-step windows with 10 and 5 collisions; condition 1 apart.
        let runs = [run(0, 10), run(0, 20), run(1, 2)];
        let b = Band::of(&runs, 0, "collisions");
        assert_eq!(b.mean.len(), 200);
        assert!((b.mean[199] - 7.5).abs() < 1e-9);
        // Sample std of {10, 5}: sqrt(12.5).
        assert!((b.std[199] - 12.5f64.sqrt()).abs() < 1e-9);
        let size = Band::of(&runs, 1, "map_size");
        assert_eq!((size.mean[9], size.std[9]), (10.0, 0.0));
    }
}
