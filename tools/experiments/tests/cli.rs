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
            "step,collisions_100,reward_mean_100,clustering_error_100,forward_frac_100,map_size,condition,seed,missing"
        )
    );
    // 2 conditions x 3 seeds x 2000 steps.
    assert_eq!(lines.clone().count(), 12_000);
    assert!(lines.next().unwrap().starts_with("1,"));
    assert!(text.contains(",ng_sim_T0.5,3,\n"));
    let md = std::fs::read_to_string(a.join("summary.md")).unwrap();
    assert!(md.contains("| ng_sim_T0.5 |") && md.contains("| random_w1 |"));
    assert_eq!(md, std::fs::read_to_string(b.join("summary.md")).unwrap());
    // Another seed range gives other numbers.
    let c = scratch("det-c");
    let oc = run(&["run", quick, "--out", c.to_str().unwrap(), "--seeds", "1"]);
    assert!(oc.status.success());
    let cc = std::fs::read_to_string(c.join("metrics.csv")).unwrap();
    assert_eq!(cc.lines().count(), 1 + 2 * 2000);
    let first_seed_rows: Vec<&str> = text.lines().filter(|l| l.ends_with(",1,")).collect();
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

/// The pixels of a PNG the report wrote: (width, height, RGB bytes).
fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut r = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

#[test]
fn report_draws_every_figure_of_the_paper_file_and_writes_the_tables() {
    let out = scratch("report");
    let o = run(&[
        "report",
        "config/experiments/paper.toml",
        "--out",
        out.to_str().unwrap(),
        "--seeds",
        "2",
        "--steps",
        "1500",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let figures = [
        "fig2-traces.png",
        "fig3-maps.png",
        "fig4-left.png",
        "fig4-right.png",
        "fig5-left.png",
        "fig5-right.png",
        "gng-size.png",
    ];
    for f in figures {
        assert!(md.contains(&format!("]({f})")), "report.md links {f}");
        let (w, h, px) = decode(&out.join(f));
        assert!(w >= 800 && h >= 300, "{f}: {w}x{h}");
        // Drawn on: a good share of the pixels is not the white background.
        let inked = px.chunks(3).filter(|p| p != &[255, 255, 255]).count();
        assert!(
            inked * 50 > (w * h) as usize,
            "{f}: {inked} of {} pixels",
            w * h
        );
    }
    // The traces mark collisions in pure red; a learning robot collides at first.
    let (_, _, px) = decode(&out.join("fig2-traces.png"));
    assert!(px.chunks(3).any(|p| p == [255, 0, 0]), "collisions drawn");
    // 3 traced robots (one per map kind) by 4 traces: the figure is 3 rows by 4 columns.
    let (w, h, _) = decode(&out.join("fig2-traces.png"));
    assert_eq!((w, h), (20 + 380 * 4, 60 + 330 * 3));
    for row in [
        "| kohonen_sim_T0.5 | Kohonen map | 100 |",
        "| ng_sim_T0.5 | Neural Gas | 100 |",
        "| gng_sim_T0.5 | Growing Neural Gas | 32 |",
        "## Growing Neural Gas: size over time",
    ] {
        assert!(md.contains(row), "no '{row}' in:\n{md}");
    }
    // λ = 50: 2 units, then one more every 50 steps: 12 after step 500 on every seed.
    let growth = md
        .lines()
        .find(|l| l.starts_with("| gng_sim_T0.5 | 4 |"))
        .unwrap_or("");
    assert!(growth.contains("| 12 |"), "{growth}");
    assert!(out.join("summary.md").exists());
}

#[test]
fn report_without_a_report_table_says_where_to_look() {
    let out = scratch("report-none");
    let o = run(&[
        "report",
        "config/experiments/quick.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("quick.toml: no [report] table") && err.contains("paper.toml"),
        "{err}"
    );
}
