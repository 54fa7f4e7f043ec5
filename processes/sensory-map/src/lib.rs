//! The Sensory Map: vector quantisation of the IR input space (paper section 2 and 3).
//!
//! Three maps behind one trait, [`SensoryMap`]: a Kohonen feature map on a 2-D grid, a Neural
//! Gas, and the Growing Neural Gas the paper names as its next step. Each presentation of an input finds the best-matching neuron r' (eq. 1), computes the
//! neighbourhood activations y (eq. 2) and, when learning, moves the reference vectors (eq. 6).
//! This is the library half of the `sensory-map` process; it has no IPC.

pub mod gng;
pub mod kohonen;
pub mod neural_gas;
pub mod schedule;
pub mod task;

pub use gng::{Gng, GngSpec};
pub use kohonen::Kohonen;
pub use neural_gas::NeuralGas;
pub use schedule::Schedule;

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use somnav_interfaces::config::Learning;
use somnav_interfaces::limits;
use somnav_node::declare::LiveTable;
use somnav_node::live::{Applied, Change, learning_changed, not_live, with_key};
use somnav_node::schedule::{LEARNING, change_table, read_table};

/// The config tables whose keys the sensory map changes live, with their rules.
pub const LIVE: &[LiveTable] = &[
    LiveTable {
        name: "sensory_map",
        read: |config| read_table::<SensoryMapSpec>(config, "sensory_map"),
        changed: |table, key, value| {
            change_table(table, |m: &SensoryMapSpec| m.changed(key, value))
        },
    },
    LEARNING,
];

/// Applies `change`, a key of `sensory_map` or `learning`, to the map, the config it runs
/// by (`cfg`, changed with it) and the learning set-up it holds; nothing changes on a
/// refusal.
pub fn apply(
    change: &Change,
    map: &mut dyn SensoryMap,
    cfg: &mut SensoryMapSpec,
    learning: &mut Learning,
) -> Result<(), String> {
    match change.key.split_once('.') {
        Some(("sensory_map", key)) => {
            *cfg = cfg.changed(key, &change.value)?;
            map.retune(cfg);
            Ok(())
        }
        Some(("learning", key)) => {
            *learning = learning_changed(learning, key, &change.value)?;
            Ok(())
        }
        _ => Err(format!("{}: not a key of the sensory map", change.key)),
    }
}
use somnav_interfaces::{Input, MapChange};

/// What one presentation of x(t) to the map yields — the winner, the activations, the
/// quantisation error and a growing map's changes — as the map's own growable buffer, reused
/// step after step. The sensory-map process sends it as the graph's `Percept` payload; the
/// in-process loop hands it to the Motor Map directly.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Presentation {
    /// The best-matching neuron r' (eq. 1).
    pub winner: u32,
    /// Neighbourhood activations y_{r,r'} (eq. 2) at or above the map's activation floor, as
    /// (neuron, y) pairs, the winner first with y = 1.
    pub activations: Vec<(u32, f32)>,
    /// |x(t) − w_{r'}(t)|, the winner's distance before learning: one term of the paper's
    /// clustering error e_k.
    pub quantization_error: f32,
    /// The structural changes learning this input made (a growing map only), in order: the
    /// Motor Map applies them after its step for this percept.
    pub changes: Vec<MapChange>,
}

/// A self-organising map of the input space.
///
/// The neuron count is `len()` and may change between presentations (a growing map). Neurons
/// in a [`Presentation`] are named by id (the index for the fixed maps, a stable id for a growing
/// one), as the map was before that presentation's learning.
pub trait SensoryMap: Send {
    /// Presents x(t): eq. 1 and eq. 2 into `out`, then eq. 6 if `learn` (which also advances
    /// the map's η(t) and b(t) schedules by one learning step).
    fn present(&mut self, x: &Input, learn: bool, out: &mut Presentation);
    /// The reference vectors w_r, by position.
    fn reference_vectors(&self) -> &[Input];
    /// The neuron ids, by position (a fixed map's ids are its positions).
    fn ids(&self) -> Vec<u32> {
        (0..self.len() as u32).collect()
    }
    /// n, the dimension of the input space it quantises (the robot's sensor count).
    fn dim(&self) -> usize {
        self.reference_vectors().first().map_or(0, Input::dim)
    }
    /// Number of neurons now.
    fn len(&self) -> usize {
        self.reference_vectors().len()
    }
    /// Whether the map has no neurons (never, for the maps here; required by convention).
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Learning steps taken so far: the t of η(t) and b(t).
    fn learning_steps(&self) -> u64;
    /// Edges between neurons, by position, for drawing the map's topology (the grid of a
    /// Kohonen map, none for Neural Gas, the learnt graph of a Growing Neural Gas).
    fn edges(&self) -> Vec<(u32, u32)>;
    /// The kind of map.
    fn kind(&self) -> MapKind;
    /// Takes the live parameters of `cfg` — the config as changed live
    /// ([`SensoryMapSpec::changed`]): η(t), b(t), d_min, the activation floor, a growing map's
    /// rates. Its kind, its size and what it learnt stay.
    fn retune(&mut self, cfg: &SensoryMapSpec);
    /// What a checkpoint keeps: the reference vectors and the schedules' step.
    fn state(&self) -> MapState {
        MapState {
            kind: self.kind(),
            refs: self
                .reference_vectors()
                .iter()
                .map(|w| w.as_slice().to_vec())
                .collect(),
            learning_steps: self.learning_steps(),
            live: Vec::new(),
            graph: None,
        }
    }
    /// Takes over a checkpoint's state; fails (changing nothing) if it is of another kind or
    /// size than this map.
    fn restore(&mut self, state: &MapState) -> Result<(), String>;
}

/// The learned state of a sensory map, as checkpointed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapState {
    /// The map's kind.
    pub kind: MapKind,
    /// Reference vectors w_r, each of n components.
    pub refs: Vec<Vec<f32>>,
    /// The t of η(t) and b(t).
    pub learning_steps: u64,
    /// The live changes of its parameters applied so far, in order (the owner's): applied
    /// again on a restore, so a restarted map goes on with the changed values.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub live: Vec<Applied>,
    /// A growing map's graph; none for the fixed maps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub graph: Option<GraphState>,
}

/// What a growing map keeps beyond its reference vectors: identities, errors and edges.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraphState {
    /// Unit ids, by position (as `MapState::refs`).
    pub ids: Vec<u32>,
    /// Accumulated errors, by position.
    pub errors: Vec<f32>,
    /// Edges as (id, id, age).
    pub edges: Vec<[u32; 3]>,
    /// The next id to give: ids are never reused.
    pub next_id: u32,
}

impl MapState {
    /// Checks this state fits a map of `kind` with `len` neurons.
    pub fn check(&self, kind: MapKind, len: usize) -> Result<(), String> {
        if self.kind != kind || self.refs.len() != len {
            return Err(format!(
                "the checkpoint holds a {} map of {} neurons, the config asks for a {} map of {len}; delete the checkpoint or use the config that wrote it",
                self.kind.name(),
                self.refs.len(),
                kind.name()
            ));
        }
        Ok(())
    }

    /// The reference vectors as inputs of a map of `dim` components (the robot's sensor
    /// count); fails if one has another length.
    pub fn vectors(&self, dim: usize) -> Result<Vec<Input>, String> {
        self.refs
            .iter()
            .map(|r| {
                Input::from_slice(r).filter(|w| w.dim() == dim).ok_or_else(|| {
                    format!(
                        "the checkpoint's reference vectors have {} components, the robot has {dim} sensors; delete the checkpoint or use the config that wrote it",
                        r.len()
                    )
                })
            })
            .collect()
    }
}

/// Which map, and each map's parameters (the `[sensory_map]` table of a config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensoryMapSpec {
    /// The map in use.
    pub kind: MapKind,
    /// Activations below this are treated as zero (eq. 2 is never exactly zero; this bounds
    /// the neighbourhood a step touches: the paper's "k nearest centers").
    pub activation_floor: f32,
    /// Parameters of the Kohonen feature map.
    pub kohonen: KohonenSpec,
    /// Parameters of the Neural Gas.
    pub neural_gas: NeuralGasSpec,
    /// Parameters of the Growing Neural Gas.
    pub gng: GngSpec,
}

impl Default for SensoryMapSpec {
    fn default() -> Self {
        SensoryMapSpec {
            kind: MapKind::NeuralGas,
            activation_floor: 1e-3,
            kohonen: KohonenSpec::default(),
            neural_gas: NeuralGasSpec::default(),
            gng: GngSpec::default(),
        }
    }
}

/// The kinds of sensory map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MapKind {
    /// Kohonen feature map on a 2-D grid.
    Kohonen,
    /// Neural Gas (Martinetz) with the paper's d_min rule.
    NeuralGas,
    /// Growing Neural Gas (Fritzke): starts with two units and grows (`kind = "gng"`).
    Gng,
}

impl MapKind {
    /// Short name for tables and file names.
    pub fn name(self) -> &'static str {
        match self {
            MapKind::Kohonen => "kohonen",
            MapKind::NeuralGas => "neural_gas",
            MapKind::Gng => "gng",
        }
    }
}

/// Kohonen map parameters; b(t) is in grid units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KohonenSpec {
    /// Grid rows.
    pub rows: usize,
    /// Grid columns.
    pub cols: usize,
    /// Learning rate η(t) of eq. 6.
    pub eta: Schedule,
    /// Adaptation range b(t) of eq. 2, grid units.
    pub range: Schedule,
}

impl Default for KohonenSpec {
    fn default() -> Self {
        KohonenSpec {
            rows: 10,
            cols: 10,
            eta: Schedule::new(0.5, 0.02, 5000),
            range: Schedule::new(3.0, 0.5, 5000),
        }
    }
}

/// Neural Gas parameters; b(t) is in ranks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NeuralGasSpec {
    /// Number of neurons.
    pub neurons: usize,
    /// Learning rate η(t) of eq. 6.
    pub eta: Schedule,
    /// Adaptation range b(t) of eq. 2, in ranks.
    pub range: Schedule,
    /// The paper's overfitting guard: no update when the winner is within d_min of x(t).
    pub d_min: f32,
}

impl Default for NeuralGasSpec {
    fn default() -> Self {
        NeuralGasSpec {
            neurons: 100,
            eta: Schedule::new(0.5, 0.02, 5000),
            range: Schedule::new(10.0, 0.5, 5000),
            d_min: 0.02,
        }
    }
}

impl SensoryMapSpec {
    /// Checks the numbers; the error names the field and the allowed range.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.activation_floor > 0.0 && self.activation_floor < 1.0) {
            return Err(format!(
                "sensory_map.activation_floor = {} must be in (0, 1)",
                self.activation_floor
            ));
        }
        let k = &self.kohonen;
        if k.rows == 0 || k.cols == 0 {
            return Err("sensory_map.kohonen.rows and cols must be >= 1".into());
        }
        k.eta.validate("sensory_map.kohonen.eta")?;
        k.range.validate("sensory_map.kohonen.range")?;
        let g = &self.neural_gas;
        if g.neurons == 0 {
            return Err("sensory_map.neural_gas.neurons must be >= 1".into());
        }
        g.eta.validate("sensory_map.neural_gas.eta")?;
        g.range.validate("sensory_map.neural_gas.range")?;
        if !(g.d_min.is_finite() && g.d_min >= 0.0) {
            return Err(format!(
                "sensory_map.neural_gas.d_min = {} must be >= 0",
                g.d_min
            ));
        }
        self.gng.validate()?;
        // A percept and a snapshot hold at most MAX_NEURONS neurons: a larger map would be cut.
        let max = somnav_node::payload::MAX_NEURONS;
        limits::product(
            "sensory_map.kohonen.rows × cols",
            k.rows,
            k.cols,
            max,
            "neurons (what a percept and a map snapshot hold)",
        )?;
        let size = [
            ("neural_gas.neurons", g.neurons),
            ("gng.max_units", self.gng.max_units),
        ];
        match size.iter().find(|(_, n)| *n > max) {
            Some((name, n)) => Err(format!(
                "sensory_map.{name} = {n}: at most {max} neurons (what a percept and a map snapshot hold)"
            )),
            None => Ok(()),
        }
    }

    /// This table with `sensory_map.<key>` changed live to `value`, checked as the config
    /// is. The parameters of the map in use may change — η(t) and b(t) (a whole schedule, on
    /// the map's own clock t, or a number: that value from now on), d_min, the activation
    /// floor, a growing map's rates; its kind and its size may not.
    pub fn changed(&self, key: &str, value: &Value) -> Result<SensoryMapSpec, String> {
        let (part, field) = key.split_once('.').unwrap_or((key, ""));
        let full = format!("sensory_map.{key}");
        let fixed = |why: &str| Err(not_live(&full, why));
        match (part, field) {
            ("kind", "") => {
                return fixed(
                    "the map's neurons and what they learnt would be lost; set it in the config and start afresh",
                );
            }
            ("kohonen", "rows" | "cols") | ("neural_gas", "neurons") | ("gng", "max_units") => {
                return fixed(
                    "the map's size is fixed for a run (the Q-rows follow its neurons); set it in the config",
                );
            }
            ("activation_floor", "") => {}
            ("kohonen" | "neural_gas" | "gng", _) if part != self.kind.name() => {
                return Err(format!(
                    "{full}: the map in use is a {} map; its own keys are sensory_map.{}.*",
                    self.kind.name(),
                    self.kind.name()
                ));
            }
            _ => {}
        }
        let value = match (part, field, value) {
            ("kohonen" | "neural_gas", "eta" | "range", Value::Number(_)) => {
                serde_json::json!({ "initial": value, "final": value, "horizon": 0 })
            }
            _ => value.clone(),
        };
        with_key(self, "sensory_map", key, &value, SensoryMapSpec::validate)
    }

    /// Builds the configured map of the input space Rⁿ, n = `dim` (the robot's sensor count,
    /// checked), with reference vectors drawn uniformly from [0, 1]ⁿ (the paper's step 1; the
    /// two first units of a Growing Neural Gas) from `seed`.
    pub fn build(&self, seed: u64, dim: usize) -> Box<dyn SensoryMap> {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let mut random_vectors = |n: usize| -> Vec<Input> {
            (0..n)
                .map(|_| Input::from_fn(dim, |_| rng.random::<f32>()))
                .collect()
        };
        match self.kind {
            MapKind::Kohonen => {
                let k = &self.kohonen;
                Box::new(Kohonen::new(
                    k.rows,
                    k.cols,
                    random_vectors(k.rows * k.cols),
                    k.eta,
                    k.range,
                    self.activation_floor,
                ))
            }
            MapKind::NeuralGas => {
                let g = &self.neural_gas;
                Box::new(NeuralGas::new(
                    random_vectors(g.neurons),
                    g.eta,
                    g.range,
                    g.d_min,
                    self.activation_floor,
                ))
            }
            MapKind::Gng => {
                let v = random_vectors(2);
                Box::new(Gng::new(self.gng, self.activation_floor, v[0], v[1]))
            }
        }
    }
}

/// Eq. 1: the index of the reference vector nearest to `x` and its squared distance.
/// Ties go to the lower index, so the result does not depend on float summation order.
pub fn best_match(refs: &[Input], x: &Input) -> (usize, f32) {
    let mut best = (0, f32::INFINITY);
    for (i, w) in refs.iter().enumerate() {
        let d2 = w.distance_squared(x);
        if d2 < best.1 {
            best = (i, d2);
        }
    }
    best
}

/// Eq. 6 for one neuron: w ← w + η·y·(x − w).
pub fn adapt(w: &mut Input, x: &Input, eta: f32, y: f32) {
    w.step_toward(x, eta * y);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_match_picks_nearest_and_lowest_index_on_ties() {
        let refs = [
            Input::from([0.0, 0.0, 0.0]),
            Input::from([1.0, 1.0, 1.0]),
            Input::from([0.5, 0.5, 0.5]),
            Input::from([1.0, 1.0, 1.0]),
        ];
        let (i, d2) = best_match(&refs, &Input::from([0.9, 1.0, 1.0]));
        assert_eq!(i, 1);
        assert!((d2 - 0.01).abs() < 1e-6);
        assert_eq!(best_match(&refs, &Input::from([0.25, 0.25, 0.25])).0, 0);
    }

    #[test]
    fn adapt_is_eq6() {
        // w = 0.2, x = 1.0, η = 0.5, y = 0.5: Δw = 0.25·0.8 = 0.2 → 0.4.
        let mut w = Input::from([0.2, 0.2, 1.0]);
        adapt(&mut w, &Input::from([1.0, 0.0, 1.0]), 0.5, 0.5);
        assert!((w[0] - 0.4).abs() < 1e-6);
        assert!((w[1] - 0.15).abs() < 1e-6);
        assert_eq!(w[2], 1.0);
    }

    #[test]
    fn build_is_seeded_and_in_the_unit_cube() {
        for kind in [MapKind::Kohonen, MapKind::NeuralGas] {
            let cfg = SensoryMapSpec {
                kind,
                ..SensoryMapSpec::default()
            };
            let a = cfg.build(3, 3);
            let b = cfg.build(3, 3);
            assert_eq!(a.reference_vectors(), b.reference_vectors());
            assert_ne!(a.reference_vectors(), cfg.build(4, 3).reference_vectors());
            assert_eq!(a.len(), 100);
            assert!(
                a.reference_vectors()
                    .iter()
                    .all(|w| w.as_slice().iter().all(|v| (0.0..1.0).contains(v)))
            );
        }
    }

    #[test]
    fn state_round_trips_and_refuses_another_map() {
        let cfg = SensoryMapSpec::default();
        let mut a = cfg.build(1, 3);
        let mut p = Presentation::default();
        for i in 0..50 {
            a.present(&Input::from([i as f32 / 50.0, 0.5, 0.5]), true, &mut p);
        }
        let st = a.state();
        assert_eq!(st.learning_steps, 50);
        let mut b = cfg.build(2, 3);
        b.restore(&st).unwrap();
        assert_eq!(b.reference_vectors(), a.reference_vectors());
        assert_eq!(b.learning_steps(), 50);
        let mut k = SensoryMapSpec {
            kind: MapKind::Kohonen,
            ..cfg
        }
        .build(1, 3);
        let e = k.restore(&st).unwrap_err();
        assert!(e.contains("neural_gas map of 100"), "{e}");
    }

    #[test]
    fn a_live_change_is_checked_as_the_config_is() {
        use serde_json::json as j;
        let c = SensoryMapSpec::default();
        // A number holds from now on: a constant schedule.
        let n = c.changed("neural_gas.eta", &j!(0.1)).unwrap();
        assert_eq!(n.neural_gas.eta, Schedule::new(0.1, 0.1, 0));
        assert_eq!(n.neural_gas.range, c.neural_gas.range);
        let s = j!({ "initial": 2.0, "final": 0.2, "horizon": 100 });
        let n = c.changed("neural_gas.range", &s).unwrap();
        assert_eq!(n.neural_gas.range, Schedule::new(2.0, 0.2, 100));
        assert_eq!(
            c.changed("neural_gas.eta", &j!(0.0)).unwrap_err(),
            "sensory_map.neural_gas.eta.initial = 0 must be > 0"
        );
        assert_eq!(
            c.changed("neural_gas.d_min", &j!(0.05))
                .unwrap()
                .neural_gas
                .d_min,
            0.05
        );
        for fixed in [
            "kind",
            "neural_gas.neurons",
            "gng.max_units",
            "kohonen.rows",
        ] {
            let e = c.changed(fixed, &j!(3)).unwrap_err();
            assert!(
                e.starts_with(&format!("sensory_map.{fixed} cannot change live: ")),
                "{e}"
            );
        }
        let e = c.changed("kohonen.eta", &j!(0.1)).unwrap_err();
        assert!(e.contains("the map in use is a neural_gas map"), "{e}");
        let e = c.changed("neural_gas.sigma", &j!(0.1)).unwrap_err();
        assert_eq!(e, "sensory_map.neural_gas.sigma: no such key");
    }

    #[test]
    fn a_retuned_map_learns_with_the_new_rate_and_keeps_what_it_learnt() {
        let c = SensoryMapSpec::default();
        let mut map = c.build(3, 3);
        let before = map.reference_vectors().to_vec();
        let mut p = Presentation::default();
        map.retune(
            &c.changed("neural_gas.eta", &serde_json::json!(0.25))
                .unwrap(),
        );
        assert_eq!(map.reference_vectors(), &before[..]);
        let x = Input::from([0.9, 0.9, 0.9]);
        map.present(&x, true, &mut p);
        // Eq. 6 at the winner (y = 1): w ← w + η·(x − w), η = 0.25.
        let w = before[p.winner as usize];
        let expect = Input::from_fn(3, |k| w[k] + 0.25 * (x[k] - w[k]));
        let got = map.reference_vectors()[p.winner as usize];
        assert!(got.distance(&expect) < 1e-6, "{got:?} {expect:?}");
    }

    #[test]
    fn validation_names_fields() {
        let mut c = SensoryMapSpec::default();
        c.neural_gas.neurons = 0;
        assert!(c.validate().unwrap_err().contains("neural_gas.neurons"));
        let mut c = SensoryMapSpec::default();
        c.kohonen.range.last = -1.0;
        assert!(c.validate().unwrap_err().contains("kohonen.range.final"));
        assert!(SensoryMapSpec::default().validate().is_ok());
        let mut c = SensoryMapSpec::default();
        c.gng.max_units = 513;
        assert!(
            c.validate()
                .unwrap_err()
                .contains("gng.max_units = 513: at most 512")
        );
        let mut c = SensoryMapSpec::default();
        c.kohonen.rows = 30;
        c.kohonen.cols = 20;
        let e = c.validate().unwrap_err();
        assert!(
            e.contains("kohonen.rows × cols = 30 × 20 is out of range: at most 512 neurons"),
            "{e}"
        );
        // A product that overflows is refused, not wrapped to an empty map.
        c.kohonen.rows = 1 << 32;
        c.kohonen.cols = 1 << 32;
        assert!(c.validate().unwrap_err().contains("at most 512"));
    }
}
