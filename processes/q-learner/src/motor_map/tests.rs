use super::*;
use crate::selection::Annealing;

fn cfg() -> QLearnerSpec {
    QLearnerSpec {
        alpha: 0.5,
        gamma: 0.9,
        q_init: 0.0,
        evaluation: Evaluation::Max,
        selector: Selector::Max,
        temperature: Annealing {
            initial: 1.0,
            rate: 0.5,
            floor: 0.1,
        },
        escape: false,
    }
}

#[test]
fn eq7_8_update_by_hand() {
    let mut m = MotorMap::new(cfg(), 1);
    m.row_mut(3)[Action::Forward.index()] = 0.2;
    // R = 0.1, V = 0.5, y = (1.0 for r'=3, 0.5 for r=4), α = 0.5, γ = 0.9:
    // r'=3: 0.2 + 0.5·1.0·(0.1 + 0.45 − 0.2) = 0.375; r=4: 0 + 0.5·0.5·0.55 = 0.1375.
    m.update(Action::Forward, &[(3, 1.0), (4, 0.5)], 0.1, 0.5);
    assert!((m.q_row(3)[2] - 0.375).abs() < 1e-6);
    assert!((m.q_row(4)[2] - 0.1375).abs() < 1e-6);
    // Other actions untouched.
    assert_eq!(m.q_row(3)[0], 0.0);
}

#[test]
fn state_round_trips() {
    let mut m = MotorMap::new(cfg(), 1);
    m.process(0, &[(0, 1.0), (2, 0.5)], false, true);
    m.process(2, &[(2, 1.0)], true, true);
    let st = m.state();
    assert_eq!(st.learning_steps, 2);
    let mut n = MotorMap::new(cfg(), 9);
    n.restore(&st);
    assert_eq!(n.q_rows(), m.q_rows());
    assert_eq!(n.q_rows().len(), 2);
    assert_eq!(n.temperature(), m.temperature());
}

#[test]
fn an_inserted_neuron_starts_from_its_parents_and_a_removed_one_goes() {
    let mut m = MotorMap::new(cfg(), 1);
    *m.row_mut(4) = [0.2, -0.4, 0.8, 0.0];
    *m.row_mut(9) = [0.4, 0.0, 0.2, -0.6];
    // Ids are names, not positions: a new neuron 12 between 4 and 9 takes their mean.
    m.apply(MapChange::Inserted {
        id: 12,
        parents: [4, 9],
    });
    let r = m.q_row(12);
    for (got, want) in r.iter().zip([0.3, -0.2, 0.5, -0.3]) {
        assert!((got - want).abs() < 1e-6, "{r:?}");
    }
    // A parent never seen counts at the initial value (0): 9 and 20 give half of 9's.
    m.apply(MapChange::Inserted {
        id: 13,
        parents: [9, 20],
    });
    assert_eq!(m.q_row(13), [0.2, 0.0, 0.1, -0.3]);
    assert_eq!(m.q_rows().len(), 4, "no row is made for the unseen parent");
    // A removal drops the row (and only it), and the neuron leaves the pending
    // transition: the update that closes it touches only the neurons still there.
    m.process(4, &[(4, 1.0), (9, 0.5)], false, true);
    m.apply(MapChange::Removed { id: 9 });
    assert_eq!(
        m.q_rows().iter().map(|r| r.0).collect::<Vec<_>>(),
        [4, 12, 13]
    );
    m.process(12, &[(12, 1.0)], true, true);
    assert!(!m.q_rows().iter().any(|r| r.0 == 9), "9 was not re-made");
    assert_eq!(m.q_row(9), [0.0; 4]);
}

#[test]
fn eq9_evaluations() {
    for (ev, want) in [
        (Evaluation::Max, 0.4),
        (Evaluation::Min, -0.2),
        (Evaluation::Average, 0.1),
    ] {
        let mut m = MotorMap::new(
            QLearnerSpec {
                evaluation: ev,
                ..cfg()
            },
            1,
        );
        *m.row_mut(7) = [0.4, -0.2, 0.1, 0.1];
        assert!((m.evaluate(7) - want).abs() < 1e-6, "{ev:?}");
    }
}

#[test]
fn process_closes_the_pending_transition_with_eq5() {
    let mut m = MotorMap::new(cfg(), 1);
    *m.row_mut(0) = [0.0, 0.0, 1.0, 0.0];
    // First percept: nothing pending; max selector picks Forward in neuron 0.
    let d = m.process(0, &[(0, 1.0)], false, true);
    assert_eq!(d.action, Action::Forward);
    assert_eq!(d.reward, None);
    // Next percept at neuron 1 (all zero) after a collision: R = −0.9, V = 0:
    // Q(0, F) = 1 + 0.5·(−0.9 + 0 − 1) = 0.05.
    let d = m.process(1, &[(1, 1.0)], true, true);
    assert!((d.reward.unwrap() + 0.9).abs() < 1e-6);
    assert!((m.q_row(0)[2] - 0.05).abs() < 1e-6);
    // Without learning the transition closes but nothing changes.
    let before = m.q_rows();
    m.process(0, &[(0, 1.0)], false, false);
    assert_eq!(m.q_rows(), before);
}

#[test]
fn follow_learns_off_policy_from_the_logged_action_with_eq5_to_9() {
    let mut m = MotorMap::new(
        QLearnerSpec {
            escape: true,
            ..cfg()
        },
        1,
    );
    *m.row_mut(0) = [0.0, 0.0, 1.0, 0.0];
    *m.row_mut(1) = [0.2, 0.0, 0.0, 0.0];
    // The greedy choice in neuron 0 is Forward; the log says Backward was executed.
    let d = m.follow(0, &[(0, 1.0), (1, 0.5)], false, true, Action::Backward);
    assert_eq!((d.action, d.reward), (Action::Backward, None));
    assert_eq!(d.q_values, [0.0, 0.0, 1.0, 0.0]);
    // x' = neuron 1, no collision: R = −0.8 (eq. 5), V = max Q(1, ·) = 0.2 (eq. 9), so
    // Q(0, B) = 0 + 0.5·1.0·(−0.8 + 0.9·0.2 − 0) = −0.31 and
    // Q(1, B) = 0 + 0.5·0.5·(−0.62 − 0) = −0.155 (eq. 7-8).
    let d = m.follow(1, &[(1, 1.0)], false, true, Action::TurnLeft);
    assert!((d.reward.unwrap() + 0.8).abs() < 1e-6);
    assert!((m.q_row(0)[3] + 0.31).abs() < 1e-6, "{:?}", m.q_row(0));
    assert!((m.q_row(1)[3] + 0.155).abs() < 1e-6, "{:?}", m.q_row(1));
    assert_eq!(d.action, Action::TurnLeft);
    // The escape rule masks nothing the log did: after a collided turn left, the log's
    // turn right (the undoing turn the rule forbids) is what is kept.
    let d = m.follow(1, &[(1, 1.0)], true, true, Action::TurnRight);
    assert_eq!(d.action, Action::TurnRight);
    // Three learning steps annealed T three times (1.0 · 0.5³), as chosen ones would.
    assert_eq!(m.temperature(), 0.125);
}

#[test]
fn end_transition_prevents_an_update_across_a_discontinuity() {
    let mut m = MotorMap::new(cfg(), 1);
    m.process(0, &[(0, 1.0)], false, true);
    m.end_transition();
    let d = m.process(1, &[(1, 1.0)], true, true);
    assert_eq!(d.reward, None);
    assert!(
        m.q_rows()
            .iter()
            .all(|(_, row)| row.iter().all(|&v| v == 0.0))
    );
}

#[test]
fn each_robot_of_a_fleet_closes_its_own_transition_in_the_shared_q_values() {
    let mut m = MotorMap::new(cfg(), 1);
    *m.row_mut(0) = [0.0, 0.0, 1.0, 0.0];
    *m.row_mut(5) = [0.0, 0.0, 0.0, 1.0];
    // Robot 0 in neuron 0 takes Forward (max), robot 1 in neuron 5 Backward: two pending.
    m.seat(0);
    assert_eq!(
        m.process(0, &[(0, 1.0)], false, true).action,
        Action::Forward
    );
    m.seat(1);
    assert_eq!(
        m.process(5, &[(5, 1.0)], false, true).action,
        Action::Backward
    );
    // Robot 0's move collided, it is now in neuron 7 (all zero): R = −0.9, V = 0,
    // Q(0, F) = 1 + 0.5·(−0.9 − 1) = 0.05; robot 1's transition is untouched.
    m.seat(0);
    let d = m.process(7, &[(7, 1.0)], true, true);
    assert!((d.reward.unwrap() + 0.9).abs() < 1e-6);
    assert!((m.q_row(0)[2] - 0.05).abs() < 1e-6);
    assert_eq!(m.q_row(5), [0.0, 0.0, 0.0, 1.0]);
    // Robot 1 went back freely into neuron 0, whose best is now 0.05: R = −0.8,
    // V = 0.05, Q(5, B) = 1 + 0.5·(−0.8 + 0.9·0.05 − 1) = 0.1225.
    m.seat(1);
    let d = m.process(0, &[(0, 1.0)], false, true);
    assert!((d.reward.unwrap() + 0.8).abs() < 1e-6);
    assert!((m.q_row(5)[3] - 0.1225).abs() < 1e-6, "{:?}", m.q_row(5));
    // Four learning steps of the shared clock, one per percept of either robot.
    assert_eq!(m.learning_steps(), 4);
    // A swap of robot 1 ends its transition alone.
    m.end_transition();
    m.seat(0);
    assert!(m.process(0, &[(0, 1.0)], false, true).reward.is_some());
    m.seat(1);
    assert_eq!(m.process(0, &[(0, 1.0)], false, true).reward, None);
}

#[test]
fn temperature_anneals_only_while_learning() {
    let mut m = MotorMap::new(
        QLearnerSpec {
            selector: Selector::Boltzmann,
            ..cfg()
        },
        1,
    );
    assert_eq!(m.process(0, &[(0, 1.0)], false, false).temperature, 1.0);
    assert_eq!(m.process(0, &[(0, 1.0)], false, true).temperature, 1.0);
    assert_eq!(m.process(0, &[(0, 1.0)], false, true).temperature, 0.5);
    assert_eq!(m.temperature(), 0.25);
}

#[test]
fn a_temperature_set_live_anneals_on_from_its_value() {
    let mut m = MotorMap::new(
        QLearnerSpec {
            selector: Selector::Boltzmann,
            ..cfg()
        },
        1,
    );
    for _ in 0..2 {
        m.process(0, &[(0, 1.0)], false, true);
    }
    // T0 = 1, rate 0.5: T(2) = 0.25.
    assert_eq!((m.learning_steps(), m.temperature()), (2, 0.25));
    m.set("temperature", &serde_json::json!(0.8), 2).unwrap();
    assert_eq!(m.temperature(), 0.8);
    m.process(0, &[(0, 1.0)], false, true);
    // One learning step later: 0.8 · 0.5.
    assert_eq!(m.temperature(), 0.4);
    // Then down to the floor in force, 0.1.
    for _ in 0..5 {
        m.process(0, &[(0, 1.0)], false, true);
    }
    assert_eq!(m.temperature(), 0.1);
    // A refusal changes nothing.
    assert!(m.set("temperature", &serde_json::json!(-1.0), 8).is_err());
    assert_eq!(m.temperature(), 0.1);
    m.set("selector", &serde_json::json!("max"), 8).unwrap();
    assert_eq!(
        (m.selector(), m.config().selector),
        (Selector::Max, Selector::Max)
    );
}

#[test]
fn boltzmann_choice_is_seeded() {
    let c = QLearnerSpec {
        selector: Selector::Boltzmann,
        ..cfg()
    };
    let run = |seed| {
        let mut m = MotorMap::new(c.clone(), seed);
        (0..50)
            .map(|i| m.process(i % 3, &[(i % 3, 1.0)], i % 7 == 0, true).action)
            .collect::<Vec<_>>()
    };
    assert_eq!(run(5), run(5));
    assert_ne!(run(5), run(6));
}

#[test]
fn escape_rule_turns_away_instead_of_repeating_a_collision() {
    let c = QLearnerSpec {
        escape: true,
        ..cfg()
    };
    let mut m = MotorMap::new(c, 1);
    // Greedy prefers Forward, then TurnLeft, then TurnRight, then Backward.
    *m.row_mut(0) = [0.5, 0.4, 0.9, -1.0];
    assert_eq!(
        m.process(0, &[(0, 1.0)], false, false).action,
        Action::Forward
    );
    // Forward collided: masked, so the next best, TurnLeft.
    assert_eq!(
        m.process(0, &[(0, 1.0)], true, false).action,
        Action::TurnLeft
    );
    // After the turn Forward is tried again.
    assert_eq!(
        m.process(0, &[(0, 1.0)], false, false).action,
        Action::Forward
    );
    // It collides again: Forward masked and TurnRight (the reverse turn) too.
    *m.row_mut(0) = [0.4, 0.5, 0.9, -1.0];
    assert_eq!(
        m.process(0, &[(0, 1.0)], true, false).action,
        Action::TurnLeft
    );
    // A successful forward move ends the escape: plain greedy again.
    m.process(0, &[(0, 1.0)], false, false);
    assert_eq!(
        m.process(0, &[(0, 1.0)], false, false).action,
        Action::Forward
    );
    assert_eq!(
        m.process(0, &[(0, 1.0)], false, false).action,
        Action::Forward
    );
}

#[test]
fn escape_rule_never_undoes_the_previous_turn() {
    let c = QLearnerSpec {
        escape: true,
        ..cfg()
    };
    let mut m = MotorMap::new(c, 1);
    // Neuron 0 prefers TurnLeft, neuron 1 TurnRight: plain greedy would swing L, R, L, R.
    *m.row_mut(0) = [0.5, 0.1, 0.2, -1.0];
    *m.row_mut(1) = [0.1, 0.5, 0.3, -1.0];
    assert_eq!(
        m.process(0, &[(0, 1.0)], false, false).action,
        Action::TurnLeft
    );
    // TurnRight would undo it: the next best in neuron 1 is Forward.
    assert_eq!(
        m.process(1, &[(1, 1.0)], false, false).action,
        Action::Forward
    );
    // After a forward move nothing is masked.
    assert_eq!(
        m.process(1, &[(1, 1.0)], false, false).action,
        Action::TurnRight
    );
}

#[test]
fn without_the_escape_rule_a_frozen_greedy_map_repeats_its_collision() {
    let mut m = MotorMap::new(cfg(), 1);
    *m.row_mut(0) = [0.5, 0.4, 0.9, -1.0];
    m.process(0, &[(0, 1.0)], false, false);
    for _ in 0..10 {
        assert_eq!(
            m.process(0, &[(0, 1.0)], true, false).action,
            Action::Forward
        );
    }
}
