//! `somnav run --raw` and `somnav raw info` as the raw-recording tests call them.

use crate::somnav;
use std::path::Path;
use std::process::Output;

/// A finished command's stdout and stderr, as text.
pub fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// `somnav run config/sim.toml` in lockstep for `steps`, recording raw into `dir/raw`, state
/// in `dir/state`, metrics in `dir`; its stderr.
pub fn record_sim(dir: &Path, graph: &str, steps: u64, extra: &[&str]) -> String {
    let out = somnav()
        .args(["run", "config/sim.toml", "--no-record", "--graph", graph])
        .args(["--steps", &steps.to_string()])
        .arg("--raw")
        .arg(dir.join("raw"))
        .arg("--state-dir")
        .arg(dir.join("state"))
        .arg("--out")
        .arg(dir)
        .args(extra)
        .output()
        .unwrap();
    let (_, err) = text(&out);
    assert!(out.status.success(), "{err}");
    err
}

/// `somnav raw info RAW`: its exit code and everything it printed.
pub fn raw_info(raw: &Path) -> (Option<i32>, String) {
    let out = somnav().args(["raw", "info"]).arg(raw).output().unwrap();
    let (o, e) = text(&out);
    (out.status.code(), format!("{o}{e}"))
}

/// The line of `info` about `topic`.
pub fn info_line<'a>(info: &'a str, topic: &str) -> &'a str {
    info.lines()
        .find(|l| l.trim_start().starts_with(&format!("{topic} ")))
        .unwrap_or_else(|| panic!("no line for {topic}: {info}"))
}
