//! In-process learning speed: body + sensory map + motor map, one thread.

use anyhow::Context;
use serde::Deserialize;
use somnav_experiments::{Agent, RunConfig};
use somnav_interfaces::{Input, SENSOR_COUNTS};
use somnav_sensory_map::{MapKind, Presentation, SensoryMapSpec};
use somnav_sim::World;
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;

/// A map kind by its config name (`neural_gas`, `kohonen`, `gng`).
pub fn parse_kind(s: &str) -> Result<MapKind, String> {
    MapKind::deserialize(toml::Value::String(s.into()))
        .map_err(|_| format!("unknown map '{s}': neural_gas, kohonen or gng"))
}

/// Prints the figures for each map of `kinds` learning in `world`: a Neural Gas of `neurons`,
/// a Kohonen map of 10 × 10, a Growing Neural Gas of at most `neurons`; each with the paper's
/// three sensors and the Khepera's eight, one beside the other.
pub fn run(world: &Path, kinds: &[MapKind], neurons: usize, runs: u64) -> anyhow::Result<()> {
    let world = World::load(world)?;
    for &kind in kinds {
        for sensors in SENSOR_COUNTS {
            run_one(&world, kind, neurons, runs, sensors)?;
        }
    }
    if let Some(kb) = peak_rss_kib() {
        println!("peak resident memory: {:.1} MiB", kb as f64 / 1024.0);
    }
    Ok(())
}

fn run_one(
    world: &World,
    kind: MapKind,
    neurons: usize,
    runs: u64,
    sensors: usize,
) -> anyhow::Result<()> {
    let mut cfg: RunConfig = toml::from_str(&format!(
        "world = {:?}\n[robot]\nsensors = {sensors}",
        world.source.display().to_string()
    ))
    .context("bench config")?;
    cfg.sensory_map = SensoryMapSpec {
        kind,
        ..SensoryMapSpec::default()
    };
    cfg.sensory_map.neural_gas.neurons = neurons;
    cfg.sensory_map.gng.max_units = neurons;
    let map = match kind {
        MapKind::NeuralGas => format!("Neural Gas with {neurons} neurons"),
        MapKind::Kohonen => "Kohonen map 10 x 10".to_string(),
        MapKind::Gng => format!("Growing Neural Gas of at most {neurons} units"),
    };
    println!(
        "in-process learning, {map}, {sensors} sensors, simultaneous, Boltzmann T0 = {}, world {:?}",
        cfg.q_learner.temperature.initial, world.name
    );

    // The whole loop over full 5000-step runs (the learning horizon: a Neural Gas's b(t)
    // shrinks from 10 to 0.5 ranks, so early steps touch ~70 neurons, late ones ~4; a Growing
    // Neural Gas grows from 2 units to its bound).
    let steps = 5000u64;
    let start = Instant::now();
    let mut collisions = 0u64;
    for seed in 1..=runs {
        let mut agent = Agent::new(&cfg, world.clone(), seed)?;
        agent.run_scheme(&cfg, steps, |_, r, _| collisions += r.collided as u64);
    }
    let secs = start.elapsed().as_secs_f64();
    let total = steps * runs;
    println!(
        "  full loop (body + map + Q), {runs} runs x {steps} steps: {:.0} steps/s ({:.2} µs/step; {} collisions)",
        total as f64 / secs,
        1e6 * secs / total as f64,
        collisions
    );

    // Past the horizon: the steady state of a long deployment that goes on learning.
    let mut agent = Agent::new(&cfg, world.clone(), 99)?;
    agent.run_scheme(&cfg, steps, |_, _, _| {});
    let long = 200_000u64;
    let start = Instant::now();
    for _ in 0..long {
        black_box(agent.step(true, true));
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "  full loop past the horizon (b = final), {long} steps: {:.0} steps/s ({:.2} µs/step)",
        long as f64 / secs,
        1e6 * secs / long as f64
    );

    // The sensory map alone: eq. 1, 2 and 6 on random inputs, fresh map (largest b).
    let mut map = cfg.sensory_map.build(7, sensors);
    let inputs: Vec<Input> = (0..4096)
        .map(|i| {
            let f = |k: u32| ((i * 2654435761u32.wrapping_add(k)) % 1000) as f32 / 1000.0;
            Input::from_fn(sensors, |k| f(k as u32 + 1))
        })
        .collect();
    let mut p = Presentation::default();
    let n = 200_000usize;
    let start = Instant::now();
    for i in 0..n {
        map.present(&inputs[i % inputs.len()], true, &mut p);
        black_box(&p);
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "  sensory map alone (present + learn, schedules running): {:.0} steps/s ({:.0} ns/step)",
        n as f64 / secs,
        1e9 * secs / n as f64
    );
    Ok(())
}

/// Peak resident set size of this process, from /proc (Linux).
pub fn peak_rss_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}
