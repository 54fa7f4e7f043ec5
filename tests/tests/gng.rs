//! The Growing Neural Gas across processes: the map grows and shrinks in the sensory-map
//! process, the q-learner follows it from the percepts, and a resumed graph goes on growing.

use somnav_tests::{
    Table, assert_same_csv, collisions_per_100, graph_name, in_process_csv,
    random_policy_collisions, rrd_script, run_config_to, scratch,
};

#[test]
fn a_growing_neural_gas_graph_runs_end_to_end_and_the_motor_map_follows_it() {
    let dir = scratch("gng");
    let graph = graph_name("gng");
    let (state, rrd) = (dir.join("state"), dir.join("run.rrd"));
    run_config_to(
        "config/sim-gng.toml",
        &dir,
        &graph,
        3000,
        7,
        &[
            "--state-dir".as_ref(),
            state.as_os_str(),
            "--record".as_ref(),
            rrd.as_os_str(),
        ],
    );
    // Across processes exactly as in one: insertions and removals reached the q-learner in
    // the percepts, in order, and it applied them as the in-process Motor Map does.
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_same_csv(&csv, &in_process_csv("config/sim-gng.toml", 7, 3000));
    // The Q-rows at the end are exactly the map's units: one per unit, none for a removed one.
    use somnav_node::checkpoint::load;
    let (_, map) = load::<somnav_sensory_map::MapState>(&state, "sensory_map")
        .unwrap()
        .expect("a map checkpoint");
    let (_, q) = load::<somnav_q_learner::QState>(&state, "q_learner")
        .unwrap()
        .expect("a q checkpoint");
    let mut units = map.graph.expect("a gng graph").ids;
    units.sort_unstable();
    let rows: Vec<u32> = q.rows.iter().map(|r| r.0).collect();
    assert!(units.len() >= 40, "the map grew: {} units", units.len());
    assert_eq!(rows, units);
    // The recording (read by the stock rerun-sdk): snapshots of a growing map with its edges,
    // and the size series.
    let text = rrd_script("rrd_map.py", &rrd);
    let snaps: Vec<(u64, usize, usize)> = text
        .lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            (f[0] == "snapshot").then(|| {
                (
                    f[1].parse().unwrap(),
                    f[2].parse().unwrap(),
                    f[3].parse().unwrap(),
                )
            })
        })
        .collect();
    assert!(snaps.len() >= 20, "{text}");
    let (first, last) = (snaps[0], snaps[snaps.len() - 1]);
    assert!(
        first.1 < 10 && last.1 == units.len(),
        "{first:?} .. {last:?}"
    );
    assert!(
        snaps.iter().all(|s| s.2 >= s.1 - 1),
        "every snapshot draws a connected graph's edges: {snaps:?}"
    );
    let size_3000 = text
        .lines()
        .find(|l| l.starts_with("size\t3000\t"))
        .unwrap_or_else(|| panic!("no size at step 3000 in:\n{text}"));
    assert_eq!(size_3000, format!("size\t3000\t{}", units.len()));
}

#[test]
fn a_growing_neural_gas_resumes_with_its_graph_and_goes_on_growing() {
    use somnav_node::checkpoint::load;
    let dir = scratch("gng-resume");
    let state = dir.join("state");
    let args = |resume: bool| {
        let mut a: Vec<&std::ffi::OsStr> = vec!["--state-dir".as_ref(), state.as_os_str()];
        a.push("--no-record".as_ref());
        if resume {
            a.push("--resume".as_ref());
        }
        a
    };
    run_config_to(
        "config/sim-gng.toml",
        &dir,
        &graph_name("gngr1"),
        2000,
        3,
        &args(false),
    );
    let map_of = || {
        load::<somnav_sensory_map::MapState>(&state, "sensory_map")
            .unwrap()
            .expect("a map checkpoint")
    };
    let (step, first) = map_of();
    // The frames in flight when the graph stops are learnt too: a step or two past 2000.
    assert!((2000..=2010).contains(&step), "{step}");
    assert_eq!(first.learning_steps, step);
    let grown = |t: u64| 2 + (t / 50) as usize;
    let g1 = first.graph.clone().expect("a graph");
    assert_eq!(g1.ids.len(), grown(step), "2 units + one every 50 steps");
    // `--steps` is the graph's step: the resumed run goes on to step 3000.
    let err = run_config_to(
        "config/sim-gng.toml",
        &dir,
        &graph_name("gngr2"),
        3000,
        3,
        &args(true),
    );
    assert!(err.contains("resum"), "{err}");
    let (_, second) = map_of();
    let g2 = second.graph.expect("a graph");
    // It went on from where it was: the schedules' step, the ids (never given twice), the
    // size (20 more units in 1000 steps), and every unit it had is still there.
    // The body goes on from its journal (a step or two past 2000, like the map) to step 3000.
    let more = second.learning_steps - first.learning_steps;
    let want = 3000 - step;
    assert!(
        more.abs_diff(want) <= 10,
        "{more} more steps, {want} expected"
    );
    assert_eq!(g2.ids.len(), grown(second.learning_steps));
    assert!(g2.next_id >= g1.next_id + 19);
    assert!(g1.ids.iter().all(|id| g2.ids.contains(id)));
    let (_, q) = load::<somnav_q_learner::QState>(&state, "q_learner")
        .unwrap()
        .expect("a q checkpoint");
    let mut units = g2.ids.clone();
    units.sort_unstable();
    assert_eq!(q.rows.iter().map(|r| r.0).collect::<Vec<_>>(), units);
    // And it had not forgotten: the resumed robot avoids walls from its first steps.
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    // The resumed launcher went on with the first run's table: steps 1..=3000 once each.
    let t = Table::parse(&csv);
    t.assert_covers(1, 3000);
    let from = t.rows.iter().map(|r| r.0).find(|&s| s > 2000).unwrap_or(0);
    assert!(
        (2001..=2010).contains(&from),
        "the resumed run's first step: {from}"
    );
    let resumed = collisions_per_100(&csv, from, from + 899);
    let random = random_policy_collisions(3);
    assert!(
        resumed < 0.5 * random,
        "resumed: {resumed:.2} collisions/100, random policy {random:.2}"
    );
}
