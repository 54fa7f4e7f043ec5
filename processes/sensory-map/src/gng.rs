//! Growing Neural Gas (Fritzke 1995), the map the paper names as its next step: no preset
//! size, so learning can go on indefinitely. Units carry stable identities (an id is never
//! reused), and every insertion and removal is reported as a [`Change`], so a Motor Map that
//! keys its Q-rows by unit can follow the map across a process boundary.
//!
//! Not yet selectable as `sensory_map.kind` (issue 6 wires it in, with the Motor Map following
//! its changes); the algorithm and its structural events are here, each with a test.

use serde::{Deserialize, Serialize};
use somnav_interfaces::Input;

/// The parameters of the algorithm (Fritzke's names).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GngConfig {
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
    /// Most units; insertion stops there.
    pub max_units: usize,
}

impl Default for GngConfig {
    /// The literature's defaults (Fritzke 1995).
    fn default() -> Self {
        GngConfig {
            eps_b: 0.05,
            eps_n: 0.006,
            lambda: 100,
            a_max: 50,
            alpha: 0.5,
            d: 0.995,
            max_units: 100,
        }
    }
}

/// A structural change of the map, for whoever keys state by unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Change {
    /// Unit `id` was inserted between `parents` (its Q-values should start from theirs).
    Inserted {
        /// The new unit.
        id: u32,
        /// The unit of largest error and its worst neighbour.
        parents: [u32; 2],
    },
    /// Unit `id` lost its last edge and was removed.
    Removed {
        /// The removed unit.
        id: u32,
    },
}

/// One unit: its identity, reference vector and accumulated error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unit {
    /// Stable identity.
    pub id: u32,
    /// Reference vector w.
    pub w: Input,
    /// Accumulated squared error.
    pub error: f32,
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

/// A Growing Neural Gas.
#[derive(Debug, Clone)]
pub struct Gng {
    cfg: GngConfig,
    units: Vec<Unit>,
    edges: Vec<Edge>,
    next_id: u32,
    steps: u64,
}

impl Gng {
    /// A map of two unconnected units at `a` and `b` (Fritzke's start).
    pub fn new(cfg: GngConfig, a: Input, b: Input) -> Gng {
        Gng {
            cfg,
            units: vec![
                Unit {
                    id: 0,
                    w: a,
                    error: 0.0,
                },
                Unit {
                    id: 1,
                    w: b,
                    error: 0.0,
                },
            ],
            edges: Vec::new(),
            next_id: 2,
            steps: 0,
        }
    }

    /// The units now.
    pub fn units(&self) -> &[Unit] {
        &self.units
    }

    /// The edges now.
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }

    /// Adaptation steps so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    fn index(&self, id: u32) -> Option<usize> {
        self.units.iter().position(|u| u.id == id)
    }

    /// The nearest and second-nearest units to `x` (by index), and the squared distance to the
    /// nearest.
    pub fn nearest_two(&self, x: &Input) -> (usize, usize, f32) {
        let mut best = (usize::MAX, f32::INFINITY);
        let mut second = (usize::MAX, f32::INFINITY);
        for (i, u) in self.units.iter().enumerate() {
            let d = (x - u.w).norm_squared();
            if d < best.1 {
                second = best;
                best = (i, d);
            } else if d < second.1 {
                second = (i, d);
            }
        }
        (best.0, second.0, best.1)
    }

    /// One adaptation step with input `x`; the structural changes it made, in order.
    pub fn adapt(&mut self, x: &Input) -> Vec<Change> {
        let mut changes = Vec::new();
        self.steps += 1;
        let (s1, s2, d2) = self.nearest_two(x);
        let (id1, id2) = (self.units[s1].id, self.units[s2].id);
        // Age the winner's edges; accumulate its error; move it and its neighbours.
        for e in self.edges.iter_mut().filter(|e| e.has(id1)) {
            e.age += 1;
        }
        self.units[s1].error += d2;
        let w1 = self.units[s1].w;
        self.units[s1].w = w1 + self.cfg.eps_b * (x - w1);
        let neighbours: Vec<u32> = self
            .edges
            .iter()
            .filter(|e| e.has(id1))
            .map(|e| e.other(id1))
            .collect();
        for n in neighbours {
            if let Some(i) = self.index(n) {
                let w = self.units[i].w;
                self.units[i].w = w + self.cfg.eps_n * (x - w);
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
        // Old edges go; units left without an edge go with them (two always stay).
        let a_max = self.cfg.a_max;
        self.edges.retain(|e| e.age <= a_max);
        let edges = &self.edges;
        let isolated: Vec<u32> = self
            .units
            .iter()
            .map(|u| u.id)
            .filter(|&id| !edges.iter().any(|e| e.has(id)))
            .collect();
        for id in isolated {
            if self.units.len() <= 2 {
                break;
            }
            self.units.retain(|u| u.id != id);
            changes.push(Change::Removed { id });
        }
        // Every λ steps, a unit between the one of largest error and its worst neighbour.
        if self.steps.is_multiple_of(self.cfg.lambda)
            && self.units.len() < self.cfg.max_units
            && let Some(c) = self.insert()
        {
            changes.push(c);
        }
        for u in &mut self.units {
            u.error *= self.cfg.d;
        }
        changes
    }

    /// Fritzke's insertion: r halfway between q (largest error) and f (q's neighbour of largest
    /// error); the edge q-f becomes q-r and r-f; q's and f's errors times α; r's is q's new one.
    fn insert(&mut self) -> Option<Change> {
        let q = (0..self.units.len())
            .max_by(|&a, &b| self.units[a].error.total_cmp(&self.units[b].error))?;
        let qid = self.units[q].id;
        let f = self
            .edges
            .iter()
            .filter(|e| e.has(qid))
            .filter_map(|e| self.index(e.other(qid)))
            .max_by(|&a, &b| self.units[a].error.total_cmp(&self.units[b].error))?;
        let fid = self.units[f].id;
        let id = self.next_id;
        self.next_id += 1;
        self.units[q].error *= self.cfg.alpha;
        self.units[f].error *= self.cfg.alpha;
        self.units.push(Unit {
            id,
            w: (self.units[q].w + self.units[f].w) / 2.0,
            error: self.units[q].error,
        });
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
        Some(Change::Inserted {
            id,
            parents: [qid, fid],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f32) -> Input {
        Input::new(x, 0.0, 0.0)
    }

    fn cfg() -> GngConfig {
        GngConfig {
            lambda: 1000,
            ..GngConfig::default()
        }
    }

    #[test]
    fn the_winner_moves_by_eps_b_gains_its_error_and_links_to_the_second() {
        let mut g = Gng::new(cfg(), v(0.0), v(1.0));
        let changes = g.adapt(&v(0.2));
        assert!(changes.is_empty());
        // w0 = 0 + 0.05 · 0.2 = 0.01; the second (unit 1) is not yet a neighbour: it stays.
        assert!((g.units()[0].w[0] - 0.01).abs() < 1e-7);
        assert_eq!(g.units()[1].w[0], 1.0);
        // error = 0.2² = 0.04, then decayed by d once: 0.0398.
        assert!((g.units()[0].error - 0.04 * 0.995).abs() < 1e-7);
        assert_eq!(g.edges(), [Edge { a: 0, b: 1, age: 0 }]);
        // Now they are neighbours: unit 1 moves by ε_n: 1 + 0.006 · (0.2 − 1) = 0.9952.
        g.adapt(&v(0.2));
        assert!((g.units()[1].w[0] - 0.9952).abs() < 1e-6);
        // The edge was aged (to 1) then refreshed (to 0) in the same step.
        assert_eq!(g.edges()[0].age, 0);
    }

    #[test]
    fn an_edge_older_than_a_max_goes_and_takes_an_isolated_unit_with_it() {
        let mut g = Gng::new(GngConfig { a_max: 2, ..cfg() }, v(0.0), v(1.0));
        g.units.push(Unit {
            id: 2,
            w: v(5.0),
            error: 0.0,
        });
        g.next_id = 3;
        // Unit 0 wins near 0 (second: 1); an edge 0-2 is aged each time 0 wins.
        g.edges.push(Edge { a: 0, b: 2, age: 0 });
        assert!(g.adapt(&v(0.1)).is_empty()); // 0-2 age 1
        assert!(g.adapt(&v(0.1)).is_empty()); // age 2 = a_max: kept
        assert_eq!(g.adapt(&v(0.1)), [Change::Removed { id: 2 }]); // age 3: gone, 2 isolated
        assert_eq!(g.units().len(), 2);
        assert!(g.edges().iter().all(|e| e.joins(0, 1)));
    }

    #[test]
    fn every_lambda_steps_a_unit_splits_the_worst_edge_at_its_middle() {
        let mut g = Gng::new(GngConfig { lambda: 2, ..cfg() }, v(0.0), v(1.0));
        // Step 1 links 0-1 and gives unit 0 an error; step 2 inserts.
        g.adapt(&v(0.4));
        let changes = g.adapt(&v(0.4));
        assert_eq!(
            changes,
            [Change::Inserted {
                id: 2,
                parents: [0, 1]
            }]
        );
        let u = g.units();
        let (w0, w1) = (u[0].w[0], u[1].w[0]);
        assert!((u[2].w[0] - (w0 + w1) / 2.0).abs() < 1e-7);
        // The edge 0-1 became 0-2 and 2-1.
        assert_eq!(g.edges().len(), 2);
        assert!(g.edges().iter().any(|e| e.joins(0, 2)));
        assert!(g.edges().iter().any(|e| e.joins(2, 1)));
        assert!(!g.edges().iter().any(|e| e.joins(0, 1)));
        // q's error halved, r takes q's new error; then all decayed by d.
        assert!((u[2].error - u[0].error).abs() < 1e-9);
        // Ids are never reused: the next insertion is 3.
        assert_eq!(g.next_id, 3);
    }

    #[test]
    fn insertion_stops_at_max_units_and_errors_decay_by_d() {
        let mut g = Gng::new(
            GngConfig {
                lambda: 1,
                max_units: 4,
                ..cfg()
            },
            v(0.0),
            v(1.0),
        );
        for k in 0..200 {
            g.adapt(&v((k % 10) as f32 / 10.0));
        }
        assert_eq!(g.units().len(), 4);
        let mut h = g.clone();
        h.cfg.d = 0.5;
        let before: Vec<f32> = h.units().iter().map(|u| u.error).collect();
        h.adapt(&v(50.0)); // far from everything: only the winner's error grows
        let (s1, _, _) = g.nearest_two(&v(50.0));
        for (i, u) in h.units().iter().enumerate() {
            if i != s1 {
                assert!((u.error - 0.5 * before[i]).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn on_the_task_inputs_the_map_grows_to_its_bound_and_quantises_well() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let mut g = Gng::new(GngConfig::default(), v(0.5), v(0.6));
        let mut inserted = 0;
        for _ in 0..20_000 {
            let x = Input::new(rng.random(), rng.random(), rng.random());
            inserted += g
                .adapt(&x)
                .iter()
                .filter(|c| matches!(c, Change::Inserted { .. }))
                .count();
        }
        assert_eq!(g.units().len(), 100);
        assert!(inserted >= 98);
        // Every id is unique, and the mean distance to the nearest unit is small.
        let mut ids: Vec<u32> = g.units().iter().map(|u| u.id).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), g.units().len());
        let mean: f32 = (0..1000)
            .map(|_| {
                let x = Input::new(rng.random(), rng.random(), rng.random());
                g.nearest_two(&x).2.sqrt()
            })
            .sum::<f32>()
            / 1000.0;
        assert!(mean < 0.15, "mean quantisation error {mean}");
    }
}
