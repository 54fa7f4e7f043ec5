use super::*;
use std::path::Path;

/// A 100 x 100 arena with the robot at (50, 50) facing +x.
fn arena(extra: &str) -> World {
    let s = format!(
        "name = \"t\"\nouter = [[0, 0], [100, 0], [100, 100], [0, 100], [0, 0]]\n{extra}\n[start]\nx = 50.0\ny = 50.0\nheading_deg = 0.0\n"
    );
    World::parse(&s, Path::new("t.toml")).unwrap()
}

fn quiet() -> RobotSpec {
    RobotSpec {
        sensor_noise: 0.0,
        turn_noise_deg: 0.0,
        step_noise_cm: 0.0,
        drift_noise_deg: 0.0,
        ..RobotSpec::default()
    }
}

fn at(body: &mut Body, x: f64, y: f64, deg: f64) {
    body.set_pose(Pose {
        pos: P2::new(x, y),
        heading: deg.to_radians(),
    });
}

#[test]
fn open_space_reads_free_everywhere() {
    let b = Body::new(arena(""), quiet(), 1).unwrap();
    assert_eq!(b.readings_exact(), [1.0; MAX_SENSORS]);
}

/// The Khepera's ring, noise-free.
fn ring() -> RobotSpec {
    let eight: RobotSpec = toml::from_str("sensors = 8").unwrap();
    RobotSpec {
        sensors: eight.sensors,
        sensor_bearings_deg: eight.sensor_bearings_deg,
        sensor_places_deg: eight.sensor_places_deg,
        ..quiet()
    }
}

#[test]
fn eight_sensors_read_from_their_places_on_the_rim() {
    let mut b = Body::new(arena(""), ring(), 1).unwrap();
    // 5.75 cm from the wall x = 100, facing it. Sensor 2 sits at 13° on the rim and
    // faces 10° (its wedge −20°..40° holds the wall's normal): 100 − (94.25 + 2.75 cos 13°)
    // = 3.0705 cm → 0.6141. Sensor 1 (at 43°, facing 15°..75°) sees the wall first at 15°:
    // (100 − 94.25 − 2.75 cos 43°) / cos 15° = 3.8707 cm → 0.7741. Sensor 0 (at 68°,
    // facing 60°..120°) reaches it at 9.4 cm, past the range; the back ones see nothing.
    at(&mut b, 94.25, 50.0, 0.0);
    let r = b.readings_exact();
    let cos = |d: f64| d.to_radians().cos();
    let s2 = (100.0 - 94.25 - 2.75 * cos(13.0)) / 5.0;
    let s1 = (100.0 - 94.25 - 2.75 * cos(43.0)) / cos(15.0) / 5.0;
    assert!(
        (r[2] - s2).abs() < 1e-12 && (r[3] - s2).abs() < 1e-12,
        "{r:?}"
    );
    assert!(
        (r[1] - s1).abs() < 1e-12 && (r[4] - s1).abs() < 1e-12,
        "{r:?}"
    );
    assert!((s2 - 0.6141).abs() < 1e-4 && (s1 - 0.7741).abs() < 1e-4);
    assert_eq!([r[0], r[5], r[6], r[7]], [1.0; 4]);
    // Backed up to the wall x = 0: only the rear pair reads it, 0.75 + 2.75 − 2.75 cos 22°
    // from where it sits (at 158°, facing 180°).
    at(&mut b, 3.5, 50.0, 0.0);
    let r = b.readings_exact();
    let back = (3.5 - 2.75 * cos(22.0)) / 5.0;
    assert!(
        (r[6] - back).abs() < 1e-12 && (r[7] - back).abs() < 1e-12,
        "{r:?}"
    );
    assert_eq!(b.sense().dim(), 8);
}

#[test]
fn a_mover_is_sensed_where_it_is_at_the_bodys_step() {
    // A disc of radius 1 from x = 56 along +x at 1 cm per step: at step 1 its centre is
    // at 57, 7 cm ahead of the robot's centre, its surface 7 − 1 − 2.75 = 3.25 cm from
    // the body → 0.65; at step 2, 4.25 cm → 0.85; at step 3 beyond the range.
    let w = arena("[[mover]]\ndisc = 1.0\npath = [[56, 50], [80, 50]]\nspeed = 1.0\n");
    let mut b = Body::new(w, quiet(), 1).unwrap();
    assert_eq!(b.step(), 1);
    assert!((b.readings_exact()[1] - 0.65).abs() < 1e-12);
    b.set_step(2);
    assert!((b.readings_exact()[1] - 0.85).abs() < 1e-12);
    // A turn takes the step: the clock goes on.
    b.execute(Action::TurnLeft);
    assert_eq!(b.step(), 3);
    b.execute(Action::TurnRight);
    assert_eq!(b.readings_exact()[1], 1.0);
}

#[test]
fn another_robot_of_the_fleet_is_a_disc_of_the_robots_radius() {
    // The other robot 6 cm ahead: its surface 6 − 2.75 cm from this centre, 0.5 cm from
    // this body's surface → 0.5 / 5 = 0.1. A step forward brings the centres to 5 cm,
    // less than the two radii: it collides; backing away is free.
    let mut b = Body::new(arena(""), quiet(), 1).unwrap();
    b.set_others([P2::new(56.0, 50.0)]);
    assert!((b.readings_exact()[1] - 0.1).abs() < 1e-12);
    assert!(b.execute(Action::Forward).collided);
    assert!(!b.execute(Action::Backward).collided);
    // Gone (it drove off): the way is free.
    b.set_others([]);
    assert_eq!(b.readings_exact()[1], 1.0);
    assert!(!b.execute(Action::Forward).collided);
}

#[test]
fn the_body_collides_with_a_mover_and_gets_out_from_under_one() {
    // A disc standing 4.5 cm ahead: a step forward would bring the body to 2.5 cm of it.
    let w = arena("[[mover]]\ndisc = 1.0\nat = [54.5, 50]\n");
    let mut b = Body::new(w, quiet(), 1).unwrap();
    assert!(b.execute(Action::Forward).collided);
    assert!(!b.execute(Action::Backward).collided);
    // One appearing on the robot at step 3, its centre 0.5 cm ahead: moving further in
    // hits it, backing out is free, and then only moves away from it are.
    let w = arena("[[mover]]\ndisc = 1.0\nat = [50.5, 50]\nappears = 3\n");
    let mut b = Body::new(w, quiet(), 1).unwrap();
    assert!(!b.execute(Action::TurnLeft).collided);
    assert!(!b.execute(Action::TurnRight).collided);
    assert_eq!(b.readings_exact()[1], 0.0, "the front sensor is covered");
    assert!(b.execute(Action::Forward).collided);
    assert!(!b.execute(Action::Backward).collided);
    assert!((b.pose().pos.x - 49.0).abs() < 1e-12);
    assert!(b.execute(Action::Forward).collided);
    assert!(!b.execute(Action::Backward).collided);
    // A mover on the start at step 1 is refused at its line.
    let e = Body::new(arena("[[mover]]\ndisc = 1.0\nat = [53, 50]\n"), quiet(), 1).unwrap_err();
    assert_eq!(e.line, Some(3));
    assert!(e.message.contains("overlaps the body"), "{e}");
}

#[test]
fn a_changed_world_takes_the_body_where_it_stands_or_is_refused() {
    let mut b = Body::new(arena(""), quiet(), 1).unwrap();
    at(&mut b, 30.0, 50.0, 0.0);
    b.set_step(7);
    // A box 3 cm ahead in the new world: the front reads it (3 − 2.75 = 0.25 cm → 0.05).
    b.rehome(arena("[[box]]\nmin = [33, 40]\nmax = [40, 60]\n"))
        .unwrap();
    assert!((b.readings_exact()[1] - 0.05).abs() < 1e-12);
    assert_eq!((b.pose().pos, b.step()), (P2::new(30.0, 50.0), 7));
    // A wall through the robot, a box on it, a mover there now: refused, nothing changed.
    let e = b.rehome(arena(
        "[[wall]]\npoints = [[31, 0], [31, 40]]\n[[box]]\nmin = [28, 48]\nmax = [29, 52]\n",
    ));
    assert!(
        e.unwrap_err()
            .contains("(30.00, 50.00) is not free in t.toml: a wall 1.00 cm")
    );
    let e = b.rehome(arena("[[mover]]\ndisc = 1.0\nat = [31, 51]\nappears = 5\n"));
    assert!(
        e.unwrap_err()
            .contains("the mover of line 3 is there at step 7")
    );
    assert!(
        (b.readings_exact()[1] - 0.05).abs() < 1e-12,
        "still in the first world"
    );
}

#[test]
fn wall_ahead_reads_its_surface_distance() {
    let mut b = Body::new(arena(""), quiet(), 1).unwrap();
    // Centre 5.75 cm from the right wall x=100: 3 cm from the body surface → 3/5 = 0.6.
    at(&mut b, 94.25, 50.0, 0.0);
    let r = b.readings_exact();
    assert!((r[1] - 0.6).abs() < 1e-12, "{r:?}");
    // Left sensor wedge 30..90°: the nearest wall point seen is at 30°, 5.75/cos 30° from
    // the centre → (6.6395 - 2.75)/5 = 0.7779.
    let left = (5.75 / 30f64.to_radians().cos() - 2.75) / 5.0;
    assert!((r[0] - left).abs() < 1e-9, "{r:?}");
    assert!((r[2] - left).abs() < 1e-9, "{r:?}");
}

#[test]
fn corner_is_seen_by_the_side_sensor() {
    let mut b = Body::new(arena(""), quiet(), 1).unwrap();
    // Near the top wall y=100, facing +x: the left sensor (90° at most) sees the wall
    // straight up, 4 cm from the centre → (4 - 2.75)/5 = 0.25; the front sees nothing.
    at(&mut b, 50.0, 96.0, 0.0);
    let r = b.readings_exact();
    assert!((r[0] - 0.25).abs() < 1e-12, "{r:?}");
    assert_eq!(r[1], 1.0);
    assert_eq!(r[2], 1.0);
}

#[test]
fn thin_wall_tip_off_axis_is_seen() {
    // A thin vertical wall ending at (55, 51.5): its tip is 1.5 cm left of the front ray.
    let w = arena("[[wall]]\npoints = [[55, 51.5], [55, 70]]\n");
    let b = Body::new(w, quiet(), 1).unwrap();
    let d = (5f64.powi(2) + 1.5f64.powi(2)).sqrt();
    let r = b.readings_exact();
    assert!((r[1] - (d - 2.75) / 5.0).abs() < 1e-12, "{r:?}");
}

#[test]
fn forward_moves_one_step_and_turns_rotate() {
    let mut b = Body::new(arena(""), quiet(), 1).unwrap();
    assert!(!b.execute(Action::Forward).collided);
    assert!((b.pose().pos.x - 51.0).abs() < 1e-12);
    assert!(!b.execute(Action::Backward).collided);
    assert!((b.pose().pos.x - 50.0).abs() < 1e-12);
    b.execute(Action::TurnLeft);
    assert!((b.pose().heading - 20f64.to_radians()).abs() < 1e-12);
    b.execute(Action::TurnRight);
    b.execute(Action::TurnRight);
    assert!((b.pose().heading + 20f64.to_radians()).abs() < 1e-12);
}

#[test]
fn move_into_a_wall_is_not_executed_and_collides() {
    let mut b = Body::new(arena(""), quiet(), 1).unwrap();
    // 0.5 cm from touching the right wall: a 1 cm move would overlap it.
    at(&mut b, 96.75, 50.0, 0.0);
    assert!(b.execute(Action::Forward).collided);
    assert_eq!(b.pose().pos, P2::new(96.75, 50.0));
    // Backward is free; turning is never a collision.
    assert!(!b.execute(Action::TurnLeft).collided);
    at(&mut b, 96.75, 50.0, 0.0);
    assert!(!b.execute(Action::Backward).collided);
    // Exactly 1 cm of room: the move ends touching, which is not an overlap.
    at(&mut b, 96.25, 50.0, 0.0);
    assert!(!b.execute(Action::Forward).collided);
}

#[test]
fn sweep_catches_a_wall_tip_between_start_and_end() {
    // A thin wall whose tip pokes 2.74 cm from the path's midpoint side: both end discs
    // miss it (distance > 2.75 from each centre), the swept body does not.
    let w = arena("[[wall]]\npoints = [[50.5, 52.74], [50.5, 80]]\n");
    let mut b = Body::new(w, quiet(), 1).unwrap();
    assert!(b.world().segments[4].distance_to_point(&P2::new(50.0, 50.0)) > 2.75);
    assert!(b.world().segments[4].distance_to_point(&P2::new(51.0, 50.0)) > 2.75);
    assert!(b.execute(Action::Forward).collided);
}

#[test]
fn start_in_a_wall_is_rejected_with_its_line() {
    let s = "name = \"t\"\nouter = [[0, 0], [100, 0], [100, 100], [0, 100], [0, 0]]\n\n[start]\nx = 1.0\ny = 50.0\nheading_deg = 0.0\n";
    let w = World::parse(s, Path::new("t.toml")).unwrap();
    let e = Body::new(w, quiet(), 1).unwrap_err();
    assert_eq!(e.line, Some(4));
    assert!(e.message.contains("not free"), "{e}");
}

#[test]
fn noise_is_seeded_and_bounded() {
    let spec = RobotSpec {
        sensor_noise: 0.5,
        ..RobotSpec::default()
    };
    let mut a = Body::new(arena(""), spec.clone(), 9).unwrap();
    let mut b = Body::new(arena(""), spec, 9).unwrap();
    for _ in 0..50 {
        let (xa, xb) = (a.sense(), b.sense());
        assert_eq!(xa, xb);
        assert!(xa.as_slice().iter().all(|v| (0.0..=1.0).contains(v)));
        assert_eq!(a.execute(Action::Forward), b.execute(Action::Forward));
    }
    assert_eq!(a.pose(), b.pose());
}

#[test]
fn bad_robot_specs_are_named() {
    let spec = RobotSpec {
        step_cm: 3.0,
        ..RobotSpec::default()
    };
    let e = Body::new(arena(""), spec, 1).unwrap_err();
    assert!(e.message.contains("robot.step_cm"));
}

#[test]
fn wrap_angle_range() {
    use std::f64::consts::PI;
    assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
    assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
    assert!((wrap_angle(0.5) - 0.5).abs() < 1e-12);
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    /// A valid random world: a `w` × `h` arena, a few boxes, the start in the open.
    fn world(w: f64, h: f64, boxes: &[(f64, f64, f64, f64)], start: (f64, f64)) -> Option<World> {
        let mut src =
            format!("name = \"p\"\nouter = [[0, 0], [{w}, 0], [{w}, {h}], [0, {h}], [0, 0]]\n");
        for &(x, y, bw, bh) in boxes {
            let (x0, y0) = (x * w, y * h);
            src += &format!(
                "[[box]]\nmin = [{x0}, {y0}]\nmax = [{}, {}]\n",
                (x0 + bw).min(w - 1.0),
                (y0 + bh).min(h - 1.0)
            );
        }
        src += &format!(
            "[start]\nx = {}\ny = {}\nheading_deg = 0.0\n",
            start.0 * w,
            start.1 * h
        );
        World::parse(&src, Path::new("p.toml")).ok()
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 200,
            rng_seed: proptest::test_runner::RngSeed::Fixed(11),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        /// On any valid world, whatever the robot does: it is never inside a wall (its
        /// centre stays a radius away from every segment, and inside the arena), and every
        /// reading lies in [0, 1].
        #[test]
        fn the_robot_never_enters_a_wall_and_reads_within_0_and_1(
            w in 20.0f64..300.0,
            h in 20.0f64..300.0,
            boxes in proptest::collection::vec(
                (0.05f64..0.9, 0.05f64..0.9, 1.0f64..30.0, 1.0f64..30.0), 0..6),
            start in (0.05f64..0.95, 0.05f64..0.95),
            actions in proptest::collection::vec(0usize..4, 1..400),
            seed in any::<u64>(),
        ) {
            let Some(world) = world(w, h, &boxes, start) else {
                return Ok(());
            };
            let Ok(mut body) = Body::new(world, RobotSpec::default(), seed) else {
                // The start is too near a wall: a refused world, not a property case.
                return Ok(());
            };
            let r = body.spec().radius;
            for a in actions {
                let action = Action::from_index(a).unwrap();
                body.execute(action);
                let p = body.pose().pos;
                prop_assert!(body.world().contains(&p), "outside at {p:?}");
                let clear = body.world().clearance(&p);
                prop_assert!(clear >= r - 1e-9, "inside a wall: {clear} < {r} at {p:?}");
                let x = body.sense();
                prop_assert!(x.as_slice().iter().all(|v| (0.0..=1.0).contains(v)), "{x:?}");
            }
        }
    }
}
