//! `somnav-experiments run|report FILE --out DIR`: the paper's experiments from a definition
//! file, as metrics and a summary (`run`) or as figures and a report (`report`).

use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use somnav_experiments::report::write_report;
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
    /// Run every condition of a definition file over its seeds: metrics.csv and summary.md.
    Run(Args),
    /// Run them and draw the file's [report]: PNG figures, report.md and summary.md.
    Report(Args),
}

#[derive(clap::Args)]
struct Args {
    /// The experiment definition (e.g. config/experiments/paper.toml).
    file: PathBuf,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Worker threads, 1 to 1024 (default: the number of cores).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=1024))]
    jobs: Option<u64>,
    /// Override the file's number of seeds (1 to 10 000, as the file's `seeds`).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=somnav_experiments::config::MAX_SEEDS))]
    seeds: Option<u64>,
    /// Override the file's steps per run (1 to 10 000 000, as the file's `steps`).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=somnav_experiments::config::MAX_STEPS))]
    steps: Option<u64>,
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
    let (report, args) = match Cli::parse().command {
        Command::Run(a) => (false, a),
        Command::Report(a) => (true, a),
    };
    let Args {
        file,
        out,
        jobs,
        seeds,
        steps,
    } = args;
    let mut exp = Experiment::load(&file)?;
    if report && exp.report.is_none() {
        anyhow::bail!(
            "{}: no [report] table says what to draw; see config/experiments/paper.toml",
            file.display()
        );
    }
    if let Some(n) = seeds {
        let first = exp.seeds[0];
        let end = first.checked_add(n).with_context(|| {
            format!("--seeds {n}: first_seed {first} + {n} does not fit in 64 bits; give fewer")
        })?;
        exp.seeds = (first..end).collect();
    }
    if let Some(n) = steps {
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
    let jobs = jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |j| j as usize,
    );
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
    eprintln!(
        "{} steps in {:.1} s ({:.0} steps/s)",
        total,
        secs,
        total as f64 / secs
    );
    if report {
        for f in write_report(&out, &exp, &prepared, &runs)? {
            eprintln!("wrote {}", f.display());
        }
    } else {
        write_outputs(&out, &exp, &prepared, &runs)?;
        eprintln!(
            "wrote {}/metrics.csv and {}/summary.md",
            out.display(),
            out.display()
        );
    }
    Ok(())
}
