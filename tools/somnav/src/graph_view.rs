//! `somnav graph`: the graph a config runs, as the topology table and the config make it —
//! its processes in start order with the readers each waits for, and every topic with who
//! writes and who reads it; as text, or as Graphviz `dot`.

use crate::graph_config::{BodyKind, GraphConfig, process_name};
use crate::launch::LaunchArgs;
use somnav_node::port::service_name;
use somnav_node::topology::{self, Pattern, Role, TOPOLOGY};
use std::fmt::Write;

/// The names of `roles` in a graph with `body` (the body's process for the body role).
fn names(roles: &[Role], body: BodyKind, running: &[Role]) -> Vec<&'static str> {
    if roles.len() == Role::ALL.len() {
        return vec!["every process"];
    }
    roles
        .iter()
        .filter(|r| running.contains(r) || !r.is_process())
        .map(|r| process_name(*r, body))
        .collect()
}

/// The graph as text.
pub fn text(cfg: &GraphConfig, args: &LaunchArgs) -> String {
    let running = args.running();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "graph '{}' ({:?}, body {}, seed {}) from {}",
        args.graph,
        cfg.mode,
        cfg.body.name(),
        args.seed,
        args.config.display()
    );
    let _ = writeln!(s, "processes, in start order (stopped in reverse):");
    for role in args.processes() {
        let p = args.node(role, cfg.body, false, 1);
        let out = topology::output(role).map_or("-", |l| l.topic);
        let name = process_name(role, cfg.body);
        let program = match args.externals.get(name) {
            Some(e) => e.command.join(" "),
            None => format!("somnav-{name}"),
        };
        let _ = writeln!(
            s,
            "  {:<12} {:<19} writes {:<14} waits for {} reader(s)",
            name,
            program,
            out,
            if topology::output(role).is_some() {
                p.readers
            } else {
                0
            }
        );
    }
    for (name, e) in &args.externals {
        let list = |what: &str, v: &[&str]| {
            if v.is_empty() {
                String::new()
            } else {
                format!("; {what} {}", v.join(", "))
            }
        };
        let writes: Vec<&str> = e.writes.iter().map(String::as_str).collect();
        let _ = writeln!(
            s,
            "  {}{name} is a program of yours: {}{}{}",
            if e.node { "[[node]] " } else { "" },
            e.command.join(" "),
            list(if e.node { "reads" } else { "also reads" }, &e.reads),
            list("writes", &writes)
        );
    }
    let _ = writeln!(s, "topics:");
    for l in TOPOLOGY {
        let kind = match (l.pattern, l.per_step) {
            (Pattern::RequestResponse, _) => "request-response",
            (_, true) => "every step",
            _ => "now and then",
        };
        let mut readers: Vec<&str> = names(l.readers, cfg.body, &running);
        for (name, e) in &args.externals {
            if e.reads.contains(&l.topic) {
                readers.push(name.as_str());
            }
        }
        let _ = writeln!(
            s,
            "  {:<36} {:<16} {} -> {}",
            service_name(&args.graph, l.topic),
            kind,
            names(l.writers, cfg.body, &running).join(", "),
            readers.join(", ")
        );
    }
    for (name, e) in args.externals.iter().filter(|(_, e)| e.node) {
        for t in &e.writes {
            let _ = writeln!(
                s,
                "  {:<36} {:<16} {name} -> (a topic of its own)",
                service_name(&args.graph, t),
                "its own"
            );
        }
    }
    s
}

/// The graph as Graphviz `dot`: a node per process (and the launcher and clients), an edge
/// per topic from each writer to each reader; per-step edges bold.
pub fn dot(cfg: &GraphConfig, args: &LaunchArgs) -> String {
    let running = args.running();
    let mut s = String::new();
    let _ = writeln!(s, "digraph \"{}\" {{", args.graph);
    let _ = writeln!(s, "  rankdir=LR;");
    let _ = writeln!(s, "  node [shape=box, fontname=\"sans\"];");
    let shown: Vec<Role> = Role::ALL
        .into_iter()
        .filter(|r| running.contains(r) || *r == Role::Client)
        .collect();
    for r in &shown {
        let shape = if r.is_process() { "box" } else { "ellipse" };
        let _ = writeln!(s, "  \"{}\" [shape={shape}];", process_name(*r, cfg.body));
    }
    for (name, _) in args.externals.iter().filter(|(_, e)| e.node) {
        let _ = writeln!(s, "  \"{name}\" [shape=box, style=dashed];");
    }
    for (name, e) in &args.externals {
        for t in &e.reads {
            if let Some(l) = topology::link(t) {
                for w in l.writers.iter().filter(|w| shown.contains(w)) {
                    let _ = writeln!(
                        s,
                        "  \"{}\" -> \"{name}\" [label=\"{t}\", style=bold];",
                        process_name(*w, cfg.body)
                    );
                }
            }
        }
    }
    for l in TOPOLOGY {
        if l.writers.len() == Role::ALL.len() {
            // The event log: every process writes it; one edge from them all.
            let _ = writeln!(s, "  \"every process\" [shape=plaintext];");
            for r in l.readers.iter().filter(|r| shown.contains(r)) {
                let _ = writeln!(
                    s,
                    "  \"every process\" -> \"{}\" [label=\"{}\", style=dotted];",
                    process_name(*r, cfg.body),
                    l.topic
                );
            }
            continue;
        }
        for w in l.writers.iter().filter(|w| shown.contains(w)) {
            for r in l.readers.iter().filter(|r| shown.contains(r)) {
                let style = if l.per_step { "bold" } else { "dashed" };
                let _ = writeln!(
                    s,
                    "  \"{}\" -> \"{}\" [label=\"{}\", style={style}];",
                    process_name(*w, cfg.body),
                    process_name(*r, cfg.body),
                    l.topic
                );
            }
        }
    }
    s.push_str("}\n");
    s
}
