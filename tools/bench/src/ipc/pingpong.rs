//! The floor: one iceoryx2 hop between two processes, over the same ports and the same wait
//! strategies the graph uses. The ping side sends, waits for the answer, and times the round
//! trip; a hop is half of it.

use iceoryx2::prelude::ZeroCopySend;
use somnav_node::Node;
use somnav_node::Role;
use somnav_node::payload::Payload;
use somnav_node::wait::Wait;
use std::process::Command;
use std::time::{Duration, Instant};

/// The ping of the ping-pong.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("somnav::bench::Ping@1")]
#[repr(C)]
struct Ping {
    step: u64,
}

/// Its answer.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("somnav::bench::Pong@1")]
#[repr(C)]
struct Pong {
    step: u64,
}

impl Payload for Ping {
    const TOPIC: &'static str = "ping";
}
impl Payload for Pong {
    const TOPIC: &'static str = "pong";
}

/// The answering process: sends back every ping until the last one (step = u64::MAX),
/// waiting as `wait` says.
pub fn pong(graph: &str, wait: Wait) -> anyhow::Result<()> {
    let node = Node::open(graph, "pong", Role::CLIENT)?;
    let inbox = node.subscriber::<Ping>(4)?;
    let outbox = node.publisher::<Pong>()?;
    outbox.wait_for_subscribers(1, &node, std::time::Duration::from_secs(60))?;
    while !node.stopping() {
        if let Some(p) = inbox.wait_recv(&wait, Duration::from_millis(100))? {
            if p.step == u64::MAX {
                break;
            }
            outbox.send(Pong { step: p.step })?;
        }
    }
    Ok(())
}

/// One-way hop times of `n` round trips with both sides waiting as `wait` says, µs; and the
/// CPU seconds both processes used per 1000 round trips.
pub fn run(n: u64, wait: Wait) -> anyhow::Result<(Vec<f64>, f64)> {
    let graph = format!("bench{}", std::process::id());
    let node = Node::open(&graph, "ping", Role::CLIENT)?;
    let inbox = node.subscriber::<Pong>(4)?;
    let outbox = node.publisher::<Ping>()?;
    let mut child = Command::new(std::env::current_exe()?)
        .args(["pong", "--graph", &graph, "--wait", &super::wait_arg(&wait)])
        .spawn()?;
    outbox.wait_for_subscribers(1, &node, std::time::Duration::from_secs(60))?;
    let mut hops = Vec::with_capacity(n as usize);
    let warmup = 1000;
    let mut cpu_at_start = 0.0;
    for step in 0..n + warmup {
        if step == warmup {
            cpu_at_start = super::cpu_of(&[std::process::id(), child.id()]);
        }
        let t = Instant::now();
        outbox.send(Ping { step })?;
        loop {
            match inbox.wait_recv(&wait, Duration::from_secs(2))? {
                Some(p) if p.step == step => break,
                Some(_) => continue,
                None => anyhow::bail!("the pong process stopped answering"),
            }
        }
        if step >= warmup {
            hops.push(t.elapsed().as_secs_f64() * 1e6 / 2.0);
        }
    }
    let cpu = super::cpu_of(&[std::process::id(), child.id()]) - cpu_at_start;
    outbox.send(Ping { step: u64::MAX })?;
    child.wait()?;
    Ok((hops, cpu * 1000.0 / n as f64))
}
