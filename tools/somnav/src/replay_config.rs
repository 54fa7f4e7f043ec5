//! The graph config of a replay (`somnav replay DIR`): the recorded run's own config, kept in
//! the recording, with the replay body in place of its body; and, for a replay config written
//! by hand, which of the tables that decide differ from the recorded run's.

use somnav_interfaces::FileError;
use somnav_interfaces::config::resolve;
use somnav_node::Role;
use somnav_node::config::{Follow, Pace};
use somnav_node::payload::BodyKind;
use somnav_node::raw::{self, Meta};
use std::path::Path;

/// The tables of a graph config that decide what the graph does with a frame: a replay with
/// any of them changed does not decide as the recorded run did. They are the live tables the
/// learners (the Sensory Map and the Q-learner) declare, as their crates declare them, and
/// the `[[change]]` schedule, which changes those as the run goes. (The seed too; the replay
/// body checks it against the recording's, whichever of the config or `--seed` gives it.)
fn deciding() -> Vec<&'static str> {
    let mut tables: Vec<&'static str> = Vec::new();
    for role in [Role::SENSORY_MAP, Role::Q_LEARNER] {
        let live = crate::declared::of(role, BodyKind::REPLAY).map_or(&[][..], |d| d.live);
        for t in live {
            if !tables.contains(&t.name) {
                tables.push(t.name);
            }
        }
    }
    tables.push("change");
    tables
}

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
    /// A what-if's changes (`--set`): key, value, first step.
    pub what_if: &'a [(String, toml::Value, u64)],
}

/// One `--set KEY=VALUE@STEP` of a what-if: VALUE as the config writes it (`true`, `0.05`,
/// `"max"`, `{ initial = 0.3, rate = 0.99, floor = 0.01 }`; a bare word is a string).
pub fn what_if(arg: &str) -> Result<(String, toml::Value, u64), String> {
    let bad = |why: &str| {
        format!("--set {arg}: {why}; write KEY=VALUE@STEP, e.g. --set learning.frozen=true@2000")
    };
    let (change, step) = arg.rsplit_once('@').ok_or_else(|| bad("no @STEP"))?;
    let at: u64 = step
        .trim()
        .parse()
        .map_err(|_| bad(&format!("'{step}' is no step")))?;
    somnav_node::schedule::check_step(at).map_err(|why| bad(&why))?;
    let (key, value) = change.split_once('=').ok_or_else(|| bad("no =VALUE"))?;
    let (key, value) = (key.trim(), value.trim());
    if key.is_empty() || value.is_empty() {
        return Err(bad("an empty key or value"));
    }
    let value = config_value(value).map_err(|why| bad(&why))?;
    Ok((key.to_string(), value, at))
}

/// A value written on the command line as the config writes it (`true`, `0.05`, `"max"`,
/// `{ initial = 0.3, rate = 0.99 }`); a bare word is a string. The value is the whole
/// argument: one line, one value (text after it is refused, not dropped).
pub fn config_value(text: &str) -> Result<toml::Value, String> {
    if let Some(c) = text.chars().find(|c| c.is_control()) {
        return Err(format!(
            "the value {text:?} holds a control character ({c:?}): a value is one line"
        ));
    }
    match format!("v = {text}").parse::<toml::Table>() {
        Ok(mut t) if t.len() == 1 => Ok(t.remove("v").unwrap_or_else(|| text.into())),
        Ok(_) => Err(format!(
            "the value {text:?} is more than one value; quote it (\"…\") to set it as text"
        )),
        Err(_) => Ok(toml::Value::String(text.into())),
    }
}

/// The changes asked of the recorded run while it ran (`somnav set`), as `[[change]]`
/// tables at the step their owners applied each from, in step order: the raw recording's
/// `change` topic (none in a recording without one). A change its owners applied at
/// different steps (one had passed the step asked for) is replayed from the first, said.
fn asked_changes(dir: &Path, graph: &str) -> Vec<toml::Value> {
    use somnav_node::payload::{LiveChange, LiveKind, Payload};
    if !raw::path(dir, LiveChange::TOPIC).exists() {
        return Vec::new();
    }
    let mut notes = Vec::new();
    let Ok(msgs) = raw::read_topic::<LiveChange>(dir, graph, &mut notes) else {
        return Vec::new();
    };
    // By ask: its key, its value, and the steps its owners applied it from.
    let mut by_id: Vec<(u64, String, String, Vec<u64>)> = Vec::new();
    // A scheduled change's report (id 0) is in the config's schedule already; a world change
    // is in the recorded frames (the replay body senses nothing).
    for m in msgs
        .iter()
        .filter(|m| m.kind == LiveKind::APPLIED && m.id != 0 && m.key() != "world")
    {
        match by_id.iter_mut().find(|(id, ..)| *id == m.id) {
            Some((.., steps)) => steps.push(m.step),
            None => by_id.push((m.id, m.key().into(), m.value().into(), vec![m.step])),
        }
    }
    by_id.sort_by_key(|(_, _, _, steps)| steps.iter().min().copied());
    let mut out = Vec::new();
    for (id, key, value, steps) in by_id {
        let (first, last) = (
            steps.iter().min().copied().unwrap_or(0),
            steps.iter().max().copied().unwrap_or(0),
        );
        if first != last {
            eprintln!(
                "somnav: warning: {key} = {value} was applied by its owners from steps \
                 {first} and {last}: the replay applies it from step {first} for both, so it \
                 may leave the recorded run there"
            );
        }
        let Ok(v) = serde_json::from_str::<serde_json::Value>(&value) else {
            continue;
        };
        let Ok(v) = toml::Value::try_from(v) else {
            continue;
        };
        let mut set = toml::Table::new();
        set.insert(key, v);
        let mut c = toml::Table::new();
        c.insert("at".into(), toml::Value::Integer(first as i64));
        c.insert("set".into(), toml::Value::Table(set));
        // The order's id: the owners keep it in their checkpoints, as the run's did.
        c.insert("id".into(), toml::Value::Integer(id as i64));
        out.push(toml::Value::Table(c));
    }
    out
}

/// Takes the `world` changes out of the recorded run's schedule in `t`: the replay body feeds
/// the frames sensed in each world, and owns no world.
fn drop_world_changes(t: &mut toml::Table) {
    if let Some(toml::Value::Array(changes)) = t.get_mut("change") {
        for c in changes.iter_mut() {
            if let Some(toml::Value::Table(set)) = c.get_mut("set") {
                set.remove("world");
            }
        }
        changes.retain(|c| {
            c.get("set")
                .and_then(toml::Value::as_table)
                .is_none_or(|s| !s.is_empty())
        });
    }
}

/// Adds the changes asked of the recorded run to its config `t`, after its schedule.
fn add_asked(t: &mut toml::Table, asked: Vec<toml::Value>) {
    if asked.is_empty() {
        return;
    }
    if let toml::Value::Array(a) = t
        .entry("change")
        .or_insert_with(|| toml::Value::Array(Vec::new()))
    {
        a.extend(asked);
    }
}

/// Adds a what-if's changes to the replay config `t`: each a `[[change]]` after the recorded
/// ones, and described in `[replay] what_if` for the replay body's report.
fn add_what_if(t: &mut toml::Table, r: &mut toml::Table, what_if: &[(String, toml::Value, u64)]) {
    if what_if.is_empty() {
        return;
    }
    let changes = t
        .entry("change")
        .or_insert_with(|| toml::Value::Array(Vec::new()));
    let mut described = Vec::new();
    for (key, value, at) in what_if {
        let mut set = toml::Table::new();
        set.insert(key.clone(), value.clone());
        let mut c = toml::Table::new();
        c.insert("at".into(), toml::Value::Integer(*at as i64));
        c.insert("set".into(), toml::Value::Table(set));
        if let toml::Value::Array(a) = changes {
            a.push(toml::Value::Table(c));
        }
        described.push(toml::Value::String(format!(
            "{key} = {value} from step {at}"
        )));
    }
    r.insert("what_if".into(), toml::Value::Array(described));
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
    drop_world_changes(&mut t);
    add_asked(&mut t, asked_changes(dir, &meta.graph));
    add_what_if(&mut t, &mut r, how.what_if);
    t.insert("replay".into(), toml::Value::Table(r));
    let mut from = copy.display().to_string();
    if let Some(l) = how.learners {
        let text = somnav_interfaces::limits::read_text(
            l,
            "learners' config",
            "give a graph config whose [sensory_map], [q_learner] and [learning] to train",
        )?;
        let learners = table(&text, l)?;
        for k in deciding() {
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
    let (Ok(now), Some(mut then)) = (
        table(text, path),
        somnav_interfaces::limits::read_text(&copy, "recorded run's config", "")
            .ok()
            .and_then(|t| table(&t, &copy).ok()),
    ) else {
        return Vec::new();
    };
    // The run as it ran: with the changes asked of it.
    if let Ok(Some(m)) = Meta::read(dir) {
        add_asked(&mut then, asked_changes(dir, &m.graph));
    }
    deciding()
        .into_iter()
        .filter(|k| now.get(*k) != then.get(*k))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_is_the_whole_argument() {
        assert_eq!(config_value("0.3"), Ok(toml::Value::Float(0.3)));
        assert_eq!(config_value("max"), Ok(toml::Value::String("max".into())));
        assert_eq!(
            config_value("config/worlds/world2.toml"),
            Ok(toml::Value::String("config/worlds/world2.toml".into()))
        );
        assert!(config_value("{ initial = 0.3, rate = 0.99 }").is_ok());
        // Was taken as 0.3, the rest dropped without a word.
        let injected = config_value("0.3\n[hosts.x]\nruns = []").unwrap_err();
        assert!(injected.contains("control character"), "{injected}");
        assert!(config_value("0.3 # note").is_ok(), "a comment is no value");
        assert!(config_value("0.3\r").is_err());
        assert!(what_if("q_learner.alpha=0.3\n[x]@10").is_err());
        // A step a config can write (was refused as "invalid value: integer `-1`").
        let far = what_if("learning.frozen=true@18446744073709551615").unwrap_err();
        assert!(far.contains("9223372036854775807"), "{far}");
        assert!(what_if("learning.frozen=true@0").is_err());
    }

    #[test]
    fn the_deciding_tables_are_the_learners_live_tables_and_the_schedule() {
        let mut d = deciding();
        d.sort_unstable();
        assert_eq!(d, ["change", "learning", "q_learner", "sensory_map"]);
    }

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
            what_if: &[],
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
            what_if: &[],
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
            ["sensory_map", "learning", "q_learner"]
        );
        let missing = How {
            learners: Some(Path::new("/nonexistent/l.toml")),
            ..how
        };
        let e = config_for(&d, &missing).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/l.toml"), "{e}");
    }

    #[test]
    fn a_what_if_is_a_change_after_the_recorded_ones_as_the_config_writes_it() {
        let (k, v, at) = what_if("learning.frozen=true@2000").unwrap();
        assert_eq!(
            (k.as_str(), v, at),
            ("learning.frozen", toml::Value::Boolean(true), 2000)
        );
        let (_, v, _) = what_if("q_learner.selector=max@5").unwrap();
        assert_eq!(
            v,
            toml::Value::String("max".into()),
            "a bare word is a string"
        );
        let (_, v, _) = what_if("q_learner.temperature = 0.05 @ 7").unwrap();
        assert_eq!(v, toml::Value::Float(0.05));
        let (_, v, _) =
            what_if("q_learner.temperature={ initial = 0.3, rate = 0.99, floor = 0.01 }@9")
                .unwrap();
        assert_eq!(v["rate"].as_float(), Some(0.99));
        for bad in [
            "learning.frozen=true",
            "learning.frozen@20",
            "=1@2",
            "a=1@x",
        ] {
            let e = what_if(bad).unwrap_err();
            assert!(e.starts_with(&format!("--set {bad}: ")), "{e}");
        }
        let mut t: toml::Table = "[[change]]\nat = 10\nset = { \"learning.frozen\" = true }\n"
            .parse()
            .unwrap();
        let mut r = toml::Table::new();
        let w = [what_if("learning.frozen=false@20").unwrap()];
        add_what_if(&mut t, &mut r, &w);
        let changes = t["change"].as_array().unwrap();
        assert_eq!(changes.len(), 2);
        assert_eq!(changes[1]["at"].as_integer(), Some(20));
        assert_eq!(changes[1]["set"]["learning.frozen"].as_bool(), Some(false));
        assert_eq!(
            r["what_if"].as_array().unwrap()[0].as_str(),
            Some("learning.frozen = false from step 20")
        );
    }
}
