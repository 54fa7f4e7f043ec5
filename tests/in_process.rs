//! The in-process runs a graph's test compares with: the experiment runner's agent on a graph
//! config's learning set-up, its `metrics.csv` as the launcher writes it, the random policy's
//! collision rate.

use crate::root;
use somnav::GraphConfig;
use somnav_experiments::Agent;
use somnav_metrics::{Curves, MetricsCsv};
use somnav_sim::World;
use std::path::Path;

/// The in-process runner's CSV for the graph config `config` with `seed` (a fleet's: each
/// robot's rows step by step, then the pooled ones, as the launcher writes them).
pub fn in_process_csv(config: &str, seed: u64, steps: u64) -> String {
    let cfg = GraphConfig::load(&root().join(config))
        .unwrap()
        .run_config();
    let world = World::load(&cfg.world).unwrap();
    // The launcher labels the rows with the config's name.
    let name = Path::new(config).file_stem().unwrap().to_string_lossy();
    if !cfg.fleet.is_empty() {
        let placed: Vec<somnav_sim::fleet::Placed> = cfg
            .fleet
            .iter()
            .map(|r| somnav_sim::fleet::Placed {
                world: r
                    .world
                    .as_ref()
                    .map_or_else(|| world.clone(), |w| World::load(w).unwrap()),
                start: r.start,
                shared: r.world.is_none(),
            })
            .collect();
        let mut agent = Agent::fleet(&cfg, &placed, seed).unwrap();
        let mut records = vec![Vec::new(); cfg.fleet.len()];
        agent.run_scheme(&cfg, steps, |k, r, _| records[k].push(r));
        let curves: Vec<Curves> = records.iter().map(|r| Curves::of(r)).collect();
        let robots: Vec<(&str, &Curves)> = cfg
            .fleet
            .iter()
            .zip(&curves)
            .map(|(r, c)| (r.name.as_str(), c))
            .collect();
        let mut out = MetricsCsv::new(Vec::new(), true).unwrap();
        somnav_metrics::write_fleet_csv(&mut out, &robots, (&name, seed), "all").unwrap();
        return String::from_utf8(out.into_inner().unwrap()).unwrap();
    }
    let mut agent = Agent::new(&cfg, world, seed).unwrap();
    let mut records = Vec::new();
    agent.run_scheme(&cfg, steps, |_, r, _| records.push(r));
    let mut out = MetricsCsv::new(Vec::new(), false).unwrap();
    let label = somnav_metrics::Label {
        condition: &name,
        seed,
        robot: None,
    };
    Curves::of(&records).write_csv(&mut out, &label).unwrap();
    String::from_utf8(out.into_inner().unwrap()).unwrap()
}

/// Collisions per 100 steps of the random policy over 5000 steps with `seed`, in-process, on
/// the simulator graph's config (`config/sim.toml`).
pub fn random_policy_collisions(seed: u64) -> f64 {
    random_policy_collisions_of("config/sim.toml", seed)
}

/// Collisions per 100 steps of the random policy over 5000 steps with `seed`, in-process, on
/// the graph config `config` (its world and body).
pub fn random_policy_collisions_of(config: &str, seed: u64) -> f64 {
    let mut cfg = GraphConfig::load(&root().join(config))
        .unwrap()
        .run_config();
    cfg.q_learner.selector = somnav_q_learner::Selector::Random;
    let mut agent = Agent::new(&cfg, World::load(&cfg.world).unwrap(), seed).unwrap();
    let mut n = 0u32;
    agent.run_scheme(&cfg, 5000, |_, r, _| n += r.collided as u32);
    100.0 * n as f64 / 5000.0
}
