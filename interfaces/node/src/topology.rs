//! The graph as data: every topic, who writes it and who reads it. Each process crate says
//! which topics its process reads and writes ([`Declaration`]); the table here holds what no
//! process crate declares: how each topic travels and which tools (the launcher, clients, the
//! bridge, the user's nodes) touch it. [`Topology::of`] joins the two: from it the launcher
//! derives the processes to start, their start and stop order and how many readers each
//! writer waits for; `somnav check` and `somnav graph` print it; and a port opens only where
//! its process's declaration or this table lists it, so a reader nobody declared is an
//! error, not a hang.

use crate::declare::{Declaration, Place, Watch};
use crate::payload::{
    ActionMsg, Event, GraphStatus, LearningCurves, LinkStatus, LiveChange, LoggerStats,
    MapSnapshot, Payload, Percept, ProcStats, SensorFrame, SwapAnswer, SwapOrder, SwapRequest,
    Teleop, WheelCommand,
};
use crate::role::Role;

/// One topic of the graph as the table holds it: how it travels, and which tools write and
/// read it (a process's own ports are in its [`Declaration`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    /// The topic name (the service is `somnav/<graph>/<topic>`).
    pub topic: &'static str,
    /// The tools that publish it beside the processes that declare it.
    pub writers: &'static [Role],
    /// Every role publishes it, each process and each tool: the event log and each one's
    /// report of itself.
    pub by_all: bool,
    /// The tools that subscribe to it.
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

/// A message of every step, written by a process of the loop.
const fn step(topic: &'static str, readers: &'static [Role]) -> Topic {
    Topic {
        topic,
        writers: &[],
        by_all: false,
        readers,
        per_step: true,
        pattern: Pattern::PubSub,
    }
}

/// A message now and then, published.
const fn sometimes(
    topic: &'static str,
    writers: &'static [Role],
    readers: &'static [Role],
) -> Topic {
    Topic {
        topic,
        writers,
        by_all: false,
        readers,
        per_step: false,
        pattern: Pattern::PubSub,
    }
}

/// A message every role writes now and then (the event log, each one's report of itself).
const fn by_all(topic: &'static str, readers: &'static [Role]) -> Topic {
    Topic {
        by_all: true,
        ..sometimes(topic, &[], readers)
    }
}

/// The graph's topics.
pub const TOPICS: &[Topic] = &[
    step(SensorFrame::TOPIC, &[Role::CLIENT]),
    step(Percept::TOPIC, &[Role::CLIENT]),
    // The launcher counts the steps and the collisions from the actions.
    step(ActionMsg::TOPIC, &[Role::LAUNCHER, Role::CLIENT]),
    step(WheelCommand::TOPIC, &[Role::CLIENT]),
    sometimes(MapSnapshot::TOPIC, &[], &[Role::CLIENT]),
    // The bridge keeps its host's events for a peer the link did not reach.
    by_all(Event::TOPIC, &[Role::CLIENT, Role::BRIDGE]),
    // Each process's report of itself, for `somnav top`; the bridge carries it to the other
    // host's monitor.
    by_all(ProcStats::TOPIC, &[Role::CLIENT, Role::BRIDGE]),
    // The run's learning so far, for the monitor's sparklines.
    sometimes(
        LearningCurves::TOPIC,
        &[Role::LAUNCHER],
        &[Role::CLIENT, Role::BRIDGE],
    ),
    Topic {
        topic: SwapRequest::TOPIC,
        writers: &[Role::CLIENT],
        by_all: false,
        readers: &[Role::LAUNCHER],
        per_step: false,
        pattern: Pattern::RequestResponse,
    },
    sometimes(
        SwapOrder::TOPIC,
        &[Role::LAUNCHER],
        &[Role::LAUNCHER, Role::CLIENT],
    ),
    sometimes(
        SwapAnswer::TOPIC,
        &[Role::LAUNCHER],
        &[Role::LAUNCHER, Role::CLIENT],
    ),
    sometimes(LoggerStats::TOPIC, &[], &[Role::LAUNCHER, Role::CLIENT]),
    sometimes(
        LinkStatus::TOPIC,
        &[Role::BRIDGE],
        &[Role::LAUNCHER, Role::CLIENT],
    ),
    // An operator's program; the Q-learner reads it only where `[teleop]` enables it.
    sometimes(Teleop::TOPIC, &[Role::CLIENT], &[Role::CLIENT]),
    // `somnav set` / `get` ask, the launcher of the asker's host orders, the owners of the key
    // (the processes that declare it, a user's node) answer.
    sometimes(
        LiveChange::TOPIC,
        &[Role::CLIENT, Role::LAUNCHER, Role::NODE],
        &[Role::LAUNCHER, Role::NODE, Role::CLIENT],
    ),
    sometimes(GraphStatus::TOPIC, &[Role::LAUNCHER], &[Role::CLIENT]),
];

/// The table's entry of `topic`; `None` for a topic outside the graph (a benchmark's own).
pub fn topic(topic: &str) -> Option<&'static Topic> {
    TOPICS.iter().find(|t| t.topic == topic)
}

/// The publish-subscribe topics of the graph, in the table's order: what a recorder reads.
pub fn pubsub() -> Vec<&'static str> {
    TOPICS
        .iter()
        .filter(|t| t.pattern == Pattern::PubSub)
        .map(|t| t.topic)
        .collect()
}

/// Whether the table lets the tool `role` (or any role, for the event log) `read` or write
/// `topic`; a topic outside the graph is not the table's business.
pub fn tool_may(role: Role, topic: &str, reading: bool) -> bool {
    self::topic(topic).is_none_or(|t| {
        if reading {
            t.readers.contains(&role)
        } else {
            t.by_all || t.writers.contains(&role)
        }
    })
}

/// One topic of a graph: the table's entry with the processes that declare it added.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Link {
    /// The topic name.
    pub topic: &'static str,
    /// The roles that publish it: the processes in their declarations' order, then the
    /// tools in [`Role::TOOLS`]' order.
    pub writers: Vec<Role>,
    /// The roles that subscribe to it, in the same order.
    pub readers: Vec<Role>,
    /// Every role publishes it ([`Topic::by_all`]).
    pub by_all: bool,
    /// A message of every step ([`Topic::per_step`]).
    pub per_step: bool,
    /// How it travels.
    pub pattern: Pattern,
}

/// The graph the declared processes and the table's tools make.
#[derive(Debug, Clone)]
pub struct Topology {
    /// Every topic, in the table's order.
    pub links: Vec<Link>,
    processes: Vec<&'static Declaration>,
}

impl Topology {
    /// The graph of the `processes` (each crate's [`Declaration`]) and the table's tools.
    pub fn of(processes: &[&'static Declaration]) -> Topology {
        let links = TOPICS
            .iter()
            .map(|t| {
                let tools = if t.by_all {
                    &Role::TOOLS[..]
                } else {
                    t.writers
                };
                let mut l = Link {
                    topic: t.topic,
                    writers: Vec::new(),
                    readers: Vec::new(),
                    by_all: t.by_all,
                    per_step: t.per_step,
                    pattern: t.pattern,
                };
                let add = |side: &mut Vec<Role>, r: Role| {
                    if !side.contains(&r) {
                        side.push(r);
                    }
                };
                // The processes in their declarations' order, then the tools in theirs.
                for d in processes {
                    if t.by_all || (d.writes)().contains(&t.topic) {
                        add(&mut l.writers, d.role);
                    }
                    if (d.reads)().contains(&t.topic) {
                        add(&mut l.readers, d.role);
                    }
                }
                for r in Role::TOOLS {
                    if tools.contains(&r) {
                        add(&mut l.writers, r);
                    }
                    if t.readers.contains(&r) {
                        add(&mut l.readers, r);
                    }
                }
                l
            })
            .collect();
        Topology {
            links,
            processes: processes.to_vec(),
        }
    }

    /// The graph's entry of `topic`; `None` for a topic outside the graph.
    pub fn link(&self, topic: &str) -> Option<&Link> {
        self.links.iter().find(|l| l.topic == topic)
    }

    /// The per-step topic `role` writes (its task's output), if any.
    pub fn output(&self, role: Role) -> Option<&Link> {
        self.links
            .iter()
            .find(|l| l.per_step && l.writers.contains(&role))
    }

    /// The per-step topic `role` reads (its task's input), if it is a process of the loop.
    pub fn input(&self, role: Role) -> Option<&Link> {
        self.links.iter().find(|l| {
            l.per_step && l.readers.contains(&role) && self.place(role) == Some(Place::Loop)
        })
    }

    /// How many readers the writer of `role`'s per-step output waits for when `running` are
    /// the roles that run (its downstream, the launcher, an observer).
    pub fn readers(&self, role: Role, running: &[Role]) -> usize {
        self.output(role).map_or(0, |l| {
            l.readers.iter().filter(|r| running.contains(r)).count()
        })
    }

    /// Where the process of `role` stands in the start and stop order, as its crate
    /// declares it; `None` for a tool.
    pub fn place(&self, role: Role) -> Option<Place> {
        self.processes
            .iter()
            .find(|d| d.role == role)
            .map(|d| d.place)
    }

    /// Whether the process of `role` only watches the graph ([`Place::Observer`]).
    pub fn observes(&self, role: Role) -> bool {
        matches!(self.place(role), Some(Place::Observer(_)))
    }

    /// The control loop's roles in the order data flows through them, from the body round
    /// the ring to the role that feeds the body again.
    pub fn flow(&self) -> Vec<Role> {
        let mut order = vec![Role::BODY];
        while let Some(next) = self.output(order[order.len() - 1]).and_then(|l| {
            l.readers
                .iter()
                .copied()
                .find(|r| self.place(*r) == Some(Place::Loop) && !order.contains(r))
        }) {
            order.push(next);
        }
        order
    }

    /// The processes to start, in start order: the `observers` that run, in the order their
    /// declarations give (they must see every start), then the ring downstream first, so
    /// each one's reader exists before its writer starts; the body last. Stop in the reverse
    /// order: the body first, so no new step begins; the first observer last.
    pub fn start_order(&self, observers: &[Role]) -> Vec<Role> {
        let mut watching: Vec<(u8, Role)> = self
            .processes
            .iter()
            .filter_map(|d| match d.place {
                Place::Observer(w) if observers.contains(&d.role) => Some((w.rank, d.role)),
                _ => None,
            })
            .collect();
        watching.sort_unstable();
        watching.dedup();
        let mut order: Vec<Role> = watching.into_iter().map(|(_, r)| r).collect();
        order.extend(self.flow().into_iter().rev());
        order
    }

    /// Every role of the graph: the processes' in their declarations' order, then the tools.
    pub fn roles(&self) -> Vec<Role> {
        let mut roles: Vec<Role> = Vec::new();
        for r in self.processes.iter().map(|d| d.role).chain(Role::TOOLS) {
            if !roles.contains(&r) {
                roles.push(r);
            }
        }
        roles
    }

    /// How the observer `role` watches, as its crate declares it; `None` for a process of
    /// the loop or a tool.
    pub fn watch(&self, role: Role) -> Option<Watch> {
        match self.place(role) {
            Some(Place::Observer(w)) => Some(w),
            _ => None,
        }
    }

    /// The observers of the graph, in start order.
    pub fn observers(&self) -> Vec<Role> {
        let all: Vec<Role> = self.processes.iter().map(|d| d.role).collect();
        self.start_order(&all)
            .into_iter()
            .filter(|r| self.observes(*r))
            .collect()
    }
}

#[cfg(test)]
mod tests;
