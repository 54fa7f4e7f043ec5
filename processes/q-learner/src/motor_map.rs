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
mod tests {
    use super::*;
    use crate::selection::Annealing;

    fn cfg() -> QLearnerSpec {
        QLearnerSpec {
            alpha: 0.5,
            gamma: 0.9,
            q_init: 0.0,
            evaluation: Evaluation::Max,
            selector: Selector::Max,
            temperature: Annealing {
                initial: 1.0,
                rate: 0.5,
                floor: 0.1,
            },
            escape: false,
        }
    }

    #[test]
    fn eq7_8_update_by_hand() {
        let mut m = MotorMap::new(cfg(), 1);
        m.row_mut(3)[Action::Forward.index()] = 0.2;
        // R = 0.1, V = 0.5, y = (1.0 for r'=3, 0.5 for r=4), α = 0.5, γ = 0.9:
        // r'=3: 0.2 + 0.5·1.0·(0.1 + 0.45 − 0.2) = 0.375; r=4: 0 + 0.5·0.5·0.55 = 0.1375.
        m.update(Action::Forward, &[(3, 1.0), (4, 0.5)], 0.1, 0.5);
        assert!((m.q_row(3)[2] - 0.375).abs() < 1e-6);
        assert!((m.q_row(4)[2] - 0.1375).abs() < 1e-6);
        // Other actions untouched.
        assert_eq!(m.q_row(3)[0], 0.0);
    }

    #[test]
    fn state_round_trips() {
        let mut m = MotorMap::new(cfg(), 1);
        m.process(0, &[(0, 1.0), (2, 0.5)], false, true);
        m.process(2, &[(2, 1.0)], true, true);
        let st = m.state();
        assert_eq!(st.learning_steps, 2);
        let mut n = MotorMap::new(cfg(), 9);
        n.restore(&st);
        assert_eq!(n.q_rows(), m.q_rows());
        assert_eq!(n.q_rows().len(), 2);
        assert_eq!(n.temperature(), m.temperature());
    }

    #[test]
    fn an_inserted_neuron_starts_from_its_parents_and_a_removed_one_goes() {
        let mut m = MotorMap::new(cfg(), 1);
        *m.row_mut(4) = [0.2, -0.4, 0.8, 0.0];
        *m.row_mut(9) = [0.4, 0.0, 0.2, -0.6];
        // Ids are names, not positions: a new neuron 12 between 4 and 9 takes their mean.
        m.apply(MapChange::Inserted {
            id: 12,
            parents: [4, 9],
        });
        let r = m.q_row(12);
        for (got, want) in r.iter().zip([0.3, -0.2, 0.5, -0.3]) {
            assert!((got - want).abs() < 1e-6, "{r:?}");
        }
        // A parent never seen counts at the initial value (0): 9 and 20 give half of 9's.
        m.apply(MapChange::Inserted {
            id: 13,
            parents: [9, 20],
        });
        assert_eq!(m.q_row(13), [0.2, 0.0, 0.1, -0.3]);
        assert_eq!(m.q_rows().len(), 4, "no row is made for the unseen parent");
        // A removal drops the row (and only it), and the neuron leaves the pending
        // transition: the update that closes it touches only the neurons still there.
        m.process(4, &[(4, 1.0), (9, 0.5)], false, true);
        m.apply(MapChange::Removed { id: 9 });
        assert_eq!(
            m.q_rows().iter().map(|r| r.0).collect::<Vec<_>>(),
            [4, 12, 13]
        );
        m.process(12, &[(12, 1.0)], true, true);
        assert!(!m.q_rows().iter().any(|r| r.0 == 9), "9 was not re-made");
        assert_eq!(m.q_row(9), [0.0; 4]);
    }

    #[test]
    fn eq9_evaluations() {
        for (ev, want) in [
            (Evaluation::Max, 0.4),
            (Evaluation::Min, -0.2),
            (Evaluation::Average, 0.1),
        ] {
            let mut m = MotorMap::new(
                QLearnerSpec {
                    evaluation: ev,
                    ..cfg()
                },
                1,
            );
            *m.row_mut(7) = [0.4, -0.2, 0.1, 0.1];
            assert!((m.evaluate(7) - want).abs() < 1e-6, "{ev:?}");
        }
    }

    #[test]
    fn process_closes_the_pending_transition_with_eq5() {
        let mut m = MotorMap::new(cfg(), 1);
        *m.row_mut(0) = [0.0, 0.0, 1.0, 0.0];
        // First percept: nothing pending; max selector picks Forward in neuron 0.
        let d = m.process(0, &[(0, 1.0)], false, true);
        assert_eq!(d.action, Action::Forward);
        assert_eq!(d.reward, None);
        // Next percept at neuron 1 (all zero) after a collision: R = −0.9, V = 0:
        // Q(0, F) = 1 + 0.5·(−0.9 + 0 − 1) = 0.05.
        let d = m.process(1, &[(1, 1.0)], true, true);
        assert!((d.reward.unwrap() + 0.9).abs() < 1e-6);
        assert!((m.q_row(0)[2] - 0.05).abs() < 1e-6);
        // Without learning the transition closes but nothing changes.
        let before = m.q_rows();
        m.process(0, &[(0, 1.0)], false, false);
        assert_eq!(m.q_rows(), before);
    }

    #[test]
    fn follow_learns_off_policy_from_the_logged_action_with_eq5_to_9() {
        let mut m = MotorMap::new(
            QLearnerSpec {
                escape: true,
                ..cfg()
            },
            1,
        );
        *m.row_mut(0) = [0.0, 0.0, 1.0, 0.0];
        *m.row_mut(1) = [0.2, 0.0, 0.0, 0.0];
        // The greedy choice in neuron 0 is Forward; the log says Backward was executed.
        let d = m.follow(0, &[(0, 1.0), (1, 0.5)], false, true, Action::Backward);
        assert_eq!((d.action, d.reward), (Action::Backward, None));
        assert_eq!(d.q_values, [0.0, 0.0, 1.0, 0.0]);
        // x' = neuron 1, no collision: R = −0.8 (eq. 5), V = max Q(1, ·) = 0.2 (eq. 9), so
        // Q(0, B) = 0 + 0.5·1.0·(−0.8 + 0.9·0.2 − 0) = −0.31 and
        // Q(1, B) = 0 + 0.5·0.5·(−0.62 − 0) = −0.155 (eq. 7-8).
        let d = m.follow(1, &[(1, 1.0)], false, true, Action::TurnLeft);
        assert!((d.reward.unwrap() + 0.8).abs() < 1e-6);
        assert!((m.q_row(0)[3] + 0.31).abs() < 1e-6, "{:?}", m.q_row(0));
        assert!((m.q_row(1)[3] + 0.155).abs() < 1e-6, "{:?}", m.q_row(1));
        assert_eq!(d.action, Action::TurnLeft);
        // The escape rule masks nothing the log did: after a collided turn left, the log's
        // turn right (the undoing turn the rule forbids) is what is kept.
        let d = m.follow(1, &[(1, 1.0)], true, true, Action::TurnRight);
        assert_eq!(d.action, Action::TurnRight);
        // Three learning steps annealed T three times (1.0 · 0.5³), as chosen ones would.
        assert_eq!(m.temperature(), 0.125);
    }

    #[test]
    fn end_transition_prevents_an_update_across_a_discontinuity() {
        let mut m = MotorMap::new(cfg(), 1);
        m.process(0, &[(0, 1.0)], false, true);
        m.end_transition();
        let d = m.process(1, &[(1, 1.0)], true, true);
        assert_eq!(d.reward, None);
        assert!(
            m.q_rows()
                .iter()
                .all(|(_, row)| row.iter().all(|&v| v == 0.0))
        );
    }

    #[test]
    fn each_robot_of_a_fleet_closes_its_own_transition_in_the_shared_q_values() {
        let mut m = MotorMap::new(cfg(), 1);
        *m.row_mut(0) = [0.0, 0.0, 1.0, 0.0];
        *m.row_mut(5) = [0.0, 0.0, 0.0, 1.0];
        // Robot 0 in neuron 0 takes Forward (max), robot 1 in neuron 5 Backward: two pending.
        m.seat(0);
        assert_eq!(
            m.process(0, &[(0, 1.0)], false, true).action,
            Action::Forward
        );
        m.seat(1);
        assert_eq!(
            m.process(5, &[(5, 1.0)], false, true).action,
            Action::Backward
        );
        // Robot 0's move collided, it is now in neuron 7 (all zero): R = −0.9, V = 0,
        // Q(0, F) = 1 + 0.5·(−0.9 − 1) = 0.05; robot 1's transition is untouched.
        m.seat(0);
        let d = m.process(7, &[(7, 1.0)], true, true);
        assert!((d.reward.unwrap() + 0.9).abs() < 1e-6);
        assert!((m.q_row(0)[2] - 0.05).abs() < 1e-6);
        assert_eq!(m.q_row(5), [0.0, 0.0, 0.0, 1.0]);
        // Robot 1 went back freely into neuron 0, whose best is now 0.05: R = −0.8,
        // V = 0.05, Q(5, B) = 1 + 0.5·(−0.8 + 0.9·0.05 − 1) = 0.1225.
        m.seat(1);
        let d = m.process(0, &[(0, 1.0)], false, true);
        assert!((d.reward.unwrap() + 0.8).abs() < 1e-6);
        assert!((m.q_row(5)[3] - 0.1225).abs() < 1e-6, "{:?}", m.q_row(5));
        // Four learning steps of the shared clock, one per percept of either robot.
        assert_eq!(m.learning_steps(), 4);
        // A swap of robot 1 ends its transition alone.
        m.end_transition();
        m.seat(0);
        assert!(m.process(0, &[(0, 1.0)], false, true).reward.is_some());
        m.seat(1);
        assert_eq!(m.process(0, &[(0, 1.0)], false, true).reward, None);
    }

    #[test]
    fn temperature_anneals_only_while_learning() {
        let mut m = MotorMap::new(
            QLearnerSpec {
                selector: Selector::Boltzmann,
                ..cfg()
            },
            1,
        );
        assert_eq!(m.process(0, &[(0, 1.0)], false, false).temperature, 1.0);
        assert_eq!(m.process(0, &[(0, 1.0)], false, true).temperature, 1.0);
        assert_eq!(m.process(0, &[(0, 1.0)], false, true).temperature, 0.5);
        assert_eq!(m.temperature(), 0.25);
    }

    #[test]
    fn a_temperature_set_live_anneals_on_from_its_value() {
        let mut m = MotorMap::new(
            QLearnerSpec {
                selector: Selector::Boltzmann,
                ..cfg()
            },
            1,
        );
        for _ in 0..2 {
            m.process(0, &[(0, 1.0)], false, true);
        }
        // T0 = 1, rate 0.5: T(2) = 0.25.
        assert_eq!((m.learning_steps(), m.temperature()), (2, 0.25));
        m.set("temperature", &serde_json::json!(0.8), 2).unwrap();
        assert_eq!(m.temperature(), 0.8);
        m.process(0, &[(0, 1.0)], false, true);
        // One learning step later: 0.8 · 0.5.
        assert_eq!(m.temperature(), 0.4);
        // Then down to the floor in force, 0.1.
        for _ in 0..5 {
            m.process(0, &[(0, 1.0)], false, true);
        }
        assert_eq!(m.temperature(), 0.1);
        // A refusal changes nothing.
        assert!(m.set("temperature", &serde_json::json!(-1.0), 8).is_err());
        assert_eq!(m.temperature(), 0.1);
        m.set("selector", &serde_json::json!("max"), 8).unwrap();
        assert_eq!(
            (m.selector(), m.config().selector),
            (Selector::Max, Selector::Max)
        );
    }

    #[test]
    fn boltzmann_choice_is_seeded() {
        let c = QLearnerSpec {
            selector: Selector::Boltzmann,
            ..cfg()
        };
        let run = |seed| {
            let mut m = MotorMap::new(c.clone(), seed);
            (0..50)
                .map(|i| m.process(i % 3, &[(i % 3, 1.0)], i % 7 == 0, true).action)
                .collect::<Vec<_>>()
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }

    #[test]
    fn escape_rule_turns_away_instead_of_repeating_a_collision() {
        let c = QLearnerSpec {
            escape: true,
            ..cfg()
        };
        let mut m = MotorMap::new(c, 1);
        // Greedy prefers Forward, then TurnLeft, then TurnRight, then Backward.
        *m.row_mut(0) = [0.5, 0.4, 0.9, -1.0];
        assert_eq!(
            m.process(0, &[(0, 1.0)], false, false).action,
            Action::Forward
        );
        // Forward collided: masked, so the next best, TurnLeft.
        assert_eq!(
            m.process(0, &[(0, 1.0)], true, false).action,
            Action::TurnLeft
        );
        // After the turn Forward is tried again.
        assert_eq!(
            m.process(0, &[(0, 1.0)], false, false).action,
            Action::Forward
        );
        // It collides again: Forward masked and TurnRight (the reverse turn) too.
        *m.row_mut(0) = [0.4, 0.5, 0.9, -1.0];
        assert_eq!(
            m.process(0, &[(0, 1.0)], true, false).action,
            Action::TurnLeft
        );
        // A successful forward move ends the escape: plain greedy again.
        m.process(0, &[(0, 1.0)], false, false);
        assert_eq!(
            m.process(0, &[(0, 1.0)], false, false).action,
            Action::Forward
        );
        assert_eq!(
            m.process(0, &[(0, 1.0)], false, false).action,
            Action::Forward
        );
    }

    #[test]
    fn escape_rule_never_undoes_the_previous_turn() {
        let c = QLearnerSpec {
            escape: true,
            ..cfg()
        };
        let mut m = MotorMap::new(c, 1);
        // Neuron 0 prefers TurnLeft, neuron 1 TurnRight: plain greedy would swing L, R, L, R.
        *m.row_mut(0) = [0.5, 0.1, 0.2, -1.0];
        *m.row_mut(1) = [0.1, 0.5, 0.3, -1.0];
        assert_eq!(
            m.process(0, &[(0, 1.0)], false, false).action,
            Action::TurnLeft
        );
        // TurnRight would undo it: the next best in neuron 1 is Forward.
        assert_eq!(
            m.process(1, &[(1, 1.0)], false, false).action,
            Action::Forward
        );
        // After a forward move nothing is masked.
        assert_eq!(
            m.process(1, &[(1, 1.0)], false, false).action,
            Action::TurnRight
        );
    }

    #[test]
    fn without_the_escape_rule_a_frozen_greedy_map_repeats_its_collision() {
        let mut m = MotorMap::new(cfg(), 1);
        *m.row_mut(0) = [0.5, 0.4, 0.9, -1.0];
        m.process(0, &[(0, 1.0)], false, false);
        for _ in 0..10 {
            assert_eq!(
                m.process(0, &[(0, 1.0)], true, false).action,
                Action::Forward
            );
        }
    }
}
