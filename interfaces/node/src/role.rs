//! The roles of the graph: what each process, tool and program of the user's plays. A role is
//! a place in the data flow, not a program: a swap exchanges the body's process, not its role.
//! A role is a name: a new process crate names its own ([`Role::new`]) in its declaration, and
//! nothing here changes.

use crate::payload::BodyKind;

/// A role in the graph, by its name (as configs, `[processes.<name>]`, and status lines show
/// it). The body is one role whichever process plays it (the simulator or the Khepera
/// driver): a swap exchanges the process, not the role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Role(&'static str);

impl Role {
    /// The sensor source and wheel sink: `somnav-sim` or `somnav-khepera`.
    pub const BODY: Role = Role("body");
    /// The Sensory Map: frames in, percepts out.
    pub const SENSORY_MAP: Role = Role("sensory-map");
    /// The Motor Map: percepts in, actions out.
    pub const Q_LEARNER: Role = Role("q-learner");
    /// Actions in, wheel commands out, stop on silence.
    pub const MOTOR: Role = Role("motor");
    /// Every topic to Rerun.
    pub const LOGGER: Role = Role("logger");
    /// Every message of the graph, raw, to the stock iceoryx2 record format (`--raw DIR`).
    pub const RECORDER: Role = Role("recorder");
    /// Starts, supervises and stops the others; reads the actions for the metrics.
    pub const LAUNCHER: Role = Role("launcher");
    /// A tool that looks at a running graph (`somnav status`, `somnav swap`, the launcher's
    /// watch on which process holds a step, a watcher in Python, a test); never waited for,
    /// so it may miss the first messages of a run.
    pub const CLIENT: Role = Role("client");
    /// The link of a graph on several hosts (`somnav-bridge`): reports the link's state.
    pub const BRIDGE: Role = Role("bridge");
    /// A program of the user's beside the graph's roles (`[[node]]`): it reads the topics it
    /// declares (their writers wait for it) and may write topics of its own; the launcher
    /// starts and supervises it, and the run goes on if it ends.
    pub const NODE: Role = Role("node");

    /// The roles no process crate declares: the launcher, its clients, the bridge (started
    /// only on a graph over several hosts, outside the graph's roles) and the user's
    /// `[[node]]`s. The topology table lists the topics each touches.
    pub const TOOLS: [Role; 4] = [Role::LAUNCHER, Role::CLIENT, Role::BRIDGE, Role::NODE];

    /// The role named `name`, for a process crate's declaration of a role of its own.
    pub const fn new(name: &'static str) -> Role {
        Role(name)
    }

    /// The role's name, as configs (`[processes.<name>]`) and status lines show it.
    pub const fn name(self) -> &'static str {
        self.0
    }

    /// The process that plays it in a graph whose body is `body`: `sim`, `sensory-map`, ...
    pub fn process_name(self, body: BodyKind) -> &'static str {
        if self == Role::BODY {
            body.name()
        } else {
            self.0
        }
    }

    /// Whether a process crate plays it (not one of the [`Role::TOOLS`]).
    pub fn is_process(self) -> bool {
        !Role::TOOLS.contains(&self)
    }
}
