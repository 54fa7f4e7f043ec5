//! The `somnav-experiments` command as a user runs it: outputs, determinism, and errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("somnav-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_somnav-experiments"))
        .current_dir(root())
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn same_seed_gives_the_same_csv_byte_for_byte_whatever_the_threads() {
    let (a, b) = (scratch("det-a"), scratch("det-b"));
    let quick = "config/experiments/quick.toml";
    let oa = run(&["run", quick, "--out", a.to_str().unwrap(), "--jobs", "2"]);
    assert!(
        oa.status.success(),
        "{}",
        String::from_utf8_lossy(&oa.stderr)
    );
    let ob = run(&["run", quick, "--out", b.to_str().unwrap(), "--jobs", "1"]);
    assert!(ob.status.success());
    let ca = std::fs::read(a.join("metrics.csv")).unwrap();
    let cb = std::fs::read(b.join("metrics.csv")).unwrap();
    assert_eq!(ca, cb);
    let text = String::from_utf8(ca).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some(
            "step,collisions_100,reward_mean_100,clustering_error_100,forward_frac_100,map_size,condition,seed"
        )
    );
    // 2 conditions x 3 seeds x 2000 steps.
    assert_eq!(lines.clone().count(), 12_000);
    assert!(lines.next().unwrap().starts_with("1,"));
    assert!(text.contains(",ng_sim_T0.5,3\n"));
    let md = std::fs::read_to_string(a.join("summary.md")).unwrap();
    assert!(md.contains("| ng_sim_T0.5 |") && md.contains("| random_w1 |"));
    assert_eq!(md, std::fs::read_to_string(b.join("summary.md")).unwrap());
    // Another seed range gives other numbers.
    let c = scratch("det-c");
    let oc = run(&["run", quick, "--out", c.to_str().unwrap(), "--seeds", "1"]);
    assert!(oc.status.success());
    let cc = std::fs::read_to_string(c.join("metrics.csv")).unwrap();
    assert_eq!(cc.lines().count(), 1 + 2 * 2000);
    let first_seed_rows: Vec<&str> = text.lines().filter(|l| l.ends_with(",1")).collect();
    let cc_rows: Vec<&str> = cc.lines().skip(1).collect();
    assert_eq!(
        first_seed_rows, cc_rows,
        "seed 1 alone equals seed 1 among others"
    );
}

fn expect_error(config: &str, needles: &[&str]) {
    let d = scratch(&format!("err-{}", needles[0].len()));
    let f = d.join("bad.toml");
    std::fs::write(&f, config).unwrap();
    let o = run(&[
        "run",
        f.to_str().unwrap(),
        "--out",
        d.join("out").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    for n in needles {
        assert!(err.contains(n), "stderr lacks {n:?}: {err}");
    }
    assert!(!d.join("out").exists(), "nothing written on a config error");
}

#[test]
fn broken_definitions_exit_2_naming_file_line_and_fix() {
    expect_error(
        "[defaults]\nworld = \"config/worlds/world1.toml\"\n\n[[condition]]\nname = \"a\"\nq_learner.alpah = 0.1\n",
        &["bad.toml:", "condition 'a'", "alpah"],
    );
    expect_error(
        "[defaults]\nworld = \"config/worlds/nowhere.toml\"\n\n[[condition]]\nname = \"a\"\n",
        &["nowhere.toml", "cannot read the world file"],
    );
    expect_error("steps = [\n", &["bad.toml:"]);
}

#[test]
fn missing_definition_file_is_named() {
    let o = run(&["run", "config/experiments/none.toml", "--out", "/tmp/x"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("config/experiments/none.toml"));
}
