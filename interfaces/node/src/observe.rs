//! A process that looks on rather than steps — the logger (to Rerun), the recorder (to raw
//! files) — is an [`Observer`]: built once from its keys, it takes a [`look`](Observer::look)
//! at what came every [`EVERY`](Observer::EVERY) and [`finish`](Observer::finish)es at the
//! stop. It only polls, so no writer of the graph spends a wake-up on it. [`main`] is its whole
//! process, as [`crate::task::main`] is a step task's: the same node of the plan, the same
//! reports for `somnav top`, the same stop.

use crate::args::{self, ProcessError};
use crate::task::Context;
use crate::topology::Role;
use serde::de::DeserializeOwned;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// What an observer does after a look.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Look {
    /// Looks again after the next interval.
    On,
    /// Has stopped looking (the disk it writes to is full): waits for the stop, and is not
    /// asked to look again.
    Hold,
}

/// A process that reads the graph and writes it elsewhere.
pub trait Observer: Sized {
    /// The keys of the graph config it reads.
    type Keys: DeserializeOwned;
    /// Its role in the graph's topology.
    const ROLE: Role;
    /// Its process name (`somnav-<NAME>`, the event log's source).
    const NAME: &'static str;
    /// How long between two looks: short enough that no topic's buffer fills in between.
    const EVERY: Duration;

    /// Opens its readers (before anything else: the graph's writers wait for them) and
    /// whatever it writes to.
    fn new(keys: Self::Keys, ctx: &Context) -> Result<Self, ProcessError>;

    /// Takes what came since the last look.
    fn look(&mut self, now: Instant) -> Result<Look, ProcessError>;

    /// At the stop: takes what is left and closes what it writes (unless it is holding).
    fn finish(self) -> Result<(), ProcessError>;
}

/// The whole process of observer `O`: its node of the plan, its keys, the look every
/// [`Observer::EVERY`] until the stop, its finish, its exit code.
pub fn main<O: Observer>() -> ExitCode {
    args::run(O::NAME, O::ROLE, |args, node| {
        let keys: O::Keys = args.params()?;
        let ctx = Context {
            args,
            node,
            checkpoint_file: None,
        };
        let mut observer = O::new(keys, &ctx)?;
        let mut looking = true;
        while !node.stopping() {
            std::thread::sleep(O::EVERY);
            if looking {
                looking = observer.look(Instant::now())? == Look::On;
            }
            node.report();
        }
        observer.finish()
    })
}
