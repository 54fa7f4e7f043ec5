//! The figure of the benchmark: each strategy's distribution of lockstep step times as a
//! cumulative curve over a log time axis, so the median and the tail read off one picture.

use plotters::prelude::*;
use somnav_experiments::report::canvas::{self, SANS, plot_err};
use std::path::Path;

/// Draws the step-time distribution of each `(label, sorted step times in µs)` into `path`.
pub fn step_times(path: &Path, title: &str, runs: &[(String, Vec<f64>)]) -> anyhow::Result<()> {
    let lo = runs
        .iter()
        .filter_map(|(_, v)| v.first())
        .fold(f64::INFINITY, |a, &b| a.min(b))
        .max(0.5);
    let hi = runs
        .iter()
        .filter_map(|(_, v)| v.get((v.len() as f64 * 0.9995) as usize))
        .fold(1.0f64, |a, &b| a.max(b));
    canvas::png(path, (900, 520), |root| {
        let mut chart = ChartBuilder::on(root)
            .caption(title, (SANS, 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d((lo * 0.8..hi * 1.25).log_scale(), 0.0..1.0)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("step time, µs (log scale)")
            .y_desc("share of steps at most this long")
            .label_style((SANS, 14))
            .draw()
            .map_err(plot_err)?;
        for (i, (label, v)) in runs.iter().enumerate() {
            let color = canvas::color(i);
            // One point per 0.1 % of the steps: the curve, not a million points.
            let every = (v.len() / 1000).max(1);
            let points = v
                .iter()
                .enumerate()
                .step_by(every)
                .map(|(k, &t)| (t, (k + 1) as f64 / v.len() as f64));
            chart
                .draw_series(LineSeries::new(points, color.stroke_width(2)))
                .map_err(plot_err)?
                .label(label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font((SANS, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(plot_err)?;
        Ok(())
    })
}
