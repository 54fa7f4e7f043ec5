//! The schedule's checks on tables made here (the owners' own tables are tested in their
//! crates and, whole, by the launcher's and the in-process runner's tests).

use super::*;
use serde_json::json;

/// A table of one live number `gain` in [0, 1] and one fixed `size`.
const GAIN: LiveTable = LiveTable {
    name: "amp",
    read: |config| {
        Ok(config
            .get("amp")
            .cloned()
            .unwrap_or(json!({"gain": 0.5, "size": 3})))
    },
    changed: |table, key, value| match key {
        "gain" => match value.as_f64() {
            Some(g) if (0.0..=1.0).contains(&g) => {
                let mut t = table.clone();
                t["gain"] = value.clone();
                Ok(t)
            }
            _ => Err(format!("amp.gain = {value}: must be in [0, 1]")),
        },
        "size" => Err(not_live("amp.size", "it is fixed for a run")),
        _ => Err(format!("amp.{key}: no such key")),
    },
};

fn change(at: u64, key: &str, value: Value) -> ChangeSpec {
    ChangeSpec {
        at,
        set: BTreeMap::from([(key.to_string(), value)]),
        id: None,
    }
}

fn check(
    config: &Map<String, Value>,
    nodes: &BTreeMap<String, BTreeMap<String, Value>>,
    schedule: &[ChangeSpec],
) -> Result<Tables, (usize, String)> {
    Owners {
        tables: vec![GAIN, RATE, LEARNING],
        config,
        nodes,
    }
    .after(schedule)
}

#[test]
fn changes_apply_in_step_order_each_checked_after_those_before_it() {
    let config = Map::new();
    let none = BTreeMap::new();
    let t = check(
        &config,
        &none,
        &[
            change(20, "amp.gain", json!(0.9)),
            change(10, "amp.gain", json!(0.1)),
        ],
    )
    .unwrap();
    // The later step's value is the one that holds after them all.
    assert_eq!(t["amp"]["gain"], json!(0.9));
    assert_eq!(t["learning"]["frozen"], json!(false));
    assert_eq!(t["rate_hz"], Value::Null, "lockstep: no pace");
    let frozen = check(&config, &none, &[change(5, "learning.frozen", json!(true))]).unwrap();
    assert_eq!(frozen["learning"]["frozen"], json!(true));
}

#[test]
fn each_refusal_names_the_change_at_fault_and_says_why() {
    let config = Map::new();
    let none = BTreeMap::new();
    let at = |s: &[ChangeSpec]| check(&config, &none, s).unwrap_err();
    let ok = change(5, "amp.gain", json!(0.2));
    assert_eq!(
        at(&[ok.clone(), change(7, "amp.gain", json!(2))]),
        (
            1,
            "[[change]] at = 7: amp.gain = 2: must be in [0, 1]".into()
        )
    );
    assert_eq!(
        at(&[change(3, "amp.size", json!(4))]).1,
        "[[change]] at = 3: amp.size cannot change live: it is fixed for a run"
    );
    assert_eq!(
        at(&[ok.clone(), ok.clone()]),
        (1, "two changes of amp.gain at step 5; keep one".into())
    );
    assert_eq!(
        at(&[change(0, "amp.gain", json!(0.1))]).1,
        "[[change]] at = 0: steps count from 1"
    );
    assert!(
        at(&[change(3, "amp", json!({"gain": 0.1}))])
            .1
            .contains("amp is a table: write each key whole")
    );
    assert_eq!(
        at(&[change(3, "motor.speed_cm_s", json!(2))]).1,
        "[[change]] at = 3: motor.speed_cm_s does not change live: the live keys are those of amp, rate_hz, learning"
    );
    assert!(
        at(&[change(3, "amp.gain", Value::Null)])
            .1
            .contains("nan or inf")
    );
    assert!(
        at(&[change(3, "rate_hz", json!(10))])
            .1
            .contains("this one runs in lockstep")
    );
    assert!(
        at(&[change(3, "learning.scheme", json!("sequential"))])
            .1
            .contains("cannot change live")
    );
    let many: Vec<ChangeSpec> = (1..=MAX_CHANGES as u64 + 1)
        .map(|s| change(s, "amp.gain", json!(0.1)))
        .collect();
    assert!(at(&many).1.contains("at most 10000 in one config"));
}

#[test]
fn a_realtime_graph_changes_its_pace_in_range_and_a_node_its_declared_keys() {
    let config: Map<String, Value> = serde_json::from_value(json!({"mode": "realtime"})).unwrap();
    let nodes = BTreeMap::from([(
        "policy".to_string(),
        BTreeMap::from([
            ("gain".to_string(), json!(2)),
            ("mode".to_string(), json!("a")),
        ]),
    )]);
    let t = check(
        &config,
        &nodes,
        &[
            change(4, "rate_hz", json!(50)),
            change(4, "policy.gain", json!(3.5)),
        ],
    )
    .unwrap();
    assert_eq!(t["rate_hz"], json!(50.0));
    assert_eq!(t["policy"]["gain"], json!(3.5));
    let e = check(&config, &nodes, &[change(4, "rate_hz", json!(5000))])
        .unwrap_err()
        .1;
    assert!(e.contains("rate_hz"), "{e}");
    let e = check(&config, &nodes, &[change(4, "policy.gain", json!("fast"))])
        .unwrap_err()
        .1;
    assert!(
        e.ends_with("policy.gain = \"fast\": the node declared a number (2)"),
        "{e}"
    );
    let e = check(&config, &nodes, &[change(4, "policy.offset", json!(1))])
        .unwrap_err()
        .1;
    assert!(
        e.ends_with("policy.offset: no such key (the node declares gain, mode)"),
        "{e}"
    );
}

#[test]
fn the_live_keys_are_the_leaves_that_change_and_the_keys_of_the_nodes() {
    let config: Map<String, Value> = serde_json::from_value(json!({"mode": "realtime"})).unwrap();
    let nodes = BTreeMap::from([(
        "policy".to_string(),
        BTreeMap::from([("gain".to_string(), json!(2))]),
    )]);
    let owners = Owners {
        tables: vec![GAIN, RATE, LEARNING],
        config: &config,
        nodes: &nodes,
    };
    let keys = owners.keys(&owners.read().unwrap());
    let names: Vec<&str> = keys.iter().map(|(k, _)| k.as_str()).collect();
    for k in [
        "amp.gain",
        "rate_hz",
        "learning.frozen",
        "learning.sensory",
        "policy.gain",
    ] {
        assert!(names.contains(&k), "{k} missing from {names:?}");
    }
    for k in ["amp.size", "learning.scheme", "amp", "learning"] {
        assert!(!names.contains(&k), "{k} in {names:?}");
    }
}
