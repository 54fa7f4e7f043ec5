//! Rerun's file sink keeps an index entry (the manifest of the RRD footer) in memory for every
//! chunk it writes, for the whole run (Rerun issue 12623): a logger that streams for hours
//! would grow without bound. So the logger streams its file without the footer, in flat
//! memory, and a clean stop rewrites the file once with it — what `rerun rrd optimize` adds —
//! so the stock `rerun rrd verify` passes and the viewer gets its random-access index. After a
//! kill -9 the footer-less stream is what is left: valid, every complete batch readable, and
//! `rerun rrd optimize` repairs it.

use crate::rerun::TimelineName;
use crate::track::Span;
use re_build_info::CrateVersion;
use re_chunk::Chunk;
use re_log_encoding::{DecoderApp, Encoder, EncodingOptions};
use re_log_types::LogMsg;
use serde::{Deserialize, Serialize};
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

/// What a recording holds, as a rewrite (or a scan) found it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Contents {
    /// Messages read.
    pub messages: u64,
    /// Frames (robot poses, one a step) it holds, and the first and last of their steps.
    pub frames: u64,
    pub first_step: Option<u64>,
    pub last_step: Option<u64>,
    /// The frames of each robot, by the entity of its pose (`/world/robot` alone,
    /// `/world/robots/<name>` of a fleet, [`crate::track::Paths::robot`] without the root).
    #[serde(default)]
    pub robots: std::collections::BTreeMap<String, Span>,
    /// Why the reading stopped early: the stream was cut (by a kill) inside a message.
    pub cut: Option<String>,
}

impl Contents {
    /// Counts the frames of one message.
    fn take(&mut self, msg: &LogMsg) {
        self.messages += 1;
        let Some((robot, steps)) = pose_steps(msg) else {
            return;
        };
        self.frames += steps.len() as u64;
        let span = self.robots.entry(robot).or_default();
        for s in steps {
            span.take(s);
            self.first_step = Some(self.first_step.map_or(s, |f| f.min(s)));
            self.last_step = Some(self.last_step.map_or(s, |l| l.max(s)));
        }
    }
}

/// Whether `path` (without its root `/`) is a robot's pose: the lone robot's or a fleet's.
fn is_pose(path: &str) -> bool {
    let named = |name: &str| !name.is_empty() && !name.contains('/');
    path == "world/robot"
        || path.strip_prefix("world/robots/").is_some_and(named)
        || path
            .strip_prefix("worlds/")
            .and_then(|p| p.strip_suffix("/robot"))
            .is_some_and(named)
}

/// The robot (its pose's entity) and the `step`s of a chunk of a robot's poses (the frames
/// a recording holds).
fn pose_steps(msg: &LogMsg) -> Option<(String, Vec<u64>)> {
    let LogMsg::ArrowMsg(_, arrow) = msg else {
        return None;
    };
    let chunk = Chunk::from_arrow_msg(arrow).ok()?;
    let path = chunk.entity_path().to_string();
    let path = path.strip_prefix('/').unwrap_or(&path);
    if !is_pose(path) {
        return None;
    }
    let steps = chunk
        .timelines()
        .get(&TimelineName::from_static_str("step"))?;
    let steps = steps.times_raw().iter().map(|&t| t.max(0) as u64).collect();
    Some((path.to_string(), steps))
}

/// What the recording `path` holds, read to its end or to where a crash cut it.
pub fn contents(path: &Path) -> Result<Contents, String> {
    let input = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = Contents::default();
    for msg in DecoderApp::decode_lazy(BufReader::new(input)) {
        match msg {
            Ok(m) => out.take(&m),
            Err(e) => {
                out.cut = Some(e.to_string());
                break;
            }
        }
    }
    Ok(out)
}

/// Where what segment `path` holds is kept once counted: `.<name>.contents` beside it.
fn sidecar(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or("run.rrd".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.contents"))
}

/// A segment's contents with the length it was counted at.
#[derive(Serialize, Deserialize)]
struct Counted {
    len: u64,
    contents: Contents,
}

/// Keeps what the finished segment `path` holds beside it, so no later logger decodes it
/// again (best effort: without it, [`contents_counted`] reads the segment).
pub fn remember(path: &Path, contents: &Contents) {
    let Ok(len) = std::fs::metadata(path).map(|m| m.len()) else {
        return;
    };
    let counted = Counted {
        len,
        contents: contents.clone(),
    };
    if let Ok(text) = serde_json::to_string(&counted) {
        let _ = somnav_node::new_file::write_whole(&sidecar(path), text.as_bytes());
    }
}

/// [`contents`] of a finished segment, from what [`remember`] kept while the segment still
/// has the length it was counted at: a logger restarted late in a long run would otherwise
/// decode the whole recording again (seconds for tens of MB, while its frames overflow).
pub fn contents_counted(path: &Path) -> Result<Contents, String> {
    let len = std::fs::metadata(path)
        .map_err(|e| format!("{}: {e}", path.display()))?
        .len();
    if let Some(c) = std::fs::read_to_string(sidecar(path))
        .ok()
        .and_then(|t| serde_json::from_str::<Counted>(&t).ok())
        .filter(|c| c.len == len)
    {
        return Ok(c.contents);
    }
    let c = contents(path)?;
    remember(path, &c);
    Ok(c)
}

/// Rewrites the recording `path` (written without a footer) with its footer, atomically: the
/// new file goes to `.<name>.tmp` beside it and replaces it only when complete. With
/// `cut_ok`, a stream that ends inside a message (a killed logger's) keeps every message
/// before it; otherwise that is an error.
pub fn add_footer(path: &Path, cut_ok: bool) -> Result<Contents, String> {
    let fix = format!(
        "the recording is complete but has no footer: `rerun rrd optimize {} -o FIXED.rrd` \
         adds it",
        path.display()
    );
    rewrite(&[path.to_path_buf()], path, cut_ok, &fix)
}

/// Writes the segments `parts` one after the other into the one recording `out`, with its
/// footer (atomically, as [`add_footer`]): the stock viewer opens one file with the run's
/// layout and its `step` timeline, which it does not for the segments opened together.
pub fn merge(parts: &[PathBuf], out: &Path) -> Result<Contents, String> {
    let fix = "the segments are whole: `rerun rrd merge` joins them";
    rewrite(parts, out, false, fix)
}

/// Copies the messages of `inputs` into `path` with a footer, through `.<name>.tmp`.
fn rewrite(inputs: &[PathBuf], path: &Path, cut_ok: bool, fix: &str) -> Result<Contents, String> {
    let fail = |what: &str, e: &dyn std::fmt::Display| {
        format!("{}: cannot {what} ({e}); {fix}", path.display())
    };
    let name = path
        .file_name()
        .map_or("run.rrd".into(), |n| n.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let inputs = inputs
        .iter()
        .map(std::fs::File::open)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| fail("read it", &e))?;
    // Made new beside it, never through a link left or planted at its name.
    let _ = std::fs::remove_file(&tmp);
    let output = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .map_err(|e| fail("create the copy", &e))?;
    let copy = || -> Result<Contents, String> {
        let mut enc = Encoder::new_eager(
            CrateVersion::LOCAL,
            EncodingOptions::PROTOBUF_COMPRESSED,
            BufWriter::new(output),
        )
        .map_err(|e| fail("start the copy", &e))?;
        let mut out = Contents::default();
        for input in inputs {
            for msg in DecoderApp::decode_lazy(BufReader::new(input)) {
                let msg = match msg {
                    Ok(m) => m,
                    Err(e) if cut_ok => {
                        out.cut = Some(e.to_string());
                        break;
                    }
                    Err(e) => return Err(fail("decode it", &e)),
                };
                out.take(&msg);
                enc.append(&msg).map_err(|e| fail("write the copy", &e))?;
            }
        }
        enc.finish().map_err(|e| fail("write the footer", &e))?;
        let mut w = enc.into_inner().map_err(|e| fail("finish the copy", &e))?;
        w.flush().map_err(|e| fail("flush the copy", &e))?;
        w.into_inner()
            .map_err(|e| fail("flush the copy", &e.into_error()))?
            .sync_all()
            .map_err(|e| fail("sync the copy", &e))?;
        Ok(out)
    };
    match copy() {
        Ok(out) => {
            std::fs::rename(&tmp, path).map_err(|e| fail("put the copy in place", &e))?;
            Ok(out)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rerun;

    /// A recording of the robot at steps 1..=n, flushed to `path`.
    fn recording(path: &Path, n: i64) {
        let rec = rerun::RecordingStreamBuilder::new("footer-test")
            .save(path)
            .unwrap();
        for step in 1..=n {
            rec.set_time_sequence("step", step);
            rec.log("world/robot", &rerun::Points2D::new([(step as f32, 0.0)]))
                .unwrap();
        }
        rec.flush_blocking().unwrap();
    }

    #[test]
    fn a_finished_segment_is_counted_once_and_recounted_when_it_changes() {
        let d = std::env::temp_dir().join(format!("somnav-footer-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let seg = d.join("run.1.rrd");
        recording(&seg, 30);
        let c = contents_counted(&seg).unwrap();
        assert_eq!(
            (c.frames, c.first_step, c.last_step),
            (30, Some(1), Some(30))
        );
        assert!(sidecar(&seg).exists());
        // The sidecar is what a later logger reads (here made to say 7 frames).
        let counted = Counted {
            len: std::fs::metadata(&seg).unwrap().len(),
            contents: Contents {
                frames: 7,
                ..c.clone()
            },
        };
        std::fs::write(sidecar(&seg), serde_json::to_string(&counted).unwrap()).unwrap();
        assert_eq!(contents_counted(&seg).unwrap().frames, 7);
        // A segment of another length is counted again.
        recording(&seg, 12);
        assert_eq!(contents_counted(&seg).unwrap().frames, 12);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn poses_are_the_lone_robots_and_each_fleet_robots() {
        assert!(is_pose("world/robot"));
        assert!(is_pose("world/robots/a"));
        assert!(is_pose("worlds/e/robot"));
        assert!(!is_pose("worlds/e/trail") && !is_pose("worlds//robot"));
        for not in [
            "world/robot/heading",
            "world/robots/a/trail",
            "world/robots/",
            "world/trail",
        ] {
            assert!(!is_pose(not), "{not}");
        }
    }
}
