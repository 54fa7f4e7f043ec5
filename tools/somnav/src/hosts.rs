//! One graph on several machines: which host runs which process (`[hosts.<name>]`), how the
//! hosts reach each other over Zenoh, and the bridge each host's launcher starts (`[zenoh]`:
//! `somnav-bridge`, iceoryx2's Zenoh link carrying the graph's own services only).
//!
//! Checked here, with the line of the key at fault: every process on exactly one host, every
//! endpoint of the form `<protocol>/<address>:<port>`, one host at least listening and every
//! other connecting, and a graph `name` both launchers share.

use serde::Deserialize;
use somnav_interfaces::limits;

/// The bridge's process name, in events, status and `[processes.bridge]`.
pub const BRIDGE: &str = "bridge";
use somnav_node::Role;

mod closed;
mod ssh_target;
use closed::secured;
pub use closed::{
    ZenohSummary, insecure_links, read_zenoh_config, unheard_connects, zenoh_config_open,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// A `[hosts.<name>]` table: what one machine runs and how its bridge meets the others.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HostSpec {
    /// The processes it runs, by role name: `body` (the simulator or the Khepera, whichever
    /// runs: the host with the serial port), `sensory-map`, `q-learner`, `motor`, `logger`.
    pub runs: Spanned<Vec<Spanned<String>>>,
    /// Zenoh endpoints its bridge listens on (`tcp/127.0.0.1:7447`); none unless named.
    #[serde(default)]
    pub listen: Vec<Spanned<String>>,
    /// Zenoh endpoints of other hosts its bridge connects to.
    #[serde(default)]
    pub connect: Vec<Spanned<String>>,
    /// A Zenoh config (json5) of the user's for this host's bridge, used as it is — for TLS or
    /// user-password authentication on a real network — instead of `listen` / `connect`.
    #[serde(default)]
    pub zenoh_config: Option<PathBuf>,
    /// The lab's keys folder (`somnav keys init DIR`): the bridge speaks TLS with mutual
    /// authentication from `DIR/<host>/`, so only hosts of the lab's CA join.
    #[serde(default)]
    pub keys: Option<Spanned<PathBuf>>,
    /// `true` lets endpoints off loopback go unauthenticated and unencrypted, on a network
    /// the user trusts; without it such an endpoint is refused.
    #[serde(default)]
    pub insecure: Option<Spanned<bool>>,
    /// `user@machine` (or an alias of `~/.ssh/config`): the launcher of another host starts
    /// this host's part over the system's OpenSSH client, so the graph starts from one
    /// terminal. Without it, the part is started by hand (`somnav run CONFIG --host NAME`).
    #[serde(default)]
    pub ssh: Option<Spanned<String>>,
    /// With `ssh`: the folder on that machine the part runs in (the config's path is taken
    /// from there); default: the login's home.
    #[serde(default)]
    pub dir: Option<Spanned<String>>,
    /// The iceoryx2 config of this host's processes (its `global.prefix` / root path: two
    /// hosts simulated on one machine are two domains); default: iceoryx2's own lookup.
    #[serde(default)]
    pub iceoryx2_config: Option<PathBuf>,
}

pub use somnav_node::config::ZenohSpec;

/// The roles a host may run, by the names `runs` takes: each declared process's but an
/// observer's that runs beside another role (the recorder beside the logger).
fn placeable() -> Vec<Role> {
    let graph = crate::declared::topology();
    graph
        .roles()
        .into_iter()
        .filter(|r| r.is_process() && graph.watch(*r).is_none_or(|w| w.beside.is_none()))
        .collect()
}

/// A fault of the split: its message and the byte offset of the key at fault.
pub type SplitError = (String, Option<usize>);

/// One host's part of a graph on several: what it runs and what the others run.
#[derive(Debug, Clone, PartialEq)]
pub struct HostPart {
    /// The host's name (`--host`).
    pub name: String,
    /// Its table.
    pub spec: HostSpec,
    /// The processes it runs.
    pub local: Vec<Role>,
    /// The processes the other hosts run.
    pub remote: Vec<Role>,
}

impl HostPart {
    /// The part of host `name` in `hosts`: an error naming the hosts there are if it is none.
    pub fn of(hosts: &BTreeMap<String, HostSpec>, name: &str) -> Result<HostPart, String> {
        let Some(spec) = hosts.get(name) else {
            let names: Vec<&str> = hosts.keys().map(String::as_str).collect();
            return Err(format!(
                "--host {name}: the config has no [hosts.{name}]; its hosts are {}",
                names.join(", ")
            ));
        };
        let roles = |h: &HostSpec| -> Vec<Role> {
            h.runs
                .get_ref()
                .iter()
                .filter_map(|r| role_named(r.get_ref()))
                .collect()
        };
        Ok(HostPart {
            name: name.to_string(),
            spec: spec.clone(),
            local: roles(spec),
            remote: hosts
                .iter()
                .filter(|(n, _)| n.as_str() != name)
                .flat_map(|(_, h)| roles(h))
                .collect(),
        })
    }

    /// Whether this host runs `role` (every host runs its own launcher; the recorder of a
    /// raw recording runs beside the logger, recording every host's topics).
    pub fn runs(&self, role: Role) -> bool {
        role == Role::LAUNCHER || self.local.contains(&placed_as(role))
    }

    /// Whether another host runs `role` (every other host runs a launcher).
    pub fn others_run(&self, role: Role) -> bool {
        role == Role::LAUNCHER || self.remote.contains(&placed_as(role))
    }
}

/// The role whose host runs `role`: the one its crate declares it runs beside (the
/// recorder's is the logger's, the observers' host), else its own.
fn placed_as(role: Role) -> Role {
    crate::declared::topology()
        .watch(role)
        .and_then(|w| w.beside)
        .unwrap_or(role)
}

/// The role of a name in `runs`.
pub fn role_named(name: &str) -> Option<Role> {
    placeable().into_iter().find(|r| r.name() == name)
}

/// Checks the split of the graph over `hosts`: each process on one host, sound endpoints, a
/// listener for every connector.
pub fn check(hosts: &BTreeMap<String, HostSpec>, zenoh: &ZenohSpec) -> Result<(), SplitError> {
    if hosts.is_empty() {
        return Ok(());
    }
    limits::whole("zenoh.discover_ms", zenoh.discover_ms, 1, 10_000, "ms")
        .map_err(|m| (m, None))?;
    limits::whole("zenoh.probe_ms", zenoh.probe_ms, 10, 60_000, "ms").map_err(|m| (m, None))?;
    if hosts.len() < 2 {
        let (name, h) = hosts.iter().next().expect("one host");
        return Err((
            format!(
                "[hosts.{name}] is the only host: a graph on one machine needs no [hosts]; \
                 name a second host or remove the table"
            ),
            Some(h.runs.span().start),
        ));
    }
    let mut placed: BTreeMap<Role, &str> = BTreeMap::new();
    for (host, h) in hosts {
        check_host(host, h, &mut placed)?;
    }
    // The control loop must run whole: a role nobody runs stops the ring. (An observer may
    // be left out: the run is then unrecorded.)
    for role in crate::declared::topology().flow() {
        if !placed.contains_key(&role) {
            return Err((
                format!("no host runs '{}': add it to one host's runs", role.name()),
                first_host(hosts),
            ));
        }
    }
    let own = |h: &HostSpec| h.zenoh_config.is_some();
    if !hosts.values().any(|h| !h.listen.is_empty() || own(h)) {
        return Err((
            "no host listens: give one host `listen = [\"tcp/<address>:<port>\"]` and the \
             others `connect` to it"
                .into(),
            first_host(hosts),
        ));
    }
    let with_keys = hosts.iter().find(|(_, h)| h.keys.is_some());
    let without = hosts
        .iter()
        .find(|(_, h)| h.keys.is_none() && h.zenoh_config.is_none());
    if let (Some((with, _)), Some((host, h))) = (with_keys, without) {
        return Err((
            format!(
                "hosts.{host} has no keys but hosts.{with} has: a host without them cannot \
                 join over TLS; name the lab's keys here too (keys = \"…\")"
            ),
            Some(h.runs.span().start),
        ));
    }
    for (host, h) in hosts {
        if h.listen.is_empty() && h.connect.is_empty() && !own(h) {
            return Err((
                format!(
                    "hosts.{host}: neither listens nor connects, so no other host reaches it; \
                     add `connect = [...]` with another host's listen endpoint"
                ),
                Some(h.runs.span().start),
            ));
        }
    }
    Ok(())
}

/// One host's table: what it runs (each process once over all hosts, in `placed`) and its
/// endpoints.
fn check_host<'a>(
    host: &'a str,
    h: &HostSpec,
    placed: &mut BTreeMap<Role, &'a str>,
) -> Result<(), SplitError> {
    if h.runs.get_ref().is_empty() {
        return Err((
            format!(
                "hosts.{host}.runs is empty: a host that runs nothing would wait for ever; \
                 give it processes or remove it"
            ),
            Some(h.runs.span().start),
        ));
    }
    for r in h.runs.get_ref() {
        let Some(role) = role_named(r.get_ref()) else {
            let names: Vec<&str> = placeable().iter().map(|r| r.name()).collect();
            return Err((
                format!(
                    "hosts.{host}.runs: no process '{}'; a host runs some of {}",
                    r.get_ref(),
                    names.join(", ")
                ),
                Some(r.span().start),
            ));
        };
        if let Some(other) = placed.insert(role, host) {
            return Err((
                format!(
                    "hosts.{host}.runs: '{}' runs on host '{other}' already; each process \
                     runs on exactly one host",
                    r.get_ref()
                ),
                Some(r.span().start),
            ));
        }
    }
    if h.zenoh_config.is_some() && !(h.listen.is_empty() && h.connect.is_empty()) {
        return Err((
            format!(
                "hosts.{host}: zenoh_config is used as it is, so its endpoints go in that \
                 file; remove listen / connect here"
            ),
            Some(h.runs.span().start),
        ));
    }
    ssh_target::check_target(host, h)?;
    if let Some(k) = h
        .keys
        .as_ref()
        .filter(|k| k.get_ref().as_os_str().is_empty())
    {
        return Err((
            format!(
                "hosts.{host}.keys: an empty path; name the folder `somnav keys init DIR \
                 --hosts …` made"
            ),
            Some(k.span().start),
        ));
    }
    for (key, list) in [("listen", &h.listen), ("connect", &h.connect)] {
        for e in list {
            endpoint(e.get_ref())
                .map_err(|m| (format!("hosts.{host}.{key}: {m}"), Some(e.span().start)))?;
        }
    }
    secured(host, h)
}

/// Where the first host table of the file is (its `runs`): the place of a fault of the split
/// as a whole.
pub fn first_host(hosts: &BTreeMap<String, HostSpec>) -> Option<usize> {
    hosts.values().map(|h| h.runs.span().start).min()
}

/// Checks one Zenoh endpoint: `<protocol>/<address>:<port>` (`tcp/10.0.0.2:7447`,
/// `tls/robot.local:7447`, `udp/[::1]:7447`), an optional `#...` metadata suffix allowed.
pub fn endpoint(e: &str) -> Result<(), String> {
    const PROTOCOLS: [&str; 5] = ["tcp", "udp", "tls", "quic", "ws"];
    let e = e.split('#').next().unwrap_or("");
    let Some((proto, addr)) = e.split_once('/') else {
        return Err(format!(
            "'{e}' is no endpoint; write <protocol>/<address>:<port>, e.g. tcp/127.0.0.1:7447"
        ));
    };
    if !PROTOCOLS.contains(&proto) {
        return Err(format!(
            "'{e}': unknown protocol '{proto}'; one of {}",
            PROTOCOLS.join(", ")
        ));
    }
    let Some((host, port)) = addr.rsplit_once(':') else {
        return Err(format!("'{e}': no port; write {proto}/<address>:<port>"));
    };
    if host.is_empty() {
        return Err(format!("'{e}': no address before the port"));
    }
    if !address(host) {
        return Err(format!(
            "'{e}': '{host}' is no address; an IPv4 address, a host name, or an IPv6 address \
             in brackets ([::1])"
        ));
    }
    match port.parse::<u16>() {
        Ok(p) if p > 0 => Ok(()),
        _ => Err(format!("'{e}': port '{port}' is not 1-65535")),
    }
}

/// Whether `host` is an endpoint's address: an IPv4 address, an IPv6 one in brackets, or a
/// host name (letters, digits, '-' and '.'; all digits and dots only as an IPv4 address).
pub(crate) fn address(host: &str) -> bool {
    if let Some(v6) = host.strip_prefix('[') {
        return v6
            .strip_suffix(']')
            .is_some_and(|a| a.parse::<std::net::Ipv6Addr>().is_ok());
    }
    if host.chars().all(|c| c.is_ascii_digit() || c == '.') {
        return host.parse::<std::net::Ipv4Addr>().is_ok();
    }
    // A DNS name, as a certificate holds it: labels of 1-63 letters, digits and '-' (not at
    // either end), 253 characters in all.
    host.len() <= 253
        && host.split('.').all(|l| {
            (1..=63).contains(&l.len())
                && l.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
                && !l.starts_with('-')
                && !l.ends_with('-')
        })
}

/// The per-step topics this host writes and another host reads: those whose every message
/// crosses the bridge from here.
pub fn crossing(part: &HostPart) -> Vec<&'static str> {
    crate::declared::topology()
        .links
        .iter()
        .filter(|l| l.per_step)
        .filter(|l| {
            l.writers
                .iter()
                .any(|w| part.runs(*w) && *w != Role::LAUNCHER)
        })
        .filter(|l| l.readers.iter().any(|r| part.others_run(*r)))
        .map(|l| l.topic)
        .collect()
}

/// The per-step topics another host writes and this one reads: the bridge wakes their readers
/// itself once it has published what came, since the writer's wake-up crosses on its own and
/// may come first.
pub fn arriving(part: &HostPart) -> Vec<&'static str> {
    crate::declared::topology()
        .links
        .iter()
        .filter(|l| l.per_step)
        .filter(|l| {
            l.writers
                .iter()
                .any(|w| *w != Role::LAUNCHER && part.others_run(*w) && !part.runs(*w))
        })
        .filter(|l| l.readers.iter().any(|r| part.runs(*r)))
        .map(|l| l.topic)
        .collect()
}

/// The Zenoh config the bridge of `part` opens: the user's `zenoh_config`, or the one
/// [`spawn`] writes from `listen` / `connect` into `<state>/bridge-<host>/zenoh.json5`.
pub fn zenoh_config(state_dir: &Path, part: &HostPart) -> PathBuf {
    match &part.spec.zenoh_config {
        Some(c) => c.clone(),
        None => state_dir
            .join(format!("bridge-{}", part.name))
            .join("zenoh.json5"),
    }
}

#[cfg(test)]
pub(crate) fn two_hosts() -> BTreeMap<String, HostSpec> {
    let text = r#"
        [robot]
        runs = ["body", "motor"]
        listen = ["tcp/127.0.0.1:7447"]
        [learner]
        runs = ["sensory-map", "q-learner", "logger"]
        connect = ["tcp/127.0.0.1:7447"]
    "#;
    toml::from_str(text).expect("two hosts")
}

#[cfg(test)]
mod tests;
