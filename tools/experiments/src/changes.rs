//! A run's live changes checked as the processes apply them: the `[[change]]` schedule (and
//! a change asked of a running graph, `somnav set`) applied in step order to the learners'
//! tables — and a graph's wheels, pace and nodes' keys — each read back by the config's own
//! rules, so a refusal is the config's message.

use crate::config::{GraphParts, RunConfig};
use somnav_interfaces::config::Learning;
use somnav_node::live::{MAX_CHANGES, learning_changed, not_live};
use somnav_q_learner::QConfig;
use somnav_sensory_map::MapConfig;

/// A node's key `key` (of `keys`, the node `node`'s) changed live to `value`: a key it
/// declared, and a value of the same kind as the declared one.
fn node_changed(
    keys: &mut std::collections::BTreeMap<String, somnav_node::live::Value>,
    node: &str,
    key: &str,
    value: &somnav_node::live::Value,
) -> Result<(), String> {
    use somnav_node::live::Value as V;
    let Some(declared) = keys.get(key) else {
        return Err(format!(
            "{node}.{key}: no such key (the node declares {})",
            {
                let names: Vec<&str> = keys.keys().map(String::as_str).collect();
                names.join(", ")
            }
        ));
    };
    let kind = |v: &V| match v {
        V::Bool(_) => "a yes/no (true or false)",
        V::Number(_) => "a number",
        V::String(_) => "a text",
        V::Array(_) => "a list",
        V::Object(_) => "a table",
        V::Null => "nothing",
    };
    if kind(declared) != kind(value) {
        return Err(format!(
            "{node}.{key} = {value}: the node declared {} ({declared})",
            kind(declared)
        ));
    }
    keys.insert(key.to_string(), value.clone());
    Ok(())
}

impl RunConfig {
    /// Checks the `[[change]]` schedule as the processes will apply it, in step order: each
    /// key one a learner changes live, each value valid after the changes before it (the
    /// config's own rules). The error gives the index of the `[[change]]` at fault.
    pub fn check_changes(&self) -> Result<(), (usize, String)> {
        self.after_changes().map(|_| ())
    }

    /// The learners' tables after every change of the schedule, checked as
    /// [`RunConfig::check_changes`] says: what a running graph's values are once it has
    /// applied them (`somnav get`).
    pub fn after_changes(&self) -> Result<Tables, (usize, String)> {
        let n: usize = self.change.iter().map(|c| c.set.len()).sum();
        if n > MAX_CHANGES {
            return Err((
                0,
                format!("{n} changes: at most {MAX_CHANGES} in one config"),
            ));
        }
        let mut order: Vec<(u64, usize, &String, &somnav_node::live::Value)> = Vec::new();
        for (i, c) in self.change.iter().enumerate() {
            if c.at == 0 {
                return Err((i, "[[change]] at = 0: steps count from 1".into()));
            }
            if c.set.is_empty() {
                return Err((
                    i,
                    "[[change]] sets nothing: add set = { \"key\" = value }".into(),
                ));
            }
            order.extend(c.set.iter().map(|(k, v)| (c.at, i, k, v)));
        }
        // Stable: two changes at one step keep the file's order (as the processes apply them).
        order.sort_by_key(|&(at, i, _, _)| (at, i));
        let (mut q, mut m, mut l, mut g) = (
            self.q_learner.clone(),
            self.sensory_map.clone(),
            self.learning.clone(),
            self.graph.clone(),
        );
        let mut seen = std::collections::HashSet::new();
        for &(at, i, key, value) in &order {
            if !seen.insert((at, key)) {
                return Err((i, format!("two changes of {key} at step {at}; keep one")));
            }
            let fail = |e: String| (i, format!("[[change]] at = {at}: {e}"));
            if value.is_null() {
                // TOML has no null: it is what a NaN or an infinity becomes.
                return Err(fail(format!("{key} = nan or inf: give a finite number")));
            }
            match key.split_once('.') {
                Some(("q_learner", k)) => q = q.changed(k, value).map_err(fail)?,
                Some(("sensory_map", k)) => m = m.changed(k, value).map_err(fail)?,
                Some(("learning", k)) => l = learning_changed(&l, k, value).map_err(fail)?,
                Some((node, k)) if g.as_ref().is_some_and(|g| g.nodes.contains_key(node)) => {
                    if let Some(keys) = g.as_mut().and_then(|g| g.nodes.get_mut(node)) {
                        node_changed(keys, node, k, value).map_err(fail)?;
                    }
                }
                Some(("motor", k)) => match &mut g {
                    Some(g) => g.motor = g.motor.changed(k, value).map_err(fail)?,
                    None => return Err(fail(no_graph(key))),
                },
                None if key == "rate_hz" => match &mut g {
                    Some(GraphParts {
                        rate_hz: Some(r), ..
                    }) => *r = rate_changed(value).map_err(fail)?,
                    Some(_) => {
                        return Err(fail(not_live(
                            "rate_hz",
                            "it paces a realtime graph; this one runs in lockstep",
                        )));
                    }
                    None => return Err(fail(no_graph(key))),
                },
                _ if !key.contains('.') && value.is_object() => {
                    return Err(fail(format!(
                        "{key} is a table: write each key whole and in quotes, \
                         set = {{ \"{key}.<name>\" = value }}"
                    )));
                }
                _ => {
                    return Err(fail(format!(
                        "{key} does not change live: the live keys are those of \
                         sensory_map, q_learner and learning (e.g. \"learning.frozen\")"
                    )));
                }
            }
        }
        Ok(Tables {
            q_learner: q,
            sensory_map: m,
            learning: l,
            graph: g,
        })
    }
}

/// The refusal of a graph's key (`motor.*`, `rate_hz`) in a run in one process.
fn no_graph(key: &str) -> String {
    format!("{key} is a graph's (its wheels or pace): a run in one process has none")
}

/// `rate_hz` changed live to `value`, in the config's range.
fn rate_changed(value: &somnav_node::live::Value) -> Result<f64, String> {
    let r = value
        .as_f64()
        .ok_or_else(|| format!("rate_hz = {value}: give a number of steps per second"))?;
    somnav_interfaces::limits::real("rate_hz", r, 0.01, 1000.0, "steps per second")?;
    Ok(r)
}

/// The tables of a run's config that change live, as they stand after some changes.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Tables {
    /// The Motor Map's.
    pub q_learner: QConfig,
    /// The Sensory Map's.
    pub sensory_map: MapConfig,
    /// Which parts learn.
    pub learning: Learning,
    /// A graph's wheels and pace (their keys at the top: `motor`, `rate_hz`).
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub graph: Option<GraphParts>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_nodes_key_changes_to_a_value_of_the_kind_it_declared() {
        use serde_json::json;
        let mut keys = std::collections::BTreeMap::from([
            ("gain".to_string(), json!(0.5)),
            ("mode".to_string(), json!("calm")),
        ]);
        node_changed(&mut keys, "policy", "gain", &json!(2)).unwrap();
        assert_eq!(keys["gain"], json!(2));
        assert_eq!(
            node_changed(&mut keys, "policy", "gain", &json!("fast")).unwrap_err(),
            "policy.gain = \"fast\": the node declared a number (2)"
        );
        assert_eq!(
            node_changed(&mut keys, "policy", "offset", &json!(1)).unwrap_err(),
            "policy.offset: no such key (the node declares gain, mode)"
        );
        node_changed(&mut keys, "policy", "mode", &json!("brisk")).unwrap();
        assert_eq!(keys["mode"], json!("brisk"));
    }
}
