//! The clients of a running graph: `somnav status` (its launcher's status messages) and
//! `somnav swap` (a request-response to its launcher).

use somnav_node::discovery::running_graphs;
use somnav_node::payload::BodyKind;
use somnav_node::payload::{GraphStatus, LinkStatus, MAX_PROCS, Payload};
use somnav_node::port::{SEAT_WAIT, Seat};
use somnav_node::{Inbox, Node, Role, swap};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// The graph named, or the only one running.
pub(crate) fn the_graph(graph: Option<String>) -> anyhow::Result<String> {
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

/// `somnav swap`'s words, `[ROBOT] BODY`: the robot (none: the lone robot) and the body.
fn swap_words(what: &[String]) -> anyhow::Result<(Option<&str>, BodyKind)> {
    let (robot, body) = match what {
        [body] => (None, body),
        [robot, body] => (Some(robot.as_str()), body),
        _ => anyhow::bail!(
            "somnav swap [ROBOT] BODY: give the body (sim, khepera), after the fleet's robot it is for"
        ),
    };
    let body = <BodyKind as clap::ValueEnum>::from_str(body, true).map_err(|_| {
        anyhow::anyhow!("somnav swap: {body:?} is no body; swap to sim or khepera (a fleet's robot is named first: somnav swap b khepera)")
    })?;
    Ok((robot, body))
}

/// Asks the launcher of `graph` (or of the only running graph) to put the robot `what`
/// names (`[ROBOT] BODY`) in the body it names, and prints its answer; an error if it
/// refused or did not answer.
pub fn swap(what: &[String], graph: Option<String>) -> anyhow::Result<()> {
    let (robot, body) = swap_words(what)?;
    let graph = the_graph(graph)?;
    let (done, text) = ask_swap(robot, body, &graph)?;
    println!("graph {graph}: {text}");
    anyhow::ensure!(done, "the launcher did not swap (see above)");
    Ok(())
}

/// Asks the launcher of `graph` to put robot `robot` (none: the lone robot) in `body`:
/// whether it did, and its answer.
pub fn ask_swap(
    robot: Option<&str>,
    body: BodyKind,
    graph: &str,
) -> anyhow::Result<(bool, String)> {
    let node = Node::open(graph, &format!("swap-{}", std::process::id()), Role::CLIENT)?;
    node.seat(Seat::Client, SEAT_WAIT)?;
    let reply = swap::request(&node, robot, body, Duration::from_secs(10))?;
    Ok((reply.done.is_yes(), reply.text().to_string()))
}

/// Prints the status of the running graphs (or of `only`); `Ok(false)` if none answered.
/// A graph on several hosts shows every host's part (their launchers' status crosses the
/// bridges like any service of the graph) and each host's link.
pub fn status(only: Option<String>) -> anyhow::Result<bool> {
    let graphs = match only {
        Some(g) => vec![g],
        None => running_graphs()?,
    };
    let mut any = false;
    for g in graphs {
        let node = Node::open(&g, &format!("status-{}", std::process::id()), Role::CLIENT)?;
        node.seat(Seat::Client, SEAT_WAIT)?;
        let inbox = node.subscriber::<GraphStatus>(8)?;
        let links = node.subscriber::<LinkStatus>(8)?;
        // Each launcher publishes twice a second, each bridge at least once a second.
        let parts = gather(&inbox, Duration::from_millis(1200), |s| {
            (s.host().to_string(), s.launcher_pid)
        })?;
        if parts.is_empty() {
            println!("graph {g}: no status (no launcher running?)");
            continue;
        }
        any = true;
        for st in parts.values() {
            print_part(&g, st);
        }
        let links = gather(&links, Duration::from_millis(100), |l| l.host().to_string())?;
        for l in links.values() {
            print_link(l);
        }
    }
    if !any {
        println!("no running somnav graph answered");
    }
    Ok(any)
}

/// The latest message of each sender (by `key`) that arrives within `wait`.
fn gather<T: Payload, K: Ord>(
    inbox: &Inbox<T>,
    wait: Duration,
    key: impl Fn(&T) -> K,
) -> anyhow::Result<BTreeMap<K, T>> {
    let mut latest = BTreeMap::new();
    let until = Instant::now() + wait;
    while let Some(left) = until.checked_duration_since(Instant::now()) {
        match inbox.recv_timeout(left)? {
            Some(m) => {
                latest.insert(key(&m), m);
            }
            None => break,
        }
    }
    Ok(latest)
}

/// One launcher's part of the graph.
fn print_part(g: &str, st: &GraphStatus) {
    let host = match st.host() {
        "" => String::new(),
        h => format!("  host {h}"),
    };
    println!(
        "graph {g}{host}  launcher pid {}  up {:.1} s  step {}  {:.0} steps/s  collisions/100 {:.2}  reward {:+.3}  map {}  gaps {}",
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
    let robots = st.robots();
    if !robots.is_empty() {
        println!(
            "  {:<10} {:>7} {:>8} {:>7} {:>15} {:>8} {:>8}",
            "robot", "body", "step", "missing", "collisions/100", "reward", "forward"
        );
        for r in robots {
            println!(
                "  {:<10} {:>7} {:>8} {:>7} {:>15.2} {:>+8.3} {:>8.2}",
                r.name(),
                r.body_shown(),
                r.step,
                r.missing,
                r.collisions_100,
                r.reward_100,
                r.forward_100
            );
        }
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

/// One host's link, as its bridge reports it.
fn print_link(l: &LinkStatus) {
    let peer = match l.peer() {
        "" => "(no peer yet)",
        p => p,
    };
    if l.up.is_yes() {
        println!(
            "  link {} -> {peer}: up {:.1} s, round trip {:.2} ms (median {:.2} ms), down {} times",
            l.host(),
            l.since_ms as f64 / 1e3,
            f64::from(l.rtt_us) / 1e3,
            f64::from(l.rtt_median_us) / 1e3,
            l.downs
        );
    } else {
        println!(
            "  link {} -> {peer}: DOWN for {:.1} s, down {} times",
            l.host(),
            l.since_ms as f64 / 1e3,
            l.downs
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn swap_takes_a_body_or_a_fleets_robot_and_a_body() {
        let words = |w: &[&str]| {
            swap_words(&w.iter().map(|s| s.to_string()).collect::<Vec<_>>())
                .map(|(r, b)| (r.map(str::to_string), b))
        };
        assert_eq!(words(&["khepera"]).unwrap(), (None, BodyKind::KHEPERA));
        assert_eq!(
            words(&["b", "sim"]).unwrap(),
            (Some("b".into()), BodyKind::SIM)
        );
        let e = words(&["b", "robot"]).unwrap_err().to_string();
        assert!(
            e.contains("\"robot\" is no body") && e.contains("somnav swap b khepera"),
            "{e}"
        );
        assert!(words(&["a", "b", "sim"]).is_err());
    }
}
