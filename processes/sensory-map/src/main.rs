//! `somnav-sensory-map`: the Sensory Map as a process: SensorFrame in, Percept out.

use serde::Deserialize;
use somnav_interfaces::Stream;
use somnav_interfaces::checkpoint::Checkpointer;
use somnav_interfaces::config::{CheckpointSpec, Learning, load};
use somnav_interfaces::ipc::{Task, serve};
use somnav_interfaces::payload::{Activation, MAX_ACTIVE, Percept, SensorFrame};
use somnav_interfaces::process::{self, ProcessError};
use somnav_sensory_map::{MapConfig, SensoryMap};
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
}

/// Checkpoint name of this component's state.
const KIND: &str = "sensory_map";

struct MapTask {
    map: Box<dyn SensoryMap>,
    learning: Learning,
    percept: somnav_sensory_map::Percept,
    checkpoints: Checkpointer,
    /// (seq, source) of the last frame: a frame sent again (after a peer restarted) is
    /// presented but not learnt twice.
    last: Option<(u64, u32)>,
}

impl Task for MapTask {
    type In = SensorFrame;
    type Out = Percept;

    fn process(&mut self, frame: &SensorFrame) -> Option<Percept> {
        let fresh = self.last != Some((frame.seq, frame.source));
        self.last = Some((frame.seq, frame.source));
        let learn = fresh && self.learning.phase(frame.seq).sensory;
        self.map.present(&frame.input(), learn, &mut self.percept);
        let p = &self.percept;
        let mut out = Percept {
            seq: frame.seq,
            source: frame.source,
            collided: frame.collided,
            winner: p.winner,
            quantization_error: p.quantization_error,
            map_len: self.map.len() as u32,
            n_active: p.activations.len().min(MAX_ACTIVE) as u32,
            active: [Activation::default(); MAX_ACTIVE],
        };
        for (slot, &(neuron, y)) in out.active.iter_mut().zip(&p.activations) {
            *slot = Activation { neuron, y };
        }
        if learn {
            let map = &self.map;
            self.checkpoints.save_due(frame.seq, || map.state());
        }
        Some(out)
    }

    fn finish(&mut self) -> Option<Percept> {
        if let Some((seq, _)) = self.last {
            self.checkpoints.save(seq, &self.map.state());
        }
        None
    }
}

fn main() -> ExitCode {
    process::run("sensory-map", |args, node| {
        let keys: Keys = load(&args.config)?;
        keys.sensory_map
            .validate()
            .map_err(|m| ProcessError::invalid(&args.config, m))?;
        let seed = args.seed.unwrap_or(keys.seed);
        let mut map = keys.sensory_map.build(Stream::MapInit.seed(seed));
        let checkpoints = Checkpointer::new(args.state_dir.clone(), KIND, keys.checkpoint.every);
        let mut last = None;
        if let Some((step, state)) = checkpoints.resume(args.resume)? {
            map.restore(&state)
                .map_err(|m| ProcessError::invalid(&checkpoints.file(), m))?;
            eprintln!("somnav-sensory-map: resumed from step {step}");
            last = Some((step, 0));
        }
        let mut task = MapTask {
            map,
            learning: keys.learning,
            percept: Default::default(),
            checkpoints,
            last,
        };
        serve(node, &mut task, Duration::from_millis(50)).map_err(ProcessError::from)
    })
}
