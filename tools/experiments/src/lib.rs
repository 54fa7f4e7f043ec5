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
use somnav_metrics::{MetricsCsv, atomic_write};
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
        let mut table = MetricsCsv::new(out)?;
        for r in runs {
            let name = &prepared[r.condition].condition.name;
            r.curves.write_csv(&mut table, name, r.seed)?;
        }
        table.flush()
    })?;
    let sums = summary::summarise(exp, prepared, runs);
    let md = summary::markdown(exp, &sums);
    atomic_write(&dir.join("summary.md"), |out| out.write_all(md.as_bytes()))?;
    Ok(())
}
