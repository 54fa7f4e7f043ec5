//! The `sensory-map` process's task: SensorFrame in, Percept out. It presents each frame to
//! the map (eq. 1, 2, and eq. 6 when learning), publishes a snapshot of the map now and then
//! for the logger, and passes a growing map's insertions and removals on in order, as many as
//! a percept holds, the rest in the next ones.

use crate::{LIVE, MapKind, MapState, SensoryMap, SensoryMapSpec, apply};
use serde::Deserialize;
use somnav_interfaces::config::{Learning, Sensing, default_seed};
use somnav_interfaces::{MAX_SENSORS, MapChange, Stream};
use somnav_node::config::{Mode, SnapshotSpec};
use somnav_node::declare::{Declaration, Place};
use somnav_node::fleet::{FleetRobot, InOrder};
use somnav_node::live::{ChangeSpec, Live, flatten};
use somnav_node::payload::{
    BodyKind, LiveChange, MAX_CHANGES, MAX_EDGES, MAX_NEURONS, MapKindTag, MapSnapshot, Payload,
    Percept, SensorFrame,
};
use somnav_node::{Context, Outbox, ProcessError, Role, Task};
use std::collections::VecDeque;
use std::time::Instant;

/// What the sensory map is to the launcher: its role, the config's tables it reads (its [`Keys`]),
/// the live tables it owns.
pub const DECLARATION: Declaration = Declaration {
    role: Role::SENSORY_MAP,
    body: None,
    keys: somnav_node::declare::fields::<Keys>,
    live: LIVE,
    reads: || vec![SensorFrame::TOPIC, LiveChange::TOPIC],
    writes: || vec![Percept::TOPIC, MapSnapshot::TOPIC, LiveChange::TOPIC],
    place: Place::Loop,
};

/// The keys of the graph config the sensory map reads.
#[derive(Deserialize)]
pub struct Keys {
    #[serde(default)]
    sensory_map: SensoryMapSpec,
    #[serde(default)]
    learning: Learning,
    /// n, the input space's dimension: `[robot] sensors`.
    #[serde(default)]
    robot: Sensing,
    #[serde(default = "default_seed")]
    seed: u64,
    #[serde(default)]
    snapshots: SnapshotSpec,
    /// The changes the config schedules (`[[change]]`); the map's own are applied.
    #[serde(default)]
    change: Vec<ChangeSpec>,
    /// The fleet's robots (`[[fleet]]`), whose frames it takes in the fleet's order.
    #[serde(default)]
    fleet: Vec<FleetRobot>,
    /// How the bodies pace the graph: in lockstep a fleet's frames are taken in order.
    #[serde(default)]
    mode: Mode,
}

/// The map in the graph.
pub struct MapTask {
    map: Box<dyn SensoryMap>,
    /// Where the periodic map snapshots go (for the logger; none in a unit test).
    snapshots: Option<Outbox<MapSnapshot>>,
    snapshot_every: u64,
    /// The config the map runs by, as changed live.
    cfg: SensoryMapSpec,
    learning: Learning,
    /// Its live changes: those to come and those applied.
    live: Live,
    percept: crate::Presentation,
    /// Each robot's (step, body) of its last frame: a frame sent again (after a peer
    /// restarted) is presented but not learnt twice. One robot unless a fleet.
    last: Vec<Option<(u64, BodyKind)>>,
    /// The step of the last frame presented, of any robot.
    step: Option<u64>,
    /// A lockstep fleet's frames, held until those before them in the fleet's order came.
    order: Option<InOrder<SensorFrame>>,
    /// Whether the last frame was learnt.
    learnt: bool,
    /// Whether a live change was applied at the last frame (state to checkpoint).
    retuned: bool,
    /// Structural changes not yet sent (more than one percept holds), oldest first.
    changes: VecDeque<MapChange>,
}

impl MapTask {
    /// The task around `map` (built from `cfg`), learning as `learning` says, that resumes
    /// after step `last` and applies its changes of `live` as they come due.
    pub fn with(
        map: Box<dyn SensoryMap>,
        cfg: SensoryMapSpec,
        learning: Learning,
        last: Option<u64>,
        live: Live,
    ) -> MapTask {
        MapTask {
            map,
            snapshots: None,
            snapshot_every: 0,
            cfg,
            learning,
            live,
            percept: Default::default(),
            last: vec![last.map(|s| (s, BodyKind(0)))],
            step: last,
            order: None,
            learnt: false,
            retuned: false,
            changes: VecDeque::new(),
        }
    }
}

impl Task for MapTask {
    type In = SensorFrame;
    type Out = Percept;
    type Keys = Keys;
    type State = MapState;
    const DECLARATION: &'static Declaration = &DECLARATION;
    const NAME: &'static str = "sensory-map";
    const CHECKPOINT: Option<&'static str> = Some("sensory_map");

    fn new(
        keys: Keys,
        ctx: &Context,
        resumed: Option<(u64, MapState)>,
    ) -> Result<MapTask, ProcessError> {
        keys.sensory_map.validate().map_err(|m| ctx.invalid(m))?;
        let dim = keys.robot.validate().map_err(|m| ctx.invalid(m))?;
        let mut map = keys
            .sensory_map
            .build(Stream::MapInit.seed(ctx.seed(keys.seed)), dim);
        let mut last = None;
        let (mut cfg, mut learning) = (keys.sensory_map, keys.learning);
        let mut live = Live::new(&flatten(&keys.change), LIVE, Some(ctx.events()?)).asked_on(
            ctx.node,
            LIVE,
            Self::NAME,
        )?;
        if let Some((step, state)) = resumed {
            map.restore(&state).map_err(|m| ctx.bad_checkpoint(m))?;
            live.resume(step, &state.live, |c, _| {
                apply(c, map.as_mut(), &mut cfg, &mut learning)
            })
            .map_err(|m| ctx.bad_checkpoint(m))?;
            last = Some(step);
        }
        let mut task =
            MapTask::with(map, cfg, learning, last, live).fleet(keys.fleet.len(), keys.mode, last);
        task.snapshots = Some(ctx.publisher::<MapSnapshot>()?);
        task.snapshot_every = keys.snapshots.every;
        Ok(task)
    }

    fn idle(&mut self, _now: Instant) -> Option<Percept> {
        // A change asked of a held graph is answered while it waits.
        self.live.take_orders(self.step.map_or(1, |s| s + 1));
        None
    }

    fn process(&mut self, frame: &SensorFrame, now: Instant) -> Option<Percept> {
        match &mut self.order {
            None => self.present(frame),
            // Robot k's frame of step t waits for those before it in the fleet's order.
            Some(o) => {
                o.push(frame.robot as usize, frame.step, *frame);
                self.more(now)
            }
        }
    }

    fn more(&mut self, _now: Instant) -> Option<Percept> {
        let (_, frame) = self.order.as_mut()?.pop()?;
        self.present(&frame)
    }

    fn progress(&self) -> Option<(u64, bool)> {
        self.step.map(|step| (step, self.learnt || self.retuned))
    }

    fn state(&self) -> Option<MapState> {
        Some(MapState {
            live: self.live.applied(),
            ..self.map.state()
        })
    }
}

impl MapTask {
    /// The same task serving a fleet of `robots` (0 or 1: a lone robot), which in lockstep
    /// takes their frames in the fleet's order from the step after `last`.
    pub fn fleet(mut self, robots: usize, mode: Mode, last: Option<u64>) -> MapTask {
        let robots = robots.max(1);
        self.last.resize(robots, self.last[0]);
        if robots > 1 && mode == Mode::Lockstep {
            self.order = Some(InOrder::new(robots, last.map_or(1, |s| s + 1)));
        }
        self
    }

    /// Presents a frame (eq. 1, 2, and eq. 6 when learning): its percept. A frame of no robot
    /// of the fleet is dropped.
    fn present(&mut self, frame: &SensorFrame) -> Option<Percept> {
        let last = self.last.get_mut(frame.robot as usize)?;
        let fresh = *last != Some((frame.step, frame.body));
        *last = Some((frame.step, frame.body));
        self.step = Some(frame.step);
        self.retuned = fresh && {
            self.live.take_orders(frame.step);
            let (map, cfg, learning) = (self.map.as_mut(), &mut self.cfg, &mut self.learning);
            self.live
                .apply_due(frame.step, map.learning_steps(), |c, _| {
                    apply(c, map, cfg, learning)
                })
        };
        self.learnt = fresh && self.learning.phase(frame.step).sensory;
        self.map
            .present(&frame.input(), self.learnt, &mut self.percept);
        self.changes.extend(self.percept.changes.drain(..));
        let p = &self.percept;
        let mut out = Percept::new(frame, p.winner, p.quantization_error, self.map.len() as u32);
        for &(neuron, y) in &p.activations {
            out.push_activation(neuron, y);
        }
        send_changes(&mut self.changes, &mut out);
        if let Some(s) = &self.snapshots
            && self.snapshot_every > 0
            && frame.step.is_multiple_of(self.snapshot_every)
            && s.subscribers() > 0
        {
            // A lost snapshot costs the logger one picture, never the control loop a step.
            let _ = s.send(snapshot(self.map.as_ref(), frame.step));
        }
        Some(out)
    }
}

/// Moves the oldest waiting changes into the percept, as many as it holds; the rest wait for
/// the next percept, so the q-learner sees every change, in order.
fn send_changes(waiting: &mut VecDeque<MapChange>, out: &mut Percept) {
    out.n_changes = 0;
    while (out.n_changes as usize) < MAX_CHANGES
        && let Some(c) = waiting.pop_front()
    {
        out.changes[out.n_changes as usize] = c.into();
        out.n_changes += 1;
    }
}

/// The map as a snapshot message.
pub fn snapshot(map: &dyn SensoryMap, step: u64) -> MapSnapshot {
    let mut s = MapSnapshot {
        step,
        learning_steps: map.learning_steps(),
        kind: match map.kind() {
            MapKind::Kohonen => MapKindTag::KOHONEN,
            MapKind::NeuralGas => MapKindTag::NEURAL_GAS,
            MapKind::Gng => MapKindTag::GNG,
        },
        n_neurons: map.len().min(MAX_NEURONS) as u32,
        n_edges: 0,
        dim: map.dim() as u32,
        refs: [[0.0; MAX_SENSORS]; MAX_NEURONS],
        edges: [[0; 2]; MAX_EDGES],
    };
    for (slot, w) in s.refs.iter_mut().zip(map.reference_vectors()) {
        slot[..w.dim()].copy_from_slice(w.as_slice());
    }
    let edges = map.edges();
    s.n_edges = edges.len().min(MAX_EDGES) as u32;
    for (slot, &(a, b)) in s.edges.iter_mut().zip(&edges) {
        *slot = [a, b];
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use somnav_node::live::{Applied, Change};
    use somnav_node::payload::Flag;
    use somnav_node::payload::padded;

    fn frame(step: u64) -> SensorFrame {
        SensorFrame {
            step,
            stamp_ns: step * 1_000_000,
            body: BodyKind::SIM,
            robot: 0,
            collided: Flag::NO,
            sensors: 3,
            ranges: padded([0.2, 0.9, 0.5]),
            raw: [0; 8],
            pose: [0.0; 3],
        }
    }

    #[test]
    fn changes_beyond_one_percept_wait_for_the_next_in_order() {
        let mut waiting: VecDeque<MapChange> =
            (0..11).map(|id| MapChange::Removed { id }).collect();
        let mut p = Percept::new(&frame(1), 0, 0.0, 2);
        let mut seen = Vec::new();
        for _ in 0..3 {
            send_changes(&mut waiting, &mut p);
            seen.push(p.n_changes);
            seen.extend(p.changes().map(|c| match c {
                MapChange::Removed { id } => id,
                MapChange::Inserted { id, .. } => 1000 + id,
            }));
        }
        // 8 in the first percept, the other 3 in the second, none in the third.
        let mut want = vec![8];
        want.extend(0..8);
        want.push(3);
        want.extend(8..11);
        want.push(0);
        assert_eq!(seen, want);
    }

    /// A task around the default map, with the changes `all`, resuming after `last`.
    fn task(all: &[Change], last: Option<u64>) -> MapTask {
        let cfg = SensoryMapSpec::default();
        let live = Live::new(all, LIVE, None);
        MapTask::with(cfg.build(1, 3), cfg, Learning::default(), last, live)
    }

    #[test]
    fn a_lockstep_fleets_frames_are_learnt_in_the_fleets_order_whatever_their_arrival() {
        let t0 = Instant::now();
        let of = |robot: u32, step: u64, x: [f32; 3]| SensorFrame {
            robot,
            ranges: padded(x),
            ..frame(step)
        };
        let (a1, b1, a2, b2) = (
            of(0, 1, [0.1, 0.2, 0.3]),
            of(1, 1, [0.9, 0.8, 0.7]),
            of(0, 2, [0.4, 0.4, 0.4]),
            of(1, 2, [0.6, 0.1, 0.6]),
        );
        // In order, as one process steps two robots.
        let mut ordered = task(&[], None).fleet(2, Mode::Lockstep, None);
        let mut want = Vec::new();
        for f in [a1, b1, a2, b2] {
            want.push(ordered.process(&f, t0).unwrap());
        }
        // Robot 1 first at each step: held until robot 0's frame came, then both in order.
        let mut t = task(&[], None).fleet(2, Mode::Lockstep, None);
        let mut got = Vec::new();
        assert_eq!(t.process(&b1, t0), None);
        got.extend(t.process(&a1, t0));
        got.extend(t.more(t0));
        assert_eq!(t.more(t0), None);
        got.extend(t.process(&a2, t0));
        got.extend(t.process(&b2, t0));
        let unstamped = |p: &Percept| Percept { stamp_ns: 0, ..*p };
        assert_eq!(
            got.iter().map(unstamped).collect::<Vec<_>>(),
            want.iter().map(unstamped).collect::<Vec<_>>()
        );
        assert_eq!(
            got.iter().map(|p| p.robot).collect::<Vec<_>>(),
            [0, 1, 0, 1]
        );
        // A frame of a robot past the fleet is nobody's: dropped.
        assert_eq!(t.process(&of(2, 3, [0.5; 3]), t0), None);
        assert_eq!(t.progress().map(|p| p.0), Some(2));
    }

    #[test]
    fn a_change_is_applied_at_its_step_and_kept_in_the_checkpoint() {
        let frozen = Change {
            at: 3,
            key: "learning.frozen".into(),
            value: serde_json::json!(true),
            id: None,
        };
        let theirs = Change {
            at: 2,
            key: "q_learner.alpha".into(),
            value: serde_json::json!(0.1),
            id: None,
        };
        let mut t = task(&[frozen.clone(), theirs], None);
        let now = Instant::now();
        t.process(&frame(1), now);
        t.process(&frame(2), now);
        assert_eq!(t.map.learning_steps(), 2);
        assert!(
            t.state().unwrap().live.is_empty(),
            "the q-learner's key is not the map's"
        );
        t.process(&frame(3), now);
        t.process(&frame(4), now);
        assert_eq!(t.map.learning_steps(), 2, "frozen from step 3");
        assert_eq!(t.progress(), Some((4, false)));
        let state = t.state().unwrap();
        assert_eq!(
            state.live,
            vec![Applied {
                change: frozen.clone(),
                from: 2,
                step: None,
            }]
        );
        // Resumed from that checkpoint: still frozen, and the change is not applied twice.
        let mut r = task(&[frozen], Some(4));
        r.map.restore(&state).unwrap();
        r.live
            .resume(4, &state.live, |c, _| {
                apply(c, r.map.as_mut(), &mut r.cfg, &mut r.learning)
            })
            .unwrap();
        r.process(&frame(5), now);
        assert_eq!(r.map.learning_steps(), 2);
        assert_eq!(r.state().unwrap().live.len(), 1);
    }

    #[test]
    fn a_frame_sent_again_is_presented_but_not_learnt_twice() {
        let mut t = task(&[], None);
        assert_eq!(t.progress(), None);
        let now = Instant::now();
        let p1 = t.process(&frame(1), now).unwrap();
        assert_eq!(
            (p1.step, p1.body, p1.collided),
            (1, BodyKind::SIM, Flag::NO)
        );
        assert_eq!(p1.activations()[0].neuron, p1.winner, "the winner first");
        assert_eq!(t.progress(), Some((1, true)));
        let steps = t.map.learning_steps();
        let again = t.process(&frame(1), now).unwrap();
        assert_eq!(again.winner, p1.winner);
        assert_eq!(t.progress(), Some((1, false)), "presented, not learnt");
        assert_eq!(t.map.learning_steps(), steps);
        // A map resumed after step 1 does not learn step 1 again either.
        let mut resumed = task(&[], Some(1));
        resumed.process(&frame(1), now);
        assert_eq!(
            resumed.progress(),
            Some((1, true)),
            "another body: a new frame"
        );
    }
}
