//! Experiment definition files: a `[defaults]` run configuration and a list of conditions, each
//! a set of overrides of it. Every error names the file, the line and the fix.

use serde::Deserialize;
use somnav_interfaces::config::{Learning, resolve};
use somnav_interfaces::{FileError, key_line, line_of};
use somnav_node::fleet::FleetRobot;
use somnav_node::live::ChangeSpec;
use somnav_node::payload::BodyKind;
use somnav_q_learner::{QLearnerSpec, Selector};
use somnav_sensory_map::SensoryMapSpec;
use somnav_sim::RobotSpec;
use std::path::{Path, PathBuf};
use toml::{Spanned, Table, Value};

/// Most steps a run may have: each run's records are kept for its curves (24 bytes a step).
pub const MAX_STEPS: u64 = 10_000_000;
/// Most seeds an experiment may run per condition.
pub const MAX_SEEDS: u64 = 10_000;
/// A definition file that cannot be used, with the place and the fix.
pub type ConfigError = FileError;

/// Training that precedes the measured run (the generalisation experiment): both maps learn
/// in `world` for `steps` with `selector`; then the run proper starts in the run's world.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pretrain {
    /// The training world.
    pub world: PathBuf,
    /// Training steps.
    pub steps: u64,
    /// Selector during training.
    #[serde(default = "default_pretrain_selector")]
    pub selector: Selector,
}

fn default_pretrain_selector() -> Selector {
    Selector::Boltzmann
}

/// Everything one run needs: the world, the robot and both maps.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The world file of the measured run.
    pub world: PathBuf,
    /// The robot.
    #[serde(default)]
    pub robot: RobotSpec,
    /// The sensory map.
    #[serde(default)]
    pub sensory_map: SensoryMapSpec,
    /// The motor map.
    #[serde(default)]
    pub q_learner: QLearnerSpec,
    /// Who learns when.
    #[serde(default)]
    pub learning: Learning,
    /// Optional training before the measured run.
    #[serde(default)]
    pub pretrain: Option<Pretrain>,
    /// Live parameters changed at given steps (`[[change]]`), applied as the graph's
    /// processes apply them.
    #[serde(default)]
    pub change: Vec<ChangeSpec>,
    /// Several robots sharing the two maps (`[[fleet]]`): simulated, each at its start, in
    /// `world` (they sense and collide with each other) or in a world of its own. None: one
    /// robot, at the world's start.
    #[serde(default)]
    pub fleet: Vec<FleetRobot>,
}

impl RunConfig {
    /// Checks the numbers of every part; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        self.robot.validate()?;
        self.sensory_map.validate()?;
        self.q_learner.validate()?;
        self.check_fleet()?;
        self.check_changes().map_err(|(_, m)| m)
    }

    /// A fleet's tables: their names and ports ([`somnav_node::fleet::check`]), simulated
    /// bodies only (this runner has no serial port), no training before the run.
    fn check_fleet(&self) -> Result<(), String> {
        let at = |i: usize, m: String| format!("[[fleet]] {}: {m}", i + 1);
        somnav_node::fleet::check(&self.fleet).map_err(|(i, m)| at(i, m))?;
        if let Some((i, r)) = self
            .fleet
            .iter()
            .enumerate()
            .find(|(_, r)| r.body != BodyKind::SIM)
        {
            return Err(at(
                i,
                format!(
                    "body = \"{}\": the experiment runner simulates its robots; run a fleet \
                     with real ones as a graph (somnav run)",
                    r.body
                ),
            ));
        }
        if !self.fleet.is_empty() && self.pretrain.is_some() {
            return Err(
                "[pretrain] trains one robot; a fleet learns from the start (drop \
                        one of them)"
                    .into(),
            );
        }
        Ok(())
    }

    /// The number of robots it runs: the fleet's, or one.
    pub fn robots(&self) -> usize {
        self.fleet.len().max(1)
    }
}

/// One condition of an experiment: a named run configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Condition {
    /// Unique name, the `condition` column of the CSV.
    pub name: String,
    /// The random-policy condition whose collision rate this one is compared with.
    pub baseline: Option<String>,
    /// The full configuration (defaults with the condition's overrides).
    pub run: RunConfig,
}

/// A whole experiment definition file.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// Where it came from.
    pub path: PathBuf,
    /// Steps per measured run.
    pub steps: u64,
    /// Seeds `first_seed .. first_seed + seeds`.
    pub seeds: Vec<u64>,
    /// A run with this many collisions in a row counts as stuck.
    pub stuck_after: u32,
    /// The mean reward over 1000 steps that ends the "poor phase" of learning.
    pub good_reward: f64,
    /// The conditions in file order.
    pub conditions: Vec<Condition>,
    /// What `somnav-experiments report` draws, if the file says.
    pub report: Option<ReportSpec>,
}

/// The `[report]` table: which conditions the figures of `somnav-experiments report` show.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReportSpec {
    /// The seed whose robot is traced (Fig. 2) and whose maps are drawn (Fig. 3).
    #[serde(default = "default_first_seed")]
    pub seed: u64,
    /// One condition per map kind: a row of traces, a panel of reference vectors and a row of
    /// the comparison table each.
    pub maps: Vec<String>,
    /// Worlds the trained robots are deployed in for the traces (Fig. 2.3, 2.4).
    pub unknown_worlds: Vec<PathBuf>,
    /// The learning-curve figures (Fig. 4, 5 and more).
    #[serde(default)]
    pub figure: Vec<FigureSpec>,
}

/// One figure of learning curves: a column of panels per entry of `panels`, a row per metric.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FigureSpec {
    /// PNG file name in the output folder.
    pub file: String,
    /// The figure's title, also its caption in `report.md`.
    pub title: String,
    /// The columns: each a titled set of conditions drawn over each other.
    pub panels: Vec<PanelSpec>,
    /// The rows: metrics of `metrics.csv` (`collisions`, `reward`, `clustering_error`,
    /// `forward_share`, `map_size`).
    #[serde(default = "default_metrics")]
    pub metrics: Vec<String>,
}

/// A column of a figure.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PanelSpec {
    /// Column title.
    pub title: String,
    /// Conditions drawn, each as its mean over seeds with a ±1 standard deviation band.
    pub conditions: Vec<String>,
}

fn default_metrics() -> Vec<String> {
    ["collisions", "reward", "clustering_error"]
        .map(String::from)
        .to_vec()
}

/// The metrics a figure can draw.
pub const METRICS: [&str; 5] = [
    "collisions",
    "reward",
    "clustering_error",
    "forward_share",
    "map_size",
];

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ExperimentFile {
    #[serde(default = "default_steps")]
    steps: u64,
    #[serde(default = "default_seeds")]
    seeds: u64,
    #[serde(default = "default_first_seed")]
    first_seed: u64,
    #[serde(default = "default_stuck_after")]
    stuck_after: u32,
    #[serde(default = "default_good_reward")]
    good_reward: f64,
    #[serde(default)]
    defaults: Table,
    #[serde(default)]
    condition: Vec<Spanned<Table>>,
    #[serde(default)]
    report: Option<Spanned<ReportSpec>>,
}

fn default_steps() -> u64 {
    5000
}
fn default_seeds() -> u64 {
    10
}
fn default_first_seed() -> u64 {
    1
}
fn default_stuck_after() -> u32 {
    50
}
fn default_good_reward() -> f64 {
    0.05
}

/// Overlays `over` onto `base`, table by table.
fn merge(base: &mut Table, over: &Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(Value::Table(b)), Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

impl Experiment {
    /// Loads and validates an experiment definition file.
    pub fn load(path: &Path) -> Result<Experiment, ConfigError> {
        let src = somnav_interfaces::limits::read_text(
            path,
            "experiment file",
            "definitions live in config/experiments/",
        )?;
        Experiment::parse(&src, path)
    }

    /// Parses definition text; `path` labels errors and anchors relative world paths.
    pub fn parse(src: &str, path: &Path) -> Result<Experiment, ConfigError> {
        let err = |line: Option<usize>, message: String| ConfigError {
            path: path.to_path_buf(),
            line,
            message,
        };
        let file: ExperimentFile = toml::from_str(src)
            .map_err(|e| err(e.span().map(|s| line_of(src, s.start)), e.message().into()))?;
        use somnav_interfaces::limits::{real, whole};
        let checks = [
            whole("steps", file.steps, 1, MAX_STEPS, "steps"),
            whole("seeds", file.seeds, 1, MAX_SEEDS, "seeds"),
            whole(
                "first_seed",
                file.first_seed,
                0,
                u64::MAX - file.seeds.min(MAX_SEEDS),
                "(first_seed + seeds must fit in 64 bits)",
            ),
            real(
                "good_reward",
                file.good_reward,
                -1.0,
                1.0,
                "(a mean reward, eq. 5)",
            )
            .map(|_| 0),
            whole(
                "stuck_after",
                u64::from(file.stuck_after),
                1,
                MAX_STEPS,
                "steps",
            ),
        ];
        if let Some(Err(m)) = checks.into_iter().find(Result::is_err) {
            let line = key_line::key_of(&m).and_then(|k| key_line::key_line(src, k));
            return Err(err(line, m));
        }
        if file.condition.is_empty() {
            return Err(err(
                None,
                "no [[condition]] tables; add at least one (an empty one runs the defaults)".into(),
            ));
        }
        let mut conditions: Vec<Condition> = Vec::new();
        for spanned in &file.condition {
            let line = Some(line_of(src, spanned.span().start));
            let mut over = spanned.get_ref().clone();
            let name = match over.remove("name") {
                Some(Value::String(s)) if !s.is_empty() => s,
                _ => {
                    return Err(err(
                        line,
                        "a condition needs a name = \"...\" (unique, used in the CSV)".into(),
                    ));
                }
            };
            if conditions.iter().any(|c| c.name == name) {
                return Err(err(
                    line,
                    format!("condition name '{name}' is used twice; names must be unique"),
                ));
            }
            let baseline = match over.remove("baseline") {
                None => None,
                Some(Value::String(s)) => Some(s),
                Some(_) => {
                    return Err(err(
                        line,
                        "baseline must be the name of a random-policy condition".into(),
                    ));
                }
            };
            let mut table = file.defaults.clone();
            merge(&mut table, &over);
            let mut run: RunConfig =
                Value::Table(table)
                    .try_into()
                    .map_err(|e: toml::de::Error| {
                        err(line, format!("condition '{name}': {}", e.message()))
                    })?;
            // A world change names its file as `world` does: from the definition's place.
            for c in &mut run.change {
                if let Some(serde_json::Value::String(w)) = c.set.get_mut("world") {
                    *w = resolve(Path::new(w.as_str()), path).display().to_string();
                }
            }
            run.validate()
                .map_err(|m| err(line, format!("condition '{name}': {m}")))?;
            run.world = resolve(&run.world, path);
            if let Some(p) = &mut run.pretrain {
                p.world = resolve(&p.world, path);
            }
            for r in &mut run.fleet {
                if let Some(w) = &mut r.world {
                    *w = resolve(w, path);
                }
            }
            conditions.push(Condition {
                name,
                baseline,
                run,
            });
        }
        for c in &conditions {
            if let Some(b) = &c.baseline {
                match conditions.iter().find(|o| &o.name == b) {
                    Some(o) if o.run.q_learner.selector == Selector::Random => {}
                    Some(_) => {
                        return Err(err(
                            None,
                            format!(
                                "condition '{}': baseline '{b}' is not a random-policy condition (q_learner.selector = \"random\")",
                                c.name
                            ),
                        ));
                    }
                    None => {
                        return Err(err(
                            None,
                            format!(
                                "condition '{}': baseline '{b}' is not a condition of this file",
                                c.name
                            ),
                        ));
                    }
                }
            }
        }
        let report = match file.report {
            None => None,
            Some(spanned) => {
                // The span starts before the header: name the header's line.
                let at = src.find("[report]").unwrap_or(spanned.span().start);
                let line = Some(line_of(src, at));
                let mut spec = spanned.into_inner();
                spec.check(&conditions)
                    .map_err(|m| err(line, format!("[report]: {m}")))?;
                for w in &mut spec.unknown_worlds {
                    *w = resolve(w, path);
                }
                Some(spec)
            }
        };
        Ok(Experiment {
            path: path.to_path_buf(),
            steps: file.steps,
            seeds: (file.first_seed..file.first_seed + file.seeds).collect(),
            stuck_after: file.stuck_after,
            good_reward: file.good_reward,
            conditions,
            report,
        })
    }
}

impl ReportSpec {
    /// Checks every name refers to a condition of the file and every metric is known.
    fn check(&self, conditions: &[Condition]) -> Result<(), String> {
        let known = |n: &String| conditions.iter().any(|c| &c.name == n);
        if self.maps.is_empty() {
            return Err("maps = [...] needs at least one condition".into());
        }
        let names = self.maps.iter().chain(
            self.figure
                .iter()
                .flat_map(|f| f.panels.iter())
                .flat_map(|p| &p.conditions),
        );
        for n in names {
            if !known(n) {
                return Err(format!("'{n}' is not a condition of this file"));
            }
        }
        for f in &self.figure {
            if f.panels.is_empty() || f.panels.iter().any(|p| p.conditions.is_empty()) {
                return Err(format!("figure '{}': every panel needs conditions", f.file));
            }
            if !f.file.ends_with(".png") || f.file.contains('/') {
                return Err(format!(
                    "figure '{}': file must be a plain name ending in .png",
                    f.file
                ));
            }
            if let Some(m) = f.metrics.iter().find(|m| !METRICS.contains(&m.as_str())) {
                return Err(format!(
                    "figure '{}': unknown metric '{m}' (one of {})",
                    f.file,
                    METRICS.join(", ")
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use somnav_sensory_map::MapKind;

    const BASE: &str = r#"
steps = 100
seeds = 2

[defaults]
world = "config/worlds/world1.toml"
q_learner.alpha = 0.3

[[condition]]
name = "random"
q_learner.selector = "random"

[[condition]]
name = "kohonen"
baseline = "random"
sensory_map.kind = "kohonen"
"#;

    fn parse(s: &str) -> Result<Experiment, ConfigError> {
        Experiment::parse(s, Path::new("x/y/e.toml"))
    }

    #[test]
    fn conditions_override_the_defaults() {
        let e = parse(BASE).unwrap();
        assert_eq!(e.steps, 100);
        assert_eq!(e.seeds, vec![1, 2]);
        assert_eq!(e.conditions.len(), 2);
        let k = &e.conditions[1];
        assert_eq!(k.run.sensory_map.kind, MapKind::Kohonen);
        assert_eq!(k.run.q_learner.alpha, 0.3);
        assert_eq!(k.baseline.as_deref(), Some("random"));
        assert_eq!(e.conditions[0].run.q_learner.selector, Selector::Random);
        // Untouched parts keep their defaults.
        assert_eq!(k.run.q_learner.gamma, QLearnerSpec::default().gamma);
    }

    #[test]
    fn unknown_key_in_a_condition_names_condition_and_line() {
        let s = BASE.replace("sensory_map.kind", "sensory_map.knd");
        let e = parse(&s).unwrap_err();
        assert_eq!(e.line, Some(13), "the line of the [[condition]] header");
        assert!(e.message.contains("condition 'kohonen'"), "{e}");
        assert!(e.message.contains("knd"), "{e}");
    }

    #[test]
    fn bad_values_and_names_are_reported() {
        let e = parse(&BASE.replace("alpha = 0.3", "alpha = 3.0")).unwrap_err();
        assert!(e.message.contains("q_learner.alpha"), "{e}");
        let e = parse(&BASE.replace("name = \"kohonen\"", "name = \"random\"")).unwrap_err();
        assert!(e.message.contains("used twice"), "{e}");
        let e = parse(&BASE.replace("baseline = \"random\"", "baseline = \"nope\"")).unwrap_err();
        assert!(e.message.contains("not a condition"), "{e}");
        let e = parse(&BASE.replace("\"kohonen\"\nbaseline", "\"kohonen\"\nbaselin")).unwrap_err();
        assert!(e.message.contains("baselin"), "{e}");
        let e = parse("steps = \"many\"").unwrap_err();
        assert_eq!(e.line, Some(1));
    }

    #[test]
    fn missing_file_is_named() {
        let e = Experiment::load(Path::new("/no/such.toml")).unwrap_err();
        assert!(e.to_string().starts_with("/no/such.toml: cannot read"));
    }

    #[test]
    fn the_report_table_is_checked_against_the_conditions() {
        let report = r#"
[report]
maps = ["kohonen"]
unknown_worlds = ["../worlds/world2.toml"]

[[report.figure]]
file = "f.png"
title = "t"
panels = [{ title = "p", conditions = ["random", "kohonen"] }]
"#;
        let e = parse(&format!("{BASE}{report}")).unwrap();
        let r = e.report.unwrap();
        assert_eq!(r.seed, 1);
        assert_eq!(r.maps, ["kohonen"]);
        assert_eq!(r.figure[0].panels[0].conditions, ["random", "kohonen"]);
        assert_eq!(r.figure[0].metrics, default_metrics());
        let bad = format!("{BASE}{}", report.replace("[\"random\", ", "[\"rnd\", "));
        let e = parse(&bad).unwrap_err();
        assert!(
            e.message.contains("[report]: 'rnd' is not a condition"),
            "{e}"
        );
        assert_eq!(e.line, Some(18), "the line of [report]: {e}");
        let bad = format!("{BASE}{report}metrics = [\"speed\"]\n");
        assert!(
            parse(&bad)
                .unwrap_err()
                .message
                .contains("unknown metric 'speed'")
        );
        let bad = format!("{BASE}{}", report.replace("f.png", "../f.png"));
        assert!(parse(&bad).unwrap_err().message.contains("plain name"));
    }
}
