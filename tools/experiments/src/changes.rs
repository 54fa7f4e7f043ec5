//! A run's live changes checked as the processes apply them: the `[[change]]` schedule
//! applied in step order to the learners' tables, each read back by the config's own rules
//! (their owners' [`somnav_node::declare::LiveTable`]s, checked by
//! [`somnav_node::schedule`], as a graph's are), so a refusal is the config's message.

use crate::config::RunConfig;
use somnav_interfaces::config::Learning;
use somnav_node::declare::LiveTable;
use somnav_node::schedule::Owners;
use somnav_q_learner::QLearnerSpec;
use somnav_sensory_map::SensoryMapSpec;

/// The live tables of a run in one process: the learners' (each once) and the world.
fn learners() -> Vec<LiveTable> {
    let mut tables: Vec<LiveTable> = Vec::new();
    for t in somnav_sensory_map::LIVE
        .iter()
        .chain(somnav_q_learner::LIVE)
    {
        if !tables.iter().any(|x| x.name == t.name) {
            tables.push(*t);
        }
    }
    tables.push(somnav_sim::WORLD);
    tables
}

impl RunConfig {
    /// Checks the `[[change]]` schedule as the processes will apply it, in step order: each
    /// key one a learner changes live, each value valid after the changes before it (the
    /// config's own rules). The error gives the index of the `[[change]]` at fault.
    pub fn check_changes(&self) -> Result<(), (usize, String)> {
        self.after_changes().map(|_| ())
    }

    /// The learners' tables after every change of the schedule, checked as
    /// [`RunConfig::check_changes`] says.
    pub fn after_changes(&self) -> Result<Tables, (usize, String)> {
        let mut config = serde_json::Map::new();
        let table = |v: serde_json::Result<serde_json::Value>| v.map_err(|e| (0, e.to_string()));
        config.insert(
            "q_learner".into(),
            table(serde_json::to_value(&self.q_learner))?,
        );
        config.insert(
            "sensory_map".into(),
            table(serde_json::to_value(&self.sensory_map))?,
        );
        config.insert(
            "learning".into(),
            table(serde_json::to_value(&self.learning))?,
        );
        config.insert("world".into(), self.world.display().to_string().into());
        let nodes = Default::default();
        let after = Owners {
            tables: learners(),
            config: &config,
            nodes: &nodes,
        }
        .after(&self.change)?;
        let typed = |name: &str| after.get(name).cloned().unwrap_or_default();
        let read = |e: serde_json::Error| (0, e.to_string());
        Ok(Tables {
            q_learner: serde_json::from_value(typed("q_learner")).map_err(read)?,
            sensory_map: serde_json::from_value(typed("sensory_map")).map_err(read)?,
            learning: serde_json::from_value(typed("learning")).map_err(read)?,
        })
    }
}

/// The tables of a run's config that change live, as they stand after some changes.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Tables {
    /// The Motor Map's.
    pub q_learner: QLearnerSpec,
    /// The Sensory Map's.
    pub sensory_map: SensoryMapSpec,
    /// Which parts learn.
    pub learning: Learning,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(changes: &str) -> RunConfig {
        toml::from_str(&format!("world = \"w.toml\"\n{changes}")).unwrap()
    }

    #[test]
    fn a_world_change_is_checked_by_loading_its_file() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let w2 = root.join("config/worlds/world2.toml");
        let ok = run(&format!(
            "[[change]]\nat = 50\nset = {{ world = \"{}\" }}\n",
            w2.display()
        ));
        assert_eq!(ok.check_changes(), Ok(()));
        let (i, e) = run("[[change]]\nat = 50\nset = { world = \"/nonexistent/w.toml\" }\n")
            .check_changes()
            .unwrap_err();
        assert_eq!(i, 0);
        assert!(
            e.contains("world = \"/nonexistent/w.toml\": /nonexistent/w.toml: cannot read"),
            "{e}"
        );
        let broken = root.join("tests/corpus/world/mover-one-point.toml");
        let (_, e) = run(&format!(
            "[[change]]\nat = 50\nset = {{ world = \"{}\" }}\n",
            broken.display()
        ))
        .check_changes()
        .unwrap_err();
        assert!(
            e.contains("mover-one-point.toml:10: a path needs two waypoints"),
            "{e}"
        );
        let (_, e) = run("[[change]]\nat = 50\nset = { world = 2 }\n")
            .check_changes()
            .unwrap_err();
        assert!(e.contains("give the path of a world file"), "{e}");
    }

    #[test]
    fn the_learners_tables_change_by_their_own_rules_and_nothing_else_does() {
        let t = run("[[change]]\nat = 10\nset = { \"q_learner.alpha\" = 0.3, \"learning.frozen\" = true }\n")
            .after_changes()
            .unwrap();
        assert_eq!((t.q_learner.alpha, t.learning.frozen), (0.3, true));
        let (i, e) = run("[[change]]\nat = 1\nset = { \"q_learner.alpha\" = 0.1 }\n[[change]]\nat = 5\nset = { \"motor.speed_cm_s\" = 2 }\n")
            .check_changes()
            .unwrap_err();
        assert_eq!(i, 1);
        assert_eq!(
            e,
            "[[change]] at = 5: motor.speed_cm_s does not change live: the live keys are those of sensory_map, learning, q_learner, world"
        );
    }
}
