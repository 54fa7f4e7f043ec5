//! `somnav-experiments report`: the paper's figures as PNG files and a Markdown summary, from
//! an experiment file's `[report]` table: the robot's traces (Fig. 2), the maps' reference
//! vectors (Fig. 3), learning curves with bands over seeds (Fig. 4, 5), and the tables that
//! compare the map kinds on the same seeds, with a growing map's size over time.

pub mod canvas;
pub mod curves;
pub mod traces;

use crate::config::{Experiment, ReportSpec};
use crate::run::{Prepared, RunResult};
use crate::summary::{self, ConditionSummary, first_cell, pm};
use anyhow::Context;
use somnav_sensory_map::MapKind;
use somnav_sim::World;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use traces::{Followed, TRACE_STEPS, kind_name};

/// File of the traces figure.
pub const TRACES_PNG: &str = "fig2-traces.png";
/// File of the maps figure.
pub const MAPS_PNG: &str = "fig3-maps.png";

/// Writes every figure, `report.md` and `summary.md` into `dir` (created if missing); returns
/// the files written.
pub fn write_report(
    dir: &Path,
    exp: &Experiment,
    prepared: &[Prepared],
    runs: &[RunResult],
) -> anyhow::Result<Vec<PathBuf>> {
    let spec = exp.report.as_ref().with_context(|| {
        format!(
            "{} has no [report] table saying what to draw; see config/experiments/paper.toml",
            exp.path.display()
        )
    })?;
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create the output folder {}", dir.display()))?;
    let unknown = spec
        .unknown_worlds
        .iter()
        .map(|p| World::load(p))
        .collect::<Result<Vec<_>, _>>()?;
    let robots = spec
        .maps
        .iter()
        .map(|name| {
            let p = prepared
                .iter()
                .find(|p| &p.condition.name == name)
                .with_context(|| format!("no condition {name}"))?;
            Ok(traces::follow(p, spec.seed, exp.steps, &unknown)?)
        })
        .collect::<anyhow::Result<Vec<Followed>>>()?;

    let mut written = Vec::new();
    let cols = robots.iter().map(|r| r.traces.len()).max().unwrap_or(1);
    let path = dir.join(TRACES_PNG);
    canvas::png(&path, traces::traces_size(robots.len(), cols), |root| {
        traces::draw_traces(
            root,
            "Fig. 2: traces before and after learning, and in unknown worlds",
            &robots,
        )
    })?;
    written.push(path);
    let path = dir.join(MAPS_PNG);
    canvas::png(&path, traces::maps_size(robots.len()), |root| {
        traces::draw_maps(
            root,
            &format!(
                "Fig. 3: reference vectors on left × front sensor after {} steps",
                exp.steps
            ),
            &robots,
        )
    })?;
    written.push(path);
    for fig in &spec.figure {
        let path = dir.join(&fig.file);
        canvas::png(
            &path,
            curves::size(fig.metrics.len(), fig.panels.len()),
            |root| curves::draw(root, fig, prepared, runs),
        )?;
        written.push(path);
    }

    let sums = summary::summarise(exp, prepared, runs);
    let md = markdown(exp, spec, &robots, prepared, runs, &sums);
    let path = dir.join("report.md");
    somnav_metrics::atomic_write(&path, |out| out.write_all(md.as_bytes()))?;
    written.push(path);
    let path = dir.join("summary.md");
    let md = summary::markdown(exp, &sums);
    somnav_metrics::atomic_write(&path, |out| out.write_all(md.as_bytes()))?;
    written.push(path);
    Ok(written)
}

/// The map kind of a condition.
fn kind_of(prepared: &[Prepared], c: usize) -> MapKind {
    prepared[c].condition.run.sensory_map.kind
}

/// Mean, min and max over seeds of the map size after step `t` (1-based) of condition `c`.
fn size_at(runs: &[RunResult], c: usize, t: usize) -> Option<(f64, f64, f64)> {
    let v: Vec<f64> = runs
        .iter()
        .filter(|r| r.condition == c)
        .filter_map(|r| r.curves.map_size.get(t - 1).copied())
        .collect();
    if v.is_empty() {
        return None;
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    Some((mean, lo, hi))
}

/// A Markdown table with a `condition` column, then `head`, one row per (condition, cells).
fn table(s: &mut String, head: &[String], rows: impl Iterator<Item = (String, Vec<String>)>) {
    let _ = writeln!(
        s,
        "| condition | {} |\n|---|{}",
        head.join(" | "),
        "---|".repeat(head.len())
    );
    for (name, cells) in rows {
        let _ = writeln!(s, "| {name} | {} |", cells.join(" | "));
    }
}

/// "mean (min-max)" of a size over seeds, or the one value when every seed agrees.
fn size_cell(mean: f64, lo: f64, hi: f64) -> String {
    if lo == hi {
        format!("{mean:.0}")
    } else {
        format!("{mean:.1} ({lo:.0}-{hi:.0})")
    }
}

/// `report.md`: each figure with its caption, the comparison of the map kinds and the growth
/// of the growing maps.
fn markdown(
    exp: &Experiment,
    spec: &ReportSpec,
    robots: &[Followed],
    prepared: &[Prepared],
    runs: &[RunResult],
    sums: &[ConditionSummary],
) -> String {
    let index = |name: &str| prepared.iter().position(|p| p.condition.name == name);
    let mut s = String::new();
    let (first, last) = (
        exp.seeds.first().copied().unwrap_or(0),
        exp.seeds.last().copied().unwrap_or(0),
    );
    let _ = writeln!(
        s,
        "# Report of {}\n\n{} steps per run, seeds {first}..={last}. Written by \
         `somnav-experiments report {} --out DIR`; the numbers of every condition are in \
         `summary.md`.\n",
        exp.path.display(),
        exp.steps,
        exp.path.display()
    );

    let _ = writeln!(s, "## Map kinds on the same seeds\n");
    let _ = writeln!(
        s,
        "Mean ± std over seeds {first}..={last}; the last 1000 of {} steps, and the whole run.\n",
        exp.steps
    );
    let _ = writeln!(
        s,
        "| condition | sensory map | neurons at the end | collisions/100 (last 1000) | reward (last 1000) | clustering error (last 1000) | collisions/100 (whole run) | first step reward ≥ {} |\n|---|---|---|---|---|---|---|---|",
        exp.good_reward
    );
    for name in &spec.maps {
        let (Some(c), Some(sum)) = (index(name), sums.iter().find(|x| &x.name == name)) else {
            continue;
        };
        let size = size_at(runs, c, exp.steps as usize)
            .map_or("-".into(), |(m, lo, hi)| size_cell(m, lo, hi));
        let _ = writeln!(
            s,
            "| {name} | {} | {size} | {} | {} | {} | {} | {} |",
            kind_name(kind_of(prepared, c)),
            pm(sum.stat(|f| f.last_collisions_100), 2),
            pm(sum.stat(|f| f.last_reward), 4),
            pm(sum.stat(|f| f.last_error), 4),
            pm(sum.stat(|f| f.all_collisions_100), 2),
            first_cell(&sum.rewarded_steps),
        );
    }

    // Growing maps that start from nothing (a pretrained map is full-grown already).
    let growing: Vec<usize> = (0..prepared.len())
        .filter(|&c| kind_of(prepared, c) == MapKind::Gng)
        .filter(|&c| prepared[c].condition.run.pretrain.is_none())
        .collect();
    if !growing.is_empty() {
        let steps = exp.steps as usize;
        let marks: Vec<usize> = [100, 500, 1000, 2000, 3000, 4000, steps]
            .into_iter()
            .filter(|&t| t <= steps)
            .collect();
        let _ = writeln!(
            s,
            "\n## Growing Neural Gas: size over time\n\nNeurons after the step, mean over seeds \
             (min-max); it starts with 2 and grows by one every λ steps while under its bound.\n"
        );
        let head: Vec<String> = marks.iter().map(|t| format!("step {t}")).collect();
        let rows = growing.iter().map(|&c| {
            let cells = marks.iter().map(|&t| {
                size_at(runs, c, t).map_or("-".into(), |(m, lo, hi)| size_cell(m, lo, hi))
            });
            (prepared[c].condition.name.clone(), cells.collect())
        });
        table(&mut s, &head, rows);
    }

    let names: Vec<String> = robots.first().map_or(Vec::new(), |r| {
        r.traces.iter().map(|t| t.title.clone()).collect()
    });
    let _ = writeln!(
        s,
        "\n## Fig. 2: traces\n\n![Fig. 2]({TRACES_PNG})\n\nSeed {}, {TRACE_STEPS} steps each, one row \
         per map kind: {}. In the unknown worlds the maps learnt in the first are frozen and the \
         robot chooses greedily with the escape rule (the deployment policy). Green: start; red: \
         a collision.\n",
        spec.seed,
        names.join("; ")
    );
    let rows = robots.iter().map(|r| {
        let cells = r
            .traces
            .iter()
            .map(|t| format!("{} collisions", t.hits.len()));
        (r.condition.clone(), cells.collect())
    });
    table(&mut s, &names, rows);
    let _ = writeln!(
        s,
        "\n## Fig. 3: the sensory maps\n\n![Fig. 3]({MAPS_PNG})\n\nSeed {}: the reference vectors \
         (red) after {} steps, projected on the left × front sensor plane (0 = an obstacle at \
         contact, at the upper left as in the paper), over the inputs of the last {TRACE_STEPS} \
         steps (grey), with the map's topology: the Kohonen grid, none for Neural Gas, the graph \
         a Growing Neural Gas learnt.\n",
        spec.seed, exp.steps
    );
    for fig in &spec.figure {
        let _ = writeln!(
            s,
            "## {}\n\n![{}]({})\n\nMean over seeds {first}..={last} of the 100-step sliding \
             metric, with a band of ±1 standard deviation over seeds.\n",
            fig.title, fig.title, fig.file
        );
    }
    s
}
