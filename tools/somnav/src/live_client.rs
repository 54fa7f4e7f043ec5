//! `somnav set` and `somnav get`: a client's ask on the graph's `change` topic to the
//! launcher of this machine, and its answer (see `run/live_desk.rs` for the launcher's end).

use crate::client::the_graph;
use crate::replay_config::config_value;
use somnav_node::discovery::launcher_pid;
use somnav_node::payload::{LiveChange, LiveKind, Payload};
use somnav_node::port::{SEAT_WAIT, Seat};
use somnav_node::{Inbox, Node, Outbox, Role};
use std::time::{Duration, Instant};

/// How long a client waits for the launcher's answer: more than the launcher waits for the
/// owners, so the answer says why.
const ANSWER_WITHIN: Duration = Duration::from_secs(12);

/// A client's ports on the graph, and the launcher it asks.
struct Asker {
    node: Node,
    inbox: Inbox<LiveChange>,
    out: Outbox<LiveChange>,
    graph: String,
    launcher: u32,
}

impl Asker {
    fn open(graph: Option<String>, what: &str) -> anyhow::Result<Asker> {
        let graph = the_graph(graph)?;
        let Some(launcher) = launcher_pid(&graph)? else {
            anyhow::bail!(
                "graph '{graph}' is not running on this machine (somnav status lists those \
                 that are): nothing was {what}"
            );
        };
        let node = Node::open(
            &graph,
            &format!("live-{}", std::process::id()),
            Role::CLIENT,
        )?;
        node.seat(Seat::Client, SEAT_WAIT)?;
        Ok(Asker {
            inbox: node.reader(LiveChange::MAX_BUFFER)?,
            out: node.publisher()?,
            node,
            graph,
            launcher,
        })
    }

    /// Sends `ask` and takes the messages about it until the ANSWER: the VALUEs before it
    /// and the answer.
    fn ask(&self, mut ask: LiveChange) -> anyhow::Result<(Vec<LiveChange>, LiveChange)> {
        ask.to_pid = self.launcher;
        self.out.send(ask)?;
        let t0 = Instant::now();
        let mut values = Vec::new();
        while t0.elapsed() < ANSWER_WITHIN && !self.node.stopping() {
            let Some(m) = self.inbox.recv_timeout(Duration::from_millis(20))? else {
                continue;
            };
            if m.id != ask.id {
                continue;
            }
            match m.kind {
                LiveKind::VALUE => values.push(m),
                LiveKind::ANSWER => return Ok((values, m)),
                _ => {}
            }
        }
        anyhow::bail!(
            "graph '{}': its launcher (pid {}) did not answer within {} s; the change may \
             or may not apply (somnav get shows what holds)",
            self.graph,
            self.launcher,
            ANSWER_WITHIN.as_secs()
        )
    }
}

/// A new id for an ask of this client: its pid, and a count begun at the clock's
/// milliseconds, so neither a second ask of one monitor nor a later process that gets the
/// same pid reuses one (the launcher orders the change under the ask's id).
fn ask_id() -> u64 {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    let ms = (somnav_node::payload::stamp_now() / 1_000_000) as u32;
    u64::from(std::process::id()) << 32 | u64::from(ms.wrapping_add(n))
}

/// Asks the launcher to change `key` to `value` (as the config writes it) from step `at`
/// (default: the next step every owner can make); prints its answer; an error if refused.
pub fn set(key: &str, value: &str, at: Option<u64>, graph: Option<String>) -> anyhow::Result<()> {
    let (graph, answer) = ask_set(key, value, at, graph)?;
    println!("graph {graph}: {key} = {value}: {}", answer.text());
    // Owners that did not answer in time (a graph held, or paced slower than the wait): not
    // a refusal, the change may still apply.
    anyhow::ensure!(
        answer.done.is_yes() || answer.count > 0,
        "the change was refused (see above)"
    );
    anyhow::ensure!(
        answer.done.is_yes(),
        "no answer from {} of its owners in time: not refused, it may still apply; `somnav get \
         {key}` shows what holds",
        answer.count
    );
    Ok(())
}

/// The change of [`set`], answered in a line (`applied from step N`, `queued: …`); an error
/// with the reason if refused (the monitor's `f` and `p` keys).
pub fn change(key: &str, value: &str, graph: &str) -> anyhow::Result<String> {
    let (_, answer) = ask_set(key, value, None, Some(graph.to_string()))?;
    anyhow::ensure!(answer.done.is_yes(), "{}", answer.text());
    Ok(answer.text().to_string())
}

/// The world file a `world` change names (a path, quoted or not, from the asker's working
/// folder), made absolute: the launcher and the simulator may run elsewhere.
fn world_file(value: &str) -> anyhow::Result<serde_json::Value> {
    let path = match config_value(value) {
        Ok(toml::Value::String(s)) => s,
        _ => value.to_string(),
    };
    let abs = std::fs::canonicalize(&path).map_err(|e| {
        anyhow::anyhow!(
            "world = {value}: cannot find that world file from here ({e}); give its path"
        )
    })?;
    Ok(serde_json::Value::String(abs.display().to_string()))
}

/// Asks for the change and takes the launcher's answer.
fn ask_set(
    key: &str,
    value: &str,
    at: Option<u64>,
    graph: Option<String>,
) -> anyhow::Result<(String, LiveChange)> {
    let a = Asker::open(graph, "changed")?;
    let json = if key == somnav_sim::WORLD.name {
        world_file(value)?
    } else {
        serde_json::to_value(config_value(value).map_err(|why| anyhow::anyhow!("{key}: {why}"))?)?
    };
    let mut ask = LiveChange::new(LiveKind::SET, ask_id(), "somnav set", "");
    anyhow::ensure!(
        ask.set_change(key, &json.to_string()),
        "{key} = {value}: too long for a live change (key {} bytes, value {} bytes at most)",
        somnav_node::payload::LIVE_KEY,
        somnav_node::payload::LIVE_VALUE
    );
    if let Some(step) = at {
        somnav_node::schedule::check_step(step).map_err(|why| anyhow::anyhow!("--at {why}"))?;
    }
    ask.at = at.unwrap_or(0);
    let (_, answer) = a.ask(ask)?;
    Ok((a.graph, answer))
}

/// Asks the launcher of this machine for every process's checkpoint now (`somnav top`'s
/// `c`): its answer, who was asked.
pub fn checkpoints(graph: &str) -> anyhow::Result<String> {
    let a = Asker::open(Some(graph.to_string()), "asked")?;
    let ask = LiveChange::new(LiveKind::CHECKPOINT, ask_id(), "somnav top", "");
    let (_, answer) = a.ask(ask)?;
    anyhow::ensure!(answer.done.is_yes(), "{}", answer.text());
    Ok(answer.text().to_string())
}

/// The value of the live key `key` now, as the config writes it (the monitor's `f` key).
pub fn value_of(key: &str, graph: &str) -> anyhow::Result<String> {
    let (_, values) = ask_get(Some(key), Some(graph.to_string()))?;
    values
        .iter()
        .find(|v| v.key() == key)
        .map(|v| v.value().to_string())
        .ok_or_else(|| anyhow::anyhow!("graph '{graph}' has no live key {key}"))
}

/// Lists the live keys under `key` (every one without it) with their values and origins.
pub fn get(key: Option<&str>, graph: Option<String>) -> anyhow::Result<()> {
    let (answer, values) = ask_get(key, graph)?;
    println!("graph {} at step {}:", answer.0, answer.1);
    let width = values.iter().map(|v| v.key().len()).max().unwrap_or(0);
    for v in &values {
        println!("  {:<width$}  {:<24}  {}", v.key(), v.value(), v.text());
    }
    Ok(())
}

/// The live keys under `key` with their values: ((graph, step of the answer), values).
fn ask_get(
    key: Option<&str>,
    graph: Option<String>,
) -> anyhow::Result<((String, u64), Vec<LiveChange>)> {
    let a = Asker::open(graph, "asked")?;
    let mut ask = LiveChange::new(LiveKind::GET, ask_id(), "somnav get", "");
    ask.set_change(key.unwrap_or(""), "");
    let (values, answer) = a.ask(ask)?;
    anyhow::ensure!(answer.done.is_yes(), "{}", answer.text());
    anyhow::ensure!(
        values.len() == answer.count as usize,
        "graph '{}': {} of the {} values came (the client's buffer overflowed?); ask again",
        a.graph,
        values.len(),
        answer.count
    );
    Ok(((a.graph, answer.step), values))
}
