//! The paper's experiments in one process, with no IPC: the same body, sensory-map and
//! motor-map libraries the process graph runs, stepped in the graph's order, each seeded on its
//! own random stream, so a seed gives the same numbers here and across processes.

pub mod agent;
pub mod changes;
pub mod config;
pub mod report;
pub mod run;
pub mod summary;

pub use agent::Agent;
pub use config::{ConfigError, Experiment, RunConfig};
pub use run::{Prepared, RunResult, run_all};
pub use somnav_metrics::StepRecord;

use anyhow::Context;
use somnav_metrics::{Curves, Label, MetricsCsv, atomic_write, write_fleet_csv};
use std::io::Write;
use std::path::Path;

/// Writes `metrics.csv` and `summary.md` into `dir` (created if missing).
///
/// Each file is written to a temporary name and renamed, so an interrupted run never leaves a
/// half-written file under the final name.
pub fn write_outputs(
    dir: &Path,
    exp: &Experiment,
    prepared: &[Prepared],
    runs: &[RunResult],
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create the output folder {}", dir.display()))?;
    let csv = dir.join("metrics.csv");
    atomic_write(&csv, |out| {
        // A `robot` column only where a condition has a fleet: a file without one keeps its
        // bytes.
        let fleet = prepared.iter().any(|p| !p.fleet.is_empty());
        let mut table = MetricsCsv::new(out, fleet)?;
        for (i, r) in runs.iter().enumerate() {
            let c = &prepared[r.condition].condition;
            match r.robot {
                None => {
                    let of = Label {
                        condition: &c.name,
                        seed: r.seed,
                        robot: None,
                    };
                    r.curves.write_csv(&mut table, &of)?;
                }
                // After a fleet's last robot of a seed, the rows of all its robots, step by
                // step (as the launcher writes a graph's).
                Some(k) if k + 1 == c.run.fleet.len() => {
                    let robots: Vec<(&str, &Curves)> = runs[i + 1 - c.run.fleet.len()..=i]
                        .iter()
                        .zip(&c.run.fleet)
                        .map(|(r, f)| (f.name.as_str(), &r.curves))
                        .collect();
                    write_fleet_csv(
                        &mut table,
                        &robots,
                        (&c.name, r.seed),
                        somnav_node::fleet::POOLED,
                    )?;
                }
                Some(_) => {}
            }
        }
        table.flush()
    })?;
    let sums = summary::summarise(exp, prepared, runs);
    let md = summary::markdown(exp, &sums);
    atomic_write(&dir.join("summary.md"), |out| out.write_all(md.as_bytes()))?;
    Ok(())
}
