//! `somnav`: start the process graph from a config, watch it, stop it cleanly.

use clap::Parser;
use somnav::cli::{Cli, Command};
use somnav::commands::{self, GraphFormat};
use somnav::{client, live_client, monitor, start};
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = Cli::parse();
    if !matches!(
        cli.command,
        Command::Run { .. }
            | Command::Replay { .. }
            | Command::Echo { .. }
            | Command::Hz { .. }
            | Command::Top { .. }
    ) {
        print_until_closed();
    }
    match cli.command {
        Command::Run { config, opts } => start::run_graph(config, opts),
        Command::Replay {
            dir,
            pace,
            follow,
            learners,
            what_if,
            opts,
        } => start::replay(&dir, (pace, follow), learners.as_deref(), &what_if, opts),
        Command::Status { graph } => match client::status(graph) {
            Ok(true) => ExitCode::SUCCESS,
            Ok(false) => ExitCode::from(1),
            Err(e) => failed(e),
        },
        Command::Swap { what, graph } => {
            client::swap(&what, graph).map_or_else(failed, |()| ExitCode::SUCCESS)
        }
        Command::Set {
            key,
            value,
            at,
            graph,
        } => live_client::set(&key, &value, at, graph).map_or_else(failed, |()| ExitCode::SUCCESS),
        Command::Get { key, graph } => {
            live_client::get(key.as_deref(), graph).map_or_else(failed, |()| ExitCode::SUCCESS)
        }
        Command::Top { graph, once, json } => {
            monitor::top(graph, once, json).map_or_else(failed, |()| ExitCode::SUCCESS)
        }
        Command::Echo {
            topic,
            graph,
            json,
            every,
        } => monitor::tap(graph, &topic, monitor::echo::Tap::Echo { json, every })
            .map_or_else(failed, |()| ExitCode::SUCCESS),
        Command::Hz {
            topic,
            graph,
            seconds,
        } => monitor::tap(graph, &topic, monitor::echo::Tap::Hz { seconds })
            .map_or_else(failed, |()| ExitCode::SUCCESS),
        Command::Check { config } => commands::check(&config),
        Command::Graph {
            config,
            dot,
            json,
            opts,
        } => {
            let format = match (dot, json) {
                (true, _) => GraphFormat::Dot,
                (_, true) => GraphFormat::Json,
                _ => GraphFormat::Text,
            };
            commands::graph(&config, format, opts)
        }
        Command::Layout { json: _ } => commands::layout(),
        Command::Raw { command } => commands::raw(command),
        Command::Keys { command } => commands::keys(command),
        Command::Version { config } => match somnav::remote::version_line(config.as_deref()) {
            Ok(line) => {
                println!("{line}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(2)
            }
        },
    }
}

/// A command that prints and ends (`check`, `graph`, `status` ...) ends as a Unix tool does
/// when the reader of its output goes (`| head -1`): quietly, by SIGPIPE (exit 141), instead
/// of a panic at the next line. The launcher keeps running whatever becomes of its
/// terminal, and `echo`, `hz` and `top` see the closed output and end by themselves.
fn print_until_closed() {
    // SAFETY: signal() with SIG_DFL installs no handler; this runs before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

/// A client's failure: said, exit 1.
fn failed(e: anyhow::Error) -> ExitCode {
    eprintln!("error: {e:#}");
    ExitCode::from(1)
}
