//! The graph's event log across an outage. An event crosses the link like any sample, the
//! moment it is written — or never, if the link is down then (a peer unreachable, a bridge
//! restarting): Zenoh keeps nothing for a peer it cannot reach. So each bridge also keeps the
//! last [`KEPT`] events of its own host's processes and answers Zenoh queries for them on
//! `somnav/<graph>/event-log/<host>`, and asks the other bridges every period for theirs
//! since the last it got. An event fetched that way which the link did not bring within
//! [`HOLD`] is published here as its writer sent it (same sender, host, pid and number), so the
//! learner's recording holds the robot host's outage events; the logger records each event
//! once by its number and marks the ones that never came.

use serde::{Deserialize, Serialize};
use somnav_node::payload::{Event, EventKey, Level};
use somnav_node::{Inbox, IpcError, Node, Outbox};
use std::collections::{BTreeMap, HashSet, VecDeque};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::query::Queryable;
use zenoh::sample::Locality;

/// Events of its own host each bridge keeps for the others: an outage's worth, and more.
pub const KEPT: usize = 1024;
/// How long an event fetched from a peer waits for the link to bring it before it is
/// published here: the link takes a millisecond when it is up.
pub const HOLD: Duration = Duration::from_secs(1);

/// One event as it travels in a query's answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Wire {
    /// Its place in the answering bridge's keep.
    index: u64,
    step: u64,
    level: u32,
    process: String,
    host: String,
    pid: u32,
    number: u32,
    text: String,
}

impl Wire {
    fn of(index: u64, e: &Event) -> Wire {
        Wire {
            index,
            step: e.step,
            level: e.level.0,
            process: e.process().into(),
            host: e.host().into(),
            pid: e.pid,
            number: e.number,
            text: e.text().into(),
        }
    }

    fn event(&self) -> Event {
        Event::new(self.step, Level(self.level), &self.process, &self.text).from_origin(
            &self.host,
            self.pid,
            self.number,
        )
    }
}

/// A query's answer: who keeps the events (the bridge's run, so a restarted bridge's keep
/// is asked from its start) and those after the asker's cursor.
#[derive(Debug, Serialize, Deserialize)]
struct Answer {
    host: String,
    run: u64,
    events: Vec<Wire>,
}

/// This host's last events, numbered in the order they came.
#[derive(Debug)]
struct Keep {
    run: u64,
    next: u64,
    events: VecDeque<(u64, Event)>,
    keys: HashSet<EventKey>,
}

impl Keep {
    fn new(run: u64) -> Keep {
        Keep {
            run,
            next: 0,
            events: VecDeque::with_capacity(KEPT),
            keys: HashSet::new(),
        }
    }

    /// Keeps `e` (once: a writer's history, or an event the peers sent back, comes again).
    fn push(&mut self, e: Event) {
        if !self.keys.insert(e.key()) {
            return;
        }
        if self.events.len() == KEPT
            && let Some((_, old)) = self.events.pop_front()
        {
            self.keys.remove(&old.key());
        }
        self.events.push_back((self.next, e));
        self.next += 1;
    }

    /// The answer to an asker whose cursor is `after` (the run and last index it got).
    fn answer(&self, host: &str, after: Option<(u64, u64)>) -> Answer {
        let from = match after {
            Some((run, index)) if run == self.run => index + 1,
            _ => 0,
        };
        Answer {
            host: host.into(),
            run: self.run,
            events: self
                .events
                .iter()
                .filter(|(i, _)| *i >= from)
                .map(|(i, e)| Wire::of(*i, e))
                .collect(),
        }
    }
}

/// The cursor parameter of a query: `<host>=<run>.<index>` per peer, `;`-separated.
fn cursor_of(text: &str) -> Option<(u64, u64)> {
    let (run, index) = text.split_once('.')?;
    Some((run.parse().ok()?, index.parse().ok()?))
}

/// Events fetched from the peers, waiting for the link to bring them or for their turn.
#[derive(Debug, Default)]
struct Late {
    /// Every event of another host seen here (from the link, or published by this bridge).
    seen: HashSet<EventKey>,
    held: Vec<(Instant, Event)>,
}

impl Late {
    /// Notes an event of another host that is here now.
    fn saw(&mut self, e: &Event) {
        self.seen.insert(e.key());
    }

    /// Holds `e`, fetched at `now`, unless it is here already.
    fn hold(&mut self, e: Event, now: Instant) {
        let key = e.key();
        if !self.seen.contains(&key) && !self.held.iter().any(|(_, h)| h.key() == key) {
            self.held.push((now, e));
        }
    }

    /// The held events the link has not brought within [`HOLD`]: to publish now.
    fn due(&mut self, now: Instant) -> Vec<Event> {
        let mut out = Vec::new();
        let seen = &mut self.seen;
        self.held.retain(|(at, e)| {
            if seen.contains(&e.key()) {
                return false;
            }
            if now.duration_since(*at) < HOLD {
                return true;
            }
            seen.insert(e.key());
            out.push(*e);
            false
        });
        out
    }
}

/// The event log's side of one bridge: its reader and writer of the graph's `event` topic,
/// its keep and the Zenoh queryable serving it, and the thread asking the peers.
pub struct EventLog {
    host: String,
    reader: Inbox<Event>,
    writer: Outbox<Event>,
    keep: Arc<Mutex<Keep>>,
    fetched: Arc<Mutex<Vec<Event>>>,
    late: Late,
    _answers: Queryable<()>,
}

impl EventLog {
    /// The reader of this host's events: opened first thing, so the launcher (which waits
    /// for it) says nothing before it listens.
    pub fn reader(node: &Node) -> Result<Inbox<Event>, String> {
        node.reader::<Event>(somnav_node::payload::MAX_BUFFER)
            .map_err(|e| e.to_string())
    }

    /// Keeps `host`'s events from `reader`, answers for them, and asks the peers every
    /// `period`.
    pub fn start(
        node: &Node,
        reader: Inbox<Event>,
        session: &zenoh::Session,
        host: &str,
        period: Duration,
    ) -> Result<EventLog, String> {
        let text = |e: IpcError| e.to_string();
        let writer = node.publisher::<Event>().map_err(text)?;
        let graph = node.graph().to_string();
        let run = u64::from(std::process::id()) << 32
            | u64::from(
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.subsec_nanos()),
            );
        let keep = Arc::new(Mutex::new(Keep::new(run)));
        let own = format!("somnav/{graph}/event-log/{host}");
        let (serving, name) = (keep.clone(), host.to_string());
        let answers = session
            .declare_queryable(&own)
            .allowed_origin(Locality::Remote)
            .callback(move |q| {
                let after = q.parameters().get(name.as_str()).and_then(cursor_of);
                let answer = serving
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .answer(&name, after);
                if let Ok(body) = serde_json::to_vec(&answer) {
                    let _ = q.reply(q.key_expr().clone(), body).wait();
                }
            })
            .wait()
            .map_err(|e| format!("cannot declare the event log {own}: {e}"))?;
        let fetched = Arc::new(Mutex::new(Vec::new()));
        let (session, into) = (session.clone(), fetched.clone());
        let others = format!("somnav/{graph}/event-log/*");
        std::thread::Builder::new()
            .name("event-log".into())
            .spawn(move || {
                let mut cursors: BTreeMap<String, (u64, u64)> = BTreeMap::new();
                loop {
                    let started = Instant::now();
                    let got = fetch(&session, &others, &mut cursors, period);
                    if !got.is_empty() {
                        into.lock()
                            .unwrap_or_else(PoisonError::into_inner)
                            .extend(got);
                    }
                    std::thread::sleep(period.saturating_sub(started.elapsed()));
                }
            })
            .map_err(|e| format!("cannot start the event log's thread: {e}"))?;
        Ok(EventLog {
            host: host.to_string(),
            reader,
            writer,
            keep,
            fetched,
            late: Late::default(),
            _answers: answers,
        })
    }

    /// Takes the events that came since the last call: keeps this host's, notes the others',
    /// and publishes those fetched from the peers that the link did not bring in time.
    pub fn pump(&mut self) -> Result<(), String> {
        let now = Instant::now();
        while let Some(e) = self.reader.try_recv().map_err(|e| e.to_string())? {
            if e.host() == self.host {
                self.keep
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .push(e);
            } else {
                self.late.saw(&e);
            }
        }
        let fetched =
            std::mem::take(&mut *self.fetched.lock().unwrap_or_else(PoisonError::into_inner));
        for e in fetched {
            self.late.hold(e, now);
        }
        for e in self.late.due(now) {
            self.writer.send(e).map_err(|e| e.to_string())?;
        }
        Ok(())
    }
}

/// Asks every other bridge once for its events after `cursors`, within `timeout`; moves
/// each answering host's cursor on.
fn fetch(
    session: &zenoh::Session,
    others: &str,
    cursors: &mut BTreeMap<String, (u64, u64)>,
    timeout: Duration,
) -> Vec<Event> {
    let params: Vec<String> = cursors
        .iter()
        .map(|(h, (run, i))| format!("{h}={run}.{i}"))
        .collect();
    let selector = format!("{others}?{}", params.join(";"));
    let Ok(replies) = session
        .get(selector)
        .allowed_destination(Locality::Remote)
        .timeout(timeout)
        .wait()
    else {
        return Vec::new();
    };
    let mut out = Vec::new();
    while let Ok(reply) = replies.recv() {
        let Ok(sample) = reply.result() else { continue };
        let Ok(answer) = serde_json::from_slice::<Answer>(&sample.payload().to_bytes()) else {
            continue;
        };
        take(&answer, cursors, &mut out);
    }
    out
}

/// Takes an answer's events and moves its host's cursor to the last of them.
fn take(answer: &Answer, cursors: &mut BTreeMap<String, (u64, u64)>, out: &mut Vec<Event>) {
    if let Some(last) = answer.events.last() {
        cursors.insert(answer.host.clone(), (answer.run, last.index));
    }
    out.extend(answer.events.iter().map(Wire::event));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(host: &str, number: u32, text: &str) -> Event {
        Event::new(40 + u64::from(number), Level::WARN, "launcher", text)
            .from_origin(host, 77, number)
    }

    #[test]
    fn an_event_travels_whole_in_an_answer() {
        let e = ev("robot", 3, "link from 'robot' to 'learner' down at step 43");
        let w = Wire::of(9, &e);
        let back: Wire =
            serde_json::from_slice(&serde_json::to_vec(&w).expect("json")).expect("parse");
        assert_eq!(back, w);
        assert_eq!(back.event(), e);
        assert_eq!((back.index, e.sender()), (9, "launcher@robot".to_string()));
    }

    #[test]
    fn the_keep_answers_from_the_askers_cursor_once_each_and_the_last_1024() {
        let mut k = Keep::new(5);
        for n in 0..3 {
            k.push(ev("robot", n, "x"));
        }
        // The same event again (a writer's history after a reconnect) is kept once.
        k.push(ev("robot", 1, "x"));
        let all = k.answer("robot", None);
        assert_eq!((all.host.as_str(), all.run), ("robot", 5));
        let idx: Vec<u64> = all.events.iter().map(|w| w.index).collect();
        assert_eq!(idx, [0, 1, 2]);
        // After index 1 of this run: only 2. A cursor of another run (this bridge
        // restarted): everything.
        assert_eq!(k.answer("robot", Some((5, 1))).events.len(), 1);
        assert_eq!(k.answer("robot", Some((4, 1))).events.len(), 3);
        for n in 3..1100 {
            k.push(ev("robot", n, "x"));
        }
        let all = k.answer("robot", None);
        assert_eq!(all.events.len(), KEPT);
        assert_eq!(all.events[0].number, 1100 - 1024);
        // What fell out of the keep is no longer known: it would be kept again if it came.
        assert!(!k.keys.contains(&ev("robot", 0, "x").key()));
    }

    #[test]
    fn cursors_parse_and_move_to_the_last_event_of_each_answer() {
        assert_eq!(cursor_of("12.7"), Some((12, 7)));
        assert_eq!(cursor_of("12"), None);
        assert_eq!(cursor_of("a.7"), None);
        let mut k = Keep::new(8);
        for n in 0..4 {
            k.push(ev("robot", n, "x"));
        }
        let mut cursors = BTreeMap::new();
        let mut out = Vec::new();
        take(&k.answer("robot", None), &mut cursors, &mut out);
        assert_eq!((out.len(), cursors.get("robot")), (4, Some(&(8, 3))));
        // Nothing new: the cursor stays.
        take(&k.answer("robot", Some((8, 3))), &mut cursors, &mut out);
        assert_eq!((out.len(), cursors.get("robot")), (4, Some(&(8, 3))));
    }

    #[test]
    fn a_fetched_event_is_published_only_if_the_link_did_not_bring_it_within_the_hold() {
        let t0 = Instant::now();
        let mut late = Late::default();
        let (came, lost) = (ev("robot", 0, "came"), ev("robot", 1, "lost"));
        late.hold(came, t0);
        late.hold(lost, t0);
        late.hold(lost, t0 + Duration::from_millis(10));
        // The link brings one of them; nothing is due before the hold is over.
        late.saw(&came);
        assert!(late.due(t0 + HOLD / 2).is_empty());
        assert_eq!(late.due(t0 + HOLD), vec![lost]);
        // Published once: fetched again, it is seen already.
        late.hold(lost, t0 + HOLD);
        late.hold(came, t0 + HOLD);
        assert!(late.due(t0 + 3 * HOLD).is_empty());
    }
}
