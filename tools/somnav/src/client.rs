//! The clients of a running graph: `somnav status` (its launcher's status messages) and
//! `somnav swap` (a request-response to its launcher).

use crate::graph_config::BodyKind;
use somnav_node::discovery::running_graphs;
use somnav_node::payload::{GraphStatus, MAX_PROCS};
use somnav_node::{Node, Role, swap};
use std::time::Duration;

/// The graph named, or the only one running.
fn the_graph(graph: Option<String>) -> anyhow::Result<String> {
    if let Some(g) = graph {
        return Ok(g);
    }
    let running = running_graphs()?;
    match running.as_slice() {
        [one] => Ok(one.clone()),
        [] => anyhow::bail!("no somnav graph is running (start one with somnav run)"),
        many => anyhow::bail!(
            "{} graphs are running ({}): name one with --graph",
            many.len(),
            many.join(", ")
        ),
    }
}

/// Asks the launcher of `graph` (or of the only running graph) to swap its body to `body`,
/// and prints its answer; an error if it refused or did not answer.
pub fn swap(body: BodyKind, graph: Option<String>) -> anyhow::Result<()> {
    let graph = the_graph(graph)?;
    let node = Node::open(
        &graph,
        &format!("swap-{}", std::process::id()),
        Role::Client,
    )?;
    let reply = swap::request(&node, body.tag(), Duration::from_secs(10))?;
    println!("graph {graph}: {}", reply.text());
    anyhow::ensure!(reply.done.is_yes(), "the launcher did not swap (see above)");
    Ok(())
}

/// Prints the status of the running graphs (or of `only`); `Ok(false)` if none answered.
pub fn status(only: Option<String>) -> anyhow::Result<bool> {
    let graphs = match only {
        Some(g) => vec![g],
        None => running_graphs()?,
    };
    let mut any = false;
    for g in graphs {
        let node = Node::open(&g, &format!("status-{}", std::process::id()), Role::Client)?;
        let inbox = node.subscriber::<GraphStatus>(1)?;
        // The launcher publishes twice a second.
        let Some(st) = inbox.recv_timeout(Duration::from_millis(1500))? else {
            println!("graph {g}: no status (no launcher running?)");
            continue;
        };
        any = true;
        println!(
            "graph {g}  launcher pid {}  up {:.1} s  step {}  {:.0} steps/s  collisions/100 {:.2}  reward {:+.3}  map {}  gaps {}",
            st.launcher_pid,
            st.uptime_s,
            st.step,
            st.steps_per_s,
            st.collisions_100,
            st.reward_100,
            st.map_size,
            st.gaps
        );
        if st.logger_steps > 0 {
            println!(
                "  logger: {} steps recorded, {} missed",
                st.logger_steps, st.logger_gaps
            );
        }
        println!(
            "  {:<12} {:>8} {:>9} {:>6}",
            "process", "pid", "restarts", "state"
        );
        for p in &st.procs[..(st.n_procs as usize).min(MAX_PROCS)] {
            let state = if p.alive.is_yes() { "up" } else { "down" };
            println!(
                "  {:<12} {:>8} {:>9} {:>6}",
                p.name(),
                p.pid,
                p.restarts,
                state
            );
        }
    }
    if !any {
        println!("no running somnav graph answered");
    }
    Ok(any)
}
