//! The one place that opens iceoryx2: a node and its ports with the graph's QoS. A port opens
//! only where its process's declaration (a tool's: the topology table) lists it.
//!
//! Each topic is a publish-subscribe service for the data and an event service to wake the
//! reader: a process sleeps in the listener until a peer notifies it, after polling for as
//! long as the graph's [`crate::wait`] strategy says.

use crate::declare::Player;
use crate::payload::{
    CLIENT_SEATS, Event, LAYOUT_VERSION, MAX_NODES, MAX_SUBSCRIBERS, Payload, SEATS,
};
use crate::role::Role;
use crate::stats::{PortCount, Report};
use crate::topology;
use crate::wait::{Cadence, Phases, Wait};
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::FileDescriptorBased;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use std::cell::{Cell, OnceCell, RefCell};
use std::fmt::Debug;
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

mod domain;
mod events;
mod report;
mod seat;
mod stop;
pub use domain::{Domain, Site, domain, iceoryx2_config_fault, set_site, site};
use events::EventWire;
pub use events::Events;
pub use seat::{SEAT_WAIT, Seat};
pub use stop::{
    CLOSE_GRACE_ENV, DEFAULT_CLOSE_GRACE, EXIT_FORCED, close_grace, parse_close_grace,
    request_stop, stop_requested,
};
use stop::{launcher, launcher_gone, stop_flag};

/// The iceoryx2 service flavour: inter-process, single-threaded ports.
pub type Svc = ipc::Service;

/// Checks a graph name: it prefixes every service (`somnav/<name>/...`) and names lock files,
/// so letters, digits, `-` and `_` only, 1-64 of them.
pub fn graph_name(name: &str) -> Result<(), String> {
    let ok = |c: char| c.is_ascii_alphanumeric() || c == '-' || c == '_';
    if (1..=64).contains(&name.len()) && name.chars().all(ok) {
        Ok(())
    } else {
        Err(format!(
            "name: '{name}' is no graph name; use 1-64 letters, digits, '-' or '_'"
        ))
    }
}

/// The service name of a topic in graph `graph`: `somnav/<graph>/<topic>`.
pub fn service_name(graph: &str, topic: &str) -> String {
    format!("somnav/{graph}/{topic}")
}

/// Why a port or the loop failed; the message names the service and what to do.
#[derive(Debug)]
pub struct IpcError(pub String);

impl std::fmt::Display for IpcError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for IpcError {}

pub(crate) fn err(what: &str, name: &str, e: impl Debug) -> IpcError {
    IpcError(format!("{what} '{name}': {e:?}"))
}

/// iceoryx2 logs a warning about its missing config file unless told its level first.
pub(crate) fn quiet() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| set_log_level_from_env_or(LogLevel::Error));
}

/// The environment variable naming the iceoryx2 config — the domain — of a launcher or a
/// client started by hand (two hosts on one machine are two domains). A process of the
/// graph never reads it: its node names its domain ([`Site`]).
pub const ICEORYX2_CONFIG_ENV: &str = "SOMNAV_ICEORYX2_CONFIG";

/// The environment variable naming the host of a client started by hand on one host of a
/// graph on several machines; a process of the graph has its host from its node.
pub const HOST_ENV: &str = "SOMNAV_HOST";

impl Drop for Node {
    /// An orphan says why it stopped, where its launcher said it before: on stderr (which
    /// may block on a pipe nobody reads; then [`close_grace`] ends it).
    fn drop(&mut self) {
        if launcher_gone(launcher()) {
            eprintln!(
                "somnav: {} of graph {}: its launcher is gone; stopped",
                self.name, self.graph
            );
        }
    }
}

/// One process's node in one graph.
pub struct Node {
    node: iceoryx2::node::Node<Svc>,
    graph: String,
    name: String,
    player: Player,
    host: String,
    stop: Arc<AtomicBool>,
    /// The process's one writer of the event log, shared by all its [`Events`] (one count).
    events: OnceCell<Rc<EventWire>>,
    /// Its ports' counts and hop times, for its reports ([`Node::report`]).
    pub(crate) report: RefCell<Report>,
    /// The tool's seat it holds, if it took one ([`Node::seat`]).
    seat: OnceCell<seat::Held>,
}

impl Node {
    /// Opens the node `name` of graph `graph`, played by `player` (a process's declaration,
    /// or a tool's role), with our own signal handling (iceoryx2's would swallow Ctrl-C),
    /// and removes what dead nodes left behind.
    pub fn open(graph: &str, name: &str, player: impl Into<Player>) -> Result<Node, IpcError> {
        let player = player.into();
        domain()?;
        let stop = stop_flag().clone();
        let node_name = format!("{graph}/{name}");
        let nn: NodeName = node_name
            .as_str()
            .try_into()
            .map_err(|e| err("invalid node name", &node_name, e))?;
        domain::node_counter_is_ours()?;
        let node = NodeBuilder::new()
            .name(&nn)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| {
                let mut e = err("cannot create node", &node_name, e);
                e.0.push_str(&domain::counter_hint());
                e
            })?;
        domain::seal_node_counter();
        node.try_cleanup_dead_nodes();
        Ok(Node {
            node,
            graph: graph.to_string(),
            name: name.to_string(),
            player,
            host: site().map_or_else(
                || std::env::var(HOST_ENV).unwrap_or_default(),
                |c| c.host.clone(),
            ),
            stop,
            events: OnceCell::new(),
            report: RefCell::new(Report::new(Instant::now())),
            seat: OnceCell::new(),
        })
    }

    /// This process's host in a graph on several ([`Site`]); empty on one machine.
    pub fn host(&self) -> &str {
        &self.host
    }

    /// The graph's name.
    pub fn graph(&self) -> &str {
        &self.graph
    }

    /// The node's name within the graph (the process name: `sim`, `q-learner`, ...).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Its role.
    pub fn role(&self) -> Role {
        self.player.role()
    }

    /// Why a port of `topic` (a reader if `reading`) may not open here: neither its process's
    /// declaration nor the topology table (for a tool, or the event log anyone writes)
    /// lists it.
    pub fn may(&self, topic: &str, reading: bool) -> Result<(), IpcError> {
        let role = self.role();
        let declared = match self.player {
            Player::Process(d) => d.declares(topic, reading),
            Player::Tool(_) => false,
        };
        if declared || topology::tool_may(role, topic, reading) {
            return Ok(());
        }
        let side = if reading { "read" } else { "write" };
        let place = match self.player {
            Player::Process(_) => {
                "in its crate's declaration (its `DECLARATION`'s `reads` / `writes`)"
            }
            Player::Tool(_) => "in the topology table (interfaces/node/src/topology.rs)",
        };
        Err(IpcError(format!(
            "the {} role does not {side} topic '{topic}' {place}; declare it there, so the \
             launcher counts it",
            role.name()
        )))
    }

    /// The underlying iceoryx2 node, for services beyond publish-subscribe (request-response).
    pub fn iceoryx(&self) -> &iceoryx2::node::Node<Svc> {
        &self.node
    }

    /// Whether a stop was requested (signal, or [`Node::request_stop`]).
    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    /// Asks every loop of this process to finish.
    pub fn request_stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }

    pub(crate) fn pubsub<T: Payload>(&self) -> Result<PortFactory<Svc, T, ()>, IpcError> {
        let name = service_name(&self.graph, T::TOPIC);
        let sn: ServiceName = name
            .as_str()
            .try_into()
            .map_err(|e| err("invalid service name", &name, e))?;
        self.node
            .service_builder(&sn)
            .publish_subscribe::<T>()
            .enable_safe_overflow(true)
            .subscriber_max_buffer_size(T::MAX_BUFFER)
            .subscriber_max_borrowed_samples(4)
            .history_size(T::HISTORY)
            // Beyond the graph's own: the tools' seats (a client's ask is a publisher).
            .max_publishers(T::MAX_PUBLISHERS + CLIENT_SEATS)
            .max_subscribers(T::MAX_SUBSCRIBERS + SEATS)
            .max_nodes(MAX_NODES + SEATS)
            .open_or_create()
            .map_err(|e| {
                IpcError(format!(
                    "cannot open service '{name}': {e:?}; if it says IncompatibleTypes, a process of this graph was built against another payload layout (this one is version {LAYOUT_VERSION}): rebuild and restart all of them"
                ))
            })
    }

    fn wake(
        &self,
        topic: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, IpcError> {
        let name = service_name(&self.graph, &format!("{topic}/wake"));
        let sn: ServiceName = name
            .as_str()
            .try_into()
            .map_err(|e| err("invalid service name", &name, e))?;
        self.node
            .service_builder(&sn)
            .event()
            .max_notifiers(MAX_NODES + SEATS)
            .max_listeners(MAX_SUBSCRIBERS + SEATS)
            .max_nodes(MAX_NODES + SEATS)
            .open_or_create()
            .map_err(|e| err("cannot open event service", &name, e))
    }

    /// Keeps the service of `T` and its wake-up open on this node, with no port on them: a
    /// bridge holds every topic of the graph this way, so its link always finds the services
    /// here with the graph's settings. (A service the link finds only on the other host it
    /// makes with iceoryx2's defaults — two publishers, a buffer of two — and the graph's
    /// own processes can no longer open it; that happened when a swap stopped the one body
    /// that held the frames' service before the other started.)
    pub fn hold<T: Payload>(&self) -> Result<Held, IpcError> {
        Ok(Held {
            topic: T::TOPIC,
            _services: (
                Box::new(self.pubsub::<T>()?),
                Box::new(self.wake(T::TOPIC)?),
            ),
        })
    }

    /// The types of `T`'s service as iceoryx2 keeps them (payload, user header), for a
    /// record file's header that the stock `iox2 service replay` accepts.
    pub fn message_types<T: Payload>(
        &self,
    ) -> Result<iceoryx2::service::static_config::message_type_details::MessageTypeDetails, IpcError>
    {
        Ok(*self.pubsub::<T>()?.static_config().message_type_details())
    }

    /// A publisher of `T` with its wake-up notifier.
    pub fn publisher<T: Payload>(&self) -> Result<Outbox<T>, IpcError> {
        self.may(T::TOPIC, false)?;
        let service = self.pubsub::<T>()?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| err("cannot create publisher for", T::TOPIC, e))?;
        let notifier = self
            .wake(T::TOPIC)?
            .notifier_builder()
            .create()
            .map_err(|e| err("cannot create notifier for", T::TOPIC, e))?;
        let count = Rc::new(PortCount::new(T::TOPIC, true, 0));
        let readers = self.pubsub::<T>()?;
        self.report.borrow_mut().port(
            count.clone(),
            Some(Box::new(move || {
                readers.dynamic_config().number_of_subscribers()
            })),
        );
        Ok(Outbox {
            service,
            publisher,
            notifier,
            count,
        })
    }

    /// This process's writer of the graph's event log (every one of a process shares its
    /// publisher and its count of events).
    pub fn events(&self) -> Result<Events, IpcError> {
        let wire = match self.events.get() {
            Some(w) => w.clone(),
            None => {
                let w = Rc::new(EventWire {
                    out: self.publisher::<Event>()?,
                    host: self.host.clone(),
                    sent: Cell::new(0),
                });
                let _ = self.events.set(w.clone());
                w
            }
        };
        Ok(Events {
            out: Some(wire),
            source: self.name.clone(),
            kept: RefCell::new(Vec::new()),
        })
    }

    /// A subscriber of `T` buffering up to `buffer` samples, with its wake-up listener.
    pub fn subscriber<T: Payload>(&self, buffer: usize) -> Result<Inbox<T>, IpcError> {
        self.listening(self.subscribing::<T>(buffer, 0)?)
    }

    /// A subscriber of `T` that first takes each writer's last [`Payload::HISTORY`]
    /// messages (once the writer next sends or calls [`Outbox::update_connections`]): a
    /// loop's inbox, so a process restarted mid-step gets what was sent while it was down.
    pub fn subscriber_with_history<T: Payload>(&self, buffer: usize) -> Result<Inbox<T>, IpcError> {
        self.listening(self.subscribing::<T>(buffer, T::HISTORY)?)
    }

    /// `inbox` with a wake-up listener.
    fn listening<T: Payload>(&self, mut inbox: Inbox<T>) -> Result<Inbox<T>, IpcError> {
        inbox.listener = Some(
            self.wake(T::TOPIC)?
                .listener_builder()
                .create()
                .map_err(|e| err("cannot create listener for", T::TOPIC, e))?,
        );
        Ok(inbox)
    }

    /// A subscriber of `T` without a wake-up listener: it polls, so writers never spend a
    /// wake-up on it (the logger's way: it costs the control loop nothing per step).
    pub fn reader<T: Payload>(&self, buffer: usize) -> Result<Inbox<T>, IpcError> {
        self.subscribing::<T>(buffer, 0)
    }

    /// A polling subscriber of `T` that takes up to `history` of each writer's last messages.
    fn subscribing<T: Payload>(&self, buffer: usize, history: usize) -> Result<Inbox<T>, IpcError> {
        self.may(T::TOPIC, true)?;
        let buffer = buffer.clamp(1, T::MAX_BUFFER);
        let subscriber = self
            .pubsub::<T>()?
            .subscriber_builder()
            .buffer_size(buffer)
            .history_request(history.min(buffer))
            .create()
            .map_err(|e| err("cannot create subscriber for", T::TOPIC, e))?;
        let count = Rc::new(PortCount::new(T::TOPIC, false, buffer));
        self.report.borrow_mut().port(count.clone(), None);
        Ok(Inbox {
            count,
            subscriber,
            listener: None,
            cadence: Cell::new(Cadence::default()),
            woken_early: Cell::new(0),
        })
    }
}

/// The shortest sleep in a listener: its socket's receive timeout is whole microseconds, and
/// a timeout of 0 is none at all.
const MIN_SLEEP: Duration = Duration::from_micros(1);

/// Sending side of a topic.
pub struct Outbox<T: Payload> {
    service: PortFactory<Svc, T, ()>,
    publisher: Publisher<Svc, T, ()>,
    notifier: Notifier<Svc>,
    count: Rc<PortCount>,
}

impl<T: Payload> Outbox<T> {
    /// Publishes `msg` and wakes the readers.
    pub fn send(&self, msg: T) -> Result<(), IpcError> {
        self.publisher
            .send_copy(msg)
            .map_err(|e| err("cannot send on", T::TOPIC, e))?;
        self.count.sent();
        self.notifier
            .notify()
            .map_err(|e| err("cannot notify on", T::TOPIC, e))?;
        Ok(())
    }

    /// How many subscribers the topic has now.
    pub fn subscribers(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    /// Connects the readers that came since the last send and hands them the topic's
    /// history ([`Payload::HISTORY`]): a waiting writer calls it, so a restarted reader need
    /// not wait for its next message. Best effort: a reader it cannot reach now is tried
    /// again at the next send.
    pub fn update_connections(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let _ = self.publisher.update_connections();
    }

    /// Blocks until at least `n` subscribers are connected, so nothing sent is lost, for at
    /// most `window`: a reader that died before it subscribed (a `[[node]]` whose command
    /// fails) or never comes must not hold the graph for good, so past the window the writer
    /// goes on with the readers it has and says so in the event log (the launcher prints it,
    /// and names the program that exited). `Ok(false)` if a stop came first.
    pub fn wait_for_subscribers(
        &self,
        n: usize,
        node: &Node,
        window: Duration,
    ) -> Result<bool, IpcError> {
        let start = Instant::now();
        while self.subscribers() < n {
            if node.stopping() {
                return Ok(false);
            }
            if start.elapsed() >= window {
                let text = format!(
                    "{} of the {n} readers of '{}' came within {:.0} s: going on without the \
                     others (a program that reads it died or never subscribed)",
                    self.subscribers(),
                    T::TOPIC,
                    window.as_secs_f64()
                );
                node.events()?.warn(0, &text);
                return Ok(true);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(true)
    }
}

/// A topic's services kept open by [`Node::hold`] until it is dropped.
pub struct Held {
    /// The topic held.
    pub topic: &'static str,
    _services: (Box<dyn std::any::Any>, Box<dyn std::any::Any>),
}

/// Receiving side of a topic.
pub struct Inbox<T: Payload> {
    /// What it took, for the process's reports.
    count: Rc<PortCount>,
    subscriber: Subscriber<Svc, T, ()>,
    /// None for a polling reader.
    listener: Option<Listener<Svc>>,
    /// When its messages came, for [`Inbox::wait_recv`].
    cadence: Cell<Cadence>,
    /// Sleeps before a message's due time that a notify ended (it came early).
    woken_early: Cell<u64>,
}

impl<T: Payload> Inbox<T> {
    /// The next buffered message, without waiting.
    pub fn try_recv(&self) -> Result<Option<T>, IpcError> {
        match self.subscriber.receive() {
            Ok(Some(s)) => {
                self.count.took(s.step());
                Ok(Some(*s))
            }
            Ok(None) => {
                self.count.empty();
                Ok(None)
            }
            Err(e) => Err(err("cannot receive on", T::TOPIC, e)),
        }
    }

    /// The next buffered message with the bytes shared memory holds for it — iceoryx2's
    /// system header and the payload, as `iox2 service record` takes them — handed to `f`
    /// while the sample is borrowed (the recorder's way: no copy but the one to its file).
    pub fn try_recv_raw<R>(
        &self,
        f: impl FnOnce(&T, &[u8], &[u8]) -> R,
    ) -> Result<Option<R>, IpcError> {
        let sample = match self.subscriber.receive() {
            Ok(Some(s)) => {
                self.count.took(s.step());
                s
            }
            Ok(None) => {
                self.count.empty();
                return Ok(None);
            }
            Err(e) => return Err(err("cannot receive on", T::TOPIC, e)),
        };
        let header = sample.header();
        let payload: &T = &sample;
        // SAFETY: both point into the sample's shared memory, which stays mapped and is not
        // written while the sample is borrowed; the lengths are the types' sizes.
        let (h, p) = unsafe {
            (
                std::slice::from_raw_parts(
                    (header as *const iceoryx2::service::header::publish_subscribe::Header)
                        .cast::<u8>(),
                    std::mem::size_of_val(header),
                ),
                std::slice::from_raw_parts(
                    (payload as *const T).cast::<u8>(),
                    std::mem::size_of::<T>(),
                ),
            )
        };
        Ok(Some(f(payload, h, p)))
    }

    /// The next message within `timeout`, waiting the way `wait` says ([`Wait::phases`]):
    /// sleeping in the listener until just before a message is due, if its cadence says when,
    /// then polling the subscriber (relaxing between polls), then sleeping in the listener for
    /// the rest.
    pub fn wait_recv(&self, wait: &Wait, timeout: Duration) -> Result<Option<T>, IpcError> {
        let now = Instant::now();
        let phases = wait.phases(&self.cadence.get(), now, timeout);
        let got = self.follow(wait, phases, now + timeout)?;
        if got.is_some() {
            let mut c = self.cadence.get();
            c.arrived(Instant::now());
            self.cadence.set(c);
        }
        Ok(got)
    }

    /// Carries out `phases` until `end`.
    fn follow(&self, wait: &Wait, phases: Phases, end: Instant) -> Result<Option<T>, IpcError> {
        if let Some(until) = phases.sleep_first {
            self.sleep_until(until)?;
        }
        loop {
            if let Some(m) = self.try_recv()? {
                return Ok(Some(m));
            }
            if Instant::now() >= phases.poll_until {
                break;
            }
            wait.relax();
        }
        // Past the poll: a notification left pending while it polled makes the first sleep
        // return at once, and the loop sleeps again.
        self.recv_timeout(end.saturating_duration_since(Instant::now()))
    }

    /// Sleeps until `until` or until a writer notifies, whichever comes first, to the
    /// precision of a high-resolution timer: `ppoll` on the listener's socket, whose own
    /// receive timeout is counted in jiffies and ended 1-4 ms late here. A notification that
    /// woke it is taken off the socket (the message is then in the subscriber).
    fn sleep_until(&self, until: Instant) -> Result<(), IpcError> {
        let Some(listener) = &self.listener else {
            std::thread::sleep(until.saturating_duration_since(Instant::now()));
            return Ok(());
        };
        // The notification of a message found by polling is still on the socket: taken off
        // first (a message sent after this wakes the poll below), else the sleep ends at once.
        let drain = |l: &Listener<Svc>| match l.try_wait(|_| {}) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(err("cannot wait on", T::TOPIC, e)),
        };
        let mut fd = libc::pollfd {
            // SAFETY: the listener owns the descriptor for as long as it lives; it is only
            // polled here, never closed or read.
            fd: unsafe { listener.file_descriptor().native_handle() },
            events: libc::POLLIN,
            revents: 0,
        };
        loop {
            drain(listener)?;
            // One already there needs no sleep (a broken connection sleeps: the receive after
            // it reports the error, and a reader that cannot tell must not turn into a busy
            // one).
            if self.subscriber.has_samples().unwrap_or(false) {
                return Ok(());
            }
            let left = until.saturating_duration_since(Instant::now());
            let ts = libc::timespec {
                tv_sec: left.as_secs() as libc::time_t,
                tv_nsec: left.subsec_nanos() as libc::c_long,
            };
            // SAFETY: one pollfd and a timespec of this frame, no signal mask. An interrupted
            // wait (a signal) just returns: the caller sees the stop flag.
            match unsafe { libc::ppoll(&mut fd, 1, &ts, std::ptr::null()) } {
                0 => {
                    let mut c = self.cadence.get();
                    c.woke(until, Instant::now());
                    self.cadence.set(c);
                    return Ok(());
                }
                // A notification with no message behind it is the late one of a message found
                // by polling (the writer publishes, then notifies): taken off at the loop's
                // top, and the sleep goes on, else the reader would poll until the next is due.
                ready if ready > 0 && !self.subscriber.has_samples().unwrap_or(true) => {}
                ready => {
                    if ready > 0 {
                        self.woken_early.set(self.woken_early.get() + 1);
                        drain(listener)?;
                    }
                    return Ok(());
                }
            }
        }
    }

    /// The next message, sleeping in the listener up to `timeout` for one to arrive (a
    /// polling reader looks every millisecond).
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<T>, IpcError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(m) = self.try_recv()? {
                return Ok(Some(m));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            // Under a microsecond is no time left: iceoryx2 sets the socket's receive timeout
            // in whole microseconds, and one of 0 waits for good (a held body that woke with
            // 300 ns left slept until the next notification, which never came).
            if left < MIN_SLEEP {
                return Ok(None);
            }
            let Some(listener) = &self.listener else {
                std::thread::sleep(left.min(Duration::from_millis(1)));
                continue;
            };
            // Woken by a notify, by the timeout, or by a signal (then the caller sees the stop
            // flag); a spurious wake just loops.
            match listener.timed_wait(|_| {}, left) {
                Ok(_) => {}
                Err(ListenerWaitError::InterruptSignal) => return Ok(None),
                Err(e) => return Err(err("cannot wait on", T::TOPIC, e)),
            }
        }
    }
}

#[cfg(test)]
mod tests;
