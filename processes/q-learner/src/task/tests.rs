use super::*;
use somnav_interfaces::MapChange;
use somnav_node::live::Change;
use somnav_node::payload::padded;
use somnav_node::payload::{Flag, SensorFrame};

fn task() -> QTask {
    with_changes(&[])
}

fn with_changes(all: &[Change]) -> QTask {
    QTask::with(
        MotorMap::new(QLearnerSpec::default(), 1),
        Learning::default(),
        Live::new(all, LIVE, None),
    )
}

#[test]
fn the_learners_changes_are_applied_at_their_steps_and_checkpointed() {
    let change = |at, key: &str, value| Change {
        at,
        key: key.into(),
        value,
        id: None,
    };
    let all = [
        change(3, "q_learner.temperature", serde_json::json!(0.05)),
        change(5, "learning.frozen", serde_json::json!(true)),
        change(4, "sensory_map.neural_gas.d_min", serde_json::json!(0.1)),
    ];
    let mut t = with_changes(&all);
    let now = Instant::now();
    let temps: Vec<f32> = (1..=6)
        .map(|s| {
            t.process(&percept(s, BodyKind::SIM), now)
                .unwrap()
                .temperature
        })
        .collect();
    // T0 = 0.5, rate 0.999; 0.05 from step 3 (two learning steps taken), annealing on
    // from it; frozen from step 5: T holds.
    assert_eq!(temps[..2], [0.5, 0.5 * 0.999]);
    assert_eq!(temps[2], 0.05);
    assert_eq!(temps[3], 0.05 * 0.999);
    assert_eq!(temps[4], temps[5]);
    assert_eq!(t.progress(), Some((6, false)));
    let live = t.state().unwrap().live;
    let keys: Vec<(&str, u64)> = live
        .iter()
        .map(|a| (a.change.key.as_str(), a.from))
        .collect();
    assert_eq!(keys, [("q_learner.temperature", 2), ("learning.frozen", 4)]);
}

#[test]
fn an_operators_fresh_command_is_executed_and_learnt_then_the_learner_takes_over() {
    let task = QTask::with(
        MotorMap::new(QLearnerSpec::default(), 7),
        Learning::default(),
        Live::new(&[], LIVE, None),
    );
    let mut t = task.teleoperated(Teleoperation::new(None, Events::offline("q-learner")));
    let t0 = Instant::now();
    let ms = Duration::from_millis;
    let cmd = |action, hold_ms| Teleop {
        number: 0,
        stamp_ns: 0,
        action,
        hold_ms,
        from_pid: 42,
    };
    // Backward held 300 ms from t0: steps decided within it go backward.
    t.teleop.as_mut().unwrap().take(cmd(3, 300), t0, 0);
    for (step, at) in [(1, 0), (2, 100), (3, 299)] {
        let a = t
            .process(&percept(step, BodyKind::SIM), t0 + ms(at))
            .unwrap();
        assert_eq!(a.action, 3, "step {step}");
    }
    // Step 2 closed step 1's backward move: R = -0.8 (eq. 5), learnt.
    // At 300 ms the hold is over: the learner chooses again (not forced backward).
    let after = t.process(&percept(4, BodyKind::SIM), t0 + ms(300)).unwrap();
    assert_eq!(after.closed, Flag::YES);
    assert!((after.closed_reward + 0.8).abs() < 1e-6);
    let op = t.teleop.as_ref().unwrap();
    assert_eq!(op.steps, 3);
    let said: Vec<String> = op
        .events
        .kept()
        .iter()
        .map(|e| e.text().to_string())
        .collect();
    assert_eq!(
        said,
        [
            "teleoperated by pid 42 from step 1",
            "back to the learner at step 4 (3 steps teleoperated so far)"
        ]
    );
    // A command of no move is refused and changes nothing; the hold is capped at 2 s.
    t.teleop
        .as_mut()
        .unwrap()
        .take(cmd(9, 100), t0 + ms(400), 4);
    assert!(t.teleop.as_ref().unwrap().latest.unwrap().0.action == 3);
    t.teleop
        .as_mut()
        .unwrap()
        .take(cmd(0, 60_000), t0 + ms(500), 4);
    assert_eq!(
        t.process(&percept(5, BodyKind::SIM), t0 + ms(2499))
            .unwrap()
            .action,
        0
    );
    assert_eq!(t.teleop.as_mut().unwrap().action(t0 + ms(2500), 6), None);
}

fn percept(step: u64, body: BodyKind) -> Percept {
    let frame = SensorFrame {
        step,
        stamp_ns: step * 1_000_000,
        body,
        robot: 0,
        collided: Flag::NO,
        sensors: 3,
        ranges: padded([1.0; 3]),
        raw: [0; 8],
        pose: [0.0; 3],
    };
    let mut p = Percept::new(&frame, 3, 0.1, 10);
    p.push_activation(3, 1.0);
    p
}

#[test]
fn a_transition_closes_on_the_next_step_of_the_same_body_only() {
    let mut t = task();
    let now = Instant::now();
    let closed = |t: &mut QTask, step, src| t.process(&percept(step, src), now).unwrap().closed;
    assert_eq!(closed(&mut t, 10, BodyKind::SIM), Flag::NO);
    // The next step of the same body closes (and learns) the pending transition.
    assert_eq!(closed(&mut t, 11, BodyKind::SIM), Flag::YES);
    assert_eq!(t.progress(), Some((11, true)));
    // A swap: the first step of another body closes nothing, so no Q update spans it.
    assert_eq!(closed(&mut t, 12, BodyKind::KHEPERA), Flag::NO);
    assert_eq!(closed(&mut t, 13, BodyKind::KHEPERA), Flag::YES);
    // A gap (a lost step, a restart) closes nothing either.
    assert_eq!(closed(&mut t, 20, BodyKind::KHEPERA), Flag::NO);
    // The same percept again gets the same answer and learns nothing twice.
    let again = t.process(&percept(20, BodyKind::KHEPERA), now).unwrap();
    assert_eq!(Some(again), t.answer[0]);
    assert_eq!(t.progress(), Some((20, false)));
}

#[test]
fn each_robot_of_a_fleet_closes_its_own_transition_and_is_answered_as_itself() {
    let mut t = task().fleet(2);
    let now = Instant::now();
    let of = |robot: u32, step: u64| Percept {
        robot,
        ..percept(step, BodyKind::SIM)
    };
    let closed = |t: &mut QTask, p: Percept| t.process(&p, now).unwrap();
    // Step 10 of both robots: nothing pending for either.
    assert_eq!(closed(&mut t, of(0, 10)).closed, Flag::NO);
    assert_eq!(closed(&mut t, of(1, 10)).closed, Flag::NO);
    // Step 11 of each closes its own transition of step 10.
    let a = closed(&mut t, of(0, 11));
    assert_eq!((a.robot, a.closed), (0, Flag::YES));
    let b = closed(&mut t, of(1, 11));
    assert_eq!((b.robot, b.closed), (1, Flag::YES));
    // Robot 1 sends step 11 again: its own answer, not robot 0's.
    assert_eq!(closed(&mut t, of(1, 11)), b);
    // Robot 0 restarted (a gap): its transition ends, robot 1's goes on.
    assert_eq!(closed(&mut t, of(0, 30)).closed, Flag::NO);
    assert_eq!(closed(&mut t, of(1, 12)).closed, Flag::YES);
    // A percept of a robot past the fleet: no answer.
    assert_eq!(t.process(&of(2, 12), now), None);
}

#[test]
fn following_a_log_executes_its_actions_and_learns_nothing_across_a_missing_one() {
    let s = BodyKind::SIM.0;
    // Backward at 1, turn left at 2, nothing at 3 (the recorder missed it), forward at 4.
    let log = ActionLog::from_decisions([(1, s, 3), (2, s, 0), (4, s, 2)]);
    let mut t = task().following(Following::with(log, Events::offline("q-learner")));
    let now = Instant::now();
    let a1 = t.process(&percept(1, BodyKind::SIM), now).unwrap();
    assert_eq!((a1.action, a1.closed), (3, Flag::NO));
    let a2 = t.process(&percept(2, BodyKind::SIM), now).unwrap();
    // The logged backward move closed with R = −0.8 (eq. 5) and was learnt (eq. 7).
    assert_eq!((a2.action, a2.closed), (0, Flag::YES));
    assert!((a2.closed_reward + 0.8).abs() < 1e-6);
    assert!(t.motor.q_row(3)[3] < 0.0, "{:?}", t.motor.q_row(3));
    // Step 3 closes step 2's transition; its own action is the learner's, not learnt.
    let a3 = t.process(&percept(3, BodyKind::SIM), now).unwrap();
    assert_eq!(a3.closed, Flag::YES);
    let a4 = t.process(&percept(4, BodyKind::SIM), now).unwrap();
    assert_eq!((a4.action, a4.closed), (2, Flag::NO));
    let l = t.log.as_ref().unwrap();
    assert_eq!((l.followed, l.missing), (3, 1));
    let warned: Vec<_> = l
        .events
        .kept()
        .iter()
        .map(|e| e.text().to_string())
        .collect();
    assert!(
        warned.iter().any(|w| w.contains("no action for step 3")),
        "{warned:?}"
    );
}

#[test]
fn the_changes_a_percept_carries_are_applied_once() {
    let mut t = task();
    let now = Instant::now();
    t.process(&percept(1, BodyKind::SIM), now);
    // Percept 2 says: neuron 7 inserted between 3 and 5, then neuron 3 removed.
    let mut p = percept(2, BodyKind::SIM);
    p.changes[0] = MapChange::Inserted {
        id: 7,
        parents: [3, 5],
    }
    .into();
    p.changes[1] = MapChange::Removed { id: 3 }.into();
    p.n_changes = 2;
    t.process(&p, now);
    let ids: Vec<u32> = t.motor.q_rows().iter().map(|r| r.0).collect();
    assert_eq!(ids, [7], "3 removed, 7 made from 3 and 5 before that");
    // The same percept again (a resend) applies nothing twice.
    t.motor.apply(MapChange::Removed { id: 7 });
    t.process(&p, now);
    assert!(t.motor.q_rows().is_empty());
}
