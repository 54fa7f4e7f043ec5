//! `somnav graph`: the plan a config runs, as people read it — its processes in start order
//! with the readers each waits for, and every topic with who writes and who reads it; as
//! text, or as Graphviz `dot`. Drawn from the plan alone, as the run starts it.

use crate::declared::topology;
use crate::plan::{Plan, PlannedNode};
use somnav_node::Role;
use somnav_node::port::service_name;
use somnav_node::topology::{Link, Pattern};
use std::fmt::Write;

/// The roles that run in `plan`: the launcher and the roles of its nodes.
fn running(plan: &Plan) -> Vec<Role> {
    let mut r = vec![Role::LAUNCHER];
    r.extend(plan.nodes.iter().map(|n| n.kind.role));
    r
}

/// The names of `roles` in `plan` (the body's process for the body role): those that run,
/// and the tools that look on (clients).
fn names(plan: &Plan, roles: &[Role], running: &[Role]) -> Vec<String> {
    roles
        .iter()
        .filter(|r| running.contains(r) || !r.is_process())
        .filter(|r| **r != Role::NODE)
        .map(|r| r.process_name(plan.body).to_string())
        .collect()
}

/// Who reads `l` in `plan`: its roles', and each node of the user's that reads it beside them.
fn readers(plan: &Plan, l: &Link, running: &[Role]) -> Vec<String> {
    let mut readers = names(plan, &l.readers, running);
    for n in user_nodes(plan) {
        if n.node.inputs.iter().any(|t| t == l.topic) && !readers.contains(&n.node.name) {
            readers.push(n.node.name.clone());
        }
    }
    readers
}

/// The nodes whose program is the user's, in a role's place or beside the graph.
fn user_nodes(plan: &Plan) -> impl Iterator<Item = &PlannedNode> {
    plan.nodes.iter().filter(|n| n.kind.external)
}

/// What a node is started as: the user's command, or `somnav-<name>`.
fn program(n: &PlannedNode) -> String {
    if n.kind.external {
        n.program.join(" ")
    } else {
        format!("somnav-{}", n.node.name)
    }
}

/// The plan as text.
pub fn text(plan: &Plan) -> String {
    let running = running(plan);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "graph '{}' ({:?}, body {}, seed {}) from {}",
        plan.graph,
        plan.mode,
        plan.body,
        plan.seed,
        plan.config.display()
    );
    let _ = writeln!(s, "processes, in start order (stopped in reverse):");
    for n in plan.nodes.iter().filter(|n| n.kind.role != Role::NODE) {
        let output = topology().output(n.kind.role);
        let _ = writeln!(
            s,
            "  {:<12} {:<19} writes {:<14} waits for {} reader(s)",
            n.node.name,
            program(n),
            output.map_or("-", |l| l.topic),
            if output.is_some() { n.node.readers } else { 0 }
        );
    }
    for n in user_nodes(plan) {
        let list = |what: &str, v: &[String]| {
            if v.is_empty() {
                String::new()
            } else {
                format!("; {what} {}", v.join(", "))
            }
        };
        let beside = n.kind.role == Role::NODE;
        let _ = writeln!(
            s,
            "  {}{} is a program of yours: {}{}{}",
            if beside { "[[node]] " } else { "" },
            n.node.name,
            n.program.join(" "),
            list("reads", &n.node.inputs),
            list("writes", if beside { &n.node.outputs } else { &[] })
        );
    }
    let _ = writeln!(s, "topics:");
    for l in &topology().links {
        let writers = if l.by_all {
            "every process".to_string()
        } else {
            names(plan, &l.writers, &running).join(", ")
        };
        let kind = match (l.pattern, l.per_step) {
            (Pattern::RequestResponse, _) => "request-response",
            (_, true) => "every step",
            _ => "now and then",
        };
        let _ = writeln!(
            s,
            "  {:<36} {:<16} {} -> {}",
            service_name(&plan.graph, l.topic),
            kind,
            writers,
            readers(plan, l, &running).join(", ")
        );
    }
    for n in user_nodes(plan).filter(|n| n.kind.role == Role::NODE) {
        for t in &n.node.outputs {
            let _ = writeln!(
                s,
                "  {:<36} {:<16} {} -> (a topic of its own)",
                service_name(&plan.graph, t),
                "its own",
                n.node.name
            );
        }
    }
    s
}

/// The plan as Graphviz `dot`: a node per process (and the launcher and clients), an edge
/// per topic from each writer to each reader; per-step edges bold.
pub fn dot(plan: &Plan) -> String {
    let running = running(plan);
    let mut s = String::new();
    let _ = writeln!(s, "digraph \"{}\" {{", plan.graph);
    let _ = writeln!(s, "  rankdir=LR;");
    let _ = writeln!(s, "  node [shape=box, fontname=\"sans\"];");
    let shown: Vec<Role> = topology()
        .roles()
        .into_iter()
        .filter(|r| *r != Role::NODE && (running.contains(r) || *r == Role::CLIENT))
        .collect();
    let name = |r: &Role| r.process_name(plan.body);
    for r in &shown {
        let shape = if r.is_process() { "box" } else { "ellipse" };
        let _ = writeln!(s, "  \"{}\" [shape={shape}];", name(r));
    }
    for n in user_nodes(plan).filter(|n| n.kind.role == Role::NODE) {
        let _ = writeln!(s, "  \"{}\" [shape=box, style=dashed];", n.node.name);
    }
    for n in user_nodes(plan) {
        for t in &n.node.inputs {
            let Some(l) = topology().link(t) else {
                continue;
            };
            if l.readers.contains(&n.kind.role) && n.kind.role != Role::NODE {
                continue; // its role's own input: drawn below
            }
            for w in l.writers.iter().filter(|w| shown.contains(w)) {
                let _ = writeln!(
                    s,
                    "  \"{}\" -> \"{}\" [label=\"{t}\", style=bold];",
                    name(w),
                    n.node.name
                );
            }
        }
    }
    for l in &topology().links {
        if l.by_all {
            // The event log: every process writes it; one edge from them all.
            let _ = writeln!(s, "  \"every process\" [shape=plaintext];");
            for r in l.readers.iter().filter(|r| shown.contains(r)) {
                let _ = writeln!(
                    s,
                    "  \"every process\" -> \"{}\" [label=\"{}\", style=dotted];",
                    name(r),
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
                    name(w),
                    name(r),
                    l.topic
                );
            }
        }
    }
    s.push_str("}\n");
    s
}
