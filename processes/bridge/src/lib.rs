//! The bridge: the link between this host's iceoryx2 domain and the other hosts of one
//! graph, started and supervised by the host's launcher (`somnav run --host`) as a node of
//! the plan like every process: the topics it reads are those written here and read on
//! another host (their wake-ups wake it), the topics it writes those that arrive from another
//! host; its parameters the config's `[zenoh]` table and the Zenoh config it opens.
//!
//! It is iceoryx2's own link over Zenoh (`iceoryx2-link` with the `iceoryx2-link-tunnel`
//! backend and the `iceoryx2-integrations-zenoh-link-carrier`), as the stock
//! `iox2-link-tunnel-zenoh` builds it, with one change of schedule: the stock program
//! discovers (lists every service of the domain) before it moves each sample, ~20-30 ms a
//! crossing here; this one moves samples the moment a wake-up comes and discovers on a timer
//! of its own. It carries the graph's services (`somnav/<graph>/*`) and nothing else, and
//! probes the peers over Zenoh for `somnav status` ([`probe`]); the events of its host that no
//! link carried are kept and fetched over Zenoh ([`event_log`]).

mod complaint;
pub mod config_check;
mod discovery;
mod event_log;
mod probe;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_backend::AllowList;
use iceoryx2_link_tunnel::Tunnel;
use serde::Deserialize;
use somnav_node::args::{ProcessArgs, ProcessError};
use somnav_node::config::ZenohSpec;
use somnav_node::declare::Player;
use somnav_node::observe::{self, Look, Observer, Wake};
use somnav_node::payload::{Flag, LinkStatus, MAX_NODES, MAX_SUBSCRIBERS, SEATS};
use somnav_node::port::service_name;
use somnav_node::port::{Held, Outbox};
use somnav_node::task::Context;
use somnav_node::{Node, Role};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The link of the graph's services over Zenoh.
type ZenohLink = Link<ipc::Service, Tunnel<ZenohCarrier>>;

/// The parameters of the bridge's node of the plan.
#[derive(Deserialize)]
pub struct Keys {
    /// How often it discovers and probes (the config's `[zenoh]` table).
    #[serde(default)]
    zenoh: ZenohSpec,
    /// The Zenoh config of this host: mode, listen / connect endpoints, TLS, users — the
    /// user's `[hosts.<name>] zenoh_config` as it was at the start, or the one the launcher
    /// made from `listen` / `connect`.
    zenoh_config: ZenohConfig,
}

/// A Zenoh config as the plan carries it: its json5 text and where it came from.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ZenohConfig {
    /// The user's file, or the host's table it was made from: for messages.
    from: String,
    /// Its text.
    json5: String,
}

/// What the loop runs with, from the node of the plan.
struct Args {
    graph: String,
    host: String,
    zenoh_config: ZenohConfig,
    /// The wake-ups (iceoryx2 event services) of the per-step topics written here and read
    /// elsewhere: a notification means a sample is waiting to cross.
    wake: Vec<String>,
    /// The wake-ups of the per-step topics written elsewhere and read here: notified after
    /// each sample that came from the peers is published, so its reader never sleeps on a
    /// sample whose own wake-up crossed first.
    arrival: Vec<String>,
    /// Between discoveries (new or gone services, processes restarted) while the domain's
    /// processes or services change and for 5 periods after; 10 periods between them while
    /// it is quiet ([`discovery`]).
    discover_ms: u64,
    /// Between probes of the peers (the link's state and round trip).
    probe_ms: u64,
}

/// Refuses, at the bridge's start (a restart too), a TLS file of its Zenoh config that another
/// user could replace or read (`somnav_node::shared_dir::file_refusal`): whoever replaces
/// the CA decides who joins the link. The launcher checked the lab's keys before the run;
/// this holds for a restarted bridge and for the files of a Zenoh config of the user's.
fn tls_files_trusted(config: &zenoh::Config, from: &str) -> Result<(), String> {
    const FILES: [(&str, bool); 5] = [
        ("root_ca_certificate", false),
        ("listen_certificate", false),
        ("connect_certificate", false),
        ("listen_private_key", true),
        ("connect_private_key", true),
    ];
    for (key, private) in FILES {
        let Some(path) = config
            .get_json(&format!("transport/link/tls/{key}"))
            .ok()
            .and_then(|j| serde_json::from_str::<Option<String>>(&j).ok().flatten())
        else {
            continue;
        };
        let why = somnav_node::shared_dir::file_refusal(Path::new(&path), private)
            .map_err(|e| format!("{from}: tls {key} {path}: {e}"))?;
        if let Some(why) = why {
            return Err(format!("{from}: tls {key}: {why}"));
        }
    }
    Ok(())
}

/// The whole bridge process: `--check-config FILE` (the launcher's check of a Zenoh config
/// before anything starts), else the [`Bridge`] on the observers' loop.
pub fn main() -> ExitCode {
    let argv: Vec<std::ffi::OsString> = std::env::args_os().collect();
    if argv.len() == 3 && argv[1] == "--check-config" {
        return config_check::run(Path::new(&argv[2]));
    }
    observe::main::<Bridge>()
}

/// The loop's arguments from the node of the plan (`node`: the host it runs on).
fn bridge_args(keys: Keys, plan: &ProcessArgs, node: &Node) -> Args {
    let wake = |topics: &[String]| {
        topics
            .iter()
            .map(|t| service_name(&plan.graph, &format!("{t}/wake")))
            .collect()
    };
    Args {
        graph: plan.graph.clone(),
        host: node.host().to_string(),
        zenoh_config: keys.zenoh_config,
        wake: wake(&plan.inputs),
        arrival: wake(&plan.outputs),
        discover_ms: keys.zenoh.discover_ms,
        probe_ms: keys.zenoh.probe_ms,
    }
}

/// The bridge: the link and its timers, the probe of the peers, the event log it carries.
pub struct Bridge {
    args: Args,
    status: Outbox<LinkStatus>,
    /// Every topic of the graph held open here ([`hold_topics`]).
    _held: Vec<Held>,
    probe: probe::Probe,
    events: event_log::EventLog,
    link: ZenohLink,
    /// The wake-ups of the topics that arrive here, notified after each arrival.
    readers: Vec<Notifier<ipc::Service>>,
    schedule: discovery::Schedule,
    domain_dirs: [PathBuf; 2],
    next_discovery: Instant,
    next_probe: Instant,
    probe_every: Duration,
    last_up: Flag,
    discovering: complaint::Complaint,
    propagating: complaint::Complaint,
    logging: complaint::Complaint,
}

/// What wakes the bridge: a sample from the peers (the link's listener), or one of the step
/// topics leaving this host.
pub struct BridgeWake {
    waitset: WaitSet<ipc::Service>,
    arrivals: Listener<iceoryx2::service::local_threadsafe::Service>,
    wakes: Vec<Listener<ipc::Service>>,
}

impl Wake for BridgeWake {
    type Attached<'a> = Vec<WaitSetGuard<'a, 'a, ipc::Service>>;

    fn attach(&self) -> Result<Self::Attached<'_>, ProcessError> {
        std::iter::once(self.waitset.attach_notification(&self.arrivals))
            .chain(
                self.wakes
                    .iter()
                    .map(|l| self.waitset.attach_notification(l)),
            )
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| ProcessError::Runtime(format!("cannot attach a wake-up: {e:?}")))
    }

    /// Whether samples arrived from the peers (their readers here are then woken).
    fn wait(&self, _: &Self::Attached<'_>, timeout: Duration) -> bool {
        // A signal interrupts the wait: the loop looks at the stop flag.
        let _ = self
            .waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout);
        let arrived = drain(&self.arrivals);
        for l in &self.wakes {
            drain(l);
        }
        arrived
    }
}

impl Bridge {
    /// Says a complaint of the link's, at most once per quiet period of its kind.
    fn complain(host: &str, c: &mut complaint::Complaint, what: String, now: Instant) {
        if let Some(line) = c.line(&what, now) {
            eprintln!("somnav-bridge ({host}): {line}");
        }
    }
}

impl Observer for Bridge {
    type Keys = Keys;
    type Wake = BridgeWake;
    const PLAYS: Player = Player::Tool(Role::BRIDGE);
    const NAME: &'static str = "bridge";
    /// Woken by every sample that crosses; the timers of discovery and probing bound it.
    const EVERY: Duration = Duration::from_secs(1);

    fn new(keys: Keys, ctx: &Context) -> Result<(Self, BridgeWake), ProcessError> {
        let args = bridge_args(keys, ctx.args, ctx.node);
        let host = args.host.clone();
        Bridge::open(args, ctx.node).map_err(|e| ProcessError::Runtime(format!("({host}) {e}")))
    }

    fn wait_for(&self, now: Instant) -> Duration {
        self.next_discovery
            .min(self.next_probe)
            .saturating_duration_since(now)
            .min(Self::EVERY)
    }

    fn look(&mut self, now: Instant, arrived: bool) -> Result<Look, ProcessError> {
        let host = self.args.host.as_str();
        if now >= self.next_discovery {
            if self
                .schedule
                .due(discovery::Listing::read(&self.domain_dirs), now)
                && let Err(e) = self.link.discover()
            {
                Self::complain(
                    host,
                    &mut self.discovering,
                    format!("discovery failed: {e:?}"),
                    now,
                );
            }
            self.next_discovery = now + self.schedule.period();
        }
        // Once a period for status, and each change at once. The first report follows the
        // first discovery above (a new schedule's first look discovers): the launcher starts
        // this host's processes on it, each topic leaving the host exported by then.
        let st = self.probe.status();
        if now >= self.next_probe || st.up != self.last_up {
            if st.up != self.last_up {
                self.schedule.stir(now);
            }
            let _ = self.status.send(st);
            self.last_up = st.up;
            self.next_probe = now + self.probe_every;
        }
        if let Err(e) = self.link.propagate() {
            Self::complain(
                host,
                &mut self.propagating,
                format!("propagation failed: {e:?}"),
                now,
            );
        }
        if let Err(e) = self.events.pump() {
            Self::complain(host, &mut self.logging, format!("the event log: {e}"), now);
        }
        if arrived {
            for r in &self.readers {
                // Not to the link's own listener (the same node): the wake-up stays on this
                // host, as iceoryx2-link's own relays do it.
                let _ = r.__internal_notify(EventId::new(0), true);
            }
        }
        Ok(Look::On)
    }

    /// What this host wrote last (the run's last decision, its last events) goes out before
    /// the link closes, even if the stop came before its wake-up was served.
    fn finish(mut self) -> Result<(), ProcessError> {
        if let Err(e) = self.link.propagate() {
            eprintln!(
                "somnav-bridge ({}): the last propagation failed: {e:?}",
                self.args.host
            );
        }
        let _ = self.events.pump();
        Ok(())
    }
}

impl Bridge {
    /// Opens the link of `args` over Zenoh, with this host's iceoryx2 domain (`status_node`'s)
    /// and our own signal handling; and what wakes it.
    fn open(args: Args, status_node: &Node) -> Result<(Bridge, BridgeWake), String> {
        let status = status_node
            .publisher::<LinkStatus>()
            .map_err(|e| e.to_string())?;
        let held = hold_topics(status_node)?;
        let event_reader = event_log::EventLog::reader(status_node)?;
        let zenoh_config = zenoh::Config::from_json5(&args.zenoh_config.json5).map_err(|e| {
            format!(
                "the Zenoh config of {} cannot be used: {e}; fix it, or leave [hosts.*] \
                 zenoh_config out to have one made from listen / connect",
                args.zenoh_config.from
            )
        })?;
        tls_files_trusted(&zenoh_config, &args.zenoh_config.from)?;
        let session = zenoh::Wait::wait(zenoh::open(zenoh_config))
            .map_err(|e| format!("cannot open the Zenoh session: {e}"))?;
        let probe_every = Duration::from_millis(args.probe_ms.max(10));
        let probe = probe::Probe::start(&session, &args.graph, &args.host, probe_every)?;
        let events = event_log::EventLog::start(
            status_node,
            event_reader,
            &session,
            &args.host,
            probe_every,
        )?;
        let mut link = open_link(&args, session)?;
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| format!("cannot create the wait set: {e:?}"))?;
        // Samples arriving from the peers wake the link; so do the step topics leaving this
        // host.
        let arrivals = link
            .listener()
            .map_err(|e| format!("cannot create the link's wake-up: {e:?}"))?;
        let wakes = args
            .wake
            .iter()
            .map(|name| {
                event_service(link.node(), name)?
                    .listener_builder()
                    .create()
                    .map_err(|e| format!("cannot listen to {name}: {e:?}"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let readers = args
            .arrival
            .iter()
            .map(|name| {
                event_service(link.node(), name)?
                    .notifier_builder()
                    .create()
                    .map_err(|e| format!("cannot notify {name}: {e:?}"))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let fast = Duration::from_millis(args.discover_ms.max(1));
        let now = Instant::now();
        let global = &iceoryx2::config::Config::global_config().global;
        let domain_dirs =
            [global.node_dir(), global.service_dir()].map(|p| PathBuf::from(p.to_string()));
        let quiet = Duration::from_secs(10);
        let last_up = probe.status().up;
        let bridge = Bridge {
            args,
            status,
            _held: held,
            probe,
            events,
            link,
            readers,
            schedule: discovery::Schedule::new(fast, fast * 10, fast * 5, now),
            domain_dirs,
            next_discovery: now,
            next_probe: now,
            probe_every,
            last_up,
            discovering: complaint::Complaint::new(quiet),
            propagating: complaint::Complaint::new(quiet),
            logging: complaint::Complaint::new(quiet),
        };
        Ok((
            bridge,
            BridgeWake {
                waitset,
                arrivals,
                wakes,
            },
        ))
    }
}

/// Every publish-subscribe topic of the graph (and its wake-up) held open in this domain for
/// the bridge's life, with the graph's settings: the link then always finds the service here
/// and exports it, and never makes one of iceoryx2's defaults that the graph's processes
/// cannot open (`Node::hold`).
fn hold_topics(node: &Node) -> Result<Vec<Held>, String> {
    use somnav_node::raw::{Columns, ForTopic, for_topic};
    /// Holds the service of one topic's payload type.
    struct Hold<'a>(&'a Node);
    impl ForTopic for Hold<'_> {
        type Out = Result<somnav_node::port::Held, somnav_node::IpcError>;
        fn run<T: Columns>(self) -> Self::Out {
            self.0.hold::<T>()
        }
    }
    somnav_node::topology::pubsub()
        .into_iter()
        .map(|topic| {
            for_topic(topic, Hold(node))
                .ok_or_else(|| {
                    format!("topic '{topic}' has no payload type in somnav_node::raw::for_topic")
                })?
                .map_err(|e| format!("cannot hold the graph's services: {e}"))
        })
        .collect()
}

/// The link of `args.graph`'s services over the Zenoh `session`, on its own iceoryx2 node (a
/// service only the link itself holds a port on is never exported).
fn open_link(args: &Args, session: zenoh::Session) -> Result<ZenohLink, String> {
    let config = iceoryx2::config::Config::global_config();
    let name = format!("{}/bridge-{}-link", args.graph, args.host);
    let node_name: NodeName = name
        .as_str()
        .try_into()
        .map_err(|e| format!("invalid node name {name}: {e:?}"))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| format!("cannot create the link's node: {e:?}"))?;
    let carrier = ZenohCarrier::open(session)
        .map_err(|e| format!("cannot create the Zenoh carrier: {e:?}"))?;
    let allow = AllowList::new(&[format!("somnav/{}/*", args.graph)]);
    Ok(Link::new(node, Tunnel::new(carrier, config))
        .with_filter(move |name: &ServiceName| allow.admits(name.as_str())))
}

/// The event service `name` (created if no process made it yet), opened on `node` as the
/// graph's own processes open it (`somnav_node::port`), whoever comes first.
fn event_service(
    node: &iceoryx2::node::Node<ipc::Service>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, String> {
    let sn: ServiceName = name
        .try_into()
        .map_err(|e| format!("invalid event service name {name}: {e:?}"))?;
    node.service_builder(&sn)
        .event()
        .max_notifiers(MAX_NODES + SEATS)
        .max_listeners(MAX_SUBSCRIBERS + SEATS)
        .max_nodes(MAX_NODES + SEATS)
        .open_or_create()
        .map_err(|e| format!("cannot open the event service {name}: {e:?}"))
}

/// Consumes every pending notification, so the next wait blocks until a new one; whether
/// there was one.
fn drain<S: iceoryx2::service::Service>(l: &iceoryx2::port::listener::Listener<S>) -> bool {
    let mut any = false;
    let _ = l.try_wait(|_| any = true);
    any
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tls_file_another_user_could_replace_or_read_is_refused_at_the_bridges_start() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("somnav-bridge-tls-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let (ca, key) = (dir.join("ca.pem"), dir.join("key.pem"));
        std::fs::write(&ca, "ca").unwrap();
        std::fs::write(&key, "key").unwrap();
        let mode = |p: &Path, m: u32| {
            std::fs::set_permissions(p, std::fs::Permissions::from_mode(m)).unwrap();
        };
        mode(&ca, 0o644);
        mode(&key, 0o600);
        let config = zenoh::Config::from_json5(&format!(
            "{{ transport: {{ link: {{ tls: {{ root_ca_certificate: {:?}, \
             listen_private_key: {:?} }} }} }} }}",
            ca.display().to_string(),
            key.display().to_string()
        ))
        .unwrap();
        assert_eq!(tls_files_trusted(&config, "lab.json5"), Ok(()));
        // The CA replaceable by anyone: whoever does decides who joins.
        mode(&ca, 0o666);
        let e = tls_files_trusted(&config, "lab.json5").unwrap_err();
        assert!(
            e.starts_with("lab.json5: tls root_ca_certificate: ") && e.contains("may be written"),
            "{e}"
        );
        mode(&ca, 0o644);
        // The key readable by others.
        mode(&key, 0o640);
        let e = tls_files_trusted(&config, "lab.json5").unwrap_err();
        assert!(
            e.contains("listen_private_key") && e.contains("can be read by others"),
            "{e}"
        );
        // No TLS in the config: nothing to check.
        let plain = zenoh::Config::from_json5("{ mode: \"peer\" }").unwrap();
        assert_eq!(tls_files_trusted(&plain, "plain.json5"), Ok(()));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_bridge_holds_every_publish_subscribe_topic_of_the_graph() {
        let graph = format!("unitbridgehold{}", std::process::id());
        let node = Node::open(&graph, "bridge-robot", Role::BRIDGE).unwrap();
        let mut held: Vec<&str> = hold_topics(&node)
            .unwrap()
            .iter()
            .map(|h| h.topic)
            .collect();
        let mut want = somnav_node::topology::pubsub();
        held.sort_unstable();
        want.sort_unstable();
        assert_eq!(held, want);
    }
}
