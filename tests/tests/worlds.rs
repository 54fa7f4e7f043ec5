//! The paper's "more complex problems" (issue 43), end to end: the Khepera's ring of eight
//! sensors, a world that moves, a world changed at a step of a lockstep graph and by `somnav
//! set world` on a running realtime one — each run as the in-process run (lockstep), learning,
//! recorded as the stock rerun-sdk reads it, its raw recording replayed exactly.

use somnav_tests::{
    Pause, RUN_LIMIT, assert_same_csv, collisions_per_100, config_with, graph_name, in_process_csv,
    launch, random_policy_collisions_of, replay_to, root, rrd_script, run_config_to, said_by,
    scratch, somnav,
};
use std::ffi::OsString;

#[test]
fn the_khepera_ring_of_eight_sensors_runs_as_in_process_learns_and_is_recorded() {
    let dir = scratch("eight");
    let graph = graph_name("eight");
    let (rrd, raw) = (dir.join("run.rrd"), dir.join("raw"));
    let record: [&std::ffi::OsStr; 4] = [
        "--record".as_ref(),
        rrd.as_os_str(),
        "--raw".as_ref(),
        raw.as_os_str(),
    ];
    run_config_to("config/sim-8.toml", &dir, &graph, 3000, 7, &record);
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_same_csv(&csv, &in_process_csv("config/sim-8.toml", 7, 3000));
    // The last 1000 steps well below the random policy's rate (with the same ring).
    let learnt = collisions_per_100(&csv, 2001, 3000);
    let random = random_policy_collisions_of("config/sim-8.toml", 7);
    assert!(learnt < random / 2.0, "{learnt} vs random {random}");
    // The stock rerun-sdk reads eight reading series, each a reading in [0, 1] per frame and
    // some of each seeing a wall, and the map's 100 reference vectors seen in R³.
    let text = rrd_script("rrd_sensors.py", &rrd);
    let series: Vec<Vec<&str>> = text
        .lines()
        .map(|l| l.split('\t').collect::<Vec<_>>())
        .filter(|f| f[0] == "series")
        .collect();
    let names: Vec<&str> = series.iter().map(|f| f[1]).collect();
    let want: Vec<String> = (0..8).map(|k| format!("/sensors/ir/{k}")).collect();
    assert_eq!(names, want, "{text}");
    for f in &series {
        let (n, lo, hi): (usize, f64, f64) = (
            f[2].parse().unwrap(),
            f[3].parse().unwrap(),
            f[4].parse().unwrap(),
        );
        assert!(n >= 3000 && (0.0..1.0).contains(&lo) && hi <= 1.0, "{text}");
    }
    let snap = text
        .lines()
        .find(|l| l.starts_with("snapshots"))
        .unwrap_or_else(|| panic!("{text}"));
    let f: Vec<&str> = snap.split('\t').collect();
    assert_eq!(f[2], "100", "{text}");
    // The raw recording of eight readings replays decision for decision, to the same maps.
    let again = dir.join("again");
    let (ok, err) = replay_to(&raw, &again, &graph_name("eightagain"), &[]);
    assert!(ok, "{err}");
    assert!(
        err.contains("the final checkpoints equal the recorded run's byte for byte"),
        "{err}"
    );
}

#[test]
fn a_world_that_moves_runs_as_in_process_learns_and_is_drawn_where_it_is() {
    let dir = scratch("moving");
    let graph = graph_name("moving");
    let rrd = dir.join("run.rrd");
    run_config_to(
        "config/sim-moving.toml",
        &dir,
        &graph,
        3000,
        3,
        &["--record".as_ref(), rrd.as_os_str()],
    );
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_same_csv(&csv, &in_process_csv("config/sim-moving.toml", 3, 3000));
    let learnt = collisions_per_100(&csv, 2001, 3000);
    let random = random_policy_collisions_of("config/sim-moving.toml", 3);
    assert!(learnt < random / 2.0, "{learnt} vs random {random}");
    // The stock rerun-sdk finds each mover, at each step, where the world file puts it then:
    // the disc every step, one box before step 2 500 and two from it.
    let world = somnav_sim::World::load(&root().join("config/worlds/world1-moving.toml")).unwrap();
    let text = rrd_script("rrd_movers.py", &rrd);
    let mut rows = std::collections::BTreeMap::new();
    for l in text.lines().filter(|l| !l.starts_with("walls")) {
        let f: Vec<&str> = l.split('\t').collect();
        let step: u64 = f[1].parse().unwrap();
        let centres: Vec<(f64, f64)> = f[2]
            .split(';')
            .filter(|p| !p.is_empty())
            .map(|p| {
                let (x, y) = p.split_once(',').unwrap();
                (x.parse().unwrap(), y.parse().unwrap())
            })
            .collect();
        rows.insert((f[0].to_string(), step), centres);
    }
    let (discs, boxes) = (
        rows.keys().filter(|(k, _)| k == "disc").count(),
        rows.keys().filter(|(k, _)| k == "box").count(),
    );
    assert!(
        discs >= 3000 && boxes >= 3000,
        "{discs} disc rows, {boxes} box rows"
    );
    for step in [1, 1000, 2499, 2500, 3000] {
        let want: Vec<(f64, f64)> = world
            .movers
            .iter()
            .filter(|m| m.present(step))
            .map(|m| (m.centre(step).x, m.centre(step).y))
            .collect();
        let (disc, boxes) = (
            &rows[&("disc".to_string(), step)],
            &rows[&("box".to_string(), step)],
        );
        let got: Vec<(f64, f64)> = disc.iter().chain(boxes).copied().collect();
        assert_eq!(got.len(), want.len(), "step {step}: {got:?} vs {want:?}");
        for (g, w) in got.iter().zip(&want) {
            assert!(
                (g.0 - w.0).abs() < 1e-4 && (g.1 - w.1).abs() < 1e-4,
                "step {step}: {got:?} vs {want:?}"
            );
        }
    }
    assert_eq!(rows[&("box".to_string(), 2499)].len(), 1);
    assert_eq!(rows[&("box".to_string(), 2500)].len(), 2);
}

#[test]
fn a_world_changed_at_a_step_runs_as_in_process_is_in_changes_csv_drawn_and_replayed() {
    let dir = scratch("world-change");
    let graph = graph_name("wchange");
    // At step 1500 world 1 gains its movers; at 2500 a room the robot is not in is refused.
    let far = dir.join("far.toml");
    std::fs::write(
        &far,
        "name = \"far\"\nouter = [[70, 50], [80, 50], [80, 60], [70, 60], [70, 50]]\n\
         [start]\nx = 75.0\ny = 55.0\nheading_deg = 0.0\n",
    )
    .unwrap();
    let config = config_with(
        &dir,
        "mode = \"lockstep\"",
        &format!(
            "[[change]]\nat = 1500\nset = {{ world = \"{}\" }}\n\
             [[change]]\nat = 2500\nset = {{ world = \"{}\" }}\n",
            root().join("config/worlds/world1-moving.toml").display(),
            far.display()
        ),
    );
    let (rrd, raw) = (dir.join("run.rrd"), dir.join("raw"));
    let err = run_config_to(
        &config,
        &dir,
        &graph,
        3000,
        4,
        &[
            "--record".as_ref(),
            rrd.as_os_str(),
            "--raw".as_ref(),
            raw.as_os_str(),
        ],
    );
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_same_csv(&csv, &in_process_csv(config.to_str().unwrap(), 4, 3000));
    // The change that applied has its row at its step; the refused one none, and is said.
    let changes = std::fs::read_to_string(dir.join("changes.csv")).unwrap();
    let rows: Vec<&str> = changes.lines().skip(1).collect();
    assert_eq!(rows.len(), 1, "{changes}");
    assert!(
        rows[0].starts_with("1500,world,") && rows[0].contains("world1-moving.toml"),
        "{changes}"
    );
    assert!(
        err.contains("a scheduled change was refused when it came") && err.contains("far.toml"),
        "{err}"
    );
    // The recording draws world 1 from step 0, the moving one from 1500: its movers from then.
    let text = rrd_script("rrd_movers.py", &rrd);
    let walls: Vec<&str> = text.lines().filter(|l| l.starts_with("walls")).collect();
    let w1 = somnav_sim::World::load(&root().join("config/worlds/world1.toml")).unwrap();
    assert_eq!(
        walls,
        [
            format!("walls\t0\t{}", w1.segments.len()),
            format!("walls\t1500\t{}", w1.segments.len())
        ],
        "{text}"
    );
    let first_disc = text
        .lines()
        .filter(|l| l.starts_with("disc\t") && !l.ends_with('\t'))
        .filter_map(|l| l.split('\t').nth(1)?.parse::<u64>().ok())
        .min();
    assert_eq!(first_disc, Some(1500), "{text}");
    // The raw recording replays to the same maps: its frames were sensed in each world.
    let (ok, err) = replay_to(&raw, &dir.join("again"), &graph_name("wchangeagain"), &[]);
    assert!(ok, "{err}");
    assert!(
        err.contains("the final checkpoints equal the recorded run's byte for byte"),
        "{err}"
    );
}

/// `somnav ARGS` on graph `graph`: (success, stdout and stderr).
fn ask(graph: &str, args: &[&str]) -> (bool, String) {
    said_by(somnav().args(args).args(["--graph", graph]))
}

#[test]
fn a_world_set_on_a_running_realtime_graph_applies_at_its_step_and_is_recorded_and_replayed() {
    let dir = scratch("live-world");
    let graph = graph_name("liveworld");
    let cfg = config_with(&dir, "mode = \"realtime\"\nrate_hz = 200.0", "");
    // World 1 and a disc that appears at step 200 in its open middle: the robot's place at
    // the change (step 102) is free whatever it is, the new world shows from step 200.
    let w1 = std::fs::read_to_string(root().join("config/worlds/world1.toml")).unwrap();
    let plus = dir.join("world1-plus.toml");
    std::fs::write(
        &plus,
        format!("{w1}\n[[mover]]\ndisc = 2.0\nat = [40, 32]\nappears = 200\n"),
    )
    .unwrap();
    let (raw, rrd) = (dir.join("raw"), dir.join("run.rrd"));
    let pause = Pause::new(&dir, 100);
    let mut args: Vec<OsString> = ["--steps", "400", "--seed", "5"].map(Into::into).to_vec();
    args.extend(["--raw".into(), raw.clone().into()]);
    args.extend(["--record".into(), rrd.clone().into()]);
    args.extend(pause.args());
    let child = launch(&cfg, &graph, &dir, &args);
    pause.reached(&graph);
    // Refused before anything is sent: no such file; a world file that does not parse, at
    // its line; a graph config for a world.
    let broken = root().join("tests/corpus/world/mover-one-point.toml");
    for (value, words) in [
        (
            "/nonexistent/world.toml",
            "cannot find that world file from here",
        ),
        (
            broken.to_str().unwrap(),
            "mover-one-point.toml:10: a path needs two waypoints",
        ),
        (cfg.to_str().unwrap(), "unknown field"),
    ] {
        let (ok, said) = ask(&graph, &["set", "world", value, "--at", "102"]);
        assert!(!ok, "{value} was taken: {said}");
        assert!(said.contains(words), "{value}: {said}");
    }
    let (ok, said) = ask(
        &graph,
        &["set", "world", plus.to_str().unwrap(), "--at", "102"],
    );
    assert!(ok, "{said}");
    assert!(said.contains("queued: applies from step 102"), "{said}");
    pause.release();
    let (status, err) = child.wait_within(RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    let rows: Vec<String> = std::fs::read_to_string(dir.join("changes.csv"))
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(rows.len(), 2, "{rows:?}");
    assert!(
        rows[1].starts_with("102,world,") && rows[1].contains("world1-plus.toml"),
        "{rows:?}"
    );
    // Drawn: world 1 from step 0, the new one from 102, its disc from 200.
    let text = rrd_script("rrd_movers.py", &rrd);
    let walls: Vec<&str> = text.lines().filter(|l| l.starts_with("walls")).collect();
    assert_eq!(walls, ["walls\t0\t25", "walls\t102\t25"], "{text}");
    // (A batch of frames with no mover in it has no row of them.)
    let first_disc = text
        .lines()
        .find(|l| l.starts_with("disc\t") && !l.ends_with('\t'));
    assert_eq!(first_disc, Some("disc\t200\t40.0,32.0"), "{text}");
    // The frames were sensed in each world: the replay decides as the run did.
    let (ok, err) = replay_to(&raw, &dir.join("again"), &graph_name("liveworldagain"), &[]);
    assert!(ok, "{err}");
    assert!(
        err.contains("the final checkpoints equal the recorded run's byte for byte"),
        "{err}"
    );
}
