//! Seeing into a running graph: `somnav top` (every process's health and every topic's
//! flow, on either host, with the controls at hand), `somnav top --once [--json]` (one
//! snapshot for scripts), `somnav echo` and `somnav hz` (one topic's messages and rate).

pub mod echo;
pub mod tui;
pub mod view;

use crate::client::the_graph;
use std::time::Duration;
use view::{Snapshot, Watch};

/// How long `--once` listens: a second of reports (four per process) and two statuses.
const ONCE: Duration = Duration::from_millis(1300);

/// `somnav top`: the terminal UI, or with `once` one snapshot (JSON with `json`).
pub fn top(graph: Option<String>, once: bool, json: bool) -> anyhow::Result<()> {
    let graph = the_graph(graph)?;
    let mut watch = Watch::open(&graph)?;
    if !once {
        return tui::run(watch);
    }
    watch.gather(ONCE)?;
    let snap = watch.snapshot();
    anyhow::ensure!(
        !snap.hosts.is_empty() || !snap.processes.is_empty(),
        "graph '{graph}': no launcher and no process answered within {:.1} s (is it running? \
         somnav status lists those that are)",
        ONCE.as_secs_f64()
    );
    if json {
        let doc = serde_json::json!({ "snapshot": snap, "curves": watch.curves() });
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        for line in table(&snap, usize::MAX) {
            println!("{line}");
        }
    }
    Ok(())
}

/// `somnav echo` / `somnav hz`.
pub fn tap(graph: Option<String>, topic: &str, tap: echo::Tap) -> anyhow::Result<()> {
    echo::run(&the_graph(graph)?, topic, tap)
}

/// The processes table's columns, in the terminal UI and in `--once`'s text.
pub const PROCESS_COLUMNS: [&str; 11] = [
    "host",
    "process",
    "pid",
    "state",
    "rst",
    "cpu%",
    "rss MiB",
    "step",
    "hop 1 s µs",
    "hop run µs",
    "wait",
];

/// A figure or a dash for one that is missing.
fn or_dash<T>(v: Option<T>, f: impl Fn(T) -> String) -> String {
    v.map_or_else(|| "-".into(), f)
}

/// A fleet's robots, a line each under a header (none for one robot): what each has learnt.
pub fn robot_lines(s: &Snapshot) -> Vec<String> {
    if s.robots.is_empty() {
        return Vec::new();
    }
    let mut out = vec![format!(
        "{:<10} {:<8} {:>8} {:>8} {:>15} {:>8} {:>8}",
        "robot", "body", "step", "missing", "collisions/100", "reward", "forward"
    )];
    for r in &s.robots {
        out.push(format!(
            "{:<10} {:<8} {:>8} {:>8} {:>15.2} {:>+8.3} {:>7.0}%",
            r.name,
            r.body,
            r.step,
            r.missing,
            r.collisions_100,
            r.reward_100,
            r.forward_100 * 100.0
        ));
    }
    out
}

/// The snapshot as plain lines, `width` columns at most: the processes and topics as
/// tables, or one short line per process on a terminal under 80 columns.
pub fn table(s: &Snapshot, width: usize) -> Vec<String> {
    let mut out = Vec::new();
    for h in &s.hosts {
        let host = if h.host.is_empty() {
            String::new()
        } else {
            format!(" host {}", h.host)
        };
        out.push(format!(
            "graph {}{host}: step {}  {:.0} steps/s  step time {}  collisions/100 {:.2}  reward {:+.3}  map {}  T {:.3}  forward {:.0} %",
            s.graph,
            h.step,
            h.steps_per_s,
            or_dash(h.step_time_us, |us| format!("{us:.0} µs")),
            h.collisions_100,
            h.reward_100,
            h.map_size,
            h.temperature,
            h.forward_100 * 100.0
        ));
    }
    out.extend(robot_lines(s));
    let narrow = width < 80;
    if narrow {
        for p in &s.processes {
            out.push(format!(
                "{} {} {}% {}",
                p.name,
                p.state,
                or_dash(p.cpu_pct, |c| format!("{c:.0}")),
                or_dash(p.hop.as_ref(), |h| format!("{:.0}µs", h.p50_us)),
            ));
        }
    } else {
        let c = PROCESS_COLUMNS;
        out.push(format!(
            "{:<8} {:<12} {:>7} {:<18} {:>4} {:>6} {:>7} {:>8} {:>17} {:>17}  {}",
            c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10]
        ));
        for p in &s.processes {
            out.push(format!(
                "{:<8} {:<12} {:>7} {:<18} {:>4} {:>6} {:>7} {:>8} {:>17} {:>17}  {}",
                p.host,
                p.name,
                p.pid,
                p.state,
                p.restarts,
                or_dash(p.cpu_pct, |c| format!("{c:.1}")),
                or_dash(p.rss_kib, |k| format!("{:.1}", k as f64 / 1024.0)),
                or_dash(p.step, |s| s.to_string()),
                or_dash(p.hop.as_ref(), |h| format!(
                    "{:.0}/{:.0} µs",
                    h.p50_us, h.p99_us
                )),
                or_dash(p.hop.as_ref(), |h| format!(
                    "{:.0}/{:.0} µs",
                    h.run_p50_us, h.run_p99_us
                )),
                p.wait.as_deref().unwrap_or("-"),
            ));
        }
        out.push(format!(
            "{:<14} {:<22} {:<40} {:>9} {:>9} {:>8}",
            "topic", "writer", "readers", "msgs/s", "deepest", "missed"
        ));
        for t in &s.topics {
            out.push(format!(
                "{:<14} {:<22} {:<40} {:>9} {:>9} {:>8}",
                t.topic,
                t.writers.join(","),
                t.readers.join(","),
                or_dash(t.msgs_per_s, |r| format!("{r:.1}")),
                if t.readers.is_empty() {
                    "-".into()
                } else {
                    format!("{}/{}", t.deepest, t.buffer)
                },
                t.missed
            ));
        }
    }
    for l in &s.links {
        out.push(format!(
            "link {} -> {}: {}  rtt {}/{} µs (median/p99)  down {} times  for {:.1} s",
            l.host,
            if l.peer.is_empty() { "?" } else { &l.peer },
            if l.up { "up" } else { "DOWN" },
            l.rtt_median_us,
            l.rtt_p99_us,
            l.downs,
            l.since_ms as f64 / 1000.0
        ));
    }
    out.into_iter()
        .map(|l| l.chars().take(width).collect())
        .collect()
}
