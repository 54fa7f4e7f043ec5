//! The graph config of a replay (`somnav replay DIR`): the recorded run's own config, kept in
//! the recording, with the replay body in place of its body; and, for a replay config written
//! by hand, which of the tables that decide differ from the recorded run's.

use somnav_interfaces::FileError;
use somnav_interfaces::config::resolve;
use somnav_node::config::{Follow, Pace};
use somnav_node::raw::{self, Meta};
use std::path::Path;

/// The tables of a graph config that decide what the graph does with a frame: a replay with
/// any of them changed does not decide as the recorded run did. (The seed too; the replay
/// body checks it against the recording's, whichever of the config or `--seed` gives it.)
/// The `[[change]]` schedule changes the learners' tables as the run goes.
const DECIDING: [&str; 4] = ["sensory_map", "q_learner", "learning", "change"];

fn fail(path: &Path, message: String) -> FileError {
    FileError {
        path: path.to_path_buf(),
        line: None,
        message,
    }
}

fn table(text: &str, path: &Path) -> Result<toml::Table, FileError> {
    text.parse::<toml::Table>()
        .map_err(|e| fail(path, format!("is no TOML table ({})", e.message())))
}

/// How `somnav replay` replays.
pub struct How<'a> {
    /// How fast the frames go in.
    pub pace: Pace,
    /// Who chooses the actions.
    pub follow: Follow,
    /// The graph config whose learners' tables replace the recorded ones (following the log).
    pub learners: Option<&'a Path>,
}

/// The config that replays the recording in `dir` as `how` says, as TOML text, and the
/// recording's description. Hosts and `[record]` are left out: a replay runs on one machine
/// and records only what its command line asks.
pub fn config_for(dir: &Path, how: &How) -> Result<(String, Meta), FileError> {
    let meta = Meta::read(dir)?.ok_or_else(|| {
        fail(
            &dir.join(raw::META),
            "is missing: this is no raw recording of `somnav run --raw`".into(),
        )
    })?;
    let copy = dir.join(raw::CONFIG_COPY);
    let text = somnav_interfaces::limits::read_text(
        &copy,
        "recorded run's config",
        "the raw recording is incomplete: record it again with `somnav run --raw DIR`",
    )?;
    let mut t = table(&text, &copy)?;
    for k in ["hosts", "zenoh", "name", "record", "replay"] {
        t.remove(k);
    }
    t.insert("body".into(), "replay".into());
    t.insert("seed".into(), toml::Value::Integer(meta.seed as i64));
    if let Some(toml::Value::String(w)) = t.get("world") {
        let world = resolve(Path::new(w), &meta.config);
        t.insert("world".into(), world.display().to_string().into());
    }
    let abs = std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf());
    let mut r = toml::Table::new();
    r.insert("raw".into(), abs.display().to_string().into());
    r.insert(
        "pace".into(),
        match how.pace {
            Pace::Lockstep => "lockstep",
            Pace::Recorded => "recorded",
        }
        .into(),
    );
    if how.follow == Follow::Log {
        r.insert("follow".into(), "log".into());
    }
    t.insert("replay".into(), toml::Value::Table(r));
    let mut from = copy.display().to_string();
    if let Some(l) = how.learners {
        let text = somnav_interfaces::limits::read_text(
            l,
            "learners' config",
            "give a graph config whose [sensory_map], [q_learner] and [learning] to train",
        )?;
        let learners = table(&text, l)?;
        for k in DECIDING {
            match learners.get(k) {
                Some(v) => t.insert(k.into(), v.clone()),
                None => t.remove(k),
            };
        }
        from = format!("{from}, learners from {}", l.display());
    }
    let body = toml::to_string(&t).map_err(|e| fail(&copy, e.to_string()))?;
    Ok((
        format!(
            "# Written by `somnav replay {}`: the recorded run's config ({from}) with the \
             replay body.\n{body}",
            dir.display(),
        ),
        meta,
    ))
}

/// The deciding keys whose values differ between the replay config `text` and the recorded
/// run's copy in `dir` (empty if they agree, or if the copy cannot be read).
pub fn differs(text: &str, path: &Path, dir: &Path) -> Vec<&'static str> {
    let copy = dir.join(raw::CONFIG_COPY);
    let (Ok(now), Some(then)) = (
        table(text, path),
        somnav_interfaces::limits::read_text(&copy, "recorded run's config", "")
            .ok()
            .and_then(|t| table(&t, &copy).ok()),
    ) else {
        return Vec::new();
    };
    DECIDING
        .into_iter()
        .filter(|k| now.get(*k) != then.get(*k))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_replay_config_is_the_recorded_one_with_the_replay_body() {
        let d = std::env::temp_dir().join(format!("somnav-replay-cfg-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let cfg = root.join("config/sim.toml");
        let text = std::fs::read_to_string(&cfg).unwrap() + "\n[record]\nraw = \"x\"\n";
        Meta {
            graph: "g".into(),
            layout_version: somnav_node::payload::LAYOUT_VERSION,
            seed: 9,
            config: cfg.clone(),
            started_ns: 0,
        }
        .write(&d, &text)
        .unwrap();
        let how = How {
            pace: Pace::Recorded,
            follow: Follow::Graph,
            learners: None,
        };
        let (out, meta) = config_for(&d, &how).unwrap();
        assert_eq!(meta.seed, 9);
        let t: toml::Table = out.parse().unwrap();
        assert_eq!(t["body"].as_str(), Some("replay"));
        assert_eq!(t["seed"].as_integer(), Some(9));
        assert!(t.get("record").is_none());
        assert_eq!(t["replay"]["pace"].as_str(), Some("recorded"));
        assert!(Path::new(t["world"].as_str().unwrap()).is_absolute());
        assert_eq!(t["sensory_map"]["kind"].as_str(), Some("neural_gas"));
        // Against the recorded copy: the same learners; an edited one is named.
        let p = d.join("replay.toml");
        assert_eq!(differs(&out, &p, &d), Vec::<&str>::new());
        let edited = out.replace("neural_gas", "kohonen");
        assert_eq!(differs(&edited, &p, &d), ["sensory_map"]);
        assert_eq!(differs(&text, &p, &d), Vec::<&str>::new());
        assert!(
            t["replay"].get("follow").is_none(),
            "the graph follows by default"
        );
        // Following the log with other learners: theirs replace the recorded tables, an
        // absent one is left to its defaults.
        let l = d.join("learners.toml");
        std::fs::write(
            &l,
            "[sensory_map]\nkind = \"gng\"\n[q_learner]\nalpha = 0.3\n",
        )
        .unwrap();
        let how = How {
            pace: Pace::Lockstep,
            follow: Follow::Log,
            learners: Some(&l),
        };
        let (out, _) = config_for(&d, &how).unwrap();
        let t: toml::Table = out.parse().unwrap();
        assert_eq!(t["replay"]["follow"].as_str(), Some("log"));
        assert_eq!(t["sensory_map"]["kind"].as_str(), Some("gng"));
        assert_eq!(t["q_learner"]["alpha"].as_float(), Some(0.3));
        assert!(t["q_learner"].get("selector").is_none());
        assert!(t.get("learning").is_none());
        // Neither schedules changes: the schedule agrees.
        assert_eq!(
            differs(&out, &p, &d),
            ["sensory_map", "q_learner", "learning"]
        );
        let missing = How {
            learners: Some(Path::new("/nonexistent/l.toml")),
            ..how
        };
        let e = config_for(&d, &missing).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/l.toml"), "{e}");
    }
}
