use super::*;
use somnav_node::payload::{Flag, Level};
use std::path::Path;
use std::time::Duration;

fn sim(mode: Mode) -> Sim {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let world = crate::World::load(&root.join("config/worlds/world1.toml")).unwrap();
    let body = Body::new(world, RobotSpec::default(), 1).unwrap();
    Sim::with(
        body,
        1,
        Pacer::new(mode, 20.0).unwrap(),
        Events::offline("sim"),
    )
}

fn cmd(step: u64, action: u32) -> WheelCommand {
    WheelCommand {
        step,
        stamp_ns: 0,
        body: BodyKind::SIM,
        robot: 0,
        pose: [0.0; 3],
        action,
        stop: Flag::NO,
        left: 4.0,
        right: 4.0,
        duration_ms: 250,
    }
}

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

#[test]
fn a_command_for_the_shown_step_moves_and_others_do_not() {
    let t0 = Instant::now();
    let mut s = sim(Mode::Lockstep);
    let f1 = s.start(t0).unwrap();
    assert_eq!(
        (f1.step, f1.body, f1.collided),
        (1, BodyKind::SIM, Flag::NO)
    );
    // A command for another step, or a stop, moves nothing.
    assert_eq!(s.process(&cmd(5, 2), t0), None);
    assert_eq!(
        s.process(
            &WheelCommand {
                stop: Flag::YES,
                ..cmd(1, 2)
            },
            t0
        ),
        None
    );
    assert_eq!(s.process(&cmd(1, 9), t0), None, "no such action");
    let f2 = s.process(&cmd(1, 2), t0).unwrap();
    assert_eq!(f2.step, 2);
    assert_ne!(f2.pose, f1.pose, "it moved");
    // The same command again (a resent frame's answer) is for a step gone: no move.
    assert_eq!(s.process(&cmd(1, 2), t0), None);
}

#[test]
fn a_fleets_sim_moves_once_the_others_commands_of_its_step_came_and_meets_them() {
    let t0 = Instant::now();
    // Robot 1 stands 5.8 cm ahead of robot 0 (world 1's start, heading 30°): a step
    // forward brings them to 4.8 cm, less than two radii.
    let (c, s) = (30f32.to_radians().cos(), 30f32.to_radians().sin());
    let ahead = [10.0 + 5.8 * c, 10.0 + 5.8 * s, 0.0];
    let other = |step: u64| WheelCommand {
        robot: 1,
        pose: ahead,
        ..cmd(step, 0)
    };
    let mut a = sim(Mode::Lockstep).seated(0, vec![1], "sim-a");
    let f1 = a.start(t0).unwrap();
    assert_eq!(f1.robot, 0);
    // Its own command first: it waits for robot 1's, and sends nothing again meanwhile.
    assert_eq!(a.process(&cmd(1, 2), t0), None);
    assert_eq!(a.idle(t0 + ms(5000)), None);
    // Robot 1's command of step 1: the move goes, into robot 1.
    let f2 = a.process(&other(1), t0).unwrap();
    assert_eq!((f2.step, f2.robot, f2.collided), (2, 0, Flag::YES));
    assert_eq!(f2.pose, f1.pose, "it did not move");
    // Robot 1's command of step 2 before its own: its own goes at once, and meets it.
    assert_eq!(a.process(&other(2), t0), None);
    let f3 = a.process(&cmd(2, 2), t0).unwrap();
    assert_eq!((f3.step, f3.collided), (3, Flag::YES));
    // Robot 1 in its Khepera (swapped): its command of step 3 is waited for, and it is met
    // nowhere — the move ahead is free where it stood.
    assert_eq!(a.process(&cmd(3, 2), t0), None);
    let on_robot = WheelCommand {
        body: BodyKind::KHEPERA,
        ..other(3)
    };
    assert_eq!(a.process(&on_robot, t0).unwrap().collided, Flag::NO);
    // Alone (a world of its own), the same move is free.
    let mut lone = sim(Mode::Lockstep).seated(0, vec![], "sim-a");
    lone.start(t0);
    assert_eq!(lone.process(&other(1), t0), None, "robot 1's: not its own");
    assert_eq!(lone.process(&cmd(1, 2), t0).unwrap().collided, Flag::NO);
}

#[test]
fn a_fleets_sim_released_from_a_pause_still_waits_for_the_others_command_of_its_step() {
    let t0 = Instant::now();
    let dir = std::env::temp_dir().join(format!("somnav-sim-fleet-pause-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let go = dir.join("go");
    let _ = std::fs::remove_file(&go);
    let other = |step: u64| WheelCommand {
        robot: 1,
        pose: [60.0, 60.0, 0.0],
        ..cmd(step, 0)
    };
    let mut a = sim(Mode::Lockstep)
        .seated(0, vec![1], "sim-a")
        .paused(vec![Pause::new(1, go.clone())]);
    a.start(t0).unwrap();
    assert_eq!(a.process(&other(1), t0), None);
    assert_eq!(a.process(&cmd(1, 2), t0).unwrap().step, 2);
    // Held after step 1 with its own command of step 2, robot 1's not yet come.
    assert_eq!(a.process(&cmd(2, 2), t0), None);
    std::fs::write(&go, "").unwrap();
    // Released: it does not move without robot 1's pose of step 2 (it once did, and met
    // robot 1 where it happened to be), nor send its frame again.
    assert_eq!(a.idle(t0 + ms(5)), None);
    assert_eq!(a.idle(t0 + ms(5000)), None);
    assert_eq!(a.process(&other(2), t0).unwrap().step, 3);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_restarted_sim_shows_the_last_frame_again_bit_for_bit_and_goes_on_alike() {
    let dir = std::env::temp_dir().join(format!("somnav-sim-journal-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let t0 = Instant::now();
    let mut a = sim(Mode::Lockstep).journaled(Journal::create(&dir, "sim").unwrap());
    let mut last = a.start(t0).unwrap();
    for (i, act) in [2u32, 2, 0, 2, 1, 2].into_iter().enumerate() {
        last = a.process(&cmd(i as u64 + 1, act), t0).unwrap();
    }
    assert_eq!(last.step, 7);
    // "kill -9": a new sim from the journal alone.
    let mut b = sim(Mode::Lockstep);
    assert_eq!(b.resume(&dir).unwrap(), Some(7));
    let again = b.start(t0).unwrap();
    // Sensed again, so stamped anew; all else bit for bit.
    let unstamped = |f: SensorFrame| SensorFrame { stamp_ns: 0, ..f };
    assert!(again.stamp_ns >= last.stamp_ns);
    assert_eq!(
        unstamped(again),
        unstamped(last),
        "the same step, pose, readings and collision flag"
    );
    // And the two go on identically (the noise stream was kept).
    let next_a = a.process(&cmd(7, 2), t0).unwrap();
    let next_b = b.process(&cmd(7, 2), t0).unwrap();
    assert_eq!(unstamped(next_a), unstamped(next_b));
    // A fresh state folder has nothing to resume.
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(sim(Mode::Lockstep).resume(&dir).unwrap(), None);
}

#[test]
fn a_sim_restarted_after_a_world_change_goes_on_in_that_world_bit_for_bit() {
    let dir = std::env::temp_dir().join(format!("somnav-sim-world-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // World 1 and a disc standing 7 cm ahead of the start: seen from step 3 on.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let w1 = std::fs::read_to_string(root.join("config/worlds/world1.toml")).unwrap();
    let plus = dir.join("plus.toml");
    std::fs::write(
        &plus,
        format!("{w1}\n[[mover]]\ndisc = 1.0\nat = [16, 13.5]\n"),
    )
    .unwrap();
    let change = somnav_node::live::Change {
        at: 3,
        key: "world".into(),
        value: plus.display().to_string().into(),
        id: None,
    };
    let changing = |s: Sim| Sim {
        live: Live::new(std::slice::from_ref(&change), LIVE, None),
        ..s
    };
    let journal = dir.join("journal");
    let t0 = Instant::now();
    let mut a = changing(sim(Mode::Lockstep)).journaled(Journal::create(&journal, "sim").unwrap());
    let mut plain = sim(Mode::Lockstep);
    let (mut last, mut other) = (a.start(t0).unwrap(), plain.start(t0).unwrap());
    for step in 1..=4 {
        last = a.process(&cmd(step, 2), t0).unwrap();
        other = plain.process(&cmd(step, 2), t0).unwrap();
    }
    assert_eq!(last.step, 5);
    assert_ne!(last.ranges, other.ranges, "the disc is seen");
    // "kill -9": from the journal, in the changed world, its frame bit for bit.
    let mut b = changing(sim(Mode::Lockstep));
    assert_eq!(b.resume(&journal).unwrap(), Some(5));
    let again = b.start(t0).unwrap();
    assert_eq!(
        SensorFrame {
            stamp_ns: 0,
            ..again
        },
        SensorFrame {
            stamp_ns: 0,
            ..last
        }
    );
    let (na, nb) = (
        a.process(&cmd(5, 3), t0).unwrap(),
        b.process(&cmd(5, 3), t0).unwrap(),
    );
    assert_eq!((na.ranges, na.pose), (nb.ranges, nb.pose));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn past_the_runs_last_step_the_body_stands_and_sends_its_last_frame_again_until_answered() {
    let t0 = Instant::now();
    let mut s = sim(Mode::Lockstep).until(Some(2));
    s.start(t0).unwrap();
    assert_eq!(s.process(&cmd(1, 0), t0).unwrap().step, 2);
    // The last step's command moves the body and shows its result.
    let f3 = s.process(&cmd(2, 0), t0).unwrap();
    assert_eq!(f3.step, 3);
    // Unanswered, the last frame goes out again (lost on a link, it would hold both
    // hosts' parts for good), the same.
    let again = s.idle(t0 + ms(300)).expect("sent again");
    assert_eq!((again.step, again.ranges), (3, f3.ranges));
    // The next decision is past the run: no move, and no frame sent again while the
    // graph stops.
    assert_eq!(s.process(&cmd(3, 0), t0), None);
    assert_eq!(s.idle(t0 + ms(1000)), None);
    assert_eq!(s.events.kept().len(), 1, "the one resend said");
}

#[test]
fn a_paused_body_keeps_the_command_after_its_step_until_the_file_exists() {
    let t0 = Instant::now();
    let dir = std::env::temp_dir().join(format!("somnav-sim-pause-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let go = dir.join("go");
    let _ = std::fs::remove_file(&go);
    let go_3 = dir.join("go-3");
    let _ = std::fs::remove_file(&go_3);
    let pauses = vec![Pause::new(1, go.clone()), Pause::new(3, go_3.clone())];
    let mut s = sim(Mode::Lockstep).paused(pauses);
    s.start(t0).unwrap();
    assert_eq!(s.process(&cmd(1, 2), t0).unwrap().step, 2);
    // Step 1 complete: the command of step 2 waits, and the frame of step 2 is not sent
    // again meanwhile.
    assert_eq!(s.process(&cmd(2, 2), t0), None);
    assert_eq!(s.idle_every(), PAUSE_POLL);
    assert_eq!(s.idle(t0 + ms(1000)), None);
    std::fs::write(&go, "").unwrap();
    // Released: the kept command moves the body.
    assert_eq!(s.idle(t0 + ms(1005)).unwrap().step, 3);
    assert_eq!(s.idle_every(), somnav_node::task::IDLE);
    assert_eq!(s.process(&cmd(3, 2), t0).unwrap().step, 4);
    // The second pause holds after step 3 until its own file exists.
    assert_eq!(s.process(&cmd(4, 2), t0), None);
    assert_eq!(s.idle(t0 + ms(2000)), None);
    std::fs::write(&go_3, "").unwrap();
    assert_eq!(s.idle(t0 + ms(2005)).unwrap().step, 5);
    assert!(s.events.kept().is_empty());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_frame_is_sent_again_after_250_ms_without_a_command() {
    let t0 = Instant::now();
    let mut s = sim(Mode::Lockstep);
    let f1 = s.start(t0).unwrap();
    assert_eq!(s.idle(t0 + ms(249)), None);
    assert_eq!(s.idle(t0 + ms(250)), Some(f1));
    assert_eq!(s.idle(t0 + ms(400)), None, "once per 250 ms");
    let ev = s.events.kept();
    assert_eq!(ev.len(), 1);
    assert_eq!((ev[0].level, ev[0].step), (Level::WARN, 1));
    assert!(ev[0].text().contains("frame of step 1 sent again"));
    // A new step's frame restarts the count.
    let f2 = s.process(&cmd(1, 0), t0 + ms(400)).unwrap();
    assert_eq!(s.idle(t0 + ms(649)), None);
    assert_eq!(s.idle(t0 + ms(650)), Some(f2));
}

#[test]
fn realtime_waits_out_the_period_before_it_moves() {
    let t0 = Instant::now();
    let mut s = sim(Mode::Realtime);
    s.start(t0);
    // The command came at once (fake clock: t0): the step waits the real 50 ms period,
    // and its frame counts as shown at t0 + 50 ms.
    let wall = Instant::now();
    let f2 = s.process(&cmd(1, 2), t0).unwrap();
    assert!(wall.elapsed() >= ms(45), "{:?}", wall.elapsed());
    assert_eq!(s.idle(t0 + ms(299)), None);
    assert_eq!(s.idle(t0 + ms(300)), Some(f2));
}
