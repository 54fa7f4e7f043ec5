//! `somnav-sensory-map`: the Sensory Map as a process: SensorFrame in, Percept out.

use serde::Deserialize;
use somnav_interfaces::config::{Learning, load};
use somnav_interfaces::ipc::{Task, serve};
use somnav_interfaces::payload::{Activation, MAX_ACTIVE, Percept, SensorFrame};
use somnav_interfaces::process::{self, ProcessError};
use somnav_interfaces::{FileError, Stream};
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
    #[serde(default = "first_seed")]
    seed: u64,
}

fn first_seed() -> u64 {
    1
}

struct MapTask {
    map: Box<dyn SensoryMap>,
    learning: Learning,
    percept: somnav_sensory_map::Percept,
}

impl Task for MapTask {
    type In = SensorFrame;
    type Out = Percept;

    fn process(&mut self, frame: &SensorFrame) -> Option<Percept> {
        let learn = self.learning.phase(frame.seq).sensory;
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
        Some(out)
    }
}

fn main() -> ExitCode {
    process::run("sensory-map", |args, node| {
        let keys: Keys = load(&args.config)?;
        keys.sensory_map.validate().map_err(|message| {
            ProcessError::Config(FileError {
                path: args.config.clone(),
                line: None,
                message,
            })
        })?;
        let seed = args.seed.unwrap_or(keys.seed);
        let mut task = MapTask {
            map: keys.sensory_map.build(Stream::MapInit.seed(seed)),
            learning: keys.learning,
            percept: Default::default(),
        };
        serve(node, &mut task, Duration::from_millis(50)).map_err(ProcessError::from)
    })
}
