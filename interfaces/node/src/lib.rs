//! The runtime every process of the graph shares: the payloads with their topics
//! ([`payload`]), the topology table ([`topology`]), the ports ([`port`]), the task model and
//! its serve loop ([`task`]), the process command line ([`args`]), checkpoints, a body's
//! per-step [`journal`], the raw recording's files ([`raw`]), whether a folder others reach is safe to use
//! ([`shared_dir`]), the room left for a recording
//! ([`disk`]), a fleet's robots ([`fleet`]), a process's report of itself ([`stats`]), config reading, how a reader waits ([`wait`]), the timers of a body ([`pacing`]), and the viewer a
//! run spawned ([`viewer`]). The domain types live in `somnav-interfaces`, which knows
//! nothing of IPC.

pub mod args;
pub mod checkpoint;
pub mod config;
pub mod declare;
pub mod discovery;
pub mod disk;
pub mod fleet;
pub mod journal;
pub mod layout;
pub mod live;
pub mod memory_file;
pub mod new_file;
pub mod observe;
pub mod observers;
pub mod pacing;
pub mod payload;
pub mod port;
pub mod raw;
pub mod role;
pub mod schedule;
pub mod shared_dir;
pub mod stats;
pub mod swap;
pub mod task;
pub mod topology;
pub mod viewer;
pub mod wait;

pub use args::{ProcessArgs, ProcessError};
pub use port::{Events, Inbox, IpcError, Node, Outbox};
pub use role::Role;
pub use task::{Context, Task};
