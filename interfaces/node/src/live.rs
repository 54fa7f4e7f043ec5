//! Live parameters: a key of the config changed while the run goes on, at a step boundary,
//! by the process that owns it — scheduled in the config (`[[change]]`) or asked of a
//! running graph. A change is checked exactly as the config is: the key is set in the
//! component's own table, which is read back and validated by the config's own rules, so
//! the messages are the config's. The owner applies what is due at the step boundary,
//! announces each in the event log (so the recording has it at its step) and keeps the
//! applied ones in its checkpoint. The in-process runner applies the same changes at the
//! same steps, so a schedule keeps the two byte for byte the same.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
pub use serde_json::Value;
use std::collections::VecDeque;
use std::fmt;

use crate::declare::LiveTable;
use crate::payload::{LiveChange, LiveKind, Payload};
use crate::port::{Events, Inbox, IpcError, Node, Outbox};
use somnav_interfaces::config::Learning;

/// Most changes one run may schedule (each is a few lines of a config).
pub const MAX_CHANGES: usize = 10_000;

/// One change of a live parameter: from step `at` on, `key` (the config's dotted path,
/// `q_learner.temperature`) is `value`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Change {
    /// The first step that runs with the new value.
    pub at: u64,
    /// The config's dotted path.
    pub key: String,
    /// The value, as the config would write it.
    pub value: Value,
    /// The live order it came by (`somnav set`), if it did — kept in the owner's checkpoint,
    /// so the order sent again to an owner restarted from it is not applied twice, and in a
    /// replay's `[[change]]`, so the replay's checkpoints are the run's byte for byte.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<u64>,
}

impl fmt::Display for Change {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {} from step {}", self.key, self.value, self.at)
    }
}

/// A `[[change]]` table of a config: from step `at` on, each key of `set` (quoted: the
/// config's dotted path) takes its value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChangeSpec {
    /// The first step that runs with the new values.
    pub at: u64,
    /// Each key's new value.
    pub set: std::collections::BTreeMap<String, Value>,
    /// The live order the change replays (`somnav replay` writes it; see [`Change::id`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<u64>,
}

/// The changes of `specs`, one per key, in step order (keys of one step by name).
pub fn flatten<'a>(specs: impl IntoIterator<Item = &'a ChangeSpec>) -> Vec<Change> {
    let mut all: Vec<Change> = specs
        .into_iter()
        .flat_map(|s| {
            s.set.iter().map(|(key, value)| Change {
                at: s.at,
                key: key.clone(),
                value: value.clone(),
                id: s.id,
            })
        })
        .collect();
    all.sort_by_key(|c| c.at);
    all
}

/// Whether `key` is owned by the component whose config tables (or top-level keys) are
/// `sections` (`["q_learner", "learning"]`, `["rate_hz"]`).
pub fn owned_by(key: &str, sections: &[&str]) -> bool {
    let section = key.split_once('.').map_or(key, |(s, _)| s);
    sections.contains(&section)
}

/// The names of the live `tables`.
fn names(tables: &[LiveTable]) -> Vec<&'static str> {
    tables.iter().map(|t| t.name).collect()
}

/// A change as its owner applied it: kept in the owner's checkpoint, so a process restarted
/// by its policy resumes with the changed values, not the config's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Applied {
    /// The change.
    pub change: Change,
    /// The owner's learning step when it applied it: where a schedule set live starts.
    pub from: u64,
    /// The graph step a live order's change was applied from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<u64>,
}

/// The changes one component owns: those still to come, in step order (each with the id of
/// the live order it came by, if it did), and those applied.
#[derive(Debug, Clone, Default)]
pub struct Changes {
    pending: VecDeque<Change>,
    applied: Vec<Applied>,
}

impl Changes {
    /// The changes of `all` whose key `owns` says this component owns, in step order (a
    /// stable sort: two keys at one step keep the config's order).
    pub fn new(all: &[Change], owns: impl Fn(&str) -> bool) -> Changes {
        let mut pending: Vec<Change> = all.iter().filter(|c| owns(&c.key)).cloned().collect();
        pending.sort_by_key(|c| c.at);
        Changes {
            pending: pending.into(),
            applied: Vec::new(),
        }
    }

    /// Adds a change asked of the running graph (its `id` the order's), after those due
    /// before or at its step (so a scheduled change of its step comes first).
    pub fn add(&mut self, change: Change) {
        let i = self.pending.partition_point(|c| c.at <= change.at);
        self.pending.insert(i, change);
    }

    /// Whether order `id` is still to come.
    pub fn has(&self, id: u64) -> bool {
        self.pending.iter().any(|c| c.id == Some(id))
    }

    /// Takes the next change due at `step` (its `at` is `step` or before), if any.
    pub fn next_due(&mut self, step: u64) -> Option<Change> {
        if self.pending.front()?.at <= step {
            self.pending.pop_front()
        } else {
            None
        }
    }

    /// Notes a change as applied at learning step `from`.
    pub fn note(&mut self, change: Change, from: u64) {
        self.note_at(change, from, None);
    }

    /// Notes a change as applied at learning step `from`, graph step `step` (kept for a live
    /// order's).
    fn note_at(&mut self, change: Change, from: u64, step: Option<u64>) {
        self.applied.push(Applied { change, from, step });
    }

    /// The graph step order `id` was applied from, if it was.
    pub fn applied_step(&self, id: u64) -> Option<u64> {
        self.applied
            .iter()
            .find(|a| a.change.id == Some(id))
            .map(|a| a.step.unwrap_or(a.change.at))
    }

    /// Every change applied so far, in order (for a checkpoint).
    pub fn applied(&self) -> &[Applied] {
        &self.applied
    }

    /// Resumes from a checkpoint taken at `step` that had applied `applied`: those are
    /// applied again (by the caller, in order), and the scheduled ones they include — every
    /// one due at `step` or before — are not applied twice.
    pub fn resume(&mut self, step: u64, applied: &[Applied]) {
        self.pending.retain(|c| c.at > step);
        self.applied = applied.to_vec();
    }
}

/// `cfg` with `path` (dotted, inside `cfg`'s own table: `temperature`, `neural_gas.eta`)
/// set to `value`, read back and validated by `validate`: the config's own rules and
/// messages. `section` names the table in the messages (`q_learner`).
pub fn with_key<T: Serialize + DeserializeOwned>(
    cfg: &T,
    section: &str,
    path: &str,
    value: &Value,
    validate: impl Fn(&T) -> Result<(), String>,
) -> Result<T, String> {
    let mut table = serde_json::to_value(cfg).map_err(|e| e.to_string())?;
    let mut at = &mut table;
    for part in path.split('.') {
        at = match at {
            Value::Object(m) if m.contains_key(part) => &mut m[part],
            _ => return Err(format!("{section}.{path}: no such key")),
        };
    }
    *at = value.clone();
    let changed: T =
        serde_json::from_value(table).map_err(|e| format!("{section}.{path} = {value}: {e}"))?;
    validate(&changed)?;
    Ok(changed)
}

/// The refusal of a key the config has but that cannot change while the run goes on.
pub fn not_live(key: &str, why: &str) -> String {
    format!("{key} cannot change live: {why}")
}

/// `learning` with `learning.<key>` changed live to `value`: `frozen`, `sensory` and `motor`
/// may change; the scheme's phases are fixed for a run.
pub fn learning_changed(learning: &Learning, key: &str, value: &Value) -> Result<Learning, String> {
    match key {
        "frozen" | "sensory" | "motor" => with_key(learning, "learning", key, value, |_| Ok(())),
        "scheme" | "sequential_steps" => Err(not_live(
            &format!("learning.{key}"),
            "the scheme's phases are counted from the run's first step; set it in the \
             config, or freeze the maps live (learning.frozen)",
        )),
        _ => Err(format!("learning.{key}: no such key")),
    }
}

/// A `rate_hz` change applied to `pacer`, checked with the config's range.
pub fn set_rate(pacer: &mut crate::pacing::Pacer, c: &Change) -> Result<(), String> {
    let hz = c
        .value
        .as_f64()
        .ok_or_else(|| format!("rate_hz = {}: give a number of steps per second", c.value))?;
    somnav_interfaces::limits::rate_hz(hz)?;
    pacer.set_rate(hz);
    Ok(())
}

/// The live changes of one process: `apply(change, from)` applies one to the task's
/// parts, at the task's learning step `from`.
pub struct Live {
    changes: Changes,
    events: Option<Events>,
    desk: Option<Desk>,
    /// Keys whose scheduled changes are answered on the topic too (id 0), as a live order's
    /// are: those an owner may refuse when they come (`world`), so the launcher's
    /// `changes.csv` and the logger know what happened.
    reported: &'static [&'static str],
}

/// An owner's end of the `change` topic: the launcher's orders in, the owner's answers out.
struct Desk {
    inbox: Inbox<LiveChange>,
    out: Outbox<LiveChange>,
    sections: Vec<&'static str>,
    who: String,
    host: String,
}

impl Desk {
    fn answer(&self, order: &LiveChange, kind: LiveKind, step: u64, from: u64, why: &str) {
        let mut m = order.reply(kind, &self.who, &self.host);
        (m.step, m.from) = (step, from);
        m.set_text(why);
        // An answer not sent leaves the asker to say so (it waits for every owner).
        let _ = self.out.send(m);
    }
}

impl Live {
    /// The changes of `all` whose keys are in the live `tables` (the owner's), reported to
    /// `events` (none in a unit test).
    pub fn new(all: &[Change], tables: &[LiveTable], events: Option<Events>) -> Live {
        let sections = names(tables);
        let owns = |k: &str| owned_by(k, &sections);
        Live {
            changes: Changes::new(all, owns),
            events,
            desk: None,
            reported: &[],
        }
    }

    /// Answers the scheduled changes of `keys` too, APPLIED or REFUSED with id 0.
    pub fn reporting(mut self, keys: &'static [&'static str]) -> Live {
        self.reported = keys;
        self
    }

    /// Takes the changes asked of the running graph too (`somnav set`): the orders of the
    /// keys of the live `tables` on `node`'s `change` topic, answered as `who`.
    pub fn asked_on(
        mut self,
        node: &Node,
        tables: &[LiveTable],
        who: &str,
    ) -> Result<Live, IpcError> {
        self.desk = Some(Desk {
            inbox: node.reader(LiveChange::MAX_BUFFER)?,
            out: node.publisher()?,
            sections: names(tables),
            who: who.to_string(),
            host: node.host().to_string(),
        });
        Ok(self)
    }

    /// Takes the orders waiting, before step `step` runs: each of a key this owner has is
    /// queued in step order and answered QUEUED (one due already applies at `step`, late).
    pub fn take_orders(&mut self, step: u64) {
        let Some(d) = &self.desk else {
            return;
        };
        while let Ok(Some(m)) = d.inbox.try_recv() {
            if m.kind != LiveKind::ORDER || !owned_by(m.key(), &d.sections) {
                continue;
            }
            // An order sent again (this owner restarted): answered as it stands.
            if let Some(s) = self.changes.applied_step(m.id) {
                d.answer(&m, LiveKind::APPLIED, s, 0, "");
                continue;
            }
            if self.changes.has(m.id) {
                d.answer(&m, LiveKind::QUEUED, m.at.max(step), 0, "");
                continue;
            }
            match serde_json::from_str::<Value>(m.value()) {
                Ok(value) => {
                    let at = m.at.max(1);
                    let c = Change {
                        at,
                        key: m.key().to_string(),
                        value,
                        id: Some(m.id),
                    };
                    self.changes.add(c);
                    d.answer(&m, LiveKind::QUEUED, at.max(step), 0, "");
                }
                Err(e) => d.answer(
                    &m,
                    LiveKind::REFUSED,
                    step,
                    0,
                    &format!("{} = {}: no JSON value ({e})", m.key(), m.value()),
                ),
            }
        }
    }

    /// Applies what is due at `step` (every change whose `at` is `step` or before, in order),
    /// at learning step `from`; whether any was applied (the state to checkpoint changed). A
    /// change refused now (it was checked with the config, so only a value another change
    /// made impossible) is reported and the run goes on without it.
    pub fn apply_due(
        &mut self,
        step: u64,
        from: u64,
        mut apply: impl FnMut(&Change, u64) -> Result<(), String>,
    ) -> bool {
        let mut any = false;
        while let Some(c) = self.changes.next_due(step) {
            let id =
                c.id.or_else(|| self.reported.contains(&c.key.as_str()).then_some(0));
            let order = id.map(|id| {
                let mut m = LiveChange::new(LiveKind::ORDER, id, "", "");
                m.set_change(&c.key, &c.value.to_string());
                m.at = c.at;
                m
            });
            let result = apply(&c, from);
            if let (Some(d), Some(o)) = (&self.desk, &order) {
                match &result {
                    Ok(()) => d.answer(o, LiveKind::APPLIED, step, from, ""),
                    Err(why) => d.answer(o, LiveKind::REFUSED, step, from, why),
                }
            }
            match result {
                Ok(()) => {
                    if let Some(e) = &self.events {
                        let late = if c.at < step {
                            format!(" (due at step {}: the steps between were not run)", c.at)
                        } else {
                            String::new()
                        };
                        e.announce(
                            step,
                            &format!("{} = {} from step {step}{late}", c.key, c.value),
                        );
                    }
                    let at = c.id.map(|_| step);
                    self.changes.note_at(c, from, at);
                    any = true;
                }
                Err(why) => {
                    if let Some(e) = &self.events {
                        e.warn(step, &format!("change refused at step {step}: {why}"));
                    }
                }
            }
        }
        any
    }

    /// Resumes after a checkpoint of `step` that had applied `applied`: each is applied
    /// again in order, at the learning step it was first applied at.
    pub fn resume(
        &mut self,
        step: u64,
        applied: &[Applied],
        mut apply: impl FnMut(&Change, u64) -> Result<(), String>,
    ) -> Result<(), String> {
        for a in applied {
            apply(&a.change, a.from)
                .map_err(|why| format!("its live change {} no longer applies: {why}", a.change))?;
        }
        self.changes.resume(step, applied);
        if let (Some(e), false) = (&self.events, applied.is_empty()) {
            let list: Vec<String> = applied
                .iter()
                .map(|a| format!("{} = {}", a.change.key, a.change.value))
                .collect();
            e.info(
                step,
                &format!("resumed with its live changes: {}", list.join(", ")),
            );
        }
        Ok(())
    }

    /// A body's changes due before the frame of `step` goes out: `rate_hz` paces `pacer`
    /// from that frame on (checked with the config's range).
    pub fn pace(&mut self, pacer: &mut crate::pacing::Pacer, step: u64) {
        self.take_orders(step);
        self.apply_due(step, step, |c, _| set_rate(pacer, c));
    }

    /// Every change applied so far, in order (for the checkpoint).
    pub fn applied(&self) -> Vec<Applied> {
        self.changes.applied().to_vec()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Part {
        rate: f32,
        inner: Inner,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Inner {
        on: bool,
    }

    fn check(p: &Part) -> Result<(), String> {
        if p.rate > 0.0 {
            Ok(())
        } else {
            Err(format!("part.rate = {} must be > 0", p.rate))
        }
    }

    fn part() -> Part {
        Part {
            rate: 0.5,
            inner: Inner { on: false },
        }
    }

    #[test]
    fn a_key_is_set_and_checked_by_the_configs_own_rules() {
        let p = with_key(&part(), "part", "inner.on", &json!(true), check).unwrap();
        assert_eq!(p.inner, Inner { on: true });
        assert_eq!(p.rate, 0.5);
        let p = with_key(&part(), "part", "rate", &json!(0.25), check).unwrap();
        assert_eq!(p.rate, 0.25);
        // The config's message, word for word.
        assert_eq!(
            with_key(&part(), "part", "rate", &json!(-1.0), check).unwrap_err(),
            "part.rate = -1 must be > 0"
        );
        let e = with_key(&part(), "part", "rate", &json!("fast"), check).unwrap_err();
        assert!(e.starts_with("part.rate = \"fast\": invalid type"), "{e}");
        assert_eq!(
            with_key(&part(), "part", "inner.off", &json!(1), check).unwrap_err(),
            "part.inner.off: no such key"
        );
        assert_eq!(
            with_key(&part(), "part", "rate.x", &json!(1), check).unwrap_err(),
            "part.rate.x: no such key"
        );
    }

    fn change(at: u64, key: &str) -> Change {
        Change {
            at,
            key: key.into(),
            value: json!(1),
            id: None,
        }
    }

    #[test]
    fn an_owner_takes_its_own_changes_in_step_order() {
        let all = [
            change(30, "a.x"),
            change(10, "b.y"),
            change(10, "a.y"),
            change(20, "a.z"),
        ];
        let mut c = Changes::new(&all, |k| k.starts_with("a."));
        assert_eq!(c.next_due(9), None);
        assert_eq!(c.next_due(10).map(|c| c.key), Some("a.y".into()));
        assert_eq!(c.next_due(10), None);
        // A step skipped (a gap after a restart): what was due is applied at the next one.
        assert_eq!(c.next_due(25).map(|c| c.key), Some("a.z".into()));
        assert_eq!(c.next_due(25), None);
        c.note(change(10, "a.y"), 7);
        assert_eq!(c.applied()[0].from, 7);
    }

    #[test]
    fn the_learning_keys_change_live_but_not_the_scheme() {
        let l = Learning::default();
        let frozen = learning_changed(&l, "frozen", &json!(true)).unwrap();
        assert!(frozen.frozen);
        assert_eq!(
            learning_changed(&frozen, "frozen", &json!(false)).unwrap(),
            l
        );
        let e = learning_changed(&l, "scheme", &json!("sequential")).unwrap_err();
        assert!(e.starts_with("learning.scheme cannot change live: "), "{e}");
        let e = learning_changed(&l, "frozen", &json!("yes")).unwrap_err();
        assert!(
            e.starts_with("learning.frozen = \"yes\": invalid type"),
            "{e}"
        );
        let e = learning_changed(&l, "thawed", &json!(true)).unwrap_err();
        assert_eq!(e, "learning.thawed: no such key");
    }

    #[test]
    fn a_resumed_owner_does_not_apply_a_change_twice() {
        let all = [change(10, "a.x"), change(20, "a.y"), change(30, "a.z")];
        let mut c = Changes::new(&all, |_| true);
        let before = [
            Applied {
                change: change(10, "a.x"),
                from: 9,
                step: None,
            },
            Applied {
                change: Change {
                    id: Some(7 << 32 | 1),
                    ..change(20, "a.y")
                },
                from: 19,
                step: Some(21),
            },
        ];
        // The checkpoint of step 20 had applied the change of step 10 (and that of 20).
        c.resume(20, &before);
        assert_eq!(c.applied(), &before);
        // The live order applied before the checkpoint, sent again: known, from its step.
        assert_eq!(c.applied_step(7 << 32 | 1), Some(21));
        assert_eq!(c.applied_step(8 << 32 | 1), None);
        assert_eq!(c.next_due(25), None);
        assert_eq!(c.next_due(30).map(|c| c.key), Some("a.z".into()));
    }
}
