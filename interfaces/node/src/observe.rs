//! A process that looks on rather than steps — the logger (to Rerun), the recorder (to raw
//! files), the bridge (to the other hosts) — is an [`Observer`]: built once from its keys, it
//! waits in its [`Wake`], takes a [`look`](Observer::look) at what came, and
//! [`finish`](Observer::finish)es at the stop. [`main`] is its whole process, as
//! [`crate::task::main`] is a step task's: the same node of the plan, the same reports for
//! `somnav top`, the same stop.

use crate::args::{self, ProcessError};
use crate::declare::Player;
use crate::task::Context;
use serde::de::DeserializeOwned;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// What an observer does after a look.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Look {
    /// Looks again after the next wait.
    On,
    /// Has stopped looking (the disk it writes to is full): waits for the stop, and is not
    /// asked to look again.
    Hold,
}

/// How an observer waits between two looks.
pub trait Wake {
    /// What keeps its wake-ups attached while the loop runs.
    type Attached<'a>
    where
        Self: 'a;

    /// Attaches its wake-ups, once, before the first wait.
    fn attach(&self) -> Result<Self::Attached<'_>, ProcessError>;

    /// Waits at most `timeout` (a signal cuts it short); whether a wake-up came that the
    /// look must act on.
    fn wait(&self, attached: &Self::Attached<'_>, timeout: Duration) -> bool;
}

/// The wait of an observer that polls, so that no writer of the graph spends a wake-up on
/// it (the logger, the recorder): it sleeps.
pub struct Sleep;

impl Wake for Sleep {
    type Attached<'a> = ();

    fn attach(&self) -> Result<(), ProcessError> {
        Ok(())
    }

    fn wait(&self, _: &(), timeout: Duration) -> bool {
        std::thread::sleep(timeout);
        false
    }
}

/// A process that reads the graph and writes it elsewhere.
pub trait Observer: Sized {
    /// The keys of the graph config it reads.
    type Keys: DeserializeOwned;
    /// How it waits between looks: [`Sleep`] for one that polls.
    type Wake: Wake;
    /// Who it is: its crate's declaration (the bridge: its role, whose topics the topology
    /// table lists).
    const PLAYS: Player;
    /// Its process name (`somnav-<NAME>`, the event log's source).
    const NAME: &'static str;
    /// The longest wait between two looks: short enough that no topic's buffer fills in
    /// between.
    const EVERY: Duration;

    /// Opens its readers (before anything else: the graph's writers wait for them), whatever
    /// it writes to, and its wake-ups.
    fn new(keys: Self::Keys, ctx: &Context) -> Result<(Self, Self::Wake), ProcessError>;

    /// How long the next wait may last, at `now` ([`Observer::EVERY`] unless a timer of its
    /// own is due sooner).
    fn wait_for(&self, _now: Instant) -> Duration {
        Self::EVERY
    }

    /// Takes what came since the last look; `woken`: a wake-up came that asks for action.
    fn look(&mut self, now: Instant, woken: bool) -> Result<Look, ProcessError>;

    /// At the stop: takes what is left and closes what it writes (unless it is holding).
    fn finish(self) -> Result<(), ProcessError>;
}

/// The whole process of observer `O`: its node of the plan, its keys, a wait and a look
/// until the stop, its finish, its exit code.
pub fn main<O: Observer>() -> ExitCode {
    args::run(O::NAME, O::PLAYS, |args, node| {
        let keys: O::Keys = args.params()?;
        let ctx = Context {
            args,
            node,
            checkpoint_file: None,
        };
        let (mut observer, wake) = O::new(keys, &ctx)?;
        let attached = wake.attach()?;
        let mut looking = true;
        while !node.stopping() {
            let woken = wake.wait(&attached, observer.wait_for(Instant::now()));
            if looking {
                looking = observer.look(Instant::now(), woken)? == Look::On;
            }
            node.report();
        }
        drop(attached);
        drop(wake);
        observer.finish()
    })
}
