//! A run's live changes checked as their owners will apply them: the `[[change]]` schedule
//! (and a change asked of a running graph, `somnav set`) applied in step order to the live
//! tables its processes declare ([`LiveTable`]) and to the keys of the user's nodes, each
//! value read back by its owner's own rules, so a refusal is the config's message. The
//! launcher checks a graph's schedule with every declared table; the in-process runner with
//! the learners' alone — one loop, whoever owns the keys.

use crate::declare::LiveTable;
use crate::live::{ChangeSpec, MAX_CHANGES, Value, learning_changed, not_live};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Map;
use somnav_interfaces::config::Learning;
use std::collections::{BTreeMap, HashSet};

/// The config's table `name` read as a `T` (its defaults where the config has none), as a
/// live table's value.
pub fn read_table<T: DeserializeOwned + Serialize + Default>(
    config: &Map<String, Value>,
    name: &str,
) -> Result<Value, String> {
    let table: T = match config.get(name) {
        Some(v) => serde_json::from_value(v.clone()).map_err(|e| format!("[{name}]: {e}"))?,
        None => T::default(),
    };
    serde_json::to_value(table).map_err(|e| format!("[{name}]: {e}"))
}

/// The live table `table` (a `T`) after `change`, which reads it back by its own rules.
pub fn change_table<T: DeserializeOwned + Serialize>(
    table: &Value,
    change: impl FnOnce(&T) -> Result<T, String>,
) -> Result<Value, String> {
    let now: T = serde_json::from_value(table.clone()).map_err(|e| e.to_string())?;
    serde_json::to_value(change(&now)?).map_err(|e| e.to_string())
}

/// Checks the step a change is due at: from 1, and one a config can write (a TOML integer:
/// at most 2^63 - 1, which no run reaches). The step and why not, if not.
pub fn check_step(at: u64) -> Result<(), String> {
    if at == 0 {
        return Err("0: steps count from 1".into());
    }
    if i64::try_from(at).is_err() {
        return Err(format!(
            "{at}: a step is at most {} (a config's integer)",
            i64::MAX
        ));
    }
    Ok(())
}

/// Which parts learn (`learning.frozen`, `.sensory`, `.motor`): a table both learners own.
pub const LEARNING: LiveTable = LiveTable {
    name: "learning",
    read: |config| read_table::<Learning>(config, "learning"),
    changed: |table, key, value| change_table(table, |l| learning_changed(l, key, value)),
};

/// The pace of a realtime graph (`rate_hz`), a top-level key a body owns: live in realtime
/// only (nothing paces a lockstep graph), in the config's range.
pub const RATE: LiveTable = LiveTable {
    name: "rate_hz",
    read: |config| {
        let realtime = config.get("mode").and_then(Value::as_str) == Some("realtime");
        Ok(match config.get("rate_hz") {
            _ if !realtime => Value::Null,
            Some(r) => r.clone(),
            None => Value::from(crate::config::default_rate()),
        })
    },
    changed: |table, _, value| {
        if table.is_null() {
            return Err(not_live(
                "rate_hz",
                "it paces a realtime graph; this one runs in lockstep",
            ));
        }
        let r = value
            .as_f64()
            .ok_or_else(|| format!("rate_hz = {value}: give a number of steps per second"))?;
        somnav_interfaces::limits::rate_hz(r)?;
        Ok(Value::from(r))
    },
};

/// The live tables of a run as they stand: each table by its name, each user's node's keys
/// by the node's name.
pub type Tables = BTreeMap<String, Value>;

/// What a schedule is checked against: the owners' live tables, the config they are read
/// from, and the keys the user's nodes declare (`[[node]] keys`, by node).
pub struct Owners<'a> {
    /// The live tables, each once (a table two processes own is one table).
    pub tables: Vec<LiveTable>,
    /// The config's tables (and top-level keys).
    pub config: &'a Map<String, Value>,
    /// Each node's keys and their values in the config.
    pub nodes: &'a BTreeMap<String, BTreeMap<String, Value>>,
}

impl Owners<'_> {
    /// The tables as the run starts with them.
    pub fn read(&self) -> Result<Tables, String> {
        let mut tables = Tables::new();
        for t in &self.tables {
            tables.insert(t.name.to_string(), (t.read)(self.config)?);
        }
        for (name, keys) in self.nodes {
            let keys = keys.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
            tables.insert(name.clone(), Value::Object(keys));
        }
        Ok(tables)
    }

    /// Checks `schedule` as the owners will apply it, in step order (two changes of one
    /// step in the file's order): each key one an owner changes live, each value valid
    /// after the changes before it. The tables after them all, or the index of the
    /// `[[change]]` at fault and why.
    pub fn after(&self, schedule: &[ChangeSpec]) -> Result<Tables, (usize, String)> {
        let n: usize = schedule.iter().map(|c| c.set.len()).sum();
        if n > MAX_CHANGES {
            return Err((
                0,
                format!("{n} changes: at most {MAX_CHANGES} in one config"),
            ));
        }
        let mut order: Vec<(u64, usize, &String, &Value)> = Vec::new();
        for (i, c) in schedule.iter().enumerate() {
            check_step(c.at).map_err(|e| (i, format!("[[change]] at = {e}")))?;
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
        let mut tables = self.read().map_err(|e| (0, e))?;
        let mut seen = HashSet::new();
        for &(at, i, key, value) in &order {
            if !seen.insert((at, key)) {
                return Err((i, format!("two changes of {key} at step {at}; keep one")));
            }
            let fail = |e: String| (i, format!("[[change]] at = {at}: {e}"));
            let changed = self.changed(&tables, key, value).map_err(fail)?;
            tables.insert(changed.0, changed.1);
        }
        Ok(tables)
    }

    /// `key` changed to `value` in `tables`: the name of the table it is in and the table
    /// after the change, or why not.
    pub fn changed(
        &self,
        tables: &Tables,
        key: &str,
        value: &Value,
    ) -> Result<(String, Value), String> {
        if value.is_null() {
            // TOML has no null: it is what a NaN or an infinity becomes.
            return Err(format!("{key} = nan or inf: give a finite number"));
        }
        let (name, rest) = key.split_once('.').unwrap_or((key, ""));
        let whole = || {
            format!(
                "{key} is a table: write each key whole and in quotes, \
                 set = {{ \"{key}.<name>\" = value }}"
            )
        };
        if let Some(keys) = self.nodes.get(name) {
            if rest.is_empty() {
                return Err(whole());
            }
            let mut now = tables.get(name).cloned().unwrap_or(Value::Null);
            node_changed(&mut now, keys, name, rest, value)?;
            return Ok((name.to_string(), now));
        }
        let owner = self.tables.iter().find(|t| t.name == name);
        let now = tables.get(name).unwrap_or(&Value::Null);
        match owner {
            Some(_) if rest.is_empty() && (now.is_object() || value.is_object()) => Err(whole()),
            Some(t) => Ok((name.to_string(), (t.changed)(now, rest, value)?)),
            None if rest.is_empty() && value.is_object() => Err(whole()),
            None => {
                let names: Vec<&str> = self.tables.iter().map(|t| t.name).collect();
                Err(format!(
                    "{key} does not change live: the live keys are those of {}",
                    names.join(", ")
                ))
            }
        }
    }

    /// The live keys of `tables`, with their values: a table's leaves that a change to
    /// their own value passes (a table none of whose leaves is, but that changes as one —
    /// the temperature's schedule — is one key), and every key of a user's node.
    pub fn keys(&self, tables: &Tables) -> Vec<(String, Value)> {
        let mut out = Vec::new();
        for (name, table) in tables {
            self.leaves(tables, name, table, &mut out);
        }
        out
    }

    /// The live keys at and under `key` (whose value is `v`), into `out`.
    fn leaves(&self, tables: &Tables, key: &str, v: &Value, out: &mut Vec<(String, Value)>) {
        let before = out.len();
        if let Value::Object(map) = v {
            for (k, x) in map {
                self.leaves(tables, &format!("{key}.{k}"), x, out);
            }
        }
        if out.len() == before && self.changed(tables, key, v).is_ok() {
            out.push((key.to_string(), v.clone()));
        }
    }
}

/// A node's key `key` (of `declared`, the node `node`'s) changed live to `value` in `now`
/// (its keys as they stand): a key it declared, and a value of the same kind.
fn node_changed(
    now: &mut Value,
    declared: &BTreeMap<String, Value>,
    node: &str,
    key: &str,
    value: &Value,
) -> Result<(), String> {
    let Some(was) = declared.get(key) else {
        let names: Vec<&str> = declared.keys().map(String::as_str).collect();
        return Err(format!(
            "{node}.{key}: no such key (the node declares {})",
            names.join(", ")
        ));
    };
    let kind = |v: &Value| match v {
        Value::Bool(_) => "a yes/no (true or false)",
        Value::Number(_) => "a number",
        Value::String(_) => "a text",
        Value::Array(_) => "a list",
        Value::Object(_) => "a table",
        Value::Null => "nothing",
    };
    if kind(was) != kind(value) {
        return Err(format!(
            "{node}.{key} = {value}: the node declared {} ({was})",
            kind(was)
        ));
    }
    if let Value::Object(m) = now {
        m.insert(key.to_string(), value.clone());
    }
    Ok(())
}

#[cfg(test)]
mod tests;
