//! Growing Neural Gas (Fritzke 1995), the map the paper names as its next step: no preset
//! size, so learning can go on indefinitely (section 5). Units carry stable identities (an id
//! is never reused), and every insertion and removal is reported as a [`MapChange`] in the
//! [`Presentation`], so a Motor Map that keys its Q-rows by unit follows the map across a process
//! boundary.
//!
//! Learning is Fritzke's rule, which is eq. 6 with η·y = ε_b at the winner r', ε_n at its graph
//! neighbours and 0 elsewhere. The activation y handed to the Motor Map (eq. 8) is eq. 2's
//! Kohonen form with the grid distance ‖r − r'‖ replaced by the hop distance h(r, r') in the
//! map's own graph: y = exp(−h² / 2b²), with a constant b (`range`). Why: the graph the GNG
//! learns (competitive Hebbian learning: an edge joins the two nearest units of an input) is
//! the induced Delaunay triangulation of the input data, so a few hops are "nearby situations"
//! exactly as a few grid steps are on a Kohonen map, with no ranking over every unit; units in
//! another component of the graph get 0. b does not decay because the map never stops learning.

use crate::{GraphState, MapKind, MapState, Presentation, SensoryMap, SensoryMapSpec};
use serde::{Deserialize, Serialize};
use somnav_interfaces::{Input, MapChange};

/// The parameters of the algorithm (Fritzke's names) and of the activation for the Motor Map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GngSpec {
    /// ε_b: the winner's step towards the input.
    pub eps_b: f32,
    /// ε_n: its topological neighbours' step.
    pub eps_n: f32,
    /// λ: a unit is inserted every λ adaptation steps.
    pub lambda: u64,
    /// a_max: edges older than this are removed.
    pub a_max: u32,
    /// α: the error of the two units an insertion splits is multiplied by α.
    pub alpha: f32,
    /// d: every unit's error is multiplied by d after each step.
    pub d: f32,
    /// Most units; insertion waits while the map is this large (a bound, not a preset size).
    pub max_units: usize,
    /// b of the activation y = exp(−h²/2b²) over hop distance h (eq. 2, 8), in hops.
    pub range: f32,
}

impl Default for GngSpec {
    /// Fritzke's defaults (1995) for ε_b, ε_n, a_max, α, d; for this task λ = 50 (the map
    /// reaches its size within the paper's 5000-step runs) and b = 0.4 hops (y = 0.044 one hop
    /// away, nothing beyond): the tuning is in docs/method.md.
    fn default() -> Self {
        GngSpec {
            eps_b: 0.05,
            eps_n: 0.006,
            lambda: 50,
            a_max: 50,
            alpha: 0.5,
            d: 0.995,
            max_units: 100,
            range: 0.4,
        }
    }
}

impl GngSpec {
    /// Checks the numbers; the error names the field and the allowed range.
    pub fn validate(&self) -> Result<(), String> {
        let unit = |name: &str, v: f32| {
            if v > 0.0 && v <= 1.0 {
                Ok(())
            } else {
                Err(format!("sensory_map.gng.{name} = {v} must be in (0, 1]"))
            }
        };
        unit("eps_b", self.eps_b)?;
        unit("eps_n", self.eps_n)?;
        unit("alpha", self.alpha)?;
        unit("d", self.d)?;
        if self.lambda == 0 {
            return Err("sensory_map.gng.lambda must be >= 1".into());
        }
        if self.a_max == 0 {
            return Err("sensory_map.gng.a_max must be >= 1".into());
        }
        if self.max_units < 2 {
            return Err(format!(
                "sensory_map.gng.max_units = {} must be >= 2 (the map starts with two units)",
                self.max_units
            ));
        }
        if !(self.range.is_finite() && self.range > 0.0) {
            return Err(format!(
                "sensory_map.gng.range = {} must be > 0 (hops)",
                self.range
            ));
        }
        Ok(())
    }
}

/// An edge between two units, by id, with its age.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Edge {
    /// One end.
    pub a: u32,
    /// The other end.
    pub b: u32,
    /// Steps since it was last refreshed.
    pub age: u32,
}

impl Edge {
    fn has(&self, id: u32) -> bool {
        self.a == id || self.b == id
    }

    fn joins(&self, x: u32, y: u32) -> bool {
        (self.a == x && self.b == y) || (self.a == y && self.b == x)
    }

    fn other(&self, id: u32) -> u32 {
        if self.a == id { self.b } else { self.a }
    }
}

/// A Growing Neural Gas: units by position (id, reference vector, accumulated error side by
/// side), edges by id.
#[derive(Debug, Clone)]
pub struct Gng {
    cfg: GngSpec,
    floor: f32,
    ids: Vec<u32>,
    refs: Vec<Input>,
    errors: Vec<f32>,
    edges: Vec<Edge>,
    next_id: u32,
    steps: u64,
    /// Hop distance from the winner by position (scratch of `activations`).
    hops: Vec<u32>,
}

impl Gng {
    /// A map of two unconnected units at `a` and `b` (Fritzke's start); activations below
    /// `floor` are not reported.
    pub fn new(cfg: GngSpec, floor: f32, a: Input, b: Input) -> Gng {
        Gng {
            cfg,
            floor,
            ids: vec![0, 1],
            refs: vec![a, b],
            errors: vec![0.0, 0.0],
            edges: Vec::new(),
            next_id: 2,
            steps: 0,
            hops: Vec::new(),
        }
    }

    /// The units' ids, by position.
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    /// The units' accumulated errors, by position.
    pub fn errors(&self) -> &[f32] {
        &self.errors
    }

    /// The edges now, by id.
    pub fn graph_edges(&self) -> &[Edge] {
        &self.edges
    }

    fn index(&self, id: u32) -> Option<usize> {
        self.ids.iter().position(|&u| u == id)
    }

    /// The nearest and second-nearest units to `x` (by position), and the squared distance to
    /// the nearest (eq. 1; ties go to the lower position).
    pub fn nearest_two(&self, x: &Input) -> (usize, usize, f32) {
        let mut best = (0, f32::INFINITY);
        let mut second = (1, f32::INFINITY);
        for (i, w) in self.refs.iter().enumerate() {
            let d = x.distance_squared(w);
            if d < best.1 {
                second = best;
                best = (i, d);
            } else if d < second.1 {
                second = (i, d);
            }
        }
        (best.0, second.0, best.1)
    }

    /// The activations y = exp(−h²/2b²) of the units within reach of the winner at position
    /// `s1`, by hop distance h in the graph (breadth first), as (id, y), the winner first.
    fn activations(&mut self, s1: usize, out: &mut Vec<(u32, f32)>) {
        out.clear();
        let b = self.cfg.range;
        let y = |h: u32| (-((h * h) as f32) / (2.0 * b * b)).exp();
        self.hops.clear();
        self.hops.resize(self.ids.len(), u32::MAX);
        self.hops[s1] = 0;
        out.push((self.ids[s1], 1.0));
        let mut h = 0;
        let mut frontier_start = 0;
        while y(h + 1) >= self.floor {
            let frontier_end = out.len();
            if frontier_start == frontier_end {
                break;
            }
            h += 1;
            for k in frontier_start..frontier_end {
                let id = out[k].0;
                for e in self.edges.iter().filter(|e| e.has(id)) {
                    let Some(j) = self.ids.iter().position(|&u| u == e.other(id)) else {
                        continue;
                    };
                    if self.hops[j] == u32::MAX {
                        self.hops[j] = h;
                        out.push((self.ids[j], y(h)));
                    }
                }
            }
            frontier_start = frontier_end;
        }
    }

    /// One adaptation step with input `x`; the structural changes it made, in order.
    pub fn adapt(&mut self, x: &Input) -> Vec<MapChange> {
        let (s1, s2, d2) = self.nearest_two(x);
        let mut changes = Vec::new();
        self.adapt_at(x, s1, s2, d2, &mut changes);
        changes
    }

    /// Fritzke's step for `x`, whose nearest units are at positions `s1`, `s2` (squared
    /// distance `d2` to `s1`); appends the structural changes to `changes`.
    fn adapt_at(&mut self, x: &Input, s1: usize, s2: usize, d2: f32, changes: &mut Vec<MapChange>) {
        self.steps += 1;
        let (id1, id2) = (self.ids[s1], self.ids[s2]);
        // Age the winner's edges; accumulate its error; move it and its neighbours (eq. 6).
        for e in self.edges.iter_mut().filter(|e| e.has(id1)) {
            e.age += 1;
        }
        self.errors[s1] += d2;
        self.refs[s1].step_toward(x, self.cfg.eps_b);
        for k in 0..self.edges.len() {
            let e = self.edges[k];
            if e.has(id1)
                && let Some(i) = self.index(e.other(id1))
            {
                self.refs[i].step_toward(x, self.cfg.eps_n);
            }
        }
        // Connect the two nearest (or refresh their edge).
        match self.edges.iter_mut().find(|e| e.joins(id1, id2)) {
            Some(e) => e.age = 0,
            None => self.edges.push(Edge {
                a: id1,
                b: id2,
                age: 0,
            }),
        }
        // Old edges go; units left without an edge go with them (two always stay). Only the
        // ends of a removed edge can have lost their last one.
        let a_max = self.cfg.a_max;
        let mut loose = Vec::new();
        self.edges.retain(|e| {
            let keep = e.age <= a_max;
            if !keep {
                loose.extend([e.a, e.b]);
            }
            keep
        });
        for id in loose {
            if self.ids.len() > 2
                && !self.edges.iter().any(|e| e.has(id))
                && let Some(i) = self.index(id)
            {
                self.ids.remove(i);
                self.refs.remove(i);
                self.errors.remove(i);
                changes.push(MapChange::Removed { id });
            }
        }
        // Every λ steps, a unit between the one of largest error and its worst neighbour.
        if self.steps.is_multiple_of(self.cfg.lambda)
            && self.ids.len() < self.cfg.max_units
            && let Some(c) = self.insert()
        {
            changes.push(c);
        }
        for e in &mut self.errors {
            *e *= self.cfg.d;
        }
    }

    /// Fritzke's insertion: r halfway between q (largest error) and f (q's neighbour of largest
    /// error); the edge q-f becomes q-r and r-f; q's and f's errors times α; r's is q's new one.
    fn insert(&mut self) -> Option<MapChange> {
        let errors = &self.errors;
        let q = (0..errors.len()).max_by(|&a, &b| errors[a].total_cmp(&errors[b]))?;
        let qid = self.ids[q];
        let f = self
            .edges
            .iter()
            .filter(|e| e.has(qid))
            .filter_map(|e| self.index(e.other(qid)))
            .max_by(|&a, &b| errors[a].total_cmp(&errors[b]))?;
        let fid = self.ids[f];
        let id = self.next_id;
        self.next_id += 1;
        self.errors[q] *= self.cfg.alpha;
        self.errors[f] *= self.cfg.alpha;
        self.ids.push(id);
        self.refs.push(self.refs[q].midpoint(&self.refs[f]));
        self.errors.push(self.errors[q]);
        self.edges.retain(|e| !e.joins(qid, fid));
        self.edges.push(Edge {
            a: qid,
            b: id,
            age: 0,
        });
        self.edges.push(Edge {
            a: id,
            b: fid,
            age: 0,
        });
        Some(MapChange::Inserted {
            id,
            parents: [qid, fid],
        })
    }
}

impl SensoryMap for Gng {
    fn present(&mut self, x: &Input, learn: bool, out: &mut Presentation) {
        let (s1, s2, d2) = self.nearest_two(x);
        out.winner = self.ids[s1];
        out.quantization_error = d2.sqrt();
        self.activations(s1, &mut out.activations);
        out.changes.clear();
        if learn {
            self.adapt_at(x, s1, s2, d2, &mut out.changes);
        }
    }

    fn reference_vectors(&self) -> &[Input] {
        &self.refs
    }

    fn ids(&self) -> Vec<u32> {
        self.ids.clone()
    }

    fn learning_steps(&self) -> u64 {
        self.steps
    }

    fn edges(&self) -> Vec<(u32, u32)> {
        self.edges
            .iter()
            .filter_map(|e| Some((self.index(e.a)? as u32, self.index(e.b)? as u32)))
            .collect()
    }

    fn kind(&self) -> MapKind {
        MapKind::Gng
    }

    fn retune(&mut self, cfg: &SensoryMapSpec) {
        // The bound on its size stays (the config's): units beyond it would have no row.
        self.cfg = GngSpec {
            max_units: self.cfg.max_units,
            ..cfg.gng
        };
        self.floor = cfg.activation_floor;
    }

    fn state(&self) -> MapState {
        MapState {
            kind: MapKind::Gng,
            refs: self.refs.iter().map(|w| w.as_slice().to_vec()).collect(),
            learning_steps: self.steps,
            live: Vec::new(),
            graph: Some(GraphState {
                ids: self.ids.clone(),
                errors: self.errors.clone(),
                edges: self.edges.iter().map(|e| [e.a, e.b, e.age]).collect(),
                next_id: self.next_id,
            }),
        }
    }

    fn restore(&mut self, state: &MapState) -> Result<(), String> {
        if state.kind != MapKind::Gng {
            return Err(format!(
                "the checkpoint holds a {} map, the config asks for a gng map; delete the checkpoint or use the config that wrote it",
                state.kind.name()
            ));
        }
        let g = state
            .graph
            .as_ref()
            .ok_or("the gng checkpoint has no graph (ids, errors, edges); delete it")?;
        let n = state.refs.len();
        if n < 2 || g.ids.len() != n || g.errors.len() != n {
            return Err(format!(
                "the gng checkpoint is inconsistent: {n} reference vectors, {} ids, {} errors (at least 2 of each, as many of each); delete it",
                g.ids.len(),
                g.errors.len()
            ));
        }
        let mut sorted = g.ids.clone();
        sorted.sort_unstable();
        sorted.dedup();
        if sorted.len() != n || sorted.last().is_some_and(|&m| m >= g.next_id) {
            return Err(
                "the gng checkpoint repeats a unit id or has ids at or past next_id; delete it"
                    .into(),
            );
        }
        if let Some(e) = g
            .edges
            .iter()
            .find(|e| sorted.binary_search(&e[0]).is_err() || sorted.binary_search(&e[1]).is_err())
        {
            return Err(format!(
                "the gng checkpoint has an edge {}-{} to a unit it does not hold; delete it",
                e[0], e[1]
            ));
        }
        self.refs = state.vectors(self.dim())?;
        self.ids = g.ids.clone();
        self.errors = g.errors.clone();
        self.edges = g
            .edges
            .iter()
            .map(|e| Edge {
                a: e[0],
                b: e[1],
                age: e[2],
            })
            .collect();
        self.next_id = g.next_id;
        self.steps = state.learning_steps;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f32) -> Input {
        Input::from([x, 0.0, 0.0])
    }

    fn cfg() -> GngSpec {
        GngSpec {
            lambda: 1000,
            ..GngSpec::default()
        }
    }

    fn gng(cfg: GngSpec) -> Gng {
        Gng::new(cfg, 1e-3, v(0.0), v(1.0))
    }

    /// A map of units at 0, 1, 2, … on a line, joined in a chain 0-1-2-….
    fn chain(n: u32) -> Gng {
        let mut g = gng(GngSpec {
            range: 0.7,
            ..cfg()
        });
        g.ids = (0..n).collect();
        g.refs = (0..n).map(|i| v(i as f32)).collect();
        g.errors = vec![0.0; n as usize];
        g.edges = (1..n)
            .map(|i| Edge {
                a: i - 1,
                b: i,
                age: 0,
            })
            .collect();
        g.next_id = n;
        g
    }

    #[test]
    fn the_winner_moves_by_eps_b_gains_its_error_and_links_to_the_second() {
        let mut g = gng(cfg());
        let changes = g.adapt(&v(0.2));
        assert!(changes.is_empty());
        // w0 = 0 + 0.05 · 0.2 = 0.01; the second (unit 1) is not yet a neighbour: it stays.
        assert!((g.refs[0][0] - 0.01).abs() < 1e-7);
        assert_eq!(g.refs[1][0], 1.0);
        // error = 0.2² = 0.04, then decayed by d once: 0.0398.
        assert!((g.errors[0] - 0.04 * 0.995).abs() < 1e-7);
        assert_eq!(g.graph_edges(), [Edge { a: 0, b: 1, age: 0 }]);
        // Now they are neighbours: unit 1 moves by ε_n: 1 + 0.006 · (0.2 − 1) = 0.9952.
        g.adapt(&v(0.2));
        assert!((g.refs[1][0] - 0.9952).abs() < 1e-6);
        // The edge was aged (to 1) then refreshed (to 0) in the same step.
        assert_eq!(g.graph_edges()[0].age, 0);
    }

    #[test]
    fn an_edge_older_than_a_max_goes_and_takes_an_isolated_unit_with_it() {
        let mut g = gng(GngSpec { a_max: 2, ..cfg() });
        g.ids.push(2);
        g.refs.push(v(5.0));
        g.errors.push(0.0);
        g.next_id = 3;
        // Unit 0 wins near 0 (second: 1); an edge 0-2 is aged each time 0 wins.
        g.edges.push(Edge { a: 0, b: 2, age: 0 });
        assert!(g.adapt(&v(0.1)).is_empty()); // 0-2 age 1
        assert!(g.adapt(&v(0.1)).is_empty()); // age 2 = a_max: kept
        assert_eq!(g.adapt(&v(0.1)), [MapChange::Removed { id: 2 }]); // age 3: gone
        assert_eq!(g.ids(), [0, 1]);
        assert!(g.graph_edges().iter().all(|e| e.joins(0, 1)));
    }

    #[test]
    fn every_lambda_steps_a_unit_splits_the_worst_edge_at_its_middle() {
        let mut g = gng(GngSpec { lambda: 2, ..cfg() });
        // Step 1 links 0-1 and gives unit 0 an error; step 2 inserts.
        g.adapt(&v(0.4));
        let changes = g.adapt(&v(0.4));
        assert_eq!(
            changes,
            [MapChange::Inserted {
                id: 2,
                parents: [0, 1]
            }]
        );
        let (w0, w1) = (g.refs[0][0], g.refs[1][0]);
        assert!((g.refs[2][0] - (w0 + w1) / 2.0).abs() < 1e-7);
        // The edge 0-1 became 0-2 and 2-1.
        assert_eq!(g.graph_edges().len(), 2);
        assert!(g.graph_edges().iter().any(|e| e.joins(0, 2)));
        assert!(g.graph_edges().iter().any(|e| e.joins(2, 1)));
        assert!(!g.graph_edges().iter().any(|e| e.joins(0, 1)));
        // q's error times α, r takes q's new error; then all decayed by d.
        assert!((g.errors[2] - g.errors[0]).abs() < 1e-9);
        // Ids are never reused: the next insertion is 3.
        assert_eq!(g.next_id, 3);
    }

    #[test]
    fn insertion_stops_at_max_units_and_errors_decay_by_d() {
        let mut g = gng(GngSpec {
            lambda: 1,
            max_units: 4,
            ..cfg()
        });
        for k in 0..200 {
            g.adapt(&v((k % 10) as f32 / 10.0));
        }
        assert_eq!(g.len(), 4);
        let mut h = g.clone();
        h.cfg.d = 0.5;
        let before = h.errors.clone();
        h.adapt(&v(50.0)); // far from everything: only the winner's error grows
        let (s1, _, _) = g.nearest_two(&v(50.0));
        for (i, e) in h.errors.iter().enumerate() {
            if i != s1 {
                assert!((e - 0.5 * before[i]).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn activation_is_eq2_over_hops_in_the_graph() {
        // Chain 0-1-2-3-4, b = 0.7: y(1) = exp(−1/0.98) = 0.3604, y(2) = exp(−4/0.98) = 0.01687,
        // y(3) = exp(−9/0.98) = 1.0e-4 < floor 1e-3: three hops are out of reach.
        let mut g = chain(5);
        let mut p = Presentation::default();
        g.present(&v(2.1), false, &mut p);
        assert_eq!(p.winner, 2);
        assert!((p.quantization_error - 0.1).abs() < 1e-6);
        let y: Vec<(u32, f32)> = p.activations.clone();
        assert_eq!(y.len(), 5);
        assert_eq!(y[0], (2, 1.0));
        for &(id, a) in &y[1..] {
            let want = if id == 1 || id == 3 { 0.3604 } else { 0.01687 };
            assert!((a - want).abs() < 1e-4, "unit {id}: {a}");
        }
        // From an end: 0 (1.0), 1 (0.36), 2 (0.017); 3 and 4 beyond reach.
        g.present(&v(-0.2), false, &mut p);
        let ids: Vec<u32> = p.activations.iter().map(|a| a.0).collect();
        assert_eq!(ids, [0, 1, 2]);
        // A unit in another component of the graph gets nothing.
        g.edges.retain(|e| !e.joins(0, 1));
        g.present(&v(-0.2), false, &mut p);
        assert_eq!(p.activations, [(0, 1.0)]);
        // Not learning changes nothing.
        assert_eq!(g.learning_steps(), 0);
        assert!(p.changes.is_empty());
    }

    #[test]
    fn present_learns_and_reports_its_changes_and_edges_by_position() {
        let mut g = gng(GngSpec { lambda: 2, ..cfg() });
        let mut p = Presentation::default();
        g.present(&v(0.4), true, &mut p);
        assert!(p.changes.is_empty());
        g.present(&v(0.4), true, &mut p);
        assert_eq!(
            p.changes,
            [MapChange::Inserted {
                id: 2,
                parents: [0, 1]
            }]
        );
        assert_eq!(g.ids(), [0, 1, 2]);
        let mut e = g.edges();
        e.sort_unstable();
        assert_eq!(e, [(0, 2), (2, 1)]);
        assert_eq!(g.kind(), MapKind::Gng);
    }

    #[test]
    fn state_round_trips_with_the_graph_and_broken_states_are_refused() {
        let mut g = gng(GngSpec { lambda: 3, ..cfg() });
        for k in 0..40 {
            g.adapt(&v((k % 7) as f32 / 7.0));
        }
        let st = g.state();
        let mut h = gng(cfg());
        h.restore(&st).unwrap();
        assert_eq!(h.ids, g.ids);
        assert_eq!(h.refs, g.refs);
        assert_eq!(h.errors, g.errors);
        assert_eq!(h.edges, g.edges);
        assert_eq!(h.next_id, g.next_id);
        assert_eq!(h.learning_steps(), 40);
        let mut bad = st.clone();
        bad.graph.as_mut().unwrap().ids[0] = bad.graph.as_ref().unwrap().ids[1];
        assert!(h.restore(&bad).unwrap_err().contains("repeats a unit id"));
        let mut bad = st.clone();
        bad.graph.as_mut().unwrap().edges.push([0, 999, 0]);
        assert!(h.restore(&bad).unwrap_err().contains("edge 0-999"));
        let mut bad = st.clone();
        bad.kind = MapKind::NeuralGas;
        assert!(h.restore(&bad).unwrap_err().contains("neural_gas map"));
        // A refused state changed nothing.
        assert_eq!(h.ids, g.ids);
    }

    #[test]
    fn on_the_task_inputs_the_map_grows_to_its_bound_and_quantises_well() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let mut g = Gng::new(GngSpec::default(), 1e-3, v(0.5), v(0.6));
        let mut inserted = 0;
        for _ in 0..20_000 {
            let x = Input::from([rng.random(), rng.random(), rng.random()]);
            inserted += g
                .adapt(&x)
                .iter()
                .filter(|c| matches!(c, MapChange::Inserted { .. }))
                .count();
        }
        assert_eq!(g.len(), 100);
        assert!(inserted >= 98);
        // Every id is unique, and the mean distance to the nearest unit is small.
        let mut ids = g.ids.clone();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), g.len());
        let mean: f32 = (0..1000)
            .map(|_| {
                let x = Input::from([rng.random(), rng.random(), rng.random()]);
                g.nearest_two(&x).2.sqrt()
            })
            .sum::<f32>()
            / 1000.0;
        assert!(mean < 0.15, "mean quantisation error {mean}");
    }
}
