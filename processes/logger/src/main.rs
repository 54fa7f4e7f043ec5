//! `somnav-logger`: subscribes to every topic of the graph and streams it to Rerun: a `.rrd`
//! file, a viewer over gRPC, or both. It only reads: a slow logger loses messages (and counts
//! them), never slows the control loop.

use clap::Parser;
use serde::Deserialize;
use somnav_interfaces::config::{load, resolve};
use somnav_interfaces::payload::{ActionMsg, GraphStatus, MapSnapshot, SensorFrame};
use somnav_interfaces::process::{self, ProcessArgs, ProcessError};
use somnav_logger::Logger;
use somnav_sim::World;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// The logger's command line: the common one plus its sinks.
#[derive(Debug, Clone, Parser)]
struct LoggerArgs {
    #[command(flatten)]
    base: ProcessArgs,
    /// Write the recording to this `.rrd` file.
    #[arg(long)]
    record: Option<PathBuf>,
    /// Stream to a running viewer at this gRPC URL (e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long)]
    connect: Option<String>,
}

impl AsRef<ProcessArgs> for LoggerArgs {
    fn as_ref(&self) -> &ProcessArgs {
        &self.base
    }
}

/// The keys of the graph config this process reads.
#[derive(Deserialize)]
struct Keys {
    world: PathBuf,
}

fn runtime(e: impl std::fmt::Display) -> ProcessError {
    ProcessError::Runtime(e.to_string())
}

fn open_stream(args: &LoggerArgs) -> Result<rerun::RecordingStream, ProcessError> {
    let builder =
        rerun::RecordingStreamBuilder::new("somnav").recording_id(args.base.graph.clone());
    let rec = match (&args.record, &args.connect) {
        (Some(path), None) => builder.save(path),
        (None, Some(url)) => builder.connect_grpc_opts(url.clone()),
        (Some(path), Some(url)) => {
            let uri = url.parse().map_err(runtime)?;
            let file = rerun::sink::FileSink::new(path).map_err(runtime)?;
            builder.set_sinks((file, rerun::sink::GrpcSink::new(uri)))
        }
        (None, None) => {
            return Err(ProcessError::Runtime(
                "nothing to log to: give --record FILE and/or --connect URL".into(),
            ));
        }
    };
    rec.map_err(runtime)
}

fn main() -> ExitCode {
    process::run_with::<LoggerArgs>("logger", |args, node| {
        let keys: Keys = load(&args.base.config)?;
        let world = World::load(&resolve(&keys.world, &args.base.config))?;
        // Subscribe before opening the sinks: the graph waits for this reader.
        // Deep buffers for the two messages of every step, so a logger that falls behind for
        // a while catches up instead of losing steps; the winner comes with the action.
        let frames = node.subscriber::<SensorFrame>(4096)?;
        let actions = node.subscriber::<ActionMsg>(4096)?;
        let snapshots = node.subscriber::<MapSnapshot>(4)?;
        let status = node.subscriber::<GraphStatus>(4)?;
        let rec = open_stream(args)?;
        let mut log = Logger::new(rec, &world).map_err(runtime)?;
        log.event(
            "INFO",
            &format!("logger started for graph '{}'", args.base.graph),
        )
        .map_err(runtime)?;
        let mut restarts = 0u32;
        let mut drain = |log: &mut Logger| -> Result<(), ProcessError> {
            while let Some(f) = frames.try_recv()? {
                log.frame(&f).map_err(runtime)?;
            }
            while let Some(a) = actions.try_recv()? {
                log.action(&a).map_err(runtime)?;
            }
            while let Some(s) = snapshots.try_recv()? {
                log.snapshot(&s).map_err(runtime)?;
            }
            while let Some(st) = status.try_recv()? {
                let now: u32 = st.procs.iter().map(|p| p.restarts).sum();
                if now > restarts {
                    restarts = now;
                    log.event(
                        "WARN",
                        &format!(
                            "a process was restarted ({now} restarts by step {})",
                            st.step
                        ),
                    )
                    .map_err(runtime)?;
                }
            }
            Ok(())
        };
        // One wake-up per step (the action); every topic is drained on each.
        while !node.stopping() {
            actions.wait_timeout(Duration::from_millis(50))?;
            drain(&mut log)?;
        }
        drain(&mut log)?;
        log.event(
            "INFO",
            &format!(
                "logger stopped after {} steps; {} frames missed",
                log.steps(),
                log.gaps()
            ),
        )
        .map_err(runtime)?;
        log.flush();
        Ok(())
    })
}
