//! What a process crate says of itself, once: its role, the config's tables its process reads,
//! the live tables it owns, the topics it reads and writes and its place in the start and stop
//! order. The launcher registers each crate's [`Declaration`] in one list and builds from it
//! the graph's topology (`Topology::of`, which reads these), what each node of the plan gets
//! and which process a live change is ordered to, so none is a list written again beside the
//! process; the process's own ports open only on the topics it declares.

use crate::payload::BodyKind;
use crate::role::Role;
use serde::Deserializer;
use serde::de::{self, DeserializeOwned, Visitor};
use serde_json::Value;

/// The names under which a node's parameters carry what the run gives a process beside the
/// config's tables: a process takes one by a field of that name in its `Keys` type, and the
/// plan gives each node exactly what its `Keys` names (no config key has these names).
pub mod run_keys {
    /// A body's pauses (`somnav run --pause-at STEP --pause-until FILE`, repeatable), each a
    /// step and the file whose existence ends it: `[[step, file], ...]`.
    pub const PAUSES: &str = "pauses";
    /// Where the logger writes its `.rrd` (`somnav run --record`).
    pub const RRD: &str = "rrd";
    /// The logger's live viewer (`--connect URL`, `--spawn`): a `args::Viewer`.
    pub const VIEWER: &str = "viewer";
    /// The recorder's raw folder (`--raw DIR`).
    pub const RAW_DIR: &str = "raw_dir";
    /// The config's text, which the recorder keeps with its recording (a raw recording
    /// replays with the config it was made with).
    pub const CONFIG_TEXT: &str = "config_text";
    /// All of them.
    pub const ALL: [&str; 5] = [PAUSES, RRD, VIEWER, RAW_DIR, CONFIG_TEXT];
}

/// The key of a plan that holds the text of each world the `[[change]]` schedule changes to,
/// by its file (no key of a config file): the simulator applies a world as the plan read it,
/// the logger draws it so.
pub const WORLD_TEXTS: &str = "world_texts";

/// One process of the graph, as its crate declares it.
#[derive(Debug, Clone, Copy)]
pub struct Declaration {
    /// The role it plays.
    pub role: Role,
    /// Which body it is, for a body (`None` for the other roles).
    pub body: Option<BodyKind>,
    /// The config's top-level keys its process reads, and what it takes of the run's
    /// ([`run_keys`]): its `Keys` type's fields ([`fields`]).
    pub keys: fn() -> Vec<&'static str>,
    /// The live tables (or top-level keys) it owns, each with its rules: a change of a key
    /// under one of them is checked by them and ordered to it.
    pub live: &'static [LiveTable],
    /// The topics it reads, its per-step input among them (a loop's process reads one).
    pub reads: fn() -> Vec<&'static str>,
    /// The topics it writes, its per-step output among them (a loop's process writes one);
    /// the event log and its report of itself go without saying.
    pub writes: fn() -> Vec<&'static str>,
    /// Where it stands in the start and stop order.
    pub place: Place,
}

/// A table of the config (or a top-level key) whose keys change while the run goes on, as
/// its owner declares it: its name and its rules, so a live key lives in its owner's crate
/// alone (the schedule module checks every change with them).
#[derive(Debug, Clone, Copy)]
pub struct LiveTable {
    /// The table's name (`q_learner`) or the top-level key (`rate_hz`).
    pub name: &'static str,
    /// Its value as a run starts: read from the config's tables and top-level keys by its
    /// rules, its defaults filled (`null`: it does not change live in this graph).
    pub read: fn(config: &serde_json::Map<String, Value>) -> Result<Value, String>,
    /// `table` with `key` (its dotted path inside the table; empty for a top-level key)
    /// changed to `value`, read back by the config's rules: the new table, or why not.
    pub changed: fn(table: &Value, key: &str, value: &Value) -> Result<Value, String>,
}

/// Where a process stands in the start and stop order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Place {
    /// A hop of the control loop: started after the observers, downstream first (each
    /// reader there before its writer), stopped body first, so no new step begins.
    Loop,
    /// It only watches the graph and the loop never waits on it.
    Observer(Watch),
}

/// How an observer watches: when it runs, in what order, where and how hard. It polls, is
/// started before the loop and stopped after it, given the close grace to finish.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Watch {
    /// The lowest rank starts first and stops last (the recorder, rank 0, sees the logger
    /// start and records its last words).
    pub rank: u8,
    /// The [`run_keys`] that switch it on: it runs when the run gives one of them a value
    /// (the logger a recording or a viewer, the recorder a raw folder).
    pub on: &'static [&'static str],
    /// On a graph over several hosts, the role whose host runs it too; none: a host names it
    /// in its `runs`.
    pub beside: Option<Role>,
    /// Its nice value: above 0, it yields the CPU to the control loop when both want it.
    pub nice: i32,
}

impl Declaration {
    /// Whether it is the process that plays `role` (a body: of kind `body`).
    pub fn plays(&self, role: Role, body: BodyKind) -> bool {
        self.role == role && self.body.is_none_or(|b| b == body)
    }

    /// Whether it declares that it reads (`reading`) or writes `topic`.
    pub fn declares(&self, topic: &str, reading: bool) -> bool {
        let topics = if reading { self.reads } else { self.writes };
        topics().contains(&topic)
    }
}

/// Who a node of the graph is, for the topics its ports may open: a process of ours by its
/// crate's declaration, or a tool (the launcher, a client, the bridge, a user's node) by its
/// role, whose topics the topology table lists.
#[derive(Debug, Clone, Copy)]
pub enum Player {
    /// A process its crate declares.
    Process(&'static Declaration),
    /// A tool, by its role.
    Tool(Role),
}

impl Player {
    /// The role it plays.
    pub fn role(self) -> Role {
        match self {
            Player::Process(d) => d.role,
            Player::Tool(r) => r,
        }
    }
}

impl From<Role> for Player {
    fn from(r: Role) -> Player {
        Player::Tool(r)
    }
}

impl From<&'static Declaration> for Player {
    fn from(d: &'static Declaration) -> Player {
        Player::Process(d)
    }
}

/// The field names of the struct `T` deserializes from, in its declaration's order: serde
/// hands a struct's deserializer the names it knows, and this one keeps them and reads
/// nothing. A type that is no struct (or takes its fields flattened) lists none.
pub fn fields<T: DeserializeOwned>() -> Vec<&'static str> {
    let mut lister = Lister(None);
    let _ = T::deserialize(&mut lister);
    lister.0.unwrap_or_default().to_vec()
}

/// A deserializer that only notes the field names a struct asks it for.
struct Lister(Option<&'static [&'static str]>);

impl<'de> Deserializer<'de> for &mut Lister {
    type Error = de::value::Error;

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _name: &'static str,
        fields: &'static [&'static str],
        _visitor: V,
    ) -> Result<V::Value, Self::Error> {
        self.0 = Some(fields);
        Err(de::Error::custom("fields listed"))
    }

    fn deserialize_any<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value, Self::Error> {
        Err(de::Error::custom("no struct"))
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
        option unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier
        ignored_any
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize)]
    #[allow(dead_code)]
    struct Keys {
        world: String,
        #[serde(default)]
        rate_hz: f64,
        #[serde(rename = "raw_index")]
        index: Option<u32>,
    }

    #[test]
    fn a_keys_type_lists_its_fields_by_their_config_names_in_order() {
        assert_eq!(fields::<Keys>(), ["world", "rate_hz", "raw_index"]);
        // No struct: nothing to list.
        assert!(fields::<u32>().is_empty());
        assert!(fields::<std::collections::BTreeMap<String, u32>>().is_empty());
    }

    #[test]
    fn a_body_declaration_plays_its_body_only_and_the_others_play_any() {
        let sim = Declaration {
            role: Role::BODY,
            body: Some(BodyKind::SIM),
            keys: Vec::new,
            live: &[],
            reads: || vec!["wheel_command"],
            writes: || vec!["sensor_frame"],
            place: Place::Loop,
        };
        assert!(sim.declares("wheel_command", true));
        assert!(!sim.declares("wheel_command", false));
        assert!(sim.declares("sensor_frame", false));
        assert!(sim.plays(Role::BODY, BodyKind::SIM));
        assert!(!sim.plays(Role::BODY, BodyKind::KHEPERA));
    }
}
