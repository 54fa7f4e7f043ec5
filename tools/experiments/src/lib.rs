//! The paper's experiments in one process, with no IPC: the same body, sensory-map and
//! motor-map libraries the process graph runs, stepped in the graph's order, each seeded on its
//! own random stream, so a seed gives the same numbers here and across processes.

pub mod agent;
pub mod config;
pub mod metrics;
pub mod recorder;
pub mod report;
pub mod run;
pub mod summary;

pub use agent::{Agent, StepRecord};
pub use config::{ConfigError, Experiment, RunConfig};
pub use recorder::Recorder;
pub use run::{Prepared, RunResult, run_all};

use anyhow::Context;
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
        writeln!(out, "{}", metrics::CSV_HEADER)?;
        for r in runs {
            let name = &prepared[r.condition].condition.name;
            r.curves.write_csv(out, name, r.seed)?;
        }
        Ok(())
    })?;
    let sums = summary::summarise(exp, prepared, runs);
    let md = summary::markdown(exp, &sums);
    atomic_write(&dir.join("summary.md"), |out| out.write_all(md.as_bytes()))?;
    Ok(())
}

/// Writes `path` through a temporary file that is synced and renamed into place, so a reader
/// never sees half a file.
pub(crate) fn atomic_write(
    path: &Path,
    body: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> anyhow::Result<()> {
    let tmp = path.with_extension("tmp");
    let file =
        std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
    let mut out = std::io::BufWriter::new(file);
    body(&mut out).with_context(|| format!("cannot write {}", tmp.display()))?;
    let file = out
        .into_inner()
        .map_err(|e| e.into_error())
        .with_context(|| format!("cannot flush {}", tmp.display()))?;
    file.sync_all()
        .with_context(|| format!("cannot sync {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))?;
    Ok(())
}
