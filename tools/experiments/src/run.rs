//! Running an experiment: every condition over every seed, in parallel, deterministically.

use crate::agent::Agent;
use crate::config::{Condition, Experiment};
use somnav_interfaces::Stream;
use somnav_metrics::StepRecord;
use somnav_metrics::{Curves, RunFigures};
use somnav_q_learner::Selector;
use somnav_sim::fleet::Placed;
use somnav_sim::{Body, World, WorldError};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A condition with its worlds loaded and checked, ready to run any seed.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The condition.
    pub condition: Condition,
    /// The measured run's world.
    pub world: World,
    /// The training world, if the condition pretrains.
    pub pretrain_world: Option<World>,
    /// A fleet's robots in their worlds, in the fleet's order (none: one robot in `world`).
    pub fleet: Vec<Placed>,
}

impl Prepared {
    /// Loads the condition's worlds and checks the robot fits their start poses (each of a
    /// fleet's at its own, clear of the others).
    pub fn new(condition: &Condition) -> Result<Prepared, WorldError> {
        let run = &condition.run;
        let load = |p: &std::path::Path| -> Result<World, WorldError> {
            let w = World::load(p)?;
            if run.fleet.is_empty() {
                Body::new(w.clone(), run.robot.clone(), 0)?;
            }
            Ok(w)
        };
        let world = load(&run.world)?;
        let fleet = run
            .fleet
            .iter()
            .map(|r| {
                Ok(Placed {
                    world: match &r.world {
                        Some(w) => load(w)?,
                        None => world.clone(),
                    },
                    start: r.start,
                    shared: r.world.is_none(),
                })
            })
            .collect::<Result<Vec<Placed>, WorldError>>()?;
        somnav_sim::fleet::bodies(&fleet, &run.robot, 0).map_err(|(i, message)| WorldError {
            path: fleet[i].world.source.clone(),
            line: None,
            message: format!(
                "condition '{}', [[fleet]] {} ({}): {message}",
                condition.name,
                i + 1,
                run.fleet[i].name
            ),
        })?;
        Ok(Prepared {
            world,
            pretrain_world: match &run.pretrain {
                Some(p) => Some(load(&p.world)?),
                None => None,
            },
            fleet,
            condition: condition.clone(),
        })
    }

    /// Runs this condition with `seed` for `steps` measured steps (after any pretraining),
    /// calling `tick` every 500 steps for a progress display: each robot's records, in the
    /// fleet's order (one for a lone robot).
    pub fn run(&self, seed: u64, steps: u64, tick: &dyn Fn(u64)) -> Vec<Vec<StepRecord>> {
        let cfg = &self.condition.run;
        let first_world = self.pretrain_world.as_ref().unwrap_or(&self.world);
        // The worlds were checked in `new`, so a body always fits here.
        let made = if self.fleet.is_empty() {
            Agent::new(cfg, first_world.clone(), seed).map_err(|e| e.to_string())
        } else {
            Agent::fleet(cfg, &self.fleet, seed).map_err(|(_, m)| m)
        };
        let mut agent = match made {
            Ok(a) => a,
            Err(e) => unreachable!("world checked at preparation: {e}"),
        };
        if let (Some(p), Some(_)) = (&cfg.pretrain, &self.pretrain_world) {
            agent.motor_mut().set_selector(p.selector);
            agent.motor_mut().set_escape(false);
            for t in 0..p.steps {
                agent.step(true, true);
                if t % 500 == 499 {
                    tick(500);
                }
            }
            agent.motor_mut().set_selector(cfg.q_learner.selector);
            agent.motor_mut().set_escape(cfg.q_learner.escape);
            match Body::new(
                self.world.clone(),
                cfg.robot.clone(),
                Stream::World.seed(seed),
            ) {
                Ok(b) => agent.replace_body(b),
                Err(e) => unreachable!("world checked at preparation: {e}"),
            }
        }
        let mut records = vec![Vec::with_capacity(steps as usize); cfg.robots()];
        agent.run_scheme(cfg, steps, |k, r, _| {
            records[k].push(r);
            if records[k].len() % 500 == 0 {
                tick(500);
            }
        });
        // A world change refused is part of the result: said, never silent.
        for (step, why) in agent.refused() {
            eprintln!(
                "{}, seed {seed}: the change of world at step {step} was refused: {why}",
                self.condition.name
            );
        }
        records
    }

    /// Total steps one seed of this condition runs, pretraining included: every robot's, for
    /// a fleet.
    pub fn steps_per_seed(&self, steps: u64) -> u64 {
        let run = &self.condition.run;
        (steps + run.pretrain.as_ref().map_or(0, |p| p.steps)) * run.robots() as u64
    }

    /// Whether this is a random-policy condition (a baseline).
    pub fn is_random_policy(&self) -> bool {
        self.condition.run.q_learner.selector == Selector::Random
    }
}

/// One finished run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Index of the condition in the experiment.
    pub condition: usize,
    /// The run's seed.
    pub seed: u64,
    /// The robot of a fleet (its index in the fleet); none for a lone robot.
    pub robot: Option<usize>,
    /// Every step.
    pub records: Vec<StepRecord>,
    /// Sliding means.
    pub curves: Curves,
    /// Figures for the summary.
    pub figures: RunFigures,
}

/// Runs every condition × seed on `jobs` threads: a result per robot (one per run, or each of
/// a fleet's robots). The result is ordered by condition, then seed, then robot, whatever the
/// thread timing, so the output files are the same for the same file.
pub fn run_all(
    exp: &Experiment,
    prepared: &[Prepared],
    jobs: usize,
    tick: &(dyn Fn(u64) + Sync),
) -> Vec<RunResult> {
    let work: Vec<(usize, u64)> = (0..prepared.len())
        .flat_map(|c| exp.seeds.iter().map(move |&s| (c, s)))
        .collect();
    let next = AtomicUsize::new(0);
    let done: Mutex<Vec<Option<Vec<RunResult>>>> = Mutex::new(vec![None; work.len()]);
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&(c, seed)) = work.get(i) else { break };
                    let fleet = !prepared[c].fleet.is_empty();
                    let robots = prepared[c].run(seed, exp.steps, tick);
                    let results = robots
                        .into_iter()
                        .enumerate()
                        .map(|(k, records)| {
                            let curves = Curves::of(&records);
                            let figures = RunFigures::of(&records, &curves);
                            RunResult {
                                condition: c,
                                seed,
                                robot: fleet.then_some(k),
                                records,
                                curves,
                                figures,
                            }
                        })
                        .collect();
                    let mut d = done.lock().unwrap_or_else(|p| p.into_inner());
                    d[i] = Some(results);
                }
            });
        }
    });
    done.into_inner()
        .unwrap_or_else(|p| p.into_inner())
        .into_iter()
        .flatten()
        .flatten()
        .collect()
}
