//! The world as a live key: `world` changed while the robot learns (`[[change]] at = 5000,
//! set = { world = "config/worlds/world2.toml" }`). The body stays where it stands, its noise
//! stream and step clock go on; a change to a world file that does not parse is refused when
//! the schedule is checked, one whose walls or movers stand on the robot when it comes.

use somnav_node::declare::LiveTable;
use somnav_node::live::Value;
use somnav_world::{World, WorldText};
use std::path::Path;

/// The world the body is in (`world`), a top-level key the body owns. Its value is a world
/// file's path; a change is checked by loading that file as any world is.
pub const WORLD: LiveTable = LiveTable {
    name: "world",
    read: |config| {
        Ok(match config.get("world") {
            // A plan carries the world's text; its file names it.
            Some(Value::Object(text)) => text.get("file").cloned().unwrap_or(Value::Null),
            Some(v) => v.clone(),
            None => Value::Null,
        })
    },
    changed: |_, _, value| {
        load(value)?;
        Ok(value.clone())
    },
};

/// The world a `world` change names, loaded and checked; the message names the file, the
/// line and the fix.
pub fn load(value: &Value) -> Result<World, String> {
    let file = value.as_str().ok_or_else(|| {
        format!("world = {value}: give the path of a world file (\"config/worlds/world2.toml\")")
    })?;
    WorldText::read(Path::new(file))
        .and_then(|t| t.world())
        .map_err(|e| format!("world = \"{file}\": {e}"))
}
