//! What runs now: the nodes and services of a graph, the graphs with a launcher. For the
//! launcher's start-up checks, `somnav status` and the tests.

use crate::payload::{GraphStatus, Payload};
use crate::port::{IpcError, Svc, domain, err, service_name};
use iceoryx2::prelude::*;

/// The nodes of graph `graph` now: (name, alive). Dead ones are what a killed process left.
pub fn graph_nodes(graph: &str) -> Result<Vec<(String, bool)>, IpcError> {
    use iceoryx2::node::NodeView;
    domain()?;
    let prefix = format!("{graph}/");
    let mut out = Vec::new();
    iceoryx2::node::Node::<Svc>::list(Config::global_config(), |state| {
        let (view_name, alive) = match &state {
            NodeState::Alive(v) => (v.details().as_ref().map(|d| d.name().to_string()), true),
            NodeState::Dead(v) => (v.details().as_ref().map(|d| d.name().to_string()), false),
            _ => (None, false),
        };
        if let Some(n) = view_name.filter(|n| n.starts_with(&prefix)) {
            out.push((n, alive));
        }
        CallbackProgression::Continue
    })
    .map_err(|e| err("cannot list nodes of graph", graph, e))?;
    Ok(out)
}

/// The pid of the launcher of graph `graph` on this machine, if one runs: the one a client
/// here asks (on a graph over several hosts, the others' launchers hear it too, over the link).
pub fn launcher_pid(graph: &str) -> Result<Option<u32>, IpcError> {
    domain()?;
    use iceoryx2::node::NodeView;
    let name = format!("{graph}/launcher");
    let mut pid = None;
    iceoryx2::node::Node::<Svc>::list(Config::global_config(), |state| {
        if let NodeState::Alive(v) = &state
            && v.details()
                .as_ref()
                .is_some_and(|d| d.name().as_str() == name)
        {
            pid = v.id().pid::<Svc>().ok().map(|p| p.value() as u32);
        }
        CallbackProgression::Continue
    })
    .map_err(|e| err("cannot list nodes of graph", graph, e))?;
    Ok(pid)
}

/// The names of the graphs that have a status service now (running launchers).
pub fn running_graphs() -> Result<Vec<String>, IpcError> {
    domain()?;
    let mut out = Vec::new();
    <Svc as iceoryx2::service::Service>::list(Config::global_config(), |s| {
        let name = s.static_details.name().to_string();
        if let Some(g) = name
            .strip_prefix("somnav/")
            .and_then(|r| r.strip_suffix(&format!("/{}", GraphStatus::TOPIC)))
        {
            out.push(g.to_string());
        }
        CallbackProgression::Continue
    })
    .map_err(|e| err("cannot list services", "somnav/*", e))?;
    out.sort();
    Ok(out)
}

/// The services of graph `graph` that exist now.
pub fn graph_services(graph: &str) -> Result<Vec<String>, IpcError> {
    domain()?;
    let prefix = service_name(graph, "");
    let mut out = Vec::new();
    <Svc as iceoryx2::service::Service>::list(Config::global_config(), |s| {
        let name = s.static_details.name().to_string();
        if name.starts_with(&prefix) {
            out.push(name);
        }
        CallbackProgression::Continue
    })
    .map_err(|e| err("cannot list services of graph", graph, e))?;
    Ok(out)
}
