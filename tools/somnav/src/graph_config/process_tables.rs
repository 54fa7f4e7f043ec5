//! The `[processes.<name>]` and `[[node]]` tables of a graph config: how the launcher
//! supervises each process, and the programs of the user's — in a role's place or beside the
//! graph — with what they read and write, checked against the topology table.

use super::{BodyKind, DAY_S, GraphConfig, graph_name};
use crate::hosts;
use crate::restart::{Restart, RestartPolicy};
use serde::Deserialize;
use somnav_interfaces::limits;
use somnav_node::Role;
use somnav_node::declare::Place;
use somnav_node::payload::MAX_SUBSCRIBERS;
use somnav_node::topology::{self, Pattern};
use std::path::Path;
use toml::Spanned;

/// A `[processes.<name>]` table: how the launcher supervises the process, and — for a role
/// played by a program of the user's — what to run instead of our binary.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessTable {
    /// The restart policy.
    #[serde(default)]
    pub restart: Restart,
    /// At most this many restarts within `window_s`; one more stops the graph.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// The window for `max_restarts`, seconds.
    #[serde(default = "default_window_s")]
    pub window_s: f64,
    /// Wait before the first restart, ms.
    #[serde(default = "default_backoff_ms")]
    pub backoff_ms: u64,
    /// A process that holds a step's input this long without answering it, while no step
    /// completes, is killed and restarted by its policy (none: it is only reported).
    #[serde(default)]
    pub hang_s: Option<f64>,
    /// The program that plays the role instead of `somnav-<name>` (argv; relative paths
    /// from the working directory): it is told the graph in `SOMNAV_*` variables.
    #[serde(default)]
    pub command: Option<Spanned<Vec<String>>>,
    /// Topics the program reads beside its role's input (a policy in the Q-learner's place
    /// that looks at the frames): their writers wait for it as for any reader.
    #[serde(default)]
    pub reads: Vec<Spanned<String>>,
}

fn default_max_restarts() -> u32 {
    RestartPolicy::default().max_restarts
}
fn default_window_s() -> f64 {
    RestartPolicy::default().window_s
}
fn default_backoff_ms() -> u64 {
    RestartPolicy::default().backoff_ms
}

/// A `[[node]]` table: a program of the user's beside the graph's roles.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    /// Its name in the graph (its iceoryx2 node is `<graph>/<name>`, its events' source).
    pub name: Spanned<String>,
    /// Its argv (relative paths from the working directory).
    pub command: Spanned<Vec<String>>,
    /// The graph's topics it reads: their writers wait for it as for any reader.
    #[serde(default)]
    pub reads: Vec<Spanned<String>>,
    /// Topics of its own it writes (`somnav/<graph>/<topic>`; none of the graph's).
    #[serde(default)]
    pub writes: Vec<Spanned<String>>,
    /// The restart policy (an exit 0 ends it for good; the run goes on).
    #[serde(default)]
    pub restart: Restart,
    /// At most this many restarts within `window_s`; one more and the run goes on without it.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// The window for `max_restarts`, seconds.
    #[serde(default = "default_window_s")]
    pub window_s: f64,
    /// Wait before the first restart, ms.
    #[serde(default = "default_backoff_ms")]
    pub backoff_ms: u64,
    /// Keys of its own that change live (`somnav set <name>.<key>`), with their first values.
    #[serde(default)]
    pub keys: std::collections::BTreeMap<String, somnav_node::live::Value>,
}

impl NodeSpec {
    /// The supervision it asks for.
    pub fn spec(&self) -> RestartPolicy {
        RestartPolicy {
            restart: self.restart,
            max_restarts: self.max_restarts,
            window_s: self.window_s,
            backoff_ms: self.backoff_ms,
            hang_s: None,
        }
    }
}

/// A program of the user's the launcher starts: a role's (`[processes.<name>] command`) or
/// a `[[node]]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct External {
    /// Its argv.
    pub command: Vec<String>,
    /// The topics it reads beside its role's input (all it reads, for a `[[node]]`).
    pub reads: Vec<&'static str>,
    /// Topics of its own it writes (a `[[node]]`'s).
    pub writes: Vec<String>,
    /// Whether it is a `[[node]]` (it runs whenever the graph does) rather than a role's.
    pub node: bool,
    /// A `[[node]]`'s live keys and their first values (its plan's `params.keys`).
    pub keys: serde_json::Map<String, somnav_node::live::Value>,
}

impl ProcessTable {
    /// The supervision it asks for.
    pub fn spec(&self) -> RestartPolicy {
        RestartPolicy {
            restart: self.restart,
            max_restarts: self.max_restarts,
            window_s: self.window_s,
            backoff_ms: self.backoff_ms,
            hang_s: self.hang_s,
        }
    }
}

/// Checks `[processes.<name>] command` and `reads`: a command is a program and its
/// arguments; `reads` names topics of the graph other than the role's own, for a command
/// that is not a body's.
pub(super) fn check_external(
    name: &str,
    t: &ProcessTable,
    body: BodyKind,
) -> Result<(), (String, Option<usize>)> {
    let role = if BodyKind::from_name(name).is_some() {
        Some(Role::BODY)
    } else {
        hosts::role_named(name)
    };
    if let Some(c) = &t.command {
        let at = Some(c.span().start);
        if c.get_ref().first().is_none_or(|p| p.trim().is_empty()) {
            return Err((
                format!(
                    "[processes.{name}] command: empty; give the program and its arguments, e.g. command = [\"python3\", \"tools/python-examples/braitenberg.py\"]"
                ),
                at,
            ));
        }
        if let Some(why) = program_fault(&c.get_ref()[0]) {
            return Err((format!("[processes.{name}] command: {why}"), at));
        }
        let graph = crate::declared::topology();
        let Some(role) = role.filter(|r| graph.place(*r) == Some(Place::Loop)) else {
            return Err((
                format!(
                    "[processes.{name}] command: only a role of the control loop ({}) may be played by a program of yours",
                    graph
                        .flow()
                        .iter()
                        .map(|r| r.process_name(body))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                at,
            ));
        };
        for r in &t.reads {
            let at = Some(r.span().start);
            let topic = r.get_ref();
            let Some(l) = graph.link(topic).filter(|l| l.pattern == Pattern::PubSub) else {
                return Err((
                    format!(
                        "[processes.{name}] reads: '{topic}' is no topic of the graph; the topics are {}",
                        pubsub_topics().join(", ")
                    ),
                    at,
                ));
            };
            if role == Role::BODY {
                return Err((
                    format!(
                        "[processes.{name}] reads: a body reads its wheel commands only (a swap would leave the topic's writer waiting for it)"
                    ),
                    at,
                ));
            }
            if l.writers.contains(&role) {
                return Err((
                    format!("[processes.{name}] reads: '{topic}' is the {name}'s own output"),
                    at,
                ));
            }
        }
    } else if let Some(r) = t.reads.first() {
        return Err((
            format!(
                "[processes.{name}] reads: only for a program of yours (`command`); somnav-{name} reads what the topology table says"
            ),
            Some(r.span().start),
        ));
    }
    Ok(())
}

/// Why `program` (a command's first word) cannot be started, if it cannot: a path (with a
/// `/`, from the launcher's folder) that is no executable file, or a name found on no folder
/// of `$PATH` as one. Its start would fail at run time, after the graph started.
fn program_fault(program: &str) -> Option<String> {
    use std::os::unix::fs::PermissionsExt;
    let runnable = |p: &Path| {
        std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
    };
    if program.contains('/') {
        return (!runnable(Path::new(program))).then(|| {
            format!("'{program}' is no executable file; give the program's path, or its name")
        });
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    let found = std::env::split_paths(&path).any(|d| runnable(&d.join(program)));
    (!found).then(|| {
        format!(
            "'{program}' is found in no folder of $PATH as a program; install it, or give its \
             path"
        )
    })
}

/// Checks the `[[node]]` tables: a name of their own, a command, topics of the graph to read
/// and topics of their own to write.
pub(super) fn check_nodes(
    cfg: &GraphConfig,
    processes: &[&str],
) -> Result<(), (String, Option<usize>)> {
    let mut seen: Vec<&str> = Vec::new();
    for n in &cfg.node {
        let name = n.name.get_ref().as_str();
        let at = Some(n.name.span().start);
        graph_name(name).map_err(|m| {
            (
                format!("[[node]] name: {}", m.trim_start_matches("name: ")),
                at,
            )
        })?;
        // Not any process a graph may run either: a body swapped in later (`somnav swap
        // khepera`) would start this node's command in its place.
        let reserved = BodyKind::ALL.iter().map(|b| b.name()).chain(
            crate::declared::PROCESSES
                .iter()
                .map(|d| d.role.name())
                .chain([hosts::BRIDGE]),
        );
        if processes.contains(&name)
            || seen.contains(&name)
            || name == "launcher"
            || reserved.clone().any(|r| r == name)
        {
            return Err((
                format!(
                    "[[node]] name = \"{name}\": taken (by a process a graph runs or may swap \
                     in, or another node); give it a name of its own"
                ),
                at,
            ));
        }
        seen.push(name);
        check_node(cfg, n, name, at)?;
        check_node_topics(n, name)?;
    }
    check_subscriber_limits(cfg)
}

/// One `[[node]]`'s supervision ranges and command, and that its graph runs on one machine.
fn check_node(
    cfg: &GraphConfig,
    n: &NodeSpec,
    name: &str,
    at: Option<usize>,
) -> Result<(), (String, Option<usize>)> {
    let spec = n.spec();
    let key = |k: &str| format!("[[node]] {name} {k}");
    let limit = |m: String| (m, at);
    limits::real(&key("window_s"), spec.window_s, 0.1, DAY_S, "seconds").map_err(limit)?;
    limits::whole(&key("backoff_ms"), spec.backoff_ms, 0, 60_000, "ms").map_err(limit)?;
    limits::whole(&key("max_restarts"), spec.max_restarts, 0, 1000, "restarts").map_err(limit)?;
    if n.command
        .get_ref()
        .first()
        .is_none_or(|p| p.trim().is_empty())
    {
        return Err((
            format!("[[node]] {name}: command is empty; give the program and its arguments"),
            Some(n.command.span().start),
        ));
    }
    if let Some(why) = program_fault(&n.command.get_ref()[0]) {
        return Err((
            format!("[[node]] {name} command: {why}"),
            Some(n.command.span().start),
        ));
    }
    // Its keys are `<name>.<key>`: a name that is a table of the config would take its keys.
    if !n.keys.is_empty()
        && crate::declared::live_tables()
            .iter()
            .any(|t| t.name == name)
    {
        return Err((
            format!(
                "[[node]] {name} keys: '{name}' is a table of the config, whose keys it would \
                 take; give the node another name"
            ),
            at,
        ));
    }
    if !cfg.hosts.is_empty() {
        return Err((
            format!(
                "[[node]] {name}: a graph over several hosts takes no [[node]] yet (which \
                 host would run it?); run it on one host with `somnav run`"
            ),
            at,
        ));
    }
    Ok(())
}

/// One `[[node]]`'s topics: it reads topics of the graph, and writes topics of its own.
fn check_node_topics(n: &NodeSpec, name: &str) -> Result<(), (String, Option<usize>)> {
    for r in &n.reads {
        if topology::topic(r.get_ref()).is_none_or(|t| t.pattern != Pattern::PubSub) {
            return Err((
                format!(
                    "[[node]] {name} reads: '{}' is no topic of the graph; the topics are {}",
                    r.get_ref(),
                    pubsub_topics().join(", ")
                ),
                Some(r.span().start),
            ));
        }
    }
    for w in &n.writes {
        let t = w.get_ref();
        let ok = graph_name(t).is_ok() && topology::topic(t).is_none() && !t.ends_with("wake");
        if !ok {
            return Err((
                format!(
                    "[[node]] {name} writes: '{t}' is {}; a node writes topics of its own \
                     (letters, digits, '-', '_'), the graph's have their writers",
                    if topology::topic(t).is_some() {
                        "a topic of the graph"
                    } else {
                        "no topic name"
                    }
                ),
                Some(w.span().start),
            ));
        }
    }
    Ok(())
}

/// Refuses a graph whose programs would read one topic more often than its iceoryx2 service
/// holds subscribers ([`MAX_SUBSCRIBERS`]): the reader past the limit could not connect, and
/// the topic's writer would wait for it for good. Counted for each topic: every role the
/// topology table gives it as a reader (whether it runs or not: a swap or a client may come;
/// clients such as `somnav status` count as one), and every program of the user's that reads
/// it.
fn check_subscriber_limits(cfg: &GraphConfig) -> Result<(), (String, Option<usize>)> {
    for link in crate::declared::topology()
        .links
        .iter()
        .filter(|l| l.pattern == Pattern::PubSub)
    {
        let roles = link.readers.len();
        let extra = cfg
            .processes
            .values()
            .flat_map(|t| t.reads.iter())
            .chain(cfg.node.iter().flat_map(|n| n.reads.iter()))
            .filter(|r| r.get_ref() == link.topic);
        for (k, r) in extra.enumerate() {
            if roles + k + 1 > MAX_SUBSCRIBERS {
                return Err((
                    format!(
                        "reads: '{}' would have more than {MAX_SUBSCRIBERS} readers, all its \
                         service holds ({roles} of the graph's roles, {} of them clients, and \
                         {} programs of yours); let fewer of your programs read it (one that \
                         reads it can pass it on under a topic of its own)",
                        link.topic,
                        link.readers.iter().filter(|r| **r == Role::CLIENT).count(),
                        k + 1
                    ),
                    Some(r.span().start),
                ));
            }
        }
    }
    Ok(())
}

/// The publish-subscribe topics of the graph, in the table's order.
fn pubsub_topics() -> Vec<&'static str> {
    topology::pubsub()
}

#[cfg(test)]
mod tests;
