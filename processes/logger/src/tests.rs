use super::*;
use somnav_node::payload::padded;
use somnav_node::payload::{BodyKind, Flag};

fn frame(step: u64) -> SensorFrame {
    SensorFrame {
        step,
        stamp_ns: step * 1_000_000,
        body: BodyKind::SIM,
        robot: 0,
        collided: Flag::NO,
        sensors: 3,
        ranges: padded([1.0; 3]),
        raw: [0; 8],
        pose: [10.0, 10.0, 0.0],
    }
}

#[test]
fn a_continued_logger_counts_every_segment_and_the_gap_between() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let world = World::load(&root.join("config/worlds/world1.toml")).unwrap();
    let (rec, _storage) = rerun::RecordingStreamBuilder::new("t").memory().unwrap();
    let mut log = Logger::new(rec, &world, &[]).unwrap();
    // The earlier segments hold steps 1..=1124; this logger sees 1400..=1500, and a frame
    // sent again (1450) is not recorded twice.
    let before = Span {
        frames: 1124,
        first: Some(1),
        last: Some(1124),
    };
    log.continue_after(&[("world/robot".to_string(), before)].into(), Some(1124));
    for step in (1400..=1500).chain([1450]) {
        log.frame(&frame(step));
    }
    let st = log.stats();
    assert_eq!((st.steps, st.last_step), (1124 + 101, 1500));
    assert_eq!(st.gaps, 275, "steps 1125..=1399");
    assert_eq!(st.steps + st.gaps, 1500);
    assert_eq!(log.first_step(), Some(1400));
}

#[test]
fn a_fleets_robots_are_recorded_each_as_its_own() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let world = World::load(&root.join("config/worlds/world1.toml")).unwrap();
    let (rec, _storage) = rerun::RecordingStreamBuilder::new("t").memory().unwrap();
    let names = [("a".to_string(), None), ("b".to_string(), None)];
    let mut log = Logger::new(rec, &world, &names).unwrap();
    // Both robots' frames of steps 1..=10, b's 4 lost; a frame of a third robot.
    for step in 1..=10 {
        for robot in [0, 1] {
            if (robot, step) != (1, 4) {
                log.frame(&SensorFrame {
                    robot,
                    ..frame(step)
                });
            }
        }
    }
    log.frame(&SensorFrame {
        robot: 2,
        ..frame(11)
    });
    let st = log.stats();
    assert_eq!((st.steps, st.gaps, st.last_step), (19, 1, 10));
    assert_eq!(log.strangers, 1);
    assert_eq!(log.tracks[1].trail.len(), 9);
    // b behind: the step every robot reached is b's.
    log.frame(&frame(12));
    assert_eq!(log.stats().last_step, 10);
    log.send_batch().unwrap();
}

#[test]
fn a_robot_in_a_world_of_its_own_is_drawn_in_that_world() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let world = World::load(&root.join("config/worlds/world1.toml")).unwrap();
    let own = World::load(&root.join("config/worlds/world2.toml")).unwrap();
    let dir = std::env::temp_dir().join(format!("somnav-logger-own-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rrd = dir.join("own.rrd");
    let rec = rerun::RecordingStreamBuilder::new("t").save(&rrd).unwrap();
    let robots = [("a".to_string(), None), ("b".to_string(), Some(own))];
    let mut log = Logger::new(rec, &world, &robots).unwrap();
    for step in 1..=5 {
        for robot in [0, 1] {
            log.frame(&SensorFrame {
                robot,
                ..frame(step)
            });
        }
    }
    log.send_batch().unwrap();
    log.rec.flush_blocking().unwrap();
    drop(log);
    // Each robot's frames under its own world's root, counted as poses by the footer.
    let c = footer::contents(&rrd).unwrap();
    let spans: Vec<(&str, u64)> = c
        .robots
        .iter()
        .map(|(k, s)| (k.as_str(), s.frames))
        .collect();
    assert_eq!(spans, [("world/robots/a", 5), ("worlds/b/robot", 5)]);
    assert_eq!(log_paths(&robots[1].0), "worlds/b/walls");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The walls entity of fleet robot `name` in a world of its own.
fn log_paths(name: &str) -> String {
    crate::paths::Paths::of_own(name).own_walls().unwrap()
}

#[test]
fn missed_counts_skipped_steps_from_the_first() {
    let mut last = None;
    assert_eq!(missed(&mut last, 1), 0);
    assert_eq!(missed(&mut last, 2), 0);
    // A repeat (a frame sent again) or an older step skips nothing.
    assert_eq!(missed(&mut last, 2), 0);
    assert_eq!(missed(&mut last, 1), 0);
    assert_eq!(missed(&mut last, 6), 3);
    assert_eq!(last, Some(6));
    // A resumed run's first step starts the count.
    let mut resumed = None;
    assert_eq!(missed(&mut resumed, 101), 0);
    assert_eq!(missed(&mut resumed, 105), 3);
}
