//! The Motor Map: Q-values w^{mm-sm} between sensory-map neurons and actions, learnt by the
//! paper's neural Q-learning (eq. 7-9) and read by the selectors (eq. 3-4).
//!
//! Rows are keyed by neuron id, so the Motor Map follows a growing sensory map: a row is made
//! for a neuron when it is first seen (at the initial value, paper step 1) or inserted (from
//! its parents' rows), and goes when the neuron is removed.

use crate::reward::reward;
use crate::selection::{Selector, argmax_random_tie, boltzmann, pick_cumulative, uniform};
use crate::{Evaluation, QLearnerSpec};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rustc_hash::FxHashMap;
use serde_json::Value;
use somnav_interfaces::{Action, MapChange, N_ACTIONS};
use somnav_node::live::Applied;

/// What the Motor Map decided for one percept.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The action a(t) to execute.
    pub action: Action,
    /// The winner's Q-values the choice was made from.
    pub q_values: [f32; N_ACTIONS],
    /// The temperature T(t) in force (also reported under the max selector).
    pub temperature: f32,
    /// R of the transition this percept closed (eq. 5), if one was pending.
    pub reward: Option<f32>,
}

/// The learned state of a Motor Map, as checkpointed.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QState {
    /// Q-value rows as (neuron id, row), by id.
    pub rows: Vec<(u32, [f32; N_ACTIONS])>,
    /// The t of T(t).
    pub learning_steps: u64,
    /// The live changes of its parameters applied so far, in order: applied again on a
    /// restore, so a restarted learner goes on with the changed values.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub live: Vec<Applied>,
}

/// The transition waiting for its outcome: a(t) taken in the neighbourhood y(t) of r'.
#[derive(Debug, Clone, Default)]
struct Pending {
    action: Option<Action>,
    activations: Vec<(u32, f32)>,
}

/// The deployment escape rule's memory (see [`QLearnerSpec::escape`]).
#[derive(Debug, Clone, Copy, Default)]
struct Escape {
    /// A collision happened and no forward move has succeeded since.
    active: bool,
    /// Actions that collided since the last turn.
    blocked: u8,
    /// The turn direction taken while escaping; its reverse is masked.
    turn: Option<Action>,
    /// The previous action: a turn is never undone by the next action.
    last: Option<Action>,
}

/// One robot's place at the Motor Map: its transition waiting for its outcome and its escape
/// memory. The Q-values are shared by the fleet; what one robot did is its own.
#[derive(Debug, Clone, Default)]
struct Seat {
    pending: Pending,
    escape: Escape,
}

/// Q-values plus the learning and selection state of one robot, or of a fleet's robots
/// sharing it (a seat each, [`MotorMap::seat`]).
#[derive(Debug, Clone)]
pub struct MotorMap {
    cfg: QLearnerSpec,
    selector: Selector,
    q: FxHashMap<u32, [f32; N_ACTIONS]>,
    rng: Pcg64Mcg,
    /// Learning steps taken: the t of T(t).
    t: u64,
    /// The learning step the temperature schedule in force started at (0, or the step a
    /// live change set it).
    temperature_from: u64,
    /// Each robot's seat, by its index in the fleet (one for a lone robot).
    seats: Vec<Seat>,
    /// The robot whose percept comes next.
    seat: usize,
}

impl MotorMap {
    /// A Motor Map with every Q-value at the configured fixed initial value (paper step 1).
    pub fn new(cfg: QLearnerSpec, seed: u64) -> Self {
        MotorMap {
            selector: cfg.selector,
            q: FxHashMap::default(),
            rng: Pcg64Mcg::seed_from_u64(seed),
            t: 0,
            temperature_from: 0,
            seats: vec![Seat::default()],
            seat: 0,
            cfg,
        }
    }

    /// The Q-value row of neuron `r` (the initial value for a neuron never seen).
    pub fn q_row(&self, r: u32) -> [f32; N_ACTIONS] {
        self.q
            .get(&r)
            .copied()
            .unwrap_or([self.cfg.q_init; N_ACTIONS])
    }

    /// All Q-value rows as (neuron id, row), by id.
    pub fn q_rows(&self) -> Vec<(u32, [f32; N_ACTIONS])> {
        let mut rows: Vec<_> = self.q.iter().map(|(&r, &row)| (r, row)).collect();
        rows.sort_unstable_by_key(|&(r, _)| r);
        rows
    }

    /// Follows a structural change of a growing sensory map: an inserted neuron's row is the
    /// mean of its parents' (what the situations it splits have learnt, not zero); a removed
    /// neuron's row goes, and it leaves the pending transition's neighbourhood.
    pub fn apply(&mut self, change: MapChange) {
        match change {
            MapChange::Inserted { id, parents } => {
                let (a, b) = (self.q_row(parents[0]), self.q_row(parents[1]));
                self.q
                    .insert(id, std::array::from_fn(|i| (a[i] + b[i]) / 2.0));
            }
            MapChange::Removed { id } => {
                self.q.remove(&id);
                for s in &mut self.seats {
                    s.pending.activations.retain(|&(n, _)| n != id);
                }
            }
        }
    }

    /// The selector in use.
    pub fn selector(&self) -> Selector {
        self.selector
    }

    /// Switches the selector (sequential learning starts with `Random`).
    pub fn set_selector(&mut self, s: Selector) {
        self.selector = s;
    }

    /// Turns the deployment escape rule on or off (off while training).
    pub fn set_escape(&mut self, on: bool) {
        self.cfg.escape = on;
        self.forget_escapes();
    }

    /// The temperature T(t) now (eq. 3), counted from where its schedule started.
    pub fn temperature(&self) -> f32 {
        self.cfg
            .temperature
            .at(self.t - self.temperature_from.min(self.t))
    }

    /// The parameters in force: the config's, as changed live.
    pub fn config(&self) -> &QLearnerSpec {
        &self.cfg
    }

    /// The learning steps taken so far: the t of T(t).
    pub fn learning_steps(&self) -> u64 {
        self.t
    }

    /// Changes `q_learner.<key>` to `value` live, checked as the config is
    /// ([`QLearnerSpec::changed`]); a temperature set live starts annealing at learning step
    /// `from`. Nothing changes on a refusal.
    pub fn set(&mut self, key: &str, value: &Value, from: u64) -> Result<(), String> {
        let cfg = self.cfg.changed(key, value)?;
        match key {
            "temperature" => self.temperature_from = from,
            "selector" => self.selector = cfg.selector,
            "escape" => self.forget_escapes(),
            _ => {}
        }
        self.cfg = cfg;
        Ok(())
    }

    /// What a checkpoint keeps: the Q-values and the annealing step (the owner adds the
    /// live changes it applied).
    pub fn state(&self) -> QState {
        QState {
            rows: self.q_rows(),
            learning_steps: self.t,
            live: Vec::new(),
        }
    }

    /// Takes over a checkpoint's state (the selection stream goes on from this map's seed);
    /// its live changes are the owner's to apply again.
    pub fn restore(&mut self, state: &QState) {
        self.q = state.rows.iter().copied().collect();
        self.t = state.learning_steps;
        for s in &mut self.seats {
            *s = Seat::default();
        }
    }

    /// Forgets the pending transition of the robot whose seat is taken, so no update spans a
    /// discontinuity of its body (a restart, a swap).
    pub fn end_transition(&mut self) {
        self.seats[self.seat] = Seat::default();
    }

    /// Takes the seat of robot `robot` of the fleet (0 for a lone robot): the next
    /// [`MotorMap::process`] closes its transition and keeps its next one. The robots share
    /// the Q-values, the temperature's clock and the selection stream; the fleet's fixed
    /// order of percepts makes their draws deterministic.
    pub fn seat(&mut self, robot: usize) {
        if robot >= self.seats.len() {
            self.seats.resize_with(robot + 1, Seat::default);
        }
        self.seat = robot;
    }

    fn forget_escapes(&mut self) {
        for s in &mut self.seats {
            s.escape = Escape::default();
        }
    }

    fn row_mut(&mut self, r: u32) -> &mut [f32; N_ACTIONS] {
        let init = self.cfg.q_init;
        self.q.entry(r).or_insert([init; N_ACTIONS])
    }

    /// Eq. 9: V(t) from the Q-values of the new winner r''.
    pub fn evaluate(&self, r2: u32) -> f32 {
        let row = self.q_row(r2);
        match self.cfg.evaluation {
            Evaluation::Max => row.iter().copied().fold(f32::NEG_INFINITY, f32::max),
            Evaluation::Min => row.iter().copied().fold(f32::INFINITY, f32::min),
            Evaluation::Average => row.iter().sum::<f32>() / N_ACTIONS as f32,
        }
    }

    /// Eq. 7-8: w_{ir} ← w_{ir} + α·y_{rr'}·(R + γ·V − w_{ir}) for the chosen action i and
    /// every neuron r of the neighbourhood of r'.
    pub fn update(&mut self, action: Action, activations: &[(u32, f32)], r: f32, v: f32) {
        let (alpha, gamma) = (self.cfg.alpha, self.cfg.gamma);
        let i = action.index();
        for &(n, y) in activations {
            let w = &mut self.row_mut(n)[i];
            *w += alpha * y * (r + gamma * v - *w);
        }
    }

    /// One step of the Motor Map for the percept of x(t+1).
    ///
    /// `winner` and `activations` describe x(t+1) in the sensory map; `collided` says whether
    /// the previous action's move hit something. Closes the pending transition (eq. 5, 9, 7-8)
    /// when `learn`, then selects a(t+1) (eq. 3-4 or max) and keeps it pending.
    pub fn process(
        &mut self,
        winner: u32,
        activations: &[(u32, f32)],
        collided: bool,
        learn: bool,
    ) -> Decision {
        let closed = self.close(winner, collided, learn);
        let temperature = self.temperature();
        let q_values = self.q_row(winner);
        let masked = self.escape_mask();
        let i = match self.selector {
            Selector::Max => argmax_random_tie(&q_values, masked, &mut self.rng),
            Selector::Random => uniform(masked, &mut self.rng),
            Selector::Boltzmann => {
                let p = boltzmann(&q_values, temperature, masked);
                let z: f32 = self.rng.random();
                pick_cumulative(&p, z)
            }
        };
        let action = Action::from_index(i).unwrap_or(Action::Forward);
        self.keep(action, activations, learn);
        Decision {
            action,
            q_values,
            temperature,
            reward: closed,
        }
    }

    /// One step off-policy: as [`MotorMap::process`], but a(t+1) is `action`, the one a log
    /// says was executed, not one of the selector's. Eq. 7-8 learn from any transition: the
    /// update needs only (x, a, collided, x'), not the policy that chose a. No draw is made
    /// and the escape rule is not applied (the log's action was what happened).
    pub fn follow(
        &mut self,
        winner: u32,
        activations: &[(u32, f32)],
        collided: bool,
        learn: bool,
        action: Action,
    ) -> Decision {
        let closed = self.close(winner, collided, learn);
        let d = Decision {
            action,
            q_values: self.q_row(winner),
            temperature: self.temperature(),
            reward: closed,
        };
        self.keep(action, activations, learn);
        d
    }

    /// Closes the pending transition with the new winner r'': its reward (eq. 5), and when
    /// `learn` the update of eq. 7-8 with V of eq. 9.
    fn close(&mut self, winner: u32, collided: bool, learn: bool) -> Option<f32> {
        let prev = self.seats[self.seat].pending.action?;
        let r = reward(prev, collided);
        if learn {
            let v = self.evaluate(winner);
            let acts = std::mem::take(&mut self.seats[self.seat].pending.activations);
            self.update(prev, &acts, r, v);
            self.seats[self.seat].pending.activations = acts;
        }
        if self.cfg.escape {
            self.track_escape(prev, collided);
        }
        Some(r)
    }

    /// Keeps a(t+1) pending with the neighbourhood it was chosen in; a learning step anneals
    /// T once.
    fn keep(&mut self, action: Action, activations: &[(u32, f32)], learn: bool) {
        if learn {
            self.t += 1;
        }
        let pending = &mut self.seats[self.seat].pending;
        pending.action = Some(action);
        pending.activations.clear();
        pending.activations.extend_from_slice(activations);
    }

    /// Updates the escape memory with the outcome of the previous action.
    fn track_escape(&mut self, prev: Action, collided: bool) {
        let e = &mut self.seats[self.seat].escape;
        e.last = Some(prev);
        if collided {
            e.active = true;
            e.blocked |= 1 << prev.index();
        } else if prev.reverse_turn().is_some() {
            // A turn changes the situation: a blocked move may be free now.
            e.blocked = 0;
            if e.active {
                e.turn = Some(prev);
            }
        } else if prev == Action::Forward {
            *e = Escape {
                last: Some(prev),
                ..Escape::default()
            };
        }
    }

    /// The actions the escape rule forbids now, as a bit mask over action indices.
    fn escape_mask(&self) -> u8 {
        if !self.cfg.escape {
            return 0;
        }
        let e = &self.seats[self.seat].escape;
        let bit = |a: Option<Action>| {
            a.and_then(Action::reverse_turn)
                .map_or(0, |r| 1 << r.index())
        };
        // Undoing the previous turn only brings back the situation just left (a left-right
        // livelock under a frozen greedy map).
        let mut m = bit(e.last);
        if e.active {
            m |= e.blocked | bit(e.turn);
        }
        // Never mask everything (cannot happen: at most F, B and one turn are masked).
        if m.count_ones() as usize >= N_ACTIONS {
            0
        } else {
            m
        }
    }
}

#[cfg(test)]
mod tests;
