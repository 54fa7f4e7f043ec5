//! `somnav-experiments run FILE --out DIR`: the paper's experiments from a definition file.

use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use somnav_experiments::{Experiment, Prepared, run_all, write_outputs};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

#[derive(Parser)]
#[command(
    version,
    about = "Run somnav's learning experiments in one process (no IPC)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run every condition of a definition file over its seeds.
    Run {
        /// The experiment definition (e.g. config/experiments/paper.toml).
        file: PathBuf,
        /// Output folder for metrics.csv and summary.md.
        #[arg(long)]
        out: PathBuf,
        /// Worker threads (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Override the file's number of seeds.
        #[arg(long)]
        seeds: Option<u64>,
        /// Override the file's steps per run.
        #[arg(long)]
        steps: Option<u64>,
    },
}

fn main() -> ExitCode {
    match real_main() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn real_main() -> anyhow::Result<()> {
    let Command::Run {
        file,
        out,
        jobs,
        seeds,
        steps,
    } = Cli::parse().command;
    let mut exp = Experiment::load(&file)?;
    if let Some(n) = seeds {
        anyhow::ensure!(n >= 1, "--seeds must be >= 1");
        let first = exp.seeds[0];
        exp.seeds = (first..first + n).collect();
    }
    if let Some(n) = steps {
        anyhow::ensure!(n >= 1, "--steps must be >= 1");
        exp.steps = n;
    }
    let prepared = exp
        .conditions
        .iter()
        .map(Prepared::new)
        .collect::<Result<Vec<_>, _>>()?;
    let total: u64 = prepared
        .iter()
        .map(|p| p.steps_per_seed(exp.steps) * exp.seeds.len() as u64)
        .sum();
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    eprintln!(
        "{}: {} conditions x {} seeds, {} steps in all, {} threads",
        file.display(),
        prepared.len(),
        exp.seeds.len(),
        total,
        jobs
    );
    let bar = ProgressBar::new(total).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} steps  {per_sec}  eta {eta}")
            .context("progress bar template")?,
    );
    let started = Instant::now();
    let runs = run_all(&exp, &prepared, jobs, &|n| bar.inc(n));
    bar.finish_and_clear();
    let secs = started.elapsed().as_secs_f64();
    write_outputs(&out, &exp, &prepared, &runs)?;
    eprintln!(
        "{} steps in {:.1} s ({:.0} steps/s); wrote {}/metrics.csv and {}/summary.md",
        total,
        secs,
        total as f64 / secs,
        out.display(),
        out.display()
    );
    Ok(())
}
