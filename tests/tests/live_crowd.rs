//! Live changes under load: a crowd of `somnav set` asked at once of a held graph, each
//! answered, applied at its step and recorded once.

use somnav_node::payload::{LiveChange, LiveKind};
use somnav_tests::{Pause, RUN_LIMIT, config_with, graph_name, launch, scratch, somnav};
use std::ffi::OsString;

#[test]
fn a_crowd_of_changes_asked_at_once_is_each_answered_and_recorded_once() {
    // 200 `somnav set`, 50 at a time, on a graph held at step 300, each due at a step of its
    // own: every one answered (none met an iceoryx2 limit: 72 of them had), and each applied
    // change once in `changes.csv` and in the raw recording — though their APPLIED answers
    // come one a step, faster than the launcher's inbox holds them (16 rows of 1 000 were lost).
    let dir = scratch("live-crowd");
    let graph = graph_name("livecrowd");
    let cfg = config_with(&dir, "mode = \"lockstep\"", "");
    let raw = dir.join("raw");
    let pause = Pause::new(&dir, 300);
    let mut args: Vec<OsString> = ["--steps", "800", "--seed", "4", "--no-record"]
        .map(Into::into)
        .to_vec();
    args.extend(["--raw".into(), raw.clone().into()]);
    args.extend(pause.args());
    let child = launch(&cfg, &graph, &dir, &args);
    pause.reached(&graph);
    const N: u64 = 200;
    // As the config writes it back (the shortest form: 0.1, 0.101 …).
    let value = |i: u64| format!("{}", (100 + i) as f64 / 1000.0);
    for wave in 0..4 {
        let asks: Vec<(u64, std::process::Child)> = (wave * 50..(wave + 1) * 50)
            .map(|i| {
                let c = somnav()
                    .args(["set", "q_learner.alpha", &value(i), "--at"])
                    .arg((302 + i).to_string())
                    .args(["--graph", &graph])
                    .stdout(std::process::Stdio::piped())
                    .stderr(std::process::Stdio::piped())
                    .spawn()
                    .unwrap();
                (i, c)
            })
            .collect();
        for (i, c) in asks {
            let out = c.wait_with_output().unwrap();
            let said = format!(
                "{}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            assert!(out.status.success(), "set {i}: {said}");
            assert!(
                said.contains(&format!("queued: applies from step {}", 302 + i)),
                "set {i}: {said}"
            );
        }
    }
    pause.release();
    let (status, err) = child.wait_within(RUN_LIMIT);
    assert!(status.success(), "{status}: {err}");
    assert!(!err.contains("is missing"), "{err}");
    let text = std::fs::read_to_string(dir.join("changes.csv")).unwrap();
    let rows: Vec<(u64, String)> = text
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[2].to_string())
        })
        .collect();
    let mut sorted = rows.clone();
    sorted.sort();
    let want: Vec<(u64, String)> = (0..N).map(|i| (302 + i, value(i))).collect();
    assert_eq!(sorted, want, "{text}");
    // The raw recording holds each applied change once (an owner asked again answers with
    // the step it applied from, under the same id).
    let mut notes = Vec::new();
    let msgs = somnav_node::raw::read_topic::<LiveChange>(&raw, &graph, &mut notes).unwrap();
    let mut applied: Vec<(u64, u64)> = msgs
        .iter()
        .filter(|m| m.kind == LiveKind::APPLIED)
        .map(|m| (m.step, m.id))
        .collect();
    applied.sort_unstable();
    applied.dedup();
    let steps: Vec<u64> = applied.iter().map(|(s, _)| *s).collect();
    assert_eq!(steps, (302..302 + N).collect::<Vec<_>>(), "{notes:?}");
}
