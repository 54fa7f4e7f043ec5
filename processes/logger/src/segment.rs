//! A recording in segments: a logger restarted after a crash does not write over what its
//! predecessor recorded, it goes on in the next segment (`run.rrd`, then `run.1.rrd`,
//! `run.2.rrd`, …), with the same recording id, so the stock viewer opens them as one
//! recording (`rerun run.rrd run.1.rrd …`). The segment a crash cut is given its footer again
//! (what `rerun rrd optimize` does), so `rerun rrd verify` passes on every part.

use std::path::{Path, PathBuf};

/// Segment `n` of the recording `base` (0 is `base` itself).
pub fn path(base: &Path, n: u32) -> PathBuf {
    if n == 0 {
        return base.to_path_buf();
    }
    beside(base, &n.to_string())
}

/// `run.<middle>.rrd` beside the recording `run.rrd`.
fn beside(base: &Path, middle: &str) -> PathBuf {
    let stem = base
        .file_stem()
        .map_or("run".into(), |s| s.to_string_lossy().into_owned());
    let ext = base
        .extension()
        .map_or("rrd".into(), |s| s.to_string_lossy().into_owned());
    base.with_file_name(format!("{stem}.{middle}.{ext}"))
}

/// The last segment of `base` on disk, if any.
pub fn last(base: &Path) -> Option<u32> {
    (0..).take_while(|&n| path(base, n).exists()).last()
}

/// The one file the segments of `base` are merged into at a clean stop: `run.whole.rrd`.
pub fn whole(base: &Path) -> PathBuf {
    beside(base, "whole")
}

/// Every segment of `base` on disk, in order.
pub fn all(base: &Path) -> Vec<PathBuf> {
    (0..)
        .map(|n| path(base, n))
        .take_while(|p| p.exists())
        .collect()
}

/// What a restarted logger records of its start, so the recording says where it goes on:
/// segment `seg` follows `prev`, which ends before step `from`; `first` is the first step
/// it got (none: no frame came before it stopped, and every step from `from` is missing).
pub fn restart_note(seg: &Path, prev: &Path, from: u64, first: Option<u64>) -> String {
    let (seg, prev) = (seg.display(), prev.display());
    match first {
        Some(first) if first > from => format!(
            "the logger restarted: steps {from}..={} are in no recording; {prev} ends before \
             them, {seg} goes on from step {first}",
            first - 1
        ),
        Some(first) => {
            format!("the logger restarted: {seg} goes on from step {first}, where {prev} ends")
        }
        None => format!(
            "the logger restarted: no frame came before it stopped: the steps from {from} on \
             are in no recording; {prev} ends before them, {seg} holds none"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_restart_says_where_its_segment_goes_on_and_what_is_in_none() {
        let (seg, prev) = (Path::new("run.2.rrd"), Path::new("run.1.rrd"));
        assert_eq!(
            restart_note(seg, prev, 2502, Some(2600)),
            "the logger restarted: steps 2502..=2599 are in no recording; run.1.rrd ends \
             before them, run.2.rrd goes on from step 2600"
        );
        assert_eq!(
            restart_note(seg, prev, 2502, Some(2502)),
            "the logger restarted: run.2.rrd goes on from step 2502, where run.1.rrd ends"
        );
        assert_eq!(
            restart_note(seg, prev, 2502, None),
            "the logger restarted: no frame came before it stopped: the steps from 2502 on \
             are in no recording; run.1.rrd ends before them, run.2.rrd holds none"
        );
    }

    #[test]
    fn segments_are_numbered_beside_the_first() {
        let base = Path::new("/runs/g/run.rrd");
        assert_eq!(path(base, 0), base);
        assert_eq!(path(base, 1), Path::new("/runs/g/run.1.rrd"));
        assert_eq!(path(base, 12), Path::new("/runs/g/run.12.rrd"));
        assert_eq!(whole(base), Path::new("/runs/g/run.whole.rrd"));
        let d = std::env::temp_dir().join(format!("somnav-seg-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let b = d.join("run.rrd");
        assert_eq!(last(&b), None);
        std::fs::write(&b, "").unwrap();
        std::fs::write(path(&b, 1), "").unwrap();
        assert_eq!(last(&b), Some(1));
        assert_eq!(all(&b), vec![b.clone(), path(&b, 1)]);
    }
}
