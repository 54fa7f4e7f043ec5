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
    /// The process graph against the floor: an iceoryx2 ping-pong between two processes, then
    /// the lockstep graph; step time, per hop, and their ratio.
    Ipc {
        /// Round trips of the ping-pong, and steps of the graph.
        #[arg(long, default_value_t = 20_000)]
        n: u64,
        /// The graph config.
        #[arg(long, default_value = "config/sim.toml")]
        config: PathBuf,
    },
    /// (internal) The answering side of the ping-pong.
    #[command(hide = true)]
    Pong {
        /// The graph name of the ping-pong.
        #[arg(long)]
        graph: String,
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
        Command::Ipc { n, config } => ipc::run(n, &config),
        Command::Pong { graph } => ipc::pong(&graph),
    }
}
