//! Bad raw recordings are refused by name, each by `raw info` and by a replay: another
//! layout version, another service's file, garbage, a torn end (left out, the rest read), a
//! damaged record, an edited step, a copied or a removed file, no recording at all; and a
//! replay config that differs, or follows a log it cannot, is named with the fix.

use somnav_tests::raw_cli::{info_line, raw_info, record_sim, text};
use somnav_tests::{graph_name, replay_to as replay, scratch, somnav};
use std::path::PathBuf;

#[test]
fn bad_raw_recordings_are_refused_by_name_and_a_torn_end_is_left_out() {
    let dir = scratch("raw-bad");
    record_sim(&dir, &graph_name("raw-bad"), 300, &[]);
    let rawdir = dir.join("raw");
    let copy = |name: &str| -> PathBuf {
        let d = dir.join(name);
        std::fs::create_dir_all(&d).unwrap();
        for e in std::fs::read_dir(&rawdir).unwrap().flatten() {
            if e.path().is_file() {
                std::fs::copy(e.path(), d.join(e.file_name())).unwrap();
            }
        }
        d
    };
    // Another layout version.
    let old = copy("old");
    let meta = std::fs::read_to_string(old.join("raw.toml")).unwrap();
    let v = somnav_node::payload::LAYOUT_VERSION;
    std::fs::write(
        old.join("raw.toml"),
        meta.replace(&format!("layout_version = {v}"), "layout_version = 1"),
    )
    .unwrap();
    let (ok, err) = replay(&old, &dir.join("o"), &graph_name("raw-old"), &[]);
    assert!(
        !ok && err.contains("raw.toml") && err.contains("holds payload layout 1"),
        "{err}"
    );
    assert_eq!(raw_info(&old).0, Some(2));
    // A file of another service where the frames should be.
    let mixed = copy("mixed");
    std::fs::copy(mixed.join("action.iox2"), mixed.join("sensor_frame.iox2")).unwrap();
    let (ok, err) = replay(&mixed, &dir.join("m"), &graph_name("raw-mixed"), &[]);
    assert!(
        !ok && err.contains("sensor_frame.iox2") && err.contains("holds service"),
        "{err}"
    );
    // Garbage in a file: raw info names it, reads the others, exits 1.
    let junk = copy("junk");
    std::fs::write(junk.join("percept.iox2"), "not a record file\n").unwrap();
    let (code, info) = raw_info(&junk);
    assert_eq!(code, Some(1), "{info}");
    assert!(
        info.contains("percept.iox2") && info.contains("is no iceoryx2 record file"),
        "{info}"
    );
    assert!(
        info_line(&info, "sensor_frame").contains("steps 1..=301"),
        "{info}"
    );
    // A torn last frame (a recorder killed mid-write): left out, said so, the rest replays.
    let torn = copy("torn");
    let f = torn.join("sensor_frame.iox2");
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() - 40]).unwrap();
    let (code, info) = raw_info(&torn);
    assert_eq!(code, Some(0), "{info}");
    assert!(
        info_line(&info, "sensor_frame").contains("torn last record"),
        "{info}"
    );
    let (ok, err) = replay(&torn, &dir.join("t"), &graph_name("raw-torn"), &[]);
    assert!(ok, "{err}");
    assert!(err.contains("its last record is torn"), "{err}");
    assert!(err.contains("300 frames fed (steps 1..=300)"), "{err}");
    // A record damaged in the middle (one byte that is no hex): the records before it are
    // read and the damage named (exit 1), and the replay feeds them and ends there, saying so.
    let damaged = copy("damaged");
    let f = damaged.join("sensor_frame.iox2");
    let text_of = std::fs::read_to_string(&f).unwrap();
    let at = text_of.match_indices("\npayload:  ").nth(149).unwrap().0 + "\npayload:  ".len();
    std::fs::write(&f, format!("{}z{}", &text_of[..at], &text_of[at + 1..])).unwrap();
    let (code, info) = raw_info(&damaged);
    assert_eq!(code, Some(1), "{info}");
    assert!(
        info_line(&info, "sensor_frame").contains("149 records")
            && info.contains("sensor_frame.iox2: record 150 (byte ")
            && info.contains("not hex bytes; the 149 records before it are read"),
        "{info}"
    );
    let (ok, err) = replay(&damaged, &dir.join("d"), &graph_name("raw-damaged"), &[]);
    assert!(ok, "{err}");
    assert!(
        err.contains("record 150 (byte ") && err.contains("149 frames fed"),
        "{err}"
    );
    // A frame's step edited from 150 to 5 000: the steps jump ahead and back, which no run
    // does: named as damage (exit 1), not read as steps the recorder missed.
    let edited = copy("edited");
    let f = edited.join("sensor_frame.iox2");
    let text_of = std::fs::read_to_string(&f).unwrap();
    let at = text_of.match_indices("\npayload:  ").nth(149).unwrap().0 + "\npayload:  ".len();
    assert!(
        text_of[at..].starts_with("96 00 00 00 00 00 00 00 "),
        "not step 150"
    );
    std::fs::write(
        &f,
        format!(
            "{}88 13 00 00 00 00 00 00 {}",
            &text_of[..at],
            &text_of[at + 24..]
        ),
    )
    .unwrap();
    let (code, info) = raw_info(&edited);
    assert_eq!(code, Some(1), "{info}");
    assert!(
        info.contains("sensor_frame.iox2: record 151: step 151 comes after step 5000")
            && info.contains("damaged"),
        "{info}"
    );
    // A copy of a file under another name, and a file removed: named, exit 1, and the copy
    // neither listed nor exported twice.
    let odd = copy("odd");
    std::fs::copy(odd.join("action.iox2"), odd.join("action-copy.iox2")).unwrap();
    std::fs::remove_file(odd.join("teleop.iox2")).unwrap();
    let (code, info) = raw_info(&odd);
    assert_eq!(code, Some(1), "{info}");
    assert!(
        info.contains("action-copy.iox2: holds topic 'action'")
            && info.contains("a copy put here under another name")
            && info.contains("teleop.iox2: is missing"),
        "{info}"
    );
    assert_eq!(info.matches("\n  action ").count(), 1, "{info}");
    // Not a recording at all.
    let (code, info) = raw_info(&dir.join("state"));
    assert_eq!(code, Some(2), "{info}");
    assert!(info.contains("raw.toml: is missing"), "{info}");
    // A replay config written by hand with another map: a warning naming what differs.
    let cfg = dir.join("mine.toml");
    std::fs::write(
        &cfg,
        somnav_tests::config_text("sim.toml").replace("neural_gas", "kohonen")
            + &format!("\n[replay]\nraw = {:?}\n", rawdir.display().to_string()),
    )
    .unwrap();
    let text_cfg = std::fs::read_to_string(&cfg).unwrap().replace(
        "mode = \"lockstep\"",
        "mode = \"lockstep\"\nbody = \"replay\"",
    );
    std::fs::write(&cfg, text_cfg).unwrap();
    let out = somnav()
        .arg("run")
        .arg(&cfg)
        .args(["--no-record", "--graph", &graph_name("raw-mine")])
        .arg("--state-dir")
        .arg(dir.join("mine-state"))
        .output()
        .unwrap();
    let (_, err) = text(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("differs from the recorded run's config") && err.contains("[sensory_map]"),
        "{err}"
    );
    assert!(
        err.contains("the replay diverges from the recorded run at step"),
        "{err}"
    );
    // Following the log of a recording without actions: refused by `somnav check`, naming
    // the config line and the fix; `--learners` without `--follow log` is refused too.
    let mute = copy("mute");
    std::fs::remove_file(mute.join("action.iox2")).unwrap();
    let follow = dir.join("follow.toml");
    std::fs::write(
        &follow,
        std::fs::read_to_string(&cfg).unwrap().replace(
            &format!("raw = {:?}", rawdir.display().to_string()),
            &format!("raw = {:?}\nfollow = \"log\"", mute.display().to_string()),
        ),
    )
    .unwrap();
    let out = somnav().arg("check").arg(&follow).output().unwrap();
    let (o, e) = text(&out);
    assert_eq!(out.status.code(), Some(2), "{o}{e}");
    assert!(
        format!("{o}{e}").contains("follow.toml")
            && format!("{o}{e}").contains("holds no actions (action.iox2)")
            && format!("{o}{e}").contains("follow = \"graph\""),
        "{o}{e}"
    );
    let (ok, err) = replay(
        &rawdir,
        &dir.join("l"),
        &graph_name("raw-learners"),
        &["--learners", cfg.to_str().unwrap()],
    );
    assert!(
        !ok && err.contains("--learners needs --follow log"),
        "{err}"
    );
}
