//! What keeps a graph on several hosts closed to strangers: with the lab's keys every
//! endpoint is TLS with mutual authentication; without them an endpoint off loopback is
//! refused unless the host table says `insecure = true` (and then warned of); a user's own
//! Zenoh config is held to the same rule.

use super::{HostSpec, SplitError};
use std::collections::BTreeMap;
use std::path::Path;

/// The protocols whose links Zenoh encrypts and authenticates with TLS.
const TLS_PROTOCOLS: [&str; 2] = ["tls", "quic"];

/// Closed by default: with keys, every endpoint is TLS; without, an endpoint off loopback
/// is refused unless the table says `insecure = true`.
pub(super) fn secured(host: &str, h: &HostSpec) -> Result<(), SplitError> {
    let insecure = h.insecure.as_ref().is_some_and(|i| *i.get_ref());
    if let Some(k) = &h.keys {
        let at = Some(k.span().start);
        if insecure {
            return Err((
                format!(
                    "hosts.{host}: keys and insecure = true say opposite things; remove \
                     insecure (the keys secure every link)"
                ),
                at,
            ));
        }
        if h.zenoh_config.is_some() {
            return Err((
                format!(
                    "hosts.{host}: zenoh_config is used as it is, so its TLS goes in that \
                     file; remove keys here, or remove zenoh_config and keep keys"
                ),
                at,
            ));
        }
    }
    for (key, list) in [("listen", &h.listen), ("connect", &h.connect)] {
        for e in list {
            let (proto, addr) = parts(e.get_ref());
            let at = Some(e.span().start);
            let tls = TLS_PROTOCOLS.contains(&proto);
            if h.keys.is_some() && !tls {
                return Err((
                    format!(
                        "hosts.{host}.{key}: '{}' is neither encrypted nor authenticated, and \
                         the host has keys for that: write tls/{addr}",
                        e.get_ref()
                    ),
                    at,
                ));
            }
            if h.keys.is_none() && tls {
                return Err((
                    format!(
                        "hosts.{host}.{key}: '{}' needs certificates: make the lab's keys \
                         (`somnav keys init lab-keys --hosts <every host>`) and name them here \
                         (keys = \"lab-keys\")",
                        e.get_ref()
                    ),
                    at,
                ));
            }
            if h.keys.is_none() && !insecure && !loopback(addr) {
                return Err((
                    format!(
                        "hosts.{host}.{key}: '{}' is open to anyone who reaches it: nothing \
                         authenticates the peers, which could read every frame and drive the \
                         wheels. Make the lab's keys (`somnav keys init lab-keys --hosts \
                         <every host>`), name them in every host table (keys = \"lab-keys\") \
                         and write tls/ endpoints; or, on a network you trust, say \
                         insecure = true",
                        e.get_ref()
                    ),
                    at,
                ));
            }
        }
    }
    Ok(())
}

/// What Zenoh reads in a user's `zenoh_config` (`somnav-bridge --check-config`): its
/// endpoints, and whether its TLS checks the peer's certificate or user-password
/// authentication is on.
#[derive(Debug, Default, serde::Deserialize)]
pub struct ZenohSummary {
    /// Its listen endpoints.
    pub listen: Vec<String>,
    /// Its connect endpoints.
    pub connect: Vec<String>,
    /// `transport.link.tls.enable_mtls`.
    pub mtls: bool,
    /// `transport.auth.usrpwd` set.
    pub usrpwd: bool,
    /// `scouting.multicast.enabled` (Zenoh's default: on).
    #[serde(default)]
    pub multicast: bool,
}

/// Has Zenoh itself read the user's Zenoh config `file`, as the bridge will open it: what it
/// found, or why Zenoh refuses it (and how to build the bridge, if it is not built).
pub fn read_zenoh_config(file: &Path) -> Result<ZenohSummary, String> {
    let exe = crate::placement::bin_dir()
        .map_err(|e| e.to_string())?
        .join("somnav-bridge");
    let out = std::process::Command::new(&exe)
        .arg("--check-config")
        .arg(file)
        .stdin(std::process::Stdio::null())
        .output()
        .map_err(|e| {
            format!(
                "cannot have {} read by Zenoh: no bridge {} ({e}); build it with `cargo build \
                 -p somnav-bridge`",
                file.display(),
                exe.display()
            )
        })?;
    if !out.status.success() {
        return Err(format!(
            "Zenoh cannot use {}: {}",
            file.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    serde_json::from_slice(&out.stdout).map_err(|e| format!("the bridge's summary: {e}"))
}

/// Closed by default for a user's `zenoh_config` too (what Zenoh read in it: `z`): no
/// multicast scouting; a listen endpoint off loopback needs mutual TLS or user-password
/// authentication, a connect endpoint off loopback TLS or authentication; unless
/// `insecure = true`.
pub fn zenoh_config_open(host: &str, z: &ZenohSummary, insecure: bool) -> Result<(), String> {
    if insecure {
        return Ok(());
    }
    // Whatever guards its links, multicast scouting tells the whole network the graph is
    // there and has the bridge join the peers that answer.
    if z.multicast {
        return Err(format!(
            "hosts.{host}.zenoh_config: multicast scouting is on (Zenoh's default when the \
             file says nothing): the bridge would announce the graph to the whole network and \
             join the peers it finds; add scouting: {{ multicast: {{ enabled: false }} }} to \
             the file, or say insecure = true"
        ));
    }
    if z.usrpwd {
        return Ok(());
    }
    for (key, list) in [("listen", &z.listen), ("connect", &z.connect)] {
        for e in list {
            let (proto, addr) = parts(e);
            let closed = TLS_PROTOCOLS.contains(&proto) && (key == "connect" || z.mtls);
            if !closed && !loopback(addr) {
                return Err(format!(
                    "hosts.{host}.zenoh_config: its {key} endpoint '{e}' is open to anyone who \
                     reaches it: it has neither {} nor user-password authentication; add them \
                     to the file, or use the lab's keys (`somnav keys init`, keys = \"…\") \
                     instead of a zenoh_config, or say insecure = true",
                    if key == "listen" {
                        "mutual TLS (enable_mtls)"
                    } else {
                        "TLS"
                    }
                ));
            }
        }
    }
    Ok(())
}

/// An endpoint's protocol and `<address>:<port>` (its metadata suffix dropped).
fn parts(e: &str) -> (&str, &str) {
    let e = e.split('#').next().unwrap_or("");
    e.split_once('/').unwrap_or((e, ""))
}

/// Whether the `<address>:<port>` of an endpoint is on loopback: only this machine reaches it.
fn loopback(addr: &str) -> bool {
    let host = addr.rsplit_once(':').map_or(addr, |(h, _)| h);
    if host == "localhost" {
        return true;
    }
    let host = host
        .strip_prefix('[')
        .and_then(|h| h.strip_suffix(']'))
        .unwrap_or(host);
    host.parse::<std::net::IpAddr>()
        .is_ok_and(|ip| ip.is_loopback())
}

/// The warnings of a split that `somnav check` and `somnav run` print: each endpoint off
/// loopback that `insecure = true` leaves open (of `only` host, or of all).
pub fn insecure_links(hosts: &BTreeMap<String, HostSpec>, only: Option<&str>) -> Vec<String> {
    let mut out = Vec::new();
    for (host, h) in hosts {
        if only.is_some_and(|o| o != host) || h.insecure.as_ref().is_none_or(|i| !*i.get_ref()) {
            continue;
        }
        for (key, list) in [("listen", &h.listen), ("connect", &h.connect)] {
            for e in list {
                if !loopback(parts(e.get_ref()).1) {
                    out.push(format!(
                        "warning: hosts.{host}.{key}: '{}' is insecure (insecure = true): \
                         whoever reaches it reads every frame of the graph and can write into \
                         it; `somnav keys init` makes the keys that close it",
                        e.get_ref()
                    ));
                }
            }
        }
    }
    out
}

/// Warnings for each connector on loopback whose protocol and port no host of the config
/// listens on: only this machine reaches a loopback endpoint, so nothing of the graph
/// answers it (a typo of the port, or a listener left out), and the run would wait for the
/// link. (A listener outside the config, a Zenoh router, is possible: so a warning.)
pub fn unheard_connects(hosts: &BTreeMap<String, HostSpec>, only: Option<&str>) -> Vec<String> {
    let port_of = |e: &str| {
        let (proto, addr) = parts(e);
        (
            proto.to_string(),
            addr.rsplit_once(':').map(|(_, p)| p.to_string()),
        )
    };
    let heard: Vec<_> = hosts
        .values()
        .flat_map(|h| h.listen.iter().map(|e| port_of(e.get_ref())))
        .collect();
    let mut out = Vec::new();
    for (host, h) in hosts {
        if only.is_some_and(|o| o != host) {
            continue;
        }
        for e in &h.connect {
            let e = e.get_ref();
            if loopback(parts(e).1) && !heard.contains(&port_of(e)) {
                out.push(format!(
                    "warning: hosts.{host}.connect: '{e}' is on loopback, where no host of \
                     this config listens with that protocol and port: the link would never \
                     come up; connect to a host's listen endpoint"
                ));
            }
        }
    }
    out
}
