//! Learning again from a log (`[replay] follow = "log"`), end to end with the real graph: a
//! 5000-step raw recording of a random-policy simulator run in world 1 trains each kind of
//! sensory map and its Motor Map off-policy, without the robot (`somnav replay --follow log
//! --learners`); deployed frozen (greedy, escape rule on) in worlds 1-4 the maps collide far
//! less than the random policy. The same maps trained online in world 1 are deployed the same
//! way for comparison. The test prints the README's table:
//!
//! `cargo test -p somnav-tests --test offline -- --nocapture` (~25 s)

use somnav_tests::{collisions_per_100, config_text, graph_name, scratch, somnav};

/// What a deployment did: collisions per 100 steps, and the share of forward moves (a policy
/// that only turned would never collide: it must also drive).
#[derive(Clone, Copy)]
struct Did {
    collisions: f64,
    forward: f64,
}

/// The mean of column `col` of a metrics CSV over the 100-step windows that tile 1..=`to`.
fn window_mean(csv: &str, col: usize, to: u64) -> f64 {
    let w: Vec<f64> = csv
        .lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let step: u64 = f.first()?.parse().ok()?;
            (step <= to && step.is_multiple_of(100)).then(|| f.get(col)?.parse().ok())?
        })
        .collect();
    assert_eq!(w.len() as u64, to / 100, "{csv}");
    w.iter().sum::<f64>() / w.len() as f64
}
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Steps of the random-policy recording, and of the online training.
const TRAIN: u64 = 5000;
/// Steps of each frozen deployment.
const DEPLOY: u64 = 1000;
const KINDS: [&str; 3] = ["kohonen", "neural_gas", "gng"];
const WORLDS: [u32; 4] = [1, 2, 3, 4];

/// `config/sim.toml` (absolute world 1) with the map `kind`, in world `w`.
fn config(kind: &str, w: u32) -> String {
    config_text("sim.toml")
        .replace("kind = \"neural_gas\"", &format!("kind = \"{kind}\""))
        .replace("world1.toml", &format!("world{w}.toml"))
}

/// The random policy: no learning, uniformly random moves.
fn random(c: String) -> String {
    c.replace("selector = \"boltzmann\"", "selector = \"random\"")
}

/// Deployed frozen: neither map learns; greedy choice with the deployment escape rule.
fn frozen(c: String) -> String {
    c.replace(
        "scheme = \"simultaneous\"",
        "scheme = \"simultaneous\"\nsensory = false\nmotor = false",
    )
    .replace("selector = \"boltzmann\"", "selector = \"max\"")
    .replace(
        "evaluation = \"max\"",
        "evaluation = \"max\"\nescape = true",
    )
}

/// Runs `somnav` with `args` (lockstep, no Rerun recording); its stderr, after checking it
/// succeeded.
fn run(args: &[&std::ffi::OsStr]) -> String {
    let out = somnav().args(args).arg("--no-record").output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "somnav {args:?}:\n{err}");
    err
}

/// Writes `text` as `dir/name` and returns its path.
fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// `somnav run` of `cfg` for `steps` into `dir` (state in `dir/state`, metrics in `dir`),
/// resuming the learners from their checkpoints there if `resume`; what it did.
fn run_for(cfg: &Path, dir: &Path, steps: u64, resume: bool) -> Did {
    let state = dir.join("state");
    let graph = graph_name(&dir.file_name().unwrap().to_string_lossy());
    let steps_s = steps.to_string();
    let mut args: Vec<&std::ffi::OsStr> = vec![
        "run".as_ref(),
        cfg.as_os_str(),
        "--steps".as_ref(),
        steps_s.as_ref(),
        "--graph".as_ref(),
        graph.as_ref(),
        "--state-dir".as_ref(),
        state.as_os_str(),
        "--out".as_ref(),
        dir.as_os_str(),
    ];
    if resume {
        args.push("--resume".as_ref());
    }
    run(&args);
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert!(
        csv.starts_with(
            "step,collisions_100,reward_mean_100,clustering_error_100,forward_frac_100,"
        )
    );
    Did {
        collisions: collisions_per_100(&csv, 1, steps),
        forward: window_mean(&csv, 4, steps),
    }
}

/// A fresh state folder `dir/state` holding the two learners' checkpoints of `from`.
fn deploy_state(from: &Path, dir: &Path) {
    let to = dir.join("state");
    std::fs::create_dir_all(&to).unwrap();
    for f in ["sensory_map.json", "q_learner.json"] {
        std::fs::copy(from.join(f), to.join(f))
            .unwrap_or_else(|e| panic!("{}: {e}", from.join(f).display()));
    }
}

/// Runs `jobs` two at a time (the machine's two cores; each graph is deterministic alone).
fn two_at_a_time<T: Send>(jobs: Vec<Box<dyn FnOnce() -> T + Send + '_>>) -> Vec<T> {
    let n = jobs.len();
    let queue = Mutex::new(jobs.into_iter().enumerate().collect::<Vec<_>>());
    let out = Mutex::new(Vec::with_capacity(n));
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                loop {
                    let Some((i, job)) = queue.lock().unwrap().pop() else {
                        break;
                    };
                    let r = job();
                    out.lock().unwrap().push((i, r));
                }
            });
        }
    });
    let mut out = out.into_inner().unwrap();
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}

#[test]
fn maps_trained_offline_from_a_random_policy_log_collide_far_less_than_it_deployed_frozen() {
    let dir = scratch("offline");
    // 1. The robot's log: a random-policy run in world 1, recorded raw.
    let rec = dir.join("random-run");
    let cfg = write(&rec, "random.toml", &random(config("neural_gas", 1)));
    let raw = rec.join("raw");
    let steps = TRAIN.to_string();
    let g = graph_name("offline-rec");
    run(&[
        "run".as_ref(),
        cfg.as_os_str(),
        "--steps".as_ref(),
        steps.as_ref(),
        "--graph".as_ref(),
        g.as_ref(),
        "--raw".as_ref(),
        raw.as_os_str(),
        "--state-dir".as_ref(),
        rec.join("state").as_os_str(),
    ]);

    // 2. Each map trained from the log, and online in world 1 for comparison.
    let mut jobs: Vec<Box<dyn FnOnce() -> String + Send + '_>> = Vec::new();
    for kind in KINDS {
        let (dir, raw) = (&dir, &raw);
        jobs.push(Box::new(move || {
            let out = dir.join(format!("offline-{kind}"));
            let learners = write(&out, "learners.toml", &config(kind, 1));
            let g = graph_name(&format!("off-{kind}"));
            let runs = out.join("runs");
            run(&[
                "replay".as_ref(),
                raw.as_os_str(),
                "--follow".as_ref(),
                "log".as_ref(),
                "--learners".as_ref(),
                learners.as_os_str(),
                "--graph".as_ref(),
                g.as_ref(),
                "--runs-dir".as_ref(),
                runs.as_os_str(),
                "--state-dir".as_ref(),
                out.join("state").as_os_str(),
            ])
        }));
        jobs.push(Box::new(move || {
            let out = dir.join(format!("online-{kind}"));
            let cfg = write(&out, "online.toml", &config(kind, 1));
            let d = run_for(&cfg, &out, TRAIN, false);
            format!(
                "online {kind}: {:.2} collisions/100 while learning, {:.0} % forward",
                d.collisions,
                100.0 * d.forward
            )
        }));
    }
    let said = two_at_a_time(jobs);
    for (kind, err) in KINDS.iter().zip(said.iter().step_by(2)) {
        // Every logged action was executed, and the learners learnt from the log.
        assert!(
            err.contains(&format!(
                "following the log, the learners learnt from its transitions: the graph's \
                 action equals the recorded one at all {} decisions checked",
                TRAIN + 1
            )),
            "{kind}: {err}"
        );
        assert!(
            err.contains(&format!("followed the log at {} steps; 0 had", TRAIN + 1)),
            "{kind}: {err}"
        );
        assert!(
            err.contains("the learners trained from the log"),
            "{kind}: {err}"
        );
        assert!(!err.contains("diverges"), "{kind}: {err}");
        // The replay config names the map it trained.
        let written = std::fs::read_dir(dir.join(format!("offline-{kind}/runs")))
            .unwrap()
            .flatten()
            .map(|e| e.path().join("replay.toml"))
            .find(|p| p.exists())
            .unwrap();
        let t: toml::Table = std::fs::read_to_string(&written).unwrap().parse().unwrap();
        assert_eq!(t["sensory_map"]["kind"].as_str(), Some(*kind));
        assert_eq!(t["replay"]["follow"].as_str(), Some("log"));
    }

    // 3. Deployed frozen in worlds 1-4, beside the random policy there.
    let mut jobs: Vec<Box<dyn FnOnce() -> Did + Send + '_>> = Vec::new();
    for w in WORLDS {
        let dir = &dir;
        jobs.push(Box::new(move || {
            let out = dir.join(format!("random-w{w}"));
            let cfg = write(&out, "random.toml", &random(config("neural_gas", w)));
            run_for(&cfg, &out, DEPLOY, false)
        }));
        for kind in KINDS {
            for how in ["offline", "online"] {
                jobs.push(Box::new(move || {
                    let out = dir.join(format!("deploy-{how}-{kind}-w{w}"));
                    deploy_state(&dir.join(format!("{how}-{kind}/state")), &out);
                    let cfg = write(&out, "frozen.toml", &frozen(config(kind, w)));
                    run_for(&cfg, &out, DEPLOY, true)
                }));
            }
        }
    }
    let c = two_at_a_time(jobs);
    // In job order: per world, the random policy, then (kind, offline / online).
    let per_world = 1 + 2 * KINDS.len();
    let at = |w: usize, k: usize, online: bool| c[w * per_world + 1 + 2 * k + online as usize];
    let cell = |d: Did| format!(" {:.2} ({:.0} %) |", d.collisions, 100.0 * d.forward);
    let mut table = String::from(
        "| collisions / 100 steps (forward moves), deployed frozen | world 1 (trained in) | \
         world 2 | world 3 | world 4 |\n|---|---|---|---|---|\n",
    );
    table.push_str("| random policy |");
    for w in 0..WORLDS.len() {
        table.push_str(&cell(c[w * per_world]));
    }
    table.push('\n');
    for (k, kind) in KINDS.iter().enumerate() {
        for online in [false, true] {
            let how = if online {
                "online, 5000 steps in world 1"
            } else {
                "offline, from the 5000-step random log"
            };
            table.push_str(&format!("| {kind} {how} |"));
            for w in 0..WORLDS.len() {
                table.push_str(&cell(at(w, k, online)));
            }
            table.push('\n');
        }
    }
    eprintln!(
        "{}\n{table}",
        said[1..]
            .iter()
            .step_by(2)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n")
    );
    for (w, world) in WORLDS.iter().enumerate() {
        let r = c[w * per_world].collisions;
        for (k, kind) in KINDS.iter().enumerate() {
            let off = at(w, k, false);
            assert!(
                off.collisions < 0.5 * r && off.forward > 0.5,
                "world {world}: {kind} trained offline, deployed frozen: {:.2} collisions/100 \
                 with {:.0} % forward moves, the random policy {r:.2}\n{table}",
                off.collisions,
                100.0 * off.forward
            );
        }
    }
}
