//! The roles of the graph: what each process, tool and program of the user's plays. A role is
//! a place in the data flow, not a program: a swap exchanges the body's process, not its role.

use crate::payload::BodyKind;

/// A role in the graph. The body is one role whichever process plays it (the simulator or the
/// Khepera driver): a swap exchanges the process, not the role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// The sensor source and wheel sink: `somnav-sim` or `somnav-khepera`.
    Body,
    /// The Sensory Map: frames in, percepts out.
    SensoryMap,
    /// The Motor Map: percepts in, actions out.
    QLearner,
    /// Actions in, wheel commands out, stop on silence.
    Motor,
    /// Every topic to Rerun.
    Logger,
    /// Every message of the graph, raw, to the stock iceoryx2 record format (`--raw DIR`).
    Recorder,
    /// Starts, supervises and stops the others; reads the actions for the metrics.
    Launcher,
    /// A tool that looks at a running graph (`somnav status`, `somnav swap`, the launcher's
    /// watch on which process holds a step, a watcher in Python, a test); never waited for,
    /// so it may miss the first messages of a run.
    Client,
    /// The link of a graph on several hosts (`somnav-bridge`): reports the link's state.
    Bridge,
    /// A program of the user's beside the graph's roles (`[[node]]`): it reads the topics it
    /// declares (their writers wait for it) and may write topics of its own; the launcher
    /// starts and supervises it, and the run goes on if it ends.
    Node,
}

impl Role {
    /// The roles of the control loop and its observers, in the order of the data flow.
    pub const ALL: [Role; 10] = [
        Role::Body,
        Role::SensoryMap,
        Role::QLearner,
        Role::Motor,
        Role::Logger,
        Role::Recorder,
        Role::Launcher,
        Role::Client,
        Role::Bridge,
        Role::Node,
    ];

    /// The role's name, as configs (`[processes.<name>]`) and status lines show it.
    pub const fn name(self) -> &'static str {
        match self {
            Role::Body => "body",
            Role::SensoryMap => "sensory-map",
            Role::QLearner => "q-learner",
            Role::Motor => "motor",
            Role::Logger => "logger",
            Role::Recorder => "recorder",
            Role::Launcher => "launcher",
            Role::Client => "client",
            Role::Bridge => "bridge",
            Role::Node => "node",
        }
    }

    /// The process that plays it in a graph whose body is `body`: `sim`, `sensory-map`, ...
    pub fn process_name(self, body: BodyKind) -> &'static str {
        match self {
            Role::Body => body.name(),
            r => r.name(),
        }
    }

    /// Whether the launcher starts it as a process of its own.
    pub const fn is_process(self) -> bool {
        // The bridge is started by the launcher too, but only on a graph over several hosts,
        // and outside the graph's roles (`[processes.bridge]`, not a role's table); so are
        // the user's `[[node]]`s.
        !matches!(
            self,
            Role::Launcher | Role::Client | Role::Bridge | Role::Node
        )
    }
}
