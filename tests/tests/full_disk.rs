//! A full disk never loses what was learnt, and never tears a recording: the state folder,
//! the Rerun recording and the raw recording each filled on a small tmpfs during a run.

use somnav_tests::{Pause, Table, graph_name, scratch, somnav};
use std::path::Path;

/// A tmpfs of `kib` KiB mounted at `dir`, unmounted when dropped; `None`, with the reason
/// printed, where this test cannot mount one (not root).
struct SmallDisk(std::path::PathBuf);

impl SmallDisk {
    fn mount(dir: &Path, kib: u32) -> Option<SmallDisk> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs"])
            .arg(dir)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("skipped: cannot mount a small tmpfs here (needs root)");
            return None;
        }
        Some(SmallDisk(dir.to_path_buf()))
    }

    /// Fills it: writes until the disk is full.
    fn fill(&self) {
        use std::io::Write;
        let mut f = std::fs::File::create(self.0.join("filler")).unwrap();
        let block = [0u8; 4096];
        while f.write_all(&block).and_then(|()| f.sync_all()).is_ok() {}
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_state_folder_that_fills_up_keeps_its_last_good_checkpoints_and_fails_the_run_saying_where() {
    let dir = scratch("full-state");
    let state = dir.join("state");
    let Some(disk) = SmallDisk::mount(&state, 512) else {
        return;
    };
    // Checkpoints every 500 steps; held at step 1200 while the disk is filled.
    let pause = Pause::new(&dir, 1200);
    let graph = graph_name("full-state");
    let run = somnav_tests::Launched::start(
        somnav()
            .args([
                "run",
                "config/sim.toml",
                "--seed",
                "7",
                "--steps",
                "2000",
                "--no-record",
            ])
            .args(["--graph", &graph, "--out"])
            .arg(&dir)
            .arg("--state-dir")
            .arg(&state)
            .args(pause.args()),
    );
    pause.reached(&graph);
    disk.fill();
    pause.release();
    let (status, err) = run.wait_within(somnav_tests::RUN_LIMIT);
    assert_eq!(status.code(), Some(1), "{err}");
    for kind in ["sensory_map", "q_learner"] {
        let file = state.join(format!("{kind}.json"));
        let name = kind.replace('_', "-");
        // Its line may follow the progress line's last refresh on the same line.
        let says = format!("somnav-{name}: error: the learning up to step ");
        let said = err
            .split(['\n', '\r'])
            .find_map(|l| l.find(&says).map(|i| &l[i..]))
            .unwrap_or_else(|| panic!("{kind} did not say its learning is lost: {err}"));
        assert!(
            said.contains("is not saved (")
                && said.contains("No space left on device")
                && said.ends_with(&format!(
                    "the last good checkpoint, of step 1000, is {}",
                    file.display()
                )),
            "{said}"
        );
        // Whole, of step 1000: never torn, never emptied.
        let text = std::fs::read_to_string(&file).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["step"], 1000, "{kind}");
    }
    let left: Vec<_> = std::fs::read_dir(&state)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(left.is_empty(), "temporaries left: {left:?}");
    // The metrics (on a healthy disk) hold every step.
    let t = Table::parse(&std::fs::read_to_string(dir.join("metrics.csv")).unwrap());
    t.assert_covers(1, 2000);
}

#[test]
fn recordings_whose_disks_fill_stop_whole_and_the_graph_goes_on_learning() {
    let dir = scratch("full-rrd");
    // 20 MiB each, less the 16 a recording keeps free: the Rerun recording stops near 4 MiB,
    // about step 9 000 of the 20 000 (8.7 MB recorded whole); the raw one near step 300.
    let Some(_disk) = SmallDisk::mount(&dir.join("disk"), 20 << 10) else {
        return;
    };
    let Some(_raw_disk) = SmallDisk::mount(&dir.join("raw-disk"), 20 << 10) else {
        return;
    };
    let rrd = dir.join("disk/run.rrd");
    let raw = dir.join("raw-disk/raw");
    let run = somnav_tests::Launched::start(
        somnav()
            .args(["run", "config/sim.toml", "--seed", "7", "--steps", "20000"])
            .arg("--record")
            .arg(&rrd)
            .arg("--raw")
            .arg(&raw)
            .arg("--out")
            .arg(&dir)
            .arg("--state-dir")
            .arg(dir.join("state")),
    );
    let (status, err) = run.wait_within(somnav_tests::RUN_LIMIT);
    assert!(status.success(), "{err}");
    // The step a recording said it stopped at (`… recording stops at step N, …`).
    let stop_of = |what: &str| -> u64 {
        err.split(&format!("the {what} stops at step "))
            .nth(1)
            .and_then(|r| r.split(',').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no stop of the {what} said: {err}"))
    };
    let stopped = stop_of("recording");
    assert!((1000..20000).contains(&stopped), "{err}");
    // Exact counts: every step up to the last frame the logger saw is recorded or missed.
    // (The launcher waits for it to see step 20 000; the frame of 20 001 may come later.)
    let (missed, to): (u64, u64) = err
        .split(&format!(
            "recorded the frames of {stopped} steps and missed "
        ))
        .nth(1)
        .and_then(|r| {
            let (m, rest) = r.split_once(" (to step ")?;
            Some((m.parse().ok()?, rest.split(')').next()?.parse().ok()?))
        })
        .unwrap_or_else(|| panic!("no counts of the logger: {err}"));
    assert!((20000..=20001).contains(&to), "{err}");
    assert_eq!(stopped + missed, to, "{err}");
    // Whole (the stock tools read it to its end), and exactly the steps up to the stop.
    let (ok, said) = somnav_tests::rerun_rrd(&["verify"], &rrd);
    assert!(ok, "{said}");
    let steps: Vec<u64> = somnav_tests::rrd_script("rrd_poses.py", &rrd)
        .lines()
        .map(|l| l.split('\t').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(steps, (1..=stopped).collect::<Vec<_>>());
    // The raw recording: every file whole, every step up to its stop in each.
    let raw_stop = stop_of("raw recording");
    let info = somnav().args(["raw", "info"]).arg(&raw).output().unwrap();
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(info.status.success(), "{text}");
    assert!(
        text.contains(&format!("steps 1..={raw_stop}: {raw_stop} steps\n"))
            && !text.contains("torn"),
        "{text}"
    );
    // The learning went on: every step, and the checkpoints of the end (of step 20 000, or
    // of 20 001 if the frame after the last move reached the learner before its stop).
    Table::parse(&std::fs::read_to_string(dir.join("metrics.csv")).unwrap())
        .assert_covers(1, 20000);
    for kind in ["sensory_map", "q_learner"] {
        let text = std::fs::read_to_string(dir.join("state").join(format!("{kind}.json"))).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let step = v["step"].as_u64().unwrap();
        assert!((20000..=20001).contains(&step), "{kind}: {step}");
    }
}
