//! A graph's seats for its tools on one host: a monitor (`somnav echo`, `hz`, `top`) or a
//! client asking (`somnav set`, `get`, `swap`, `status`) takes one before it opens a port,
//! and every service of the graph holds [`SEATS`] ports beyond the graph's own. So no tool,
//! however many run, takes a slot a process of the graph needs (five `somnav echo action`
//! and a new one every 50 ms had taken the motor's, whose restarts then failed), and no
//! client meets an iceoryx2 limit (200 `somnav set` at once had met *"ExceedsMaxNumberOfNodes"*):
//! a monitor beyond the seats is refused, a client waits for one.
//!
//! A seat is a listener of an event service of its own (`somnav-seats/<graph>/<kind>`,
//! outside the graph's names, so no bridge carries it to another host), as many listeners as
//! seats: a process that dies leaves its seat to the next node's cleanup of dead nodes.

use super::{IpcError, Node, Svc};
use crate::payload::{CLIENT_SEATS, MONITOR_SEATS, SEATS};
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

/// The kind of seat a tool takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Seat {
    /// A monitor, which reads for as long as it runs: refused when every seat is taken.
    Monitor,
    /// A client, which asks and is answered: waits for a seat.
    Client,
}

impl Seat {
    /// How many of the kind a host seats.
    pub fn count(self) -> usize {
        match self {
            Seat::Monitor => MONITOR_SEATS,
            Seat::Client => CLIENT_SEATS,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Seat::Monitor => "monitor",
            Seat::Client => "client",
        }
    }
}

/// A seat held: its service and listener, given back when the node goes.
pub(super) struct Held {
    _listener: iceoryx2::port::listener::Listener<Svc>,
    _service: iceoryx2::service::port_factory::event::PortFactory<Svc>,
}

/// How long a client waits for a seat: time for many asks before it (each is answered
/// within a step or two), not for a graph that does not answer.
pub const SEAT_WAIT: Duration = Duration::from_secs(60);

/// Nodes the seats' service holds at once: those seated and those trying (more are told
/// the seats are taken, and try again).
const TRYING: usize = 8 * SEATS;

impl Node {
    /// Takes a seat of `kind` for this tool, waiting up to `wait` for one to free (none for
    /// a monitor: it is refused at once); an error that says how many are taken and what to
    /// do. A node takes one seat; asking again keeps it.
    pub fn seat(&self, kind: Seat, wait: Duration) -> Result<(), IpcError> {
        if self.seat.get().is_some() {
            return Ok(());
        }
        let t0 = Instant::now();
        // Tries spread over time and over the tools waiting (by pid), 5-100 ms apart.
        let mut pause = Duration::from_millis(5 + u64::from(std::process::id() % 7));
        loop {
            match self.try_seat(kind)? {
                Some(held) => {
                    let _ = self.seat.set(held);
                    return Ok(());
                }
                None if t0.elapsed() < wait && !self.stopping() => {
                    std::thread::sleep(pause);
                    pause = (pause * 2).min(Duration::from_millis(100));
                    self.node.try_cleanup_dead_nodes();
                }
                None => return Err(IpcError(full(kind, &self.graph, wait))),
            }
        }
    }

    /// A seat if one is free now; `None` if all are taken (or too many are trying).
    fn try_seat(&self, kind: Seat) -> Result<Option<Held>, IpcError> {
        let name = format!("somnav-seats/{}/{}", self.graph, kind.name());
        let sn: ServiceName = name
            .as_str()
            .try_into()
            .map_err(|e| super::err("invalid service name", &name, e))?;
        let service = match self
            .node
            .service_builder(&sn)
            .event()
            .max_listeners(kind.count())
            .max_notifiers(1)
            .max_nodes(TRYING)
            .open_or_create()
        {
            Ok(s) => s,
            Err(e) if format!("{e:?}").contains("ExceedsMax") => return Ok(None),
            // Made by another tool at this moment: try again.
            Err(e) if format!("{e:?}").contains("InCreation") => return Ok(None),
            Err(e) => return Err(super::err("cannot open the seats", &name, e)),
        };
        match service.listener_builder().create() {
            Ok(listener) => Ok(Some(Held {
                _listener: listener,
                _service: service,
            })),
            Err(e) if format!("{e:?}").contains("ExceedsMax") => Ok(None),
            Err(e) => Err(super::err("cannot take a seat of", &name, e)),
        }
    }
}

/// Why a tool got no seat, and what to do.
fn full(kind: Seat, graph: &str, wait: Duration) -> String {
    match kind {
        Seat::Monitor => format!(
            "graph '{graph}' has {} monitors on this host already (somnav echo, hz, top): \
             close one first; the graph's own processes keep their ports",
            kind.count()
        ),
        Seat::Client => format!(
            "graph '{graph}': all {} client seats on this host stayed taken for {} s (other \
             somnav set, get, swap or status asking at once): nothing was asked; ask again",
            kind.count(),
            wait.as_secs()
        ),
    }
}
