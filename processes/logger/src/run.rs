//! The `logger` process: subscribes to every topic of the graph and streams it to Rerun: a
//! `.rrd` file, a viewer over gRPC (one it spawns, or one already running), or both. It only
//! reads, polling: a slow logger loses messages (and counts them), never slows the control loop.

use crate::{Logger, blueprint, footer, viewer};
use clap::Parser;
use serde::Deserialize;
use somnav_interfaces::config::resolve;
use somnav_node::Role;
use somnav_node::args::{self, ProcessArgs, ProcessError};
use somnav_node::config::{LoggerSpec, load};
use somnav_node::payload::{ActionMsg, Event, LoggerStats, MapSnapshot, SensorFrame};
use somnav_world::World;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The logger's command line: the common one plus its sinks.
#[derive(Debug, Clone, Parser)]
pub struct LoggerArgs {
    /// What every process is started with.
    #[command(flatten)]
    pub base: ProcessArgs,
    /// Write the recording to this `.rrd` file.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Stream to a running viewer at this gRPC URL (e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, conflicts_with = "spawn")]
    pub connect: Option<String>,
    /// Start a Rerun viewer (`rerun` on PATH) as the config's `[logger]` says, and stream to it.
    #[arg(long)]
    pub spawn: bool,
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
    #[serde(default)]
    logger: LoggerSpec,
}

/// How often the logger looks for new messages.
const POLL: Duration = Duration::from_millis(10);

fn runtime(e: impl std::fmt::Display) -> ProcessError {
    ProcessError::Runtime(e.to_string())
}

/// The recording stream to the sinks asked for, laid out by [`blueprint`].
fn open_stream(
    args: &LoggerArgs,
    spec: &LoggerSpec,
) -> Result<rerun::RecordingStream, ProcessError> {
    let url = match (&args.connect, args.spawn) {
        (Some(url), _) => Some(url.clone()),
        (None, true) => Some(viewer::spawn(spec, args.base.state_dir.as_deref())?),
        (None, false) => None,
    };
    let builder = rerun::RecordingStreamBuilder::new("somnav")
        .recording_id(args.base.graph.clone())
        .with_default_blueprint(blueprint());
    // No footer while streaming: its index would grow with every chunk (see `footer`).
    let file = |path: &PathBuf| {
        rerun::sink::FileSink::with_options(
            path,
            rerun::sink::FileSinkOptions {
                write_footer: false,
            },
        )
        .map_err(runtime)
    };
    let rec = match (&args.record, url) {
        (Some(path), None) => builder.set_sinks((file(path)?,)),
        (None, Some(url)) => builder.connect_grpc_opts(url),
        (Some(path), Some(url)) => {
            let uri = url.parse().map_err(runtime)?;
            builder.set_sinks((file(path)?, rerun::sink::GrpcSink::new(uri)))
        }
        (None, None) => {
            return Err(ProcessError::Runtime(
                "nothing to log to: give --record FILE, --connect URL and/or --spawn".into(),
            ));
        }
    };
    rec.map_err(runtime)
}

/// The whole logger process: command line, ports, sinks, the polling loop, a clean close.
pub fn main() -> ExitCode {
    args::run_with::<LoggerArgs>("logger", Role::Logger, |args, node| {
        let keys: Keys = load(&args.base.config)?;
        let world = World::load(&resolve(&keys.world, &args.base.config))?;
        // Subscribe before opening the sinks: the graph waits for this reader. Polling
        // readers, so the control loop never spends a wake-up on the logger; deep buffers
        // for the two messages of every step, so a logger that falls behind for a while
        // catches up instead of losing steps; the winner comes with the action.
        let frames = node.reader::<SensorFrame>(4096)?;
        let actions = node.reader::<ActionMsg>(4096)?;
        let snapshots = node.reader::<MapSnapshot>(4)?;
        let events_in = node.reader::<Event>(256)?;
        let stats = node.publisher::<LoggerStats>()?;
        let events = node.events()?;
        let rec = open_stream(args, &keys.logger)?;
        let mut log = Logger::new(rec, &world).map_err(runtime)?;
        events.info(
            0,
            &format!("logger started for graph '{}'", args.base.graph),
        );
        let mut last_stats = Instant::now();
        let drain = |log: &mut Logger| -> Result<(), ProcessError> {
            while let Some(f) = frames.try_recv()? {
                log.frame(&f);
            }
            while let Some(a) = actions.try_recv()? {
                log.action(&a);
            }
            while let Some(s) = snapshots.try_recv()? {
                log.snapshot(&s).map_err(runtime)?;
            }
            while let Some(e) = events_in.try_recv()? {
                log.event(&e).map_err(runtime)?;
            }
            if log.due() {
                log.send_batch().map_err(runtime)?;
            }
            Ok(())
        };
        let publish = |log: &Logger| {
            let _ = stats.send(log.stats());
        };
        // Every topic is drained each POLL: at most a few hundred steps wait.
        while !node.stopping() {
            std::thread::sleep(POLL);
            drain(&mut log)?;
            if last_stats.elapsed() >= Duration::from_millis(250) {
                last_stats = Instant::now();
                publish(&log);
            }
        }
        drain(&mut log)?;
        let st = log.stats();
        events.info(
            st.last_step,
            &format!(
                "logger stopped at step {}: frames of {} steps recorded, {} missed; {} decisions \
                 missed",
                st.last_step, st.steps, st.gaps, st.decisions_missed
            ),
        );
        drain(&mut log)?;
        log.flush().map_err(runtime)?;
        publish(&log);
        // Close the stream (the file sink writes the end of the stream and its thread ends),
        // then give the file its footer.
        drop(log);
        if let Some(path) = &args.record {
            footer::add_footer(path).map_err(ProcessError::Runtime)?;
        }
        Ok(())
    })
}
