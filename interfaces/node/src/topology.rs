//! The graph as data: every topic, who writes it and who reads it. The launcher derives from
//! this table the processes to start, their start and stop order and how many readers each
//! writer waits for; `somnav check` and `somnav graph` print it; and a port opens only where
//! the table lists its role, so a reader the table does not know is an error, not a hang.

use crate::payload::{
    ActionMsg, BodyKind, Event, GraphStatus, LearningCurves, LinkStatus, LiveChange, LoggerStats,
    MapSnapshot, Payload, Percept, ProcStats, SensorFrame, SwapAnswer, SwapOrder, SwapRequest,
    Teleop, WheelCommand,
};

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

    /// Whether it is a hop of the control loop (body → sensory map → Q-learner → motor):
    /// what `[ipc] affinity = "split"` keeps on a core of its own.
    pub const fn in_loop(self) -> bool {
        matches!(
            self,
            Role::Body | Role::SensoryMap | Role::QLearner | Role::Motor
        )
    }

    /// Whether it only watches the graph (the logger, the recorder): it polls, is started
    /// before the control loop and stopped after it, and the loop never waits on it.
    pub const fn observes(self) -> bool {
        matches!(self, Role::Logger | Role::Recorder)
    }
}

/// One topic of the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Link {
    /// The topic name (the service is `somnav/<graph>/<topic>`).
    pub topic: &'static str,
    /// The roles that publish it.
    pub writers: &'static [Role],
    /// The roles that subscribe to it.
    pub readers: &'static [Role],
    /// A message of every step: its writer sends nothing before all its readers that run are
    /// connected, so no step is lost at start-up.
    pub per_step: bool,
    /// How it travels.
    pub pattern: Pattern,
}

/// How a topic's messages travel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pattern {
    /// Publish-subscribe, with a wake-up event for blocked readers.
    PubSub,
    /// Request-response: the writers ask, the reader answers each request.
    RequestResponse,
}

/// Every role may write the event log.
const EVERYONE: &[Role] = &Role::ALL;

/// The graph's topics.
pub const TOPOLOGY: &[Link] = &[
    Link {
        topic: SensorFrame::TOPIC,
        writers: &[Role::Body],
        readers: &[Role::SensoryMap, Role::Logger, Role::Recorder, Role::Client],
        per_step: true,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: Percept::TOPIC,
        writers: &[Role::SensoryMap],
        readers: &[Role::QLearner, Role::Recorder, Role::Client],
        per_step: true,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: ActionMsg::TOPIC,
        writers: &[Role::QLearner],
        readers: &[
            Role::Motor,
            Role::Launcher,
            Role::Logger,
            Role::Recorder,
            Role::Client,
        ],
        per_step: true,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: WheelCommand::TOPIC,
        writers: &[Role::Motor],
        readers: &[Role::Body, Role::Recorder, Role::Client],
        per_step: true,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: MapSnapshot::TOPIC,
        writers: &[Role::SensoryMap],
        readers: &[Role::Logger, Role::Client, Role::Recorder],
        per_step: false,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: Event::TOPIC,
        writers: EVERYONE,
        // The bridge keeps its host's events for a peer the link did not reach.
        readers: &[Role::Logger, Role::Client, Role::Bridge, Role::Recorder],
        per_step: false,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: ProcStats::TOPIC,
        // Each process's report of itself, for `somnav top`; the bridge carries it to the
        // other host's monitor.
        writers: EVERYONE,
        readers: &[Role::Client, Role::Bridge, Role::Recorder],
        per_step: false,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: LearningCurves::TOPIC,
        // The run's learning so far, for the monitor's sparklines.
        writers: &[Role::Launcher],
        readers: &[Role::Client, Role::Bridge, Role::Recorder],
        per_step: false,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: SwapRequest::TOPIC,
        writers: &[Role::Client],
        readers: &[Role::Launcher],
        per_step: false,
        pattern: Pattern::RequestResponse,
    },
    Link {
        topic: SwapOrder::TOPIC,
        writers: &[Role::Launcher],
        readers: &[Role::Launcher, Role::Recorder, Role::Client],
        per_step: false,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: SwapAnswer::TOPIC,
        writers: &[Role::Launcher],
        readers: &[Role::Launcher, Role::Recorder, Role::Client],
        per_step: false,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: LoggerStats::TOPIC,
        writers: &[Role::Logger],
        readers: &[Role::Launcher, Role::Recorder, Role::Client],
        per_step: false,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: LinkStatus::TOPIC,
        writers: &[Role::Bridge],
        readers: &[Role::Launcher, Role::Client, Role::Recorder],
        per_step: false,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: Teleop::TOPIC,
        // An operator's program; the Q-learner reads it only where `[teleop]` enables it.
        writers: &[Role::Client],
        readers: &[Role::QLearner, Role::Recorder, Role::Client],
        per_step: false,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: LiveChange::TOPIC,
        // `somnav set` / `get` ask, the launcher of the asker's host orders, the owners of
        // the key (the learners, a user's node) answer.
        writers: &[
            Role::Client,
            Role::Launcher,
            Role::Body,
            Role::SensoryMap,
            Role::QLearner,
            Role::Motor,
            Role::Node,
        ],
        readers: &[
            Role::Launcher,
            Role::Body,
            Role::SensoryMap,
            Role::QLearner,
            Role::Motor,
            Role::Node,
            Role::Client,
            Role::Logger,
            Role::Recorder,
        ],
        per_step: false,
        pattern: Pattern::PubSub,
    },
    Link {
        topic: GraphStatus::TOPIC,
        writers: &[Role::Launcher],
        readers: &[Role::Client, Role::Recorder],
        per_step: false,
        pattern: Pattern::PubSub,
    },
];

/// The table's entry of `topic`; `None` for a topic outside the graph (a benchmark's own).
pub fn link(topic: &str) -> Option<&'static Link> {
    TOPOLOGY.iter().find(|l| l.topic == topic)
}

/// Why a port may not open: the table does not list the role on that side of the topic.
pub fn check(role: Role, topic: &str, reading: bool) -> Result<(), String> {
    let Some(l) = link(topic) else {
        return Ok(());
    };
    let (side, roles) = if reading {
        ("read", l.readers)
    } else {
        ("write", l.writers)
    };
    if roles.contains(&role) {
        Ok(())
    } else {
        Err(format!(
            "the {} role does not {side} topic '{topic}' in the graph's topology table \
             (interfaces/node/src/topology.rs); add it there, so the launcher counts it",
            role.name()
        ))
    }
}

/// The per-step topic `role` writes (its task's output), if any.
pub fn output(role: Role) -> Option<&'static Link> {
    TOPOLOGY
        .iter()
        .find(|l| l.per_step && l.writers.contains(&role))
}

/// How many readers the writer of `role`'s per-step output waits for when `running` are the
/// roles that run (its downstream, the launcher, a logger).
pub fn readers(role: Role, running: &[Role]) -> usize {
    output(role).map_or(0, |l| {
        l.readers.iter().filter(|r| running.contains(r)).count()
    })
}

/// The control loop's roles in the order data flows through them, from the body round the
/// ring to the role that feeds the body again.
pub fn flow() -> Vec<Role> {
    let mut order = vec![Role::Body];
    while let Some(next) = output(order[order.len() - 1]).and_then(|l| {
        l.readers
            .iter()
            .copied()
            .find(|r| r.is_process() && !r.observes() && !order.contains(r))
    }) {
        order.push(next);
    }
    order
}

/// The processes to start, in start order: the `observers` that run (the recorder, then the
/// logger: they must see every start), then the ring downstream first, so each one's reader
/// exists before its writer starts; the body last. Stop in the reverse order: the body first,
/// so no new step begins.
pub fn start_order(observers: &[Role]) -> Vec<Role> {
    let mut order: Vec<Role> = [Role::Recorder, Role::Logger]
        .into_iter()
        .filter(|r| observers.contains(r))
        .collect();
    order.extend(flow().into_iter().rev());
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ring_flows_body_map_q_motor() {
        assert_eq!(
            flow(),
            [Role::Body, Role::SensoryMap, Role::QLearner, Role::Motor]
        );
        assert_eq!(
            start_order(&[Role::Logger]),
            [
                Role::Logger,
                Role::Motor,
                Role::QLearner,
                Role::SensoryMap,
                Role::Body
            ]
        );
        assert_eq!(start_order(&[])[0], Role::Motor);
        assert_eq!(
            start_order(&[Role::Logger, Role::Recorder])[..3],
            [Role::Recorder, Role::Logger, Role::Motor]
        );
    }

    #[test]
    fn reader_counts_come_from_the_table() {
        let with_logger = [
            Role::Launcher,
            Role::Logger,
            Role::Motor,
            Role::QLearner,
            Role::SensoryMap,
            Role::Body,
        ];
        let bare = &with_logger[..1];
        let bare: Vec<Role> = bare.iter().chain(&with_logger[2..]).copied().collect();
        // The body's frames: the sensory map, and the logger when it runs.
        assert_eq!(readers(Role::Body, &with_logger), 2);
        assert_eq!(readers(Role::Body, &bare), 1);
        // The actions: the motor, the launcher, the logger.
        assert_eq!(readers(Role::QLearner, &with_logger), 3);
        assert_eq!(readers(Role::QLearner, &bare), 2);
        assert_eq!(readers(Role::SensoryMap, &with_logger), 1);
        assert_eq!(readers(Role::Motor, &with_logger), 1);
        assert_eq!(readers(Role::Logger, &with_logger), 0);
        // A recorder reads every per-step topic when it runs.
        let recorded: Vec<Role> = with_logger
            .iter()
            .copied()
            .chain([Role::Recorder])
            .collect();
        assert_eq!(readers(Role::Body, &recorded), 3);
        assert_eq!(readers(Role::SensoryMap, &recorded), 2);
        assert_eq!(readers(Role::Motor, &recorded), 2);
    }

    #[test]
    fn the_recorder_reads_every_publish_subscribe_topic() {
        for l in TOPOLOGY {
            assert_eq!(
                l.readers.contains(&Role::Recorder),
                l.pattern == Pattern::PubSub,
                "{}",
                l.topic
            );
        }
    }

    #[test]
    fn a_port_the_table_does_not_list_is_refused_by_name() {
        assert!(check(Role::SensoryMap, "sensor_frame", true).is_ok());
        assert!(check(Role::Body, "sensor_frame", false).is_ok());
        let e = check(Role::Motor, "sensor_frame", true).unwrap_err();
        assert!(
            e.contains("motor role does not read topic 'sensor_frame'"),
            "{e}"
        );
        assert!(check(Role::QLearner, "wheel_command", false).is_err());
        // Everyone writes events; topics outside the graph are not the table's business.
        assert!(Role::ALL.iter().all(|r| check(*r, "event", false).is_ok()));
        assert!(check(Role::Client, "bench_ping", true).is_ok());
    }

    #[test]
    fn every_process_role_but_the_logger_writes_one_per_step_topic() {
        for r in Role::ALL.iter().filter(|r| r.is_process() && !r.observes()) {
            assert!(output(*r).is_some(), "{r:?}");
        }
        for l in TOPOLOGY {
            assert!(
                !l.writers.is_empty() && !l.readers.is_empty(),
                "{}",
                l.topic
            );
        }
    }
}
