//! A raw recording: every message of a graph's publish-subscribe services, one stock iceoryx2
//! record file per service (`<topic>.iox2`, see [`file`]), and `raw.toml`, which says what
//! run they come from (graph, layout version, seed, config) and when its clock began, so a
//! replay can check it runs the same thing.

pub mod columns;
pub mod file;

use crate::payload::LAYOUT_VERSION;
use serde::{Deserialize, Serialize};
use somnav_interfaces::FileError;
use std::path::{Path, PathBuf};

pub use columns::{Columns, ForTopic, for_topic};
pub use file::{RawReader, RawWriter, Record};

/// The topic of a service name of graph `graph` (`somnav/<graph>/<topic>`), if it is one.
pub fn topic_of<'a>(service: &'a str, graph: &str) -> Option<&'a str> {
    service
        .strip_prefix("somnav/")?
        .strip_prefix(graph)?
        .strip_prefix('/')
}

/// Checks a file's payload is `T` as this build lays it out (type name with its layout
/// version, size), else names the file, what it holds and what to do.
pub fn check_payload<T: crate::payload::Payload>(r: &RawReader) -> Result<(), FileError> {
    // SAFETY: type_name only returns the static name the derive stored.
    let want = unsafe { <T as iceoryx2::prelude::ZeroCopySend>::type_name() };
    let got = &r.header.details.types.payload;
    let got_name = got.type_name().to_string();
    if got_name == want && got.size() == std::mem::size_of::<T>() {
        return Ok(());
    }
    Err(fail(
        &r.path,
        format!(
            "holds '{got_name}' of {} bytes where this build has '{want}' of {} bytes: it was \
             recorded with another payload layout; read it with the somnav build that recorded it",
            got.size(),
            std::mem::size_of::<T>()
        ),
    ))
}

/// The file of `topic` in the recording folder `dir`.
pub fn path(dir: &Path, topic: &str) -> PathBuf {
    dir.join(format!("{topic}.iox2"))
}

/// The message a record's payload bytes hold, if they are as many as a `T` has (every
/// payload of the graph is plain numbers, so any bytes of the right length are one).
pub fn decode<T: crate::payload::Payload>(payload: &[u8]) -> Option<T> {
    (payload.len() == std::mem::size_of::<T>())
        // SAFETY: the length is checked, the read is unaligned, and every bit pattern is a
        // value of a payload (numbers, number arrays and `u32` tags only).
        .then(|| unsafe { std::ptr::read_unaligned(payload.as_ptr().cast::<T>()) })
}

/// The whole records of topic `T` in the recording `dir` of graph `graph`, decoded, after
/// checking the file holds that service with this build's layout; a torn last record (a
/// killed recorder) is left out with a note in `notes`, and so is all that follows a damaged
/// record (the records before it are kept).
pub fn read_topic<T: crate::payload::Payload>(
    dir: &Path,
    graph: &str,
    notes: &mut Vec<String>,
) -> Result<Vec<T>, FileError> {
    let path = path(dir, T::TOPIC);
    let r = RawReader::open(&path)?;
    let service = r.service();
    if topic_of(&service, graph) != Some(T::TOPIC) {
        return Err(fail(
            &path,
            format!(
                "holds service '{service}', not '{}' of the recorded graph '{graph}': a file \
                 of another service or graph was put here",
                crate::port::service_name(graph, T::TOPIC)
            ),
        ));
    }
    check_payload::<T>(&r)?;
    if let Some(d) = &r.damage {
        notes.push(format!("{}: {d}", path.display()));
    }
    if r.torn > 0 {
        notes.push(format!(
            "{}: its last record is torn ({} bytes; the recorder was killed): it is left out",
            path.display(),
            r.torn
        ));
    }
    let msgs: Vec<T> = r
        .records
        .iter()
        .filter_map(|rec| decode::<T>(&rec.payload))
        .collect();
    if crate::topology::topic(T::TOPIC).is_some_and(|t| t.per_step)
        && let Some(why) = steps_back(msgs.iter().filter_map(|m| m.step()))
    {
        notes.push(format!("{}: {why}", path.display()));
    }
    Ok(msgs)
}

/// Where the steps of a per-step topic's records go back, if they do: a record of a step
/// never seen, lower than one before it and not the next after the record before it. A body
/// that sends again (restarted, resumed) repeats steps already there and goes on one by one;
/// only a file changed after it was recorded jumps ahead and back (a frame's step edited from
/// 1 000 to 5 000 read as "1 missed, 2 998 steps the recorder was down"). Its words, naming
/// the record (counted from 1).
pub fn steps_back(steps: impl IntoIterator<Item = u64>) -> Option<String> {
    let mut seen = std::collections::BTreeSet::new();
    let (mut highest, mut prev): (Option<u64>, Option<u64>) = (None, None);
    for (i, s) in steps.into_iter().enumerate() {
        if let (Some(h), Some(p)) = (highest, prev)
            && s < h
            && !seen.contains(&s)
            && p.checked_add(1) != Some(s)
        {
            return Some(format!(
                "record {}: step {s} comes after step {p} (and step {h} before it): the steps of \
                 a recording only go forward, or repeat one sent before; the file was changed \
                 after it was recorded (damaged): record the run again, or keep its records \
                 before this one",
                i + 1
            ));
        }
        seen.insert(s);
        highest = highest.max(Some(s));
        prev = Some(s);
    }
    None
}

/// The action the recorded run took at each step, by (step, body): the first decision
/// recorded for it (a percept sent again got the same answer). What a replay checks the
/// graph's decisions against, and what it executes when it follows the log.
pub struct ActionLog {
    actions: std::collections::HashMap<(u64, u32), u32>,
}

impl ActionLog {
    /// The recording's actions (`action.iox2`); `None` if it has none (an old or partial
    /// recording).
    pub fn read(
        dir: &Path,
        graph: &str,
        notes: &mut Vec<String>,
    ) -> Result<Option<ActionLog>, FileError> {
        use crate::payload::{ActionMsg, Payload};
        if !path(dir, ActionMsg::TOPIC).exists() {
            return Ok(None);
        }
        let mut actions = std::collections::HashMap::new();
        for a in read_topic::<ActionMsg>(dir, graph, notes)? {
            actions.entry((a.step, a.body.0)).or_insert(a.action);
        }
        Ok(Some(ActionLog { actions }))
    }

    /// A log of the given (step, body, action) decisions, the first of each step kept.
    pub fn from_decisions(d: impl IntoIterator<Item = (u64, u32, u32)>) -> ActionLog {
        let mut actions = std::collections::HashMap::new();
        for (step, body, a) in d {
            actions.entry((step, body)).or_insert(a);
        }
        ActionLog { actions }
    }

    /// The action index recorded for step `step` of body `body`, if the recorder got it.
    pub fn get(&self, step: u64, body: u32) -> Option<u32> {
        self.actions.get(&(step, body)).copied()
    }

    /// How many steps it holds.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether it holds no step.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

/// The file that describes a recording.
pub const META: &str = "raw.toml";
/// The folder where the recorder keeps the checkpoints the run ended with (it stops after
/// the learners), which a replay of the recording must end with too.
pub const FINAL: &str = "final";
/// The copy of the graph config the recording was made with.
pub const CONFIG_COPY: &str = "config.toml";

/// What `raw.toml` says of a recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    /// The graph's name (its services are `somnav/<graph>/<topic>`).
    pub graph: String,
    /// The payload layout the files hold ([`LAYOUT_VERSION`] of the build that wrote them).
    pub layout_version: u32,
    /// The run's seed.
    pub seed: u64,
    /// The graph config the run was started with (absolute); its text is in `config.toml`.
    pub config: PathBuf,
    /// When the recording's clock began, ns since the UNIX epoch: each record's time counts
    /// from here, in every file, across recorder restarts.
    pub started_ns: u64,
}

fn fail(path: &Path, message: String) -> FileError {
    FileError {
        path: path.to_path_buf(),
        line: None,
        message,
    }
}

impl Meta {
    /// Reads `raw.toml` of the recording `dir`; `None` if there is none yet.
    pub fn read(dir: &Path) -> Result<Option<Meta>, FileError> {
        let p = dir.join(META);
        if std::fs::symlink_metadata(&p).is_err() {
            return Ok(None);
        }
        let text = somnav_interfaces::limits::read_text(
            &p,
            "raw recording's description",
            "record with `somnav run --raw DIR`",
        )?;
        let meta: Meta = toml::from_str(&text).map_err(|e| {
            fail(
                &p,
                format!(
                    "is no raw recording's description ({}); was it edited?",
                    e.message()
                ),
            )
        })?;
        if meta.layout_version != LAYOUT_VERSION {
            return Err(fail(
                &p,
                format!(
                    "the recording holds payload layout {}, this build reads layout \
                     {LAYOUT_VERSION}; use the somnav build that recorded it",
                    meta.layout_version
                ),
            ));
        }
        Ok(Some(meta))
    }

    /// Writes it as `raw.toml` of `dir`, with the config's text beside it.
    pub fn write(&self, dir: &Path, config_text: &str) -> Result<(), FileError> {
        let p = dir.join(META);
        let text = toml::to_string(self).map_err(|e| fail(&p, e.to_string()))?;
        let note = "# A raw recording of somnav (somnav raw info <this folder>): one stock \
                    iceoryx2 record file per service.\n";
        // Written whole beside and renamed: never through a link planted at the name.
        crate::new_file::write_whole(&p, format!("{note}{text}").as_bytes())
            .map_err(|e| fail(&p, format!("cannot write ({e}); is the folder writable?")))?;
        let c = dir.join(CONFIG_COPY);
        crate::new_file::write_whole(&c, config_text.as_bytes())
            .map_err(|e| fail(&c, format!("cannot write ({e})")))
    }
}

#[cfg(test)]
mod steps_tests {
    use super::steps_back;

    #[test]
    fn steps_that_jump_ahead_and_back_are_damage_and_a_body_sending_again_is_not() {
        // In order, with a gap (a step the recorder missed): no damage.
        assert_eq!(steps_back([1, 2, 4, 5]), None);
        // A restarted body sends again from its checkpoint and goes on one by one, filling a
        // step the recorder had missed on the way.
        assert_eq!(steps_back([1, 2, 3, 5, 6, 3, 4, 5, 6, 7]), None);
        // A frame's step edited from 3 to 50: after 50 comes 4, a step never seen.
        let why = steps_back([1, 2, 50, 4, 5]).unwrap();
        assert!(
            why.starts_with("record 4: step 4 comes after step 50"),
            "{why}"
        );
        assert!(why.contains("damaged"), "{why}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_description_round_trips_and_another_layout_is_refused() {
        let d = std::env::temp_dir().join(format!("somnav-raw-meta-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        assert_eq!(Meta::read(&d).unwrap(), None);
        let m = Meta {
            graph: "g1".into(),
            layout_version: LAYOUT_VERSION,
            seed: 7,
            config: "/x/sim.toml".into(),
            started_ns: 1_700_000_000_000_000_000,
        };
        m.write(&d, "seed = 7\n").unwrap();
        assert_eq!(Meta::read(&d).unwrap(), Some(m.clone()));
        assert_eq!(
            std::fs::read_to_string(d.join(CONFIG_COPY)).unwrap(),
            "seed = 7\n"
        );
        Meta {
            layout_version: LAYOUT_VERSION - 1,
            ..m
        }
        .write(&d, "")
        .unwrap();
        let e = Meta::read(&d).unwrap_err();
        assert!(e.message.contains("holds payload layout"), "{e}");
        std::fs::write(d.join(META), "graph = 3\n").unwrap();
        assert!(
            Meta::read(&d)
                .unwrap_err()
                .message
                .contains("was it edited")
        );
        assert_eq!(path(&d, "sensor_frame"), d.join("sensor_frame.iox2"));
    }
}
