use super::*;
use serde_json::json;

#[test]
fn a_change_asked_now_leads_the_newest_step_by_100_ms_of_steps_and_at_least_2() {
    assert_eq!(lead(0.0), 2);
    assert_eq!(lead(20.0), 4);
    assert_eq!(lead(10_000.0), 1002);
}

#[test]
fn the_live_keys_are_the_leaves_that_change_and_the_tables_that_change_whole() {
    // Every declared table at its defaults: the keys are the same whatever their values.
    let (config, nodes) = (serde_json::Map::new(), BTreeMap::new());
    let owners = somnav_node::schedule::Owners {
        tables: crate::declared::live_tables(),
        config: &config,
        nodes: &nodes,
    };
    let keys = owners.keys(&owners.read().unwrap());
    let names: Vec<&str> = keys.iter().map(|(k, _)| k.as_str()).collect();
    for k in [
        "learning.frozen",
        "q_learner.alpha",
        "q_learner.selector",
        "q_learner.temperature",
        "motor.speed_cm_s",
    ] {
        assert!(names.contains(&k), "{k} missing from {names:?}");
    }
    // Not live: the map's kind and size, the scheme, the initial Q-values, the wheels'
    // geometry, a lockstep graph's pace.
    for k in [
        "sensory_map.kind",
        "learning.scheme",
        "q_learner.q_init",
        "motor.turn_deg",
        "rate_hz",
    ] {
        assert!(!names.iter().any(|n| n.starts_with(k)), "{k} in {names:?}");
    }
    assert!(!names.iter().any(|n| n.ends_with(".neurons")), "{names:?}");
    let t = &keys
        .iter()
        .find(|(k, _)| k == "q_learner.temperature")
        .unwrap()
        .1;
    assert_eq!(tidy(&t["rate"]), json!(0.999));
}

#[test]
fn a_live_pace_too_slow_to_answer_the_next_change_is_refused() {
    let pace = |hz: f64| Change {
        at: 10,
        key: "rate_hz".into(),
        value: serde_json::json!(hz),
        id: None,
    };
    // 0.01 Hz: a frame in 100 s, past the launcher's 8 s wait for an answer.
    let e = answerable(&pace(0.01)).unwrap_err();
    assert!(
        e.contains("one frame in 100 s") && e.contains("at least 0.25"),
        "{e}"
    );
    // A frame in 4 s, half the wait: answerable; and any other key is not this rule's.
    assert!(answerable(&pace(0.25)).is_ok());
    assert!(answerable(&pace(20.0)).is_ok());
    let other = Change {
        key: "q_learner.alpha".into(),
        ..pace(0.01)
    };
    assert!(answerable(&other).is_ok());
}

#[test]
fn an_f32_reads_as_written() {
    assert_eq!(tidy(&json!(0.800000011920929)), json!(0.8));
    assert_eq!(
        tidy(&json!({"a": [0.009999999776482582]})),
        json!({"a": [0.01]})
    );
    assert_eq!(tidy(&json!(0.1)), json!(0.1));
    assert_eq!(tidy(&json!(5000)), json!(5000));
}
