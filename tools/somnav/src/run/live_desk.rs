//! `somnav set` and `somnav get` as the launcher answers them. A change asked of the running
//! graph is checked as the config is (after its schedule and the changes taken before it, in
//! step order), ordered from a step every owner is still before, and answered once each owner
//! has taken it; each owner's APPLIED answer is a row of `changes.csv`. `get` lists the live
//! keys with their values and where each came from. All of it travels on the `change` topic,
//! so an owner on another host hears the order and its answer comes back.

use crate::plan::Plan;
use crate::step_log::StepLog;
use crate::supervise::Slot;
use somnav_node::live::{Change, ChangeSpec, Value};
use somnav_node::payload::BodyKind;
use somnav_node::payload::{Flag, LiveChange, LiveKind, Payload};
use somnav_node::{Events, Inbox, Node, Outbox, Role};
use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

mod again;
use again::{Again, CONFIRM_AFTER};

/// How long an ask waits for its owners before the launcher answers without them (less than
/// the client waits, so it hears why).
const OWNERS_WITHIN: Duration = Duration::from_secs(8);

/// How far past the newest step a change asked for "now" is ordered: 2 steps, or the steps
/// of 100 ms at the rate of the last second if more, so every owner is still before it
/// (each hears the order within a millisecond or so).
fn lead(steps_per_s: f64) -> u64 {
    2 + (steps_per_s * 0.1).ceil() as u64
}

/// A change asked live and ordered (by this launcher or another host's).
struct Taken {
    id: u64,
    change: Change,
    source: String,
    /// The order as sent, to send again to an owner that restarted.
    order: LiveChange,
    /// The processes that own its key.
    owners: Vec<String>,
    /// The steps its rows of `changes.csv` have (one per distinct step its owners applied
    /// it from).
    rows: Vec<u64>,
    /// The owners whose APPLIED was heard.
    applied_by: Vec<String>,
    /// Since when the graph is past its step (its APPLIEDs are then due), and how often the
    /// owners not heard were asked again.
    due_since: Option<Instant>,
    confirms: u32,
}

/// An ask waiting for its owners' answers.
struct Waiting {
    ask: LiveChange,
    at: u64,
    owners: Vec<String>,
    queued: Vec<String>,
    applied: BTreeMap<String, u64>,
    refused: BTreeMap<String, String>,
    by: Instant,
}

/// The launcher's end of the `change` topic.
pub(super) struct LiveDesk {
    inbox: Inbox<LiveChange>,
    out: Outbox<LiveChange>,
    host: String,
    pid: u32,
    taken: Vec<Taken>,
    waiting: Vec<Waiting>,
    /// (when, newest step) over the last second, for the rate.
    recent: VecDeque<(Instant, u64)>,
    /// The pid of each process of this host as last seen: a new one is a restart.
    pids: BTreeMap<String, u32>,
    /// The orders to send again, each to an owner that has not answered it yet, and why.
    resend: Vec<(u64, String, Again)>,
    last_resend: Instant,
}

impl LiveDesk {
    /// The desk of the launcher on `node`.
    pub(super) fn open(node: &Node) -> anyhow::Result<LiveDesk> {
        Ok(LiveDesk {
            inbox: node.reader(LiveChange::MAX_BUFFER)?,
            out: node.publisher()?,
            host: node.host().to_string(),
            pid: std::process::id(),
            taken: Vec::new(),
            waiting: Vec::new(),
            recent: VecDeque::new(),
            pids: BTreeMap::new(),
            resend: Vec::new(),
            last_resend: Instant::now(),
        })
    }

    /// The changes asked of the run (`somnav set --at`) that it took and that no owner
    /// applied: those due after its end, described as the schedule's are at the end.
    pub(super) fn unreached(&self) -> Vec<String> {
        self.taken
            .iter()
            .filter(|t| t.rows.is_empty())
            .map(|t| {
                format!(
                    "{} = {} at step {} ({})",
                    t.change.key, t.change.value, t.change.at, t.source
                )
            })
            .collect()
    }

    /// One round: the asks and answers that came, and the answers now due.
    pub(super) fn serve(
        &mut self,
        plan: &Plan,
        log: &mut StepLog,
        slots: &mut [Slot],
        events: &Events,
    ) -> anyhow::Result<()> {
        let now = Instant::now();
        self.recent.push_back((now, log.newest()));
        while self
            .recent
            .front()
            .is_some_and(|(t, _)| now.duration_since(*t) > Duration::from_secs(1))
        {
            self.recent.pop_front();
        }
        self.watch_restarts(slots);
        while let Some(m) = self.inbox.try_recv()? {
            match m.kind {
                LiveKind::SET if m.to_pid == self.pid => self.set(&m, plan, log, slots, events)?,
                LiveKind::GET if m.to_pid == self.pid => self.get(&m, plan, log)?,
                LiveKind::ORDER => self.heard_order(&m, plan, log.newest(), events),
                LiveKind::CHECKPOINT if m.to_pid == self.pid => {
                    self.checkpoints(&m, slots, log.newest(), events)?;
                }
                // Passed on by another host's launcher.
                LiveKind::CHECKPOINT if m.to_pid == 0 && m.host() != self.host => {
                    let asked = super::checkpoints::ask(slots);
                    events.info(
                        log.newest(),
                        &format!("checkpoints asked of {}", asked.join(", ")),
                    );
                }
                LiveKind::QUEUED | LiveKind::APPLIED | LiveKind::REFUSED => {
                    self.heard_answer(&m, log, events)?;
                }
                _ => {}
            }
        }
        self.confirm_unheard(now, log.newest(), CONFIRM_AFTER, events);
        self.send_again(now)?;
        self.answer_due(now, log.newest())
    }

    fn steps_per_s(&self) -> f64 {
        match (self.recent.front(), self.recent.back()) {
            (Some((t0, s0)), Some((t1, s1))) if t1 > t0 => {
                (s1.saturating_sub(*s0)) as f64 / t1.duration_since(*t0).as_secs_f64()
            }
            _ => 0.0,
        }
    }

    fn answer(&self, ask: &LiveChange, done: bool, step: u64, text: &str) -> anyhow::Result<()> {
        let mut a = ask.reply(LiveKind::ANSWER, Role::LAUNCHER.name(), &self.host);
        (a.done, a.step) = (Flag::from(done), step);
        a.set_text(text);
        Ok(self.out.send(a)?)
    }

    /// A client's ask for the checkpoints now: this host's processes asked, the other hosts'
    /// launchers told (on a graph over several), the client answered with who was asked.
    fn checkpoints(
        &self,
        ask: &LiveChange,
        slots: &[Slot],
        newest: u64,
        events: &Events,
    ) -> anyhow::Result<()> {
        let asked = super::checkpoints::ask(slots);
        let mut text = format!("checkpoints asked of {}", asked.join(", "));
        if !self.host.is_empty() {
            let mut on = ask.reply(LiveKind::CHECKPOINT, Role::LAUNCHER.name(), &self.host);
            on.to_pid = 0;
            self.out.send(on)?;
            text.push_str(" here, and of the other hosts' by their launchers");
        }
        events.info(newest, &text);
        self.answer(
            ask,
            !asked.is_empty() || !self.host.is_empty(),
            newest,
            &text,
        )
    }

    /// A SET: refused with the config's own message, or ordered.
    fn set(
        &mut self,
        ask: &LiveChange,
        plan: &Plan,
        log: &StepLog,
        slots: &mut [Slot],
        events: &Events,
    ) -> anyhow::Result<()> {
        let newest = log.newest();
        let key = ask.key().to_string();
        let value: Value = match serde_json::from_str(ask.value()) {
            Ok(v) => v,
            Err(e) => {
                let why = format!("{key} = {}: no value ({e})", ask.value());
                return self.answer(ask, false, newest, &why);
            }
        };
        let at = match ask.at {
            0 => newest + lead(self.steps_per_s()),
            at if at <= newest => {
                let why = format!(
                    "step {at} has passed: the graph is at step {newest}; give a later --at, \
                     or none for the next step that may"
                );
                return self.answer(ask, false, newest, &why);
            }
            at => at,
        };
        let change = Change {
            at,
            key: key.clone(),
            value,
            id: None,
        };
        if let Err(why) = self.check(plan, &change) {
            return self.answer(ask, false, newest, &why);
        }
        if let Err(why) = answerable(&change) {
            return self.answer(ask, false, newest, &why);
        }
        let owners = plan.owners_of(&key);
        if owners.iter().any(|o| o == Role::BODY.name()) && plan.body == BodyKind::REPLAY {
            let why = format!("{key} cannot change live: a replay keeps the recorded pace");
            return self.answer(ask, false, newest, &why);
        }
        let down = slots
            .iter_mut()
            .filter(|s| {
                let name = s.owner();
                owners.contains(&name)
            })
            .find_map(|s| (!s.alive()).then(|| s.name()));
        if let Some(down) = down {
            let why = format!(
                "the {down} is not running now (restarting?): nothing was changed; ask again once \
                 somnav status shows it up"
            );
            return self.answer(ask, false, newest, &why);
        }
        let mut order = ask.reply(LiveKind::ORDER, Role::LAUNCHER.name(), &self.host);
        order.at = at;
        order.count = owners.len() as u32;
        self.out.send(order)?;
        let source = format!("somnav set (pid {})", ask.from_pid);
        events.info(newest, &format!("{source}: {change} asked"));
        self.taken.push(Taken {
            id: ask.id,
            change,
            source,
            order,
            owners: owners.clone(),
            rows: Vec::new(),
            applied_by: Vec::new(),
            due_since: None,
            confirms: 0,
        });
        self.waiting.push(Waiting {
            ask: *ask,
            at,
            owners,
            queued: Vec::new(),
            applied: BTreeMap::new(),
            refused: BTreeMap::new(),
            by: Instant::now() + OWNERS_WITHIN,
        });
        Ok(())
    }

    /// The config's schedule with the changes taken live (up to a step: those applied by
    /// then, from where they took effect).
    fn run_with(&self, plan: &Plan, upto: Option<u64>) -> Vec<ChangeSpec> {
        let mut run = plan.live.changes.clone();
        if let Some(step) = upto {
            run.retain(|c| c.at <= step);
        }
        for t in &self.taken {
            let at = match upto {
                Some(step) => match t.rows.first() {
                    Some(&from) if from <= step => from,
                    _ => continue,
                },
                None => t.change.at,
            };
            run.push(spec(at, &t.change.key, &t.change.value));
        }
        run
    }

    /// `change` checked after the schedule and the changes taken before it, by its owner's
    /// rules: the config's message, with the key in place of the file.
    fn check(&self, plan: &Plan, change: &Change) -> Result<(), String> {
        let mut run = self.run_with(plan, None);
        run.push(spec(change.at, &change.key, &change.value));
        let ours = run.len() - 1;
        match plan.live.owners().after(&run) {
            Ok(_) => Ok(()),
            Err((i, m)) if i == ours => {
                let prefix = format!("[[change]] at = {}: ", change.at);
                Err(m.strip_prefix(&prefix).unwrap_or(&m).to_string())
            }
            Err((_, m)) => Err(format!("{change} would leave a later change invalid: {m}")),
        }
    }

    /// A GET: a VALUE per live key under the asked one, then the ANSWER.
    fn get(&mut self, ask: &LiveChange, plan: &Plan, log: &StepLog) -> anyhow::Result<()> {
        let newest = log.newest();
        let owners = plan.live.owners();
        let now = match owners.after(&self.run_with(plan, Some(newest))) {
            Ok(t) => t,
            Err((_, m)) => return self.answer(ask, false, newest, &m),
        };
        // The last change of each key, by step: where its value came from.
        let mut origin: BTreeMap<String, String> = BTreeMap::new();
        for c in somnav_node::live::flatten(plan.live.changes.iter()) {
            if c.at <= newest {
                origin.insert(c.key.clone(), format!("[[change]] at step {}", c.at));
            }
        }
        for t in &self.taken {
            if let Some(&from) = t.rows.first().filter(|&&s| s <= newest) {
                origin.insert(
                    t.change.key.clone(),
                    format!("{} from step {from}", t.source),
                );
            }
        }
        // The keys are tried on the values that hold now.
        let keys = owners.keys(&now);
        let wanted = ask.key();
        let mut sent = 0;
        for (key, value) in keys {
            if !(wanted.is_empty() || key == wanted || key.starts_with(&format!("{wanted}."))) {
                continue;
            }
            let mut v = ask.reply(LiveKind::VALUE, Role::LAUNCHER.name(), &self.host);
            v.set_change(&key, &tidy(&value).to_string());
            let mut from = origin.get(&key).cloned().unwrap_or_else(|| "config".into());
            if key == "q_learner.temperature" {
                from = format!("{from}; T = {} at step {newest}", log.temperature);
            }
            if let Some(robots) = robots_of(plan, &key) {
                from = format!("{from}; {robots}");
            }
            v.set_text(&from);
            v.step = newest;
            self.out.send(v)?;
            sent += 1;
        }
        if sent == 0 {
            let why = format!("{wanted}: no live key; somnav get lists them all");
            return self.answer(ask, false, newest, &why);
        }
        let mut a = ask.reply(LiveKind::ANSWER, Role::LAUNCHER.name(), &self.host);
        (a.done, a.step, a.count) = (Flag::YES, newest, sent);
        a.set_text(&format!("{sent} live keys at step {newest}"));
        Ok(self.out.send(a)?)
    }

    /// An order this launcher did not send: another host's launcher's (it counts for this
    /// host's checks too), or a program's of this machine that wrote onto the topic itself.
    /// Either way its owners may apply it, so it is taken: what they apply has its row in
    /// `changes.csv` and its value in `somnav get`, whoever ordered it.
    fn heard_order(&mut self, m: &LiveChange, plan: &Plan, newest: u64, events: &Events) {
        if self.taken.iter().any(|t| t.id == m.id) {
            return;
        }
        let source = if m.host() == self.host {
            let s = format!(
                "an order this launcher did not send (from pid {} as '{}')",
                m.from_pid,
                m.who()
            );
            events.warn(
                newest,
                &format!(
                    "{s}: {} = {} at step {}; recorded where its owners apply it",
                    m.key(),
                    m.value(),
                    m.at
                ),
            );
            s
        } else {
            format!("somnav set (pid {}, host {})", m.from_pid, m.host())
        };
        if let Ok(value) = serde_json::from_str(m.value()) {
            self.taken.push(Taken {
                id: m.id,
                change: Change {
                    at: m.at,
                    key: m.key().into(),
                    value,
                    id: None,
                },
                source,
                order: *m,
                owners: plan.owners_of(m.key()),
                rows: Vec::new(),
                applied_by: Vec::new(),
                due_since: None,
                confirms: 0,
            });
        }
    }

    /// An owner's answer: the ask's progress, and a row of `changes.csv` for an APPLIED.
    fn heard_answer(
        &mut self,
        m: &LiveChange,
        log: &mut StepLog,
        events: &Events,
    ) -> anyhow::Result<()> {
        if let Some(i) = self
            .resend
            .iter()
            .position(|(id, who, _)| *id == m.id && who == m.who())
            && self.resend.remove(i).2 == Again::Restarted
        {
            events.announce(
                m.step,
                &format!(
                    "the restarted {} took its live change {} = {} again ({})",
                    m.who(),
                    m.key(),
                    m.value(),
                    m.kind.name()
                ),
            );
        }
        if let Some(w) = self.waiting.iter_mut().find(|w| w.ask.id == m.id) {
            let who = m.who().to_string();
            match m.kind {
                LiveKind::QUEUED => w.queued.push(who),
                LiveKind::APPLIED => {
                    w.applied.insert(who, m.step);
                }
                _ => {
                    w.refused.insert(who, m.text().to_string());
                }
            }
        }
        // A scheduled change its owner reports (id 0): its row, or its refusal.
        if m.id == 0 && matches!(m.kind, LiveKind::APPLIED | LiveKind::REFUSED) {
            let why = (m.kind == LiveKind::REFUSED).then(|| m.text());
            return Ok(log.answered(m.key(), m.at, m.step, why)?);
        }
        let Some(i) = self.taken.iter().position(|t| t.id == m.id) else {
            return Ok(());
        };
        if m.kind == LiveKind::APPLIED && !self.taken[i].applied_by.iter().any(|o| o == m.who()) {
            self.taken[i].applied_by.push(m.who().to_string());
        }
        match m.kind {
            LiveKind::APPLIED if !self.taken[i].rows.contains(&m.step) => {
                let t = &mut self.taken[i];
                t.rows.push(m.step);
                t.rows.sort_unstable();
                log.asked(m.step, &t.change, &t.source)?;
            }
            LiveKind::REFUSED => {
                // Not taken after all: later checks go without it.
                self.taken.remove(i);
            }
            _ => {}
        }
        Ok(())
    }

    /// Answers each ask whose owners have all answered, or whose time is up.
    fn answer_due(&mut self, now: Instant, newest: u64) -> anyhow::Result<()> {
        let mut i = 0;
        while i < self.waiting.len() {
            let w = &self.waiting[i];
            let heard = |o: &String| {
                w.queued.contains(o) || w.applied.contains_key(o) || w.refused.contains_key(o)
            };
            let all_heard = w.owners.iter().all(heard);
            let all_applied = w.owners.iter().all(|o| w.applied.contains_key(o));
            let verdict = if let Some((who, why)) = w.refused.iter().next() {
                Some((false, w.at, format!("refused by the {who}: {why}"), 0))
            } else if all_applied {
                Some((true, w.at, applied_words(w), 0))
            } else if all_heard && w.ask.at != 0 {
                Some((true, w.at, format!("queued: applies from step {}", w.at), 0))
            } else if now >= w.by && all_heard {
                Some((
                    true,
                    w.at,
                    format!(
                        "queued for step {}: the graph is at step {newest} and has not reached \
                         it (is it held?)",
                        w.at
                    ),
                    0,
                ))
            } else if now >= w.by {
                let silent: Vec<&str> = w
                    .owners
                    .iter()
                    .filter(|o| !heard(o))
                    .map(String::as_str)
                    .collect();
                Some((
                    false,
                    newest,
                    format!(
                        "the {} did not answer within {} s: the change may still apply; \
                         somnav get shows what holds",
                        silent.join(" and the "),
                        OWNERS_WITHIN.as_secs()
                    ),
                    silent.len() as u32,
                ))
            } else {
                None
            };
            match verdict {
                Some((done, step, text, silent)) => {
                    let w = self.waiting.remove(i);
                    let step = w.applied.values().copied().min().unwrap_or(step);
                    let mut a = w
                        .ask
                        .reply(LiveKind::ANSWER, Role::LAUNCHER.name(), &self.host);
                    (a.done, a.step, a.count) = (Flag::from(done), step, silent);
                    a.set_text(&text);
                    self.out.send(a)?;
                }
                None => i += 1,
            }
        }
        Ok(())
    }
}

/// Refuses a live pace so slow that the graph could not answer the next change in time:
/// the body takes changes between its frames, so a `rate_hz` whose period is longer than
/// half of [`OWNERS_WITHIN`] (0.01 Hz: one frame in 100 s) would leave every later `somnav
/// set` unanswered, and its client told the change may or may not apply. The config may set
/// any pace of the range; a live change keeps the graph answerable.
fn answerable(change: &Change) -> Result<(), String> {
    let least = 2.0 / OWNERS_WITHIN.as_secs_f64();
    match change.value.as_f64() {
        Some(hz) if change.key == "rate_hz" && hz < least => Err(format!(
            "rate_hz = {hz} live: one frame in {:.0} s, and the graph takes changes between \
             frames, so the next change could not be answered within the {} s the launcher \
             waits; give a live rate_hz of at least {least} (a slower pace goes in the config)",
            1.0 / hz,
            OWNERS_WITHIN.as_secs()
        )),
        _ => Ok(()),
    }
}

/// For a fleet, which robots the value of `key` holds for: each robot's if its robots'
/// processes own it, and those that do not (a robot in a world of its own takes no change
/// of world); none for a learner's key or a lone robot.
fn robots_of(plan: &Plan, key: &str) -> Option<String> {
    let fleet: Vec<String> = plan
        .nodes
        .iter()
        .filter(|n| n.kind.role == Role::BODY)
        .filter_map(|n| n.robot())
        .collect();
    let owners = plan.owners_of(key);
    let owns = |r: &String| {
        let seat = somnav_node::fleet::Seat {
            index: 0,
            name: r.clone(),
        };
        crate::plan::SEATED
            .iter()
            .any(|role| owners.contains(&somnav_node::fleet::owner_name(role.name(), Some(&seat))))
    };
    let (holds, not): (Vec<String>, Vec<String>) = fleet.into_iter().partition(owns);
    match (holds.is_empty(), not.is_empty()) {
        (true, _) => None,
        (false, true) => Some(format!("each robot: {}", holds.join(", "))),
        (false, false) => Some(format!(
            "robots {}; not {} (a world of its own)",
            holds.join(", "),
            not.join(", ")
        )),
    }
}

/// "applied from step N", saying so when owners differ or when the graph had passed the step
/// asked for.
fn applied_words(w: &Waiting) -> String {
    let first = w.applied.values().copied().min().unwrap_or(w.at);
    let last = w.applied.values().copied().max().unwrap_or(w.at);
    let mut s = format!("applied from step {first}");
    if first != last {
        let each: Vec<String> = w
            .applied
            .iter()
            .map(|(who, step)| format!("the {who} from step {step}"))
            .collect();
        s = format!("applied: {}", each.join(", "));
    }
    if last > w.at {
        s.push_str(&format!(
            " (asked for step {}: the graph had passed it)",
            w.at
        ));
    }
    s
}

/// A `[[change]]` of one key.
fn spec(at: u64, key: &str, value: &Value) -> ChangeSpec {
    ChangeSpec {
        at,
        set: BTreeMap::from([(key.to_string(), value.clone())]),
        id: None,
    }
}

/// `v` with each number that is an `f32` widened (the configs' reals) written as that
/// `f32` (0.8, not 0.800000011920929).
fn tidy(v: &Value) -> Value {
    match v {
        Value::Number(n) if n.is_f64() => n
            .as_f64()
            .filter(|x| f64::from(*x as f32) == *x)
            .and_then(|x| format!("{}", x as f32).parse::<serde_json::Number>().ok())
            .map_or_else(|| v.clone(), Value::Number),
        Value::Object(m) => Value::Object(m.iter().map(|(k, x)| (k.clone(), tidy(x))).collect()),
        Value::Array(a) => Value::Array(a.iter().map(tidy).collect()),
        _ => v.clone(),
    }
}

#[cfg(test)]
mod tests;
