//! `somnav-sensory-map`: the Sensory Map as a process: SensorFrame in, Percept out.

use serde::Deserialize;
use somnav_interfaces::MapChange;
use somnav_interfaces::Stream;
use somnav_interfaces::checkpoint::Checkpointer;
use somnav_interfaces::config::{CheckpointSpec, Learning, SnapshotSpec, load};
use somnav_interfaces::ipc::{Outbox, Task, serve};
use somnav_interfaces::payload::{
    Activation, Change, MAP_GNG, MAP_KOHONEN, MAP_NEURAL_GAS, MAX_ACTIVE, MAX_CHANGES, MAX_EDGES,
    MAX_NEURONS, MapSnapshot, Percept, SensorFrame,
};
use somnav_interfaces::process::{self, ProcessError};
use somnav_sensory_map::{MapConfig, MapKind, SensoryMap};
use std::collections::VecDeque;
use std::process::ExitCode;
use std::time::Duration;

/// The keys of the graph config this process reads.
#[derive(Deserialize)]
struct Keys {
    #[serde(default)]
    sensory_map: MapConfig,
    #[serde(default)]
    learning: Learning,
    #[serde(default = "somnav_interfaces::config::default_seed")]
    seed: u64,
    #[serde(default)]
    checkpoint: CheckpointSpec,
    #[serde(default)]
    snapshots: SnapshotSpec,
}

/// Checkpoint name of this component's state.
const KIND: &str = "sensory_map";

struct MapTask {
    map: Box<dyn SensoryMap>,
    /// Where the periodic map snapshots go (for the logger), and how often.
    snapshots: Outbox<MapSnapshot>,
    snapshot_every: u64,
    learning: Learning,
    percept: somnav_sensory_map::Percept,
    checkpoints: Checkpointer,
    /// (seq, source) of the last frame: a frame sent again (after a peer restarted) is
    /// presented but not learnt twice.
    last: Option<(u64, u32)>,
    /// Structural changes not yet sent (more than one percept holds), oldest first.
    changes: VecDeque<MapChange>,
}

impl Task for MapTask {
    type In = SensorFrame;
    type Out = Percept;

    fn process(&mut self, frame: &SensorFrame) -> Option<Percept> {
        let fresh = self.last != Some((frame.seq, frame.source));
        self.last = Some((frame.seq, frame.source));
        let learn = fresh && self.learning.phase(frame.seq).sensory;
        self.map.present(&frame.input(), learn, &mut self.percept);
        self.changes.extend(self.percept.changes.drain(..));
        let p = &self.percept;
        let mut out = Percept {
            seq: frame.seq,
            source: frame.source,
            collided: frame.collided,
            winner: p.winner,
            quantization_error: p.quantization_error,
            map_len: self.map.len() as u32,
            n_active: p.activations.len().min(MAX_ACTIVE) as u32,
            n_changes: 0,
            active: [Activation::default(); MAX_ACTIVE],
            changes: [Change::default(); MAX_CHANGES],
        };
        for (slot, &(neuron, y)) in out.active.iter_mut().zip(&p.activations) {
            *slot = Activation { neuron, y };
        }
        send_changes(&mut self.changes, &mut out);
        if learn {
            let map = &self.map;
            let _ = self.checkpoints.save_due(frame.seq, || map.state());
        }
        if self.snapshot_every > 0
            && frame.seq.is_multiple_of(self.snapshot_every)
            && self.snapshots.subscribers() > 0
        {
            // A lost snapshot costs the logger one picture, never the control loop a step.
            let _ = self.snapshots.send(snapshot(self.map.as_ref(), frame.seq));
        }
        Some(out)
    }

    fn finish(&mut self) -> Option<Percept> {
        if let Some((seq, _)) = self.last {
            let _ = self.checkpoints.save(seq, &self.map.state());
        }
        None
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
fn snapshot(map: &dyn SensoryMap, seq: u64) -> MapSnapshot {
    let mut s = MapSnapshot {
        seq,
        learning_steps: map.learning_steps(),
        kind: match map.kind() {
            MapKind::Kohonen => MAP_KOHONEN,
            MapKind::NeuralGas => MAP_NEURAL_GAS,
            MapKind::Gng => MAP_GNG,
        },
        n_neurons: map.len().min(MAX_NEURONS) as u32,
        n_edges: 0,
        refs: [[0.0; 3]; MAX_NEURONS],
        edges: [[0; 2]; MAX_EDGES],
    };
    for (slot, w) in s.refs.iter_mut().zip(map.reference_vectors()) {
        *slot = [w[0], w[1], w[2]];
    }
    let edges = map.edges();
    s.n_edges = edges.len().min(MAX_EDGES) as u32;
    for (slot, &(a, b)) in s.edges.iter_mut().zip(&edges) {
        *slot = [a, b];
    }
    s
}

fn main() -> ExitCode {
    process::run("sensory-map", |args, node| {
        let keys: Keys = load(&args.config)?;
        keys.sensory_map
            .validate()
            .map_err(|m| ProcessError::invalid(&args.config, m))?;
        let seed = args.seed.unwrap_or(keys.seed);
        let mut map = keys.sensory_map.build(Stream::MapInit.seed(seed));
        let checkpoints = Checkpointer::new(
            args.state_dir.clone(),
            KIND,
            keys.checkpoint.every,
            Some(node.events()?),
        );
        let mut last = None;
        if let Some((step, state)) = checkpoints.resume(args.resume)? {
            map.restore(&state)
                .map_err(|m| ProcessError::invalid(&checkpoints.file(), m))?;
            last = Some((step, 0));
        }
        let mut task = MapTask {
            snapshots: node.publisher::<MapSnapshot>()?,
            snapshot_every: keys.snapshots.every,
            map,
            learning: keys.learning,
            percept: Default::default(),
            checkpoints,
            last,
            changes: VecDeque::new(),
        };
        serve(node, &mut task, Duration::from_millis(50), args.readers).map_err(ProcessError::from)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn changes_beyond_one_percept_wait_for_the_next_in_order() {
        let mut waiting: VecDeque<MapChange> =
            (0..11).map(|id| MapChange::Removed { id }).collect();
        let mut p = Percept {
            seq: 1,
            source: 1,
            collided: 0,
            winner: 0,
            quantization_error: 0.0,
            map_len: 2,
            n_active: 0,
            n_changes: 0,
            active: [Activation::default(); MAX_ACTIVE],
            changes: [Change::default(); MAX_CHANGES],
        };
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
}
