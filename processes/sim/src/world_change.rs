//! The world as a live key: `world` changed while the robot learns (`[[change]] at = 5000,
//! set = { world = "config/worlds/world2.toml" }`). The body stays where it stands, its noise
//! stream and step clock go on; a change to a world file that does not parse is refused when
//! the schedule is checked, one whose walls or movers stand on the robot when it comes.

use somnav_node::declare::LiveTable;
use somnav_node::live::Value;
use somnav_node::payload::LIVE_VALUE;
use somnav_world::{World, WorldText};
use std::path::Path;

pub use somnav_node::declare::WORLD_TEXTS;

/// The world the body is in (`world`), a top-level key the body owns. Its value is a world
/// file's path; a change is checked by loading that file as any world is.
pub const WORLD: LiveTable = LiveTable {
    name: "world",
    read: |config| {
        // Only a simulated body has a world to change (`null`: not live in this graph).
        if config
            .get("body")
            .and_then(Value::as_str)
            .is_some_and(|b| b != "sim")
        {
            return Ok(Value::Null);
        }
        Ok(match config.get("world") {
            // A plan carries the world's text; its file names it.
            Some(Value::Object(text)) => text.get("file").cloned().unwrap_or(Value::Null),
            Some(v) => v.clone(),
            None => Value::Null,
        })
    },
    changed: |table, _, value| {
        if table.is_null() {
            return Err(somnav_node::live::not_live(
                "world",
                "a Khepera drives in the room it is in, a replay in the recorded run's; the \
                 simulator's world changes live",
            ));
        }
        load(value)?;
        Ok(value.clone())
    },
};

/// Resolves the world file of each `world` change in the `[[change]]` tables `changes` (the
/// JSON of a config's `change` array) as `world` is resolved, from the config's place
/// `config`: a plan or a check then reads the same file whatever the working folder.
pub fn resolve_changes(changes: &mut Value, config: &Path) {
    let Some(list) = changes.as_array_mut() else {
        return;
    };
    for c in list {
        if let Some(w) = c.get_mut("set").and_then(|s| s.get_mut(WORLD.name))
            && let Some(file) = w.as_str()
        {
            let r = somnav_interfaces::config::resolve(Path::new(file), config);
            let r = std::fs::canonicalize(&r).unwrap_or(r);
            *w = Value::String(r.display().to_string());
        }
    }
}

/// The world a `world` change names, loaded and checked; the message names the file, the
/// line and the fix.
pub fn load(value: &Value) -> Result<World, String> {
    let file = value.as_str().ok_or_else(|| {
        format!("world = {value}: give the path of a world file (\"config/worlds/world2.toml\")")
    })?;
    // The path travels in a live change's value, whole.
    let len = value.to_string().len();
    if len > LIVE_VALUE {
        return Err(format!(
            "world = \"{file}\": a path of {len} bytes (quoted); a change carries at most \
             {LIVE_VALUE}: put the world file in a folder with a shorter path"
        ));
    }
    WorldText::read(Path::new(file))
        .and_then(|t| t.world())
        .map_err(|e| format!("world = \"{file}\": {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn config(v: Value) -> serde_json::Map<String, Value> {
        v.as_object().cloned().unwrap_or_default()
    }

    #[test]
    fn the_world_changes_live_for_the_simulator_only_to_a_world_that_loads() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let w2 = root.join("config/worlds/world2.toml").display().to_string();
        // A plan's world is its text: the table is its file.
        let sim = config(json!({ "world": { "file": "config/worlds/world1.toml", "toml": "" } }));
        let table = (WORLD.read)(&sim).unwrap();
        assert_eq!(table, json!("config/worlds/world1.toml"));
        assert_eq!((WORLD.changed)(&table, "", &json!(w2)).unwrap(), json!(w2));
        let e = (WORLD.changed)(&table, "", &json!("/nonexistent/w.toml")).unwrap_err();
        assert!(
            e.contains("/nonexistent/w.toml: cannot read the world file"),
            "{e}"
        );
        let e = (WORLD.changed)(&table, "", &json!(3)).unwrap_err();
        assert!(e.contains("give the path of a world file"), "{e}");
        let long = format!("/{}.toml", "w".repeat(200));
        let e = (WORLD.changed)(&table, "", &json!(long)).unwrap_err();
        assert!(e.contains("a change carries at most 192"), "{e}");
        // A Khepera, or a replay: no world of ours to change.
        for body in ["khepera", "replay"] {
            let t = (WORLD.read)(&config(json!({ "body": body, "world": "w.toml" }))).unwrap();
            let e = (WORLD.changed)(&t, "", &json!(w2)).unwrap_err();
            assert!(e.starts_with("world cannot change live: a Khepera"), "{e}");
        }
        // A relative path of a schedule, from the config's place.
        let mut changes = json!([{ "at": 5, "set": { "world": "config/worlds/world2.toml" } }]);
        resolve_changes(&mut changes, &root.join("config/sim.toml"));
        let got = changes[0]["set"]["world"].as_str().unwrap().to_string();
        assert!(
            Path::new(&got).is_absolute() && got.ends_with("config/worlds/world2.toml"),
            "{got}"
        );
    }
}
