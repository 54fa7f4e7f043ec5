//! A process of the graph is a [`Task`]: one input type, one output type, a step
//! `process(input, now)` that turns each input into at most one output (copper-style). The
//! time is an argument, never read inside a task, so every timer (watchdog, re-send, pacing)
//! is unit-tested with a fake clock. [`main`] is a whole process: it takes its node of the
//! plan, reads the task's keys from the node's parameters, resumes its checkpoint, and
//! [`serve`]s it.

use crate::args::{self, ProcessArgs, ProcessError};
use crate::checkpoint::Checkpointer;
use crate::config::{CheckpointSpec, Mode};
use crate::declare::Declaration;
use crate::payload::{Payload, stamp_now};
use crate::port::{Events, IpcError, Node, Outbox};
use crate::wait::{IpcSpec, Wait};
use serde::Deserialize;
use serde::Serialize;
use serde::de::DeserializeOwned;
use somnav_interfaces::FileError;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// How long a task waits for an input before its `idle` runs (and the stop flag is checked),
/// unless it asks for another interval.
pub const IDLE: Duration = Duration::from_millis(50);

/// A loop's inbox: deep enough for a burst, and for the history of every writer (a
/// restarted process takes it at once).
const INBOX: usize = 16;

/// One process of the graph.
pub trait Task: Sized {
    /// What it reads.
    type In: Payload;
    /// What it writes.
    type Out: Payload;
    /// The keys of the graph config it reads (the others belong to other processes).
    type Keys: DeserializeOwned;
    /// The learned state it checkpoints (`()` for a task without any).
    type State: Serialize + DeserializeOwned;
    /// What its crate declares of it: its role, the topics it reads and writes, its place.
    const DECLARATION: &'static Declaration;
    /// Its process name (`somnav-<NAME>`, the event log's source).
    const NAME: &'static str;
    /// The name of its checkpoint file, for a task with learned state.
    const CHECKPOINT: Option<&'static str> = None;

    /// Builds the task from its keys (validated here: a bad value is a config error), the
    /// process's context, and the checkpoint it resumes from (its step and state).
    fn new(
        keys: Self::Keys,
        ctx: &Context,
        resumed: Option<(u64, Self::State)>,
    ) -> Result<Self, ProcessError>;

    /// Called once, when the downstream is connected: an initial output (the first frame).
    fn start(&mut self, _now: Instant) -> Option<Self::Out> {
        None
    }

    /// One step.
    fn process(&mut self, input: &Self::In, now: Instant) -> Option<Self::Out>;

    /// Another output ready after the last call, if any: a fleet's learner that held robot
    /// k's frame until those before it came gives them on one by one. The loop sends each
    /// before it waits again.
    fn more(&mut self, _now: Instant) -> Option<Self::Out> {
        None
    }

    /// Called when no input came within [`Task::idle_every`] (a watchdog's chance to act).
    fn idle(&mut self, _now: Instant) -> Option<Self::Out> {
        None
    }

    /// Why the task cannot go on, if it cannot (checked after every call): the process
    /// stops and exits with [`crate::args::EXIT_GAVE_UP`], which the launcher does not restart.
    fn gave_up(&self) -> Option<String> {
        None
    }

    /// Whether the task has done all it had to (a replay fed its last frame): the process
    /// then stops as on a signal and exits 0, which ends the run.
    fn done(&self) -> bool {
        false
    }

    /// Called once after the loop, on a stop: a last output (a stop command).
    fn finish(&mut self, _now: Instant) -> Option<Self::Out> {
        None
    }

    /// How long to wait for an input before [`Task::idle`].
    fn idle_every(&self) -> Duration {
        IDLE
    }

    /// The step of the last input and whether it changed the state (learnt, or a live change
    /// applied); a step that is a multiple of `[checkpoint] every` is checkpointed if the
    /// state changed since the last checkpoint, and the last step at a stop.
    fn progress(&self) -> Option<(u64, bool)> {
        None
    }

    /// The learned state, for a checkpoint.
    fn state(&self) -> Option<Self::State> {
        None
    }
}

/// What a task is built with: the process's arguments and its node (for its event log and
/// any extra port).
pub struct Context<'a> {
    /// The process's command line.
    pub args: &'a ProcessArgs,
    /// Its node in the graph.
    pub node: &'a Node,
    /// The checkpoint file it resumed from (for errors about its contents).
    pub checkpoint_file: Option<PathBuf>,
}

impl Context<'_> {
    /// The run's seed: the command line's, else the config's.
    pub fn seed(&self, config_seed: u64) -> u64 {
        self.args.seed.unwrap_or(config_seed)
    }

    /// A config value the task rejected, reported against the config file.
    pub fn invalid(&self, message: String) -> ProcessError {
        ProcessError::invalid(&self.args.config, message)
    }

    /// A checkpoint whose state the task cannot take, reported against its file.
    pub fn bad_checkpoint(&self, message: String) -> ProcessError {
        ProcessError::invalid(
            self.checkpoint_file.as_deref().unwrap_or(&self.args.config),
            message,
        )
    }

    /// The process's writer of the event log.
    pub fn events(&self) -> Result<Events, IpcError> {
        self.node.events()
    }

    /// A publisher of a topic beside the task's output (the map snapshots).
    pub fn publisher<T: Payload>(&self) -> Result<Outbox<T>, IpcError> {
        self.node.publisher::<T>()
    }
}

/// The keys every process reads to wait for its input: the mode and the `[ipc]` table.
#[derive(Deserialize)]
struct WaitKeys {
    #[serde(default)]
    mode: Mode,
    #[serde(default)]
    ipc: IpcSpec,
}

/// The `[checkpoint]` key every task with learned state reads, and a fleet's robot's seat.
#[derive(Deserialize)]
struct CheckpointKey {
    #[serde(default)]
    checkpoint: CheckpointSpec,
    #[serde(default)]
    seat: Option<crate::fleet::Seat>,
}

/// The whole process of task `T`: command line, config keys, checkpoint, [`serve`], exit code.
pub fn main<T: Task>() -> ExitCode {
    args::run(T::NAME, T::DECLARATION, |args, node| {
        let keys: T::Keys = args.params()?;
        let ways: WaitKeys = args.params()?;
        let wait = ways
            .ipc
            .resolve(ways.mode)
            .map_err(|m| ProcessError::invalid(&args.config, m))?;
        let mut checkpoints = match T::CHECKPOINT {
            Some(kind) => {
                let key = args.params::<CheckpointKey>()?;
                // A fleet's robot's process (its motor) keeps its own file beside the others'.
                let kind = match key.seat {
                    Some(s) => format!("{kind}-{}", s.name),
                    None => kind.to_string(),
                };
                Some(Checkpointer::new(
                    args.state_dir.clone(),
                    &kind,
                    key.checkpoint.every,
                    Some(node.events()?),
                ))
            }
            None => None,
        };
        let resumed = match &mut checkpoints {
            Some(c) => c.resume(args.resume)?,
            None => None,
        };
        if checkpoints.is_some() {
            crate::checkpoint::listen_for_asks();
        }
        let ctx = Context {
            args,
            node,
            checkpoint_file: checkpoints.as_ref().map(Checkpointer::file),
        };
        let mut task = T::new(keys, &ctx, resumed)?;
        serve(node, &mut task, args.readers, wait, checkpoints.as_mut())
    })
}

/// Saves the task's state if its last step was learnt and is due (or, `at_stop`, always).
/// A failure during the run is reported once by the checkpointer and learning goes on; the
/// last one's, at the stop, is returned: what was learnt since the last good checkpoint is
/// then lost, and where that checkpoint is ([`Checkpointer::unsaved`]).
fn checkpoint<T: Task>(
    task: &T,
    checkpoints: &mut Option<&mut Checkpointer>,
    at_stop: bool,
) -> Result<(), String> {
    let (Some(c), Some((step, learnt))) = (checkpoints.as_deref_mut(), task.progress()) else {
        return Ok(());
    };
    let saved: Result<bool, FileError> = if at_stop {
        task.state().map_or(Ok(false), |s| c.save(step, &s))
    } else {
        c.save_due(step, learnt, || task.state())
    };
    match saved {
        Err(e) if at_stop => Err(c.unsaved(step, &e)),
        _ => Ok(()),
    }
}

/// How long a task's output waits for all its readers before it goes on without the missing
/// ones: far longer than any start-up (a Python node's is ~1 s), so no reader that comes
/// misses a step, and half the launcher's default stall window, so a reader that never
/// comes is counted out before the launcher reports a stall.
pub const READERS_WINDOW: Duration = Duration::from_secs(5);

/// Runs `task` on `node` until a stop: waits until `readers` subscribers read its output (as
/// the topology table counts them), then for each input (waited for as `wait` says)
/// publishes the output, checkpointing as it goes. Checks the stop flag at least every [`Task::idle_every`]; ends (after
/// [`Task::finish`] and a last checkpoint) when the task gives up.
pub fn serve<T: Task>(
    node: &Node,
    task: &mut T,
    readers: usize,
    wait: Wait,
    mut checkpoints: Option<&mut Checkpointer>,
) -> Result<(), ProcessError> {
    debug_assert!(T::DECLARATION.declares(T::In::TOPIC, true));
    debug_assert!(T::DECLARATION.declares(T::Out::TOPIC, false));
    // A restarted process takes what its writers sent while it was down (a fleet's
    // simulator, the others' commands of its step).
    let inbox =
        node.subscriber_with_history::<T::In>(INBOX.max(T::In::HISTORY * T::In::MAX_PUBLISHERS))?;
    let outbox = node.publisher::<T::Out>()?;
    if !outbox.wait_for_subscribers(readers.max(1), node, READERS_WINDOW)? {
        return Ok(());
    }
    node.set_wait(&wait);
    if let Some(first) = task.start(Instant::now()) {
        outbox.send(first)?;
    }
    // The stamp of the input the next output answers: their difference is the hop into
    // this process (its share of the step), reported four times a second.
    let mut answering: Option<u64> = None;
    while !node.stopping() {
        node.report();
        if crate::checkpoint::asked_now() {
            // Asked (`somnav top`'s `c`): the state now, whatever `[checkpoint] every` says;
            // the checkpointer says it in the event log, or why it could not.
            let _ = checkpoint(task, &mut checkpoints, true);
        }
        // Asked each time: a task may wait less while it holds something (a paused body).
        let out = match inbox.wait_recv(&wait, task.idle_every())? {
            Some(msg) => {
                answering = msg.stamp().or(answering);
                let out = task.process(&msg, Instant::now());
                let _ = checkpoint(task, &mut checkpoints, false);
                out
            }
            None => {
                // A reader restarted meanwhile gets this output's history now.
                outbox.update_connections();
                task.idle(Instant::now())
            }
        };
        let mut out = out;
        while let Some(mut o) = out {
            let now = stamp_now();
            o.set_stamp(now);
            outbox.send(o)?;
            let hop = answering.take().map(|sent| now.saturating_sub(sent));
            node.output(hop, o.step());
            out = task.more(Instant::now());
            if out.is_some() {
                let _ = checkpoint(task, &mut checkpoints, false);
            }
        }
        if task.gave_up().is_some() || task.done() {
            break;
        }
    }
    // Stopped: what the upstream sent before it stopped is still taken in. The launcher stops
    // the ring upstream first, so every frame a body sent is learnt by every learner, and a
    // raw recording of the run replays to the same end.
    if task.gave_up().is_none() && !task.done() {
        while let Some(msg) = inbox.try_recv()? {
            let mut out = task.process(&msg, Instant::now());
            let _ = checkpoint(task, &mut checkpoints, false);
            while let Some(o) = out {
                outbox.send(o)?;
                out = task.more(Instant::now());
                let _ = checkpoint(task, &mut checkpoints, false);
            }
        }
    }
    if let Some(last) = task.finish(Instant::now()) {
        outbox.send(last)?;
    }
    let unsaved = checkpoint(task, &mut checkpoints, true);
    if let Some(why) = task.gave_up() {
        return Err(ProcessError::GaveUp(why));
    }
    unsaved.map_err(ProcessError::Runtime)
}
