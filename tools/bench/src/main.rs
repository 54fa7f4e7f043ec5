//! `somnav-bench`: benchmarks that print figures and assert nothing. Build with `--release`
//! (and the whole workspace, for `ipc`): a debug build measures the compiler, not the code.

mod ipc;
mod learn;

use clap::{Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser)]
#[command(version, about = "somnav benchmarks (run with --release)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// In-process learning steps per second: body + sensory map + motor map, one thread.
    Learn {
        /// The world to learn in.
        #[arg(long, default_value = "config/worlds/world1.toml")]
        world: PathBuf,
        /// The maps to time, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "neural_gas,kohonen,gng", value_parser = learn::parse_kind)]
        maps: Vec<somnav_sensory_map::MapKind>,
        /// Neurons of the Neural Gas, and the bound of the Growing Neural Gas.
        #[arg(long, default_value_t = 100)]
        neurons: usize,
        /// Runs of 5000 steps (one seed each) to time.
        #[arg(long, default_value_t = 20)]
        runs: u64,
    },
    /// The process graph against the floor, for each wait strategy: an iceoryx2 ping-pong
    /// between two processes, then the lockstep graph bare and with the logger; step times,
    /// steps/s and CPU side by side.
    Ipc {
        /// Round trips of the ping-pong, and steps of the lockstep graph (0: neither).
        #[arg(long, default_value_t = 20_000)]
        n: u64,
        /// The graph config.
        #[arg(long, default_value = "config/sim.toml")]
        config: PathBuf,
        /// The wait strategies to compare: block, spin, adaptive[:µs], each with an optional
        /// +hint (the CPU's spin-loop hint between polls instead of sched_yield) and /split
        /// (`[ipc] affinity = "split"`: the control loop on a core of its own).
        #[arg(long, value_delimiter = ',', value_parser = ipc::parse_variant,
              default_value = "block,spin,spin+hint,adaptive:50,adaptive:200,adaptive:1000,block/split,adaptive:200/split")]
        waits: Vec<ipc::Variant>,
        /// Steps of each realtime run (at 20 and at 200 Hz; 0: none).
        #[arg(long, default_value_t = 400)]
        rt_steps: u64,
        /// Hold the launcher's progress watch in the lockstep runs, as `somnav run` does.
        #[arg(long)]
        progress: bool,
        /// Also run the lockstep graph bare and with `somnav top` open on it (in tmux),
        /// alternated, side by side: what the monitor costs the graph.
        #[arg(long)]
        top: bool,
        /// Draw the lockstep step-time distributions into this PNG.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
    /// (internal) The answering side of the ping-pong.
    #[command(hide = true)]
    Pong {
        /// The graph name of the ping-pong.
        #[arg(long)]
        graph: String,
        /// How it waits for a ping.
        #[arg(long, value_parser = ipc::parse_wait, default_value = "block")]
        wait: somnav_node::wait::Wait,
    },
}

fn main() -> anyhow::Result<()> {
    if cfg!(debug_assertions) {
        eprintln!("warning: a debug build; run `cargo run --release -p somnav-bench -- ...`");
    }
    match Cli::parse().command {
        Command::Learn {
            world,
            maps,
            neurons,
            runs,
        } => learn::run(&world, &maps, neurons, runs),
        Command::Ipc {
            n,
            config,
            rt_steps,
            waits,
            progress,
            top,
            plot,
        } => ipc::run(n, rt_steps, &config, &waits, progress, top, plot.as_deref()),
        Command::Pong { graph, wait } => ipc::pong(&graph, wait),
    }
}
