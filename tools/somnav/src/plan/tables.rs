//! The config's text as the plan's tables: JSON, every path resolved as the processes would
//! have resolved it, the files it names read in (the world's text, a replay's index), so no
//! process needs the config or its files.

use serde_json::{Map, Value};
use somnav_interfaces::FileError;
use somnav_interfaces::config::resolve;
use std::path::{Path, PathBuf};

/// The key of the plan (no key of a config file) that holds the description of the
/// recording a replay reads (`raw.toml`, [`somnav_node::raw::Meta`]), read once by the plan.
pub const RAW_INDEX: &str = "raw_index";

/// The config text `src` of `config` as JSON tables, with every path in it resolved as the
/// processes would have resolved it from the file's place (a replay's folder), and the
/// world file's text in place of its name ([`somnav_world::WorldText`]), so the plan means
/// the same wherever a process runs and whatever becomes of the files.
pub fn tables(src: &str, config: &Path) -> Result<Map<String, Value>, FileError> {
    let bad = |message: String| FileError {
        path: config.to_path_buf(),
        line: None,
        message,
    };
    let t: toml::Table = toml::from_str(src).map_err(|e| bad(e.message().to_string()))?;
    let Value::Object(mut m) = serde_json::to_value(t).map_err(|e| bad(e.to_string()))? else {
        return Err(bad("the config is no table".into()));
    };
    let absolute = |v: &mut Value| {
        if let Some(p) = v.as_str() {
            let r = resolve(Path::new(p), config);
            let r = std::fs::canonicalize(&r).unwrap_or(r);
            *v = Value::String(r.display().to_string());
        }
    };
    // The world travels as its text: a process restarted after its file went still has it.
    if let Some(w) = m.get_mut("world") {
        absolute(w);
        if let Some(file) = w.as_str() {
            let text = somnav_world::WorldText::read(Path::new(file))?;
            *w = serde_json::to_value(text).map_err(|e| bad(e.to_string()))?;
        }
    }
    // A world change and a fleet's robot's own world travel as their paths, their texts
    // beside them: read once, here.
    let mut files: Vec<String> = Vec::new();
    if let Some(changes) = m.get_mut("change") {
        somnav_sim::world_change::resolve_changes(changes, config);
        files.extend(
            changes
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|c| c.get("set")?.get(somnav_sim::WORLD.name)?.as_str())
                .map(str::to_string),
        );
    }
    for r in m
        .get_mut("fleet")
        .and_then(Value::as_array_mut)
        .into_iter()
        .flatten()
    {
        if let Some(w) = r.get_mut("world") {
            absolute(w);
            files.extend(w.as_str().map(str::to_string));
        }
    }
    let mut texts = Map::new();
    for file in files {
        let text = somnav_world::WorldText::read(Path::new(&file))?;
        let text = serde_json::to_value(text).map_err(|e| bad(e.to_string()))?;
        texts.insert(file, text);
    }
    if !texts.is_empty() {
        m.insert(
            somnav_sim::world_change::WORLD_TEXTS.into(),
            Value::Object(texts),
        );
    }
    if let Some(r) = m.get_mut("replay").and_then(|r| r.get_mut("raw")) {
        absolute(r);
        let dir = PathBuf::from(r.as_str().unwrap_or_default());
        // Checked by the spec (`[replay] raw`) before any plan is made.
        if let Some(meta) = somnav_node::raw::Meta::read(&dir)? {
            let index = serde_json::to_value(meta).map_err(|e| bad(e.to_string()))?;
            m.insert(RAW_INDEX.into(), index);
        }
    }
    Ok(m)
}
