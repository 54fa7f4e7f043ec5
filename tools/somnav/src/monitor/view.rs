//! What `somnav top` shows, gathered as a client that only polls: each launcher's status,
//! each process's report of itself, each bridge's link. It opens no reader of a per-step
//! topic, so the graph does no work for it beyond the few reports a second it sends anyway.

use serde::Serialize;
use somnav_node::payload::{
    GraphStatus, LearningCurves, LinkStatus, MAX_PROCS, Payload, ProcStats, ProcStatus, SensorFrame,
};
use somnav_node::port::Seat;
use somnav_node::{Inbox, Node, Role};
use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

/// A report older than this is of a process that stopped reporting (hung, or gone).
const STALE: Duration = Duration::from_secs(2);

/// Rates are counted over about this much of the reports' own time.
const RATE_WINDOW_MS: u64 = 1000;

/// The readers of a running graph's status, reports and links, and what they said last.
pub struct Watch {
    /// The graph watched.
    pub graph: String,
    _node: Node,
    status: Inbox<GraphStatus>,
    links: Inbox<LinkStatus>,
    reports: Inbox<ProcStats>,
    parts: BTreeMap<String, (Instant, GraphStatus)>,
    seen: BTreeMap<(String, String), VecDeque<(Instant, ProcStats)>>,
    link: BTreeMap<String, (Instant, LinkStatus)>,
    curves_in: Inbox<LearningCurves>,
    /// The newest curves of each host's launcher.
    run_curves: BTreeMap<String, LearningCurves>,
}

/// Learning at a glance: the run so far, as its launcher keeps it.
#[derive(Debug, Default, Clone, Serialize)]
pub struct Curves {
    /// Steps between two points (0 before the first).
    pub every: u64,
    /// Collisions per 100 steps.
    pub collisions_100: Vec<f32>,
    /// Mean reward over 100 steps.
    pub reward_100: Vec<f32>,
    /// Neurons of the sensory map.
    pub map_size: Vec<f32>,
    /// The temperature of the decision.
    pub temperature: Vec<f32>,
    /// Share of "straight ahead" over 100 decisions.
    pub forward_100: Vec<f32>,
}

impl From<&LearningCurves> for Curves {
    fn from(c: &LearningCurves) -> Curves {
        let [
            collisions_100,
            reward_100,
            map_size,
            temperature,
            forward_100,
        ] = c.curves().map(<[f32]>::to_vec);
        Curves {
            every: if c.n > 0 { c.every } else { 0 },
            collisions_100,
            reward_100,
            map_size,
            temperature,
            forward_100,
        }
    }
}

/// The whole picture at one moment, as `somnav top --once --json` prints it.
#[derive(Debug, Serialize)]
pub struct Snapshot {
    /// The graph.
    pub graph: String,
    /// Each launcher's part (one per host).
    pub hosts: Vec<HostView>,
    /// Every process, the launchers' first.
    pub processes: Vec<ProcView>,
    /// Every topic a report names.
    pub topics: Vec<TopicView>,
    /// Each host's link, as its bridge sees it.
    pub links: Vec<LinkView>,
    /// A fleet's robots, in the fleet's order (none for one robot).
    pub robots: Vec<RobotView>,
}

/// One robot of a fleet, as the launcher's record of its steps has it.
#[derive(Debug, Serialize)]
pub struct RobotView {
    /// Its name in the fleet.
    pub name: String,
    /// The body it is (`sim`, `khepera`), or `gone` (given up for good).
    pub body: String,
    /// Its last completed step, and its steps missing from the record.
    pub step: u64,
    pub missing: u64,
    /// Its collisions per 100 steps, mean reward and share of "straight ahead", over its
    /// last 100 steps.
    pub collisions_100: f32,
    pub reward_100: f32,
    pub forward_100: f32,
}

/// One launcher's part of the graph and its learning figures.
#[derive(Debug, Serialize)]
pub struct HostView {
    /// The host (empty on one machine).
    pub host: String,
    /// Its launcher's pid.
    pub launcher_pid: u32,
    /// Completed steps.
    pub step: u64,
    /// Steps per second since the start.
    pub steps_per_s: f32,
    /// The step time now: the median time between two frames of the body, µs (none where
    /// no body runs or reports).
    pub step_time_us: Option<f32>,
    /// Collisions per 100 steps.
    pub collisions_100: f32,
    /// Mean reward over 100 steps.
    pub reward_100: f32,
    /// Neurons of the sensory map.
    pub map_size: u32,
    /// The temperature of the newest decision.
    pub temperature: f32,
    /// Share of "straight ahead" among the last 100 decisions.
    pub forward_100: f32,
    /// Breaks in the step sequence the launcher saw.
    pub gaps: u64,
}

/// One process.
#[derive(Debug, Serialize)]
pub struct ProcView {
    /// Its host (empty on one machine).
    pub host: String,
    /// Its name in the graph.
    pub name: String,
    /// Its pid (0 while it restarts).
    pub pid: u32,
    /// `up`, `restarting in N s`, `gone`, `down`, or `silent` for one that stopped reporting.
    pub state: String,
    /// Restarts so far.
    pub restarts: u32,
    /// CPU over the last second, percent of one core.
    pub cpu_pct: Option<f32>,
    /// Resident memory, KiB.
    pub rss_kib: Option<u64>,
    /// The newest step it took or sent.
    pub step: Option<u64>,
    /// The hop into it over the last second and the run (none for a process off the ring).
    pub hop: Option<HopView>,
    /// How it waits for its input.
    pub wait: Option<String>,
}

/// A process's share of the step: from its input's send to its output's send, µs.
#[derive(Debug, Serialize)]
pub struct HopView {
    /// Median over the last second.
    pub p50_us: f32,
    /// 99th percentile over the last second.
    pub p99_us: f32,
    /// Median over the run.
    pub run_p50_us: f32,
    /// 99th percentile over the run.
    pub run_p99_us: f32,
    /// Hops in the last second.
    pub count_1s: u32,
}

/// One topic, from the reports of its writers and readers.
#[derive(Debug, Serialize)]
pub struct TopicView {
    /// The topic.
    pub topic: String,
    /// Its writers (`host/name` on several hosts).
    pub writers: Vec<String>,
    /// Its readers.
    pub readers: Vec<String>,
    /// Messages per second its writers sent, over about the last second.
    pub msgs_per_s: Option<f64>,
    /// The most messages a reader found waiting at once.
    pub deepest: u32,
    /// That reader's buffer.
    pub buffer: u32,
    /// Steps its readers missed.
    pub missed: u64,
}

/// One host's link.
#[derive(Debug, Serialize)]
pub struct LinkView {
    /// The bridge's host.
    pub host: String,
    /// The host at the other end.
    pub peer: String,
    /// Whether the peer answered the last probe.
    pub up: bool,
    /// Round trip, median of the last 64 probes, µs.
    pub rtt_median_us: u32,
    /// Round trip, 99th percentile of the last 64 probes, µs.
    pub rtt_p99_us: u32,
    /// Times it went down.
    pub downs: u32,
    /// Milliseconds since it last went up or down.
    pub since_ms: u64,
}

impl Watch {
    /// Opens the readers on a client node of graph `graph`.
    pub fn open(graph: &str) -> anyhow::Result<Watch> {
        let node = Node::open(graph, &format!("top-{}", std::process::id()), Role::CLIENT)?;
        node.seat(Seat::Monitor, Duration::ZERO)?;
        Ok(Watch {
            graph: graph.to_string(),
            status: node.reader(16)?,
            links: node.reader(16)?,
            reports: node.reader(128)?,
            curves_in: node.reader(LearningCurves::MAX_BUFFER)?,
            _node: node,
            parts: BTreeMap::new(),
            seen: BTreeMap::new(),
            link: BTreeMap::new(),
            run_curves: BTreeMap::new(),
        })
    }

    /// Takes in everything waiting.
    pub fn poll(&mut self) -> anyhow::Result<()> {
        let now = Instant::now();
        while let Some(st) = self.status.try_recv()? {
            self.parts.insert(st.host().to_string(), (now, st));
        }
        while let Some(c) = self.curves_in.try_recv()? {
            self.run_curves.insert(c.host().to_string(), c);
        }
        while let Some(l) = self.links.try_recv()? {
            self.link.insert(l.host().to_string(), (now, l));
        }
        while let Some(r) = self.reports.try_recv()? {
            let kept = self
                .seen
                .entry((r.host().to_string(), r.name().to_string()))
                .or_default();
            // A new pid is a new process: its counts start again.
            if kept.back().is_some_and(|(_, b)| b.pid != r.pid) {
                kept.clear();
            }
            kept.push_back((now, r));
            while kept.len() > 2
                && kept.get(1).is_some_and(|(_, second)| {
                    r.uptime_ms.saturating_sub(second.uptime_ms) >= RATE_WINDOW_MS
                })
            {
                kept.pop_front();
            }
        }
        Ok(())
    }

    /// Polls for `wait` (a snapshot's worth: a second of reports, two statuses).
    pub fn gather(&mut self, wait: Duration) -> anyhow::Result<()> {
        let until = Instant::now() + wait;
        while Instant::now() < until {
            self.poll()?;
            std::thread::sleep(Duration::from_millis(20));
        }
        self.poll()
    }

    /// The newest report of `name` on `host`, if fresh and of process `pid` (any, for 0).
    fn report(&self, host: &str, name: &str, pid: u32, now: Instant) -> Option<&ProcStats> {
        let (at, r) = self
            .seen
            .get(&(host.to_string(), name.to_string()))?
            .back()?;
        (now.duration_since(*at) < STALE && (pid == 0 || r.pid == pid)).then_some(r)
    }

    /// The run's learning so far: the curves of the launcher whose host learns (the one
    /// with the most points; on one host, its only one).
    pub fn curves(&self) -> Curves {
        self.run_curves
            .values()
            .max_by_key(|c| (c.n, c.every))
            .map(Curves::from)
            .unwrap_or_default()
    }

    /// The fresh report of the body of `host`'s part: the process that writes the frames.
    fn body_report(&self, host: &str, now: Instant) -> Option<&ProcStats> {
        self.seen
            .iter()
            .filter(|((h, _), _)| h == host)
            .filter_map(|(_, kept)| kept.back())
            .filter(|(at, _)| now.duration_since(*at) < STALE)
            .map(|(_, r)| r)
            .find(|r| {
                r.ports()
                    .iter()
                    .any(|p| p.writes.is_yes() && p.topic() == SensorFrame::TOPIC)
            })
            .filter(|r| r.period_p50_us > 0.0)
    }

    /// What the graph looks like now.
    pub fn snapshot(&self) -> Snapshot {
        let now = Instant::now();
        let mut processes = Vec::new();
        let mut hosts = Vec::new();
        let mut robots = Vec::new();
        for (host, (_, st)) in &self.parts {
            robots.extend(st.robots().iter().map(|r| RobotView {
                name: r.name().to_string(),
                body: r.body_shown().to_string(),
                step: r.step,
                missing: r.missing,
                collisions_100: r.collisions_100,
                reward_100: r.reward_100,
                forward_100: r.forward_100,
            }));
            hosts.push(HostView {
                host: host.clone(),
                launcher_pid: st.launcher_pid,
                step: st.step,
                steps_per_s: st.steps_per_s,
                step_time_us: self.body_report(host, now).map(|r| r.period_p50_us),
                collisions_100: st.collisions_100,
                reward_100: st.reward_100,
                map_size: st.map_size,
                temperature: st.temperature,
                forward_100: st.forward_100,
                gaps: st.gaps,
            });
            let launcher = ProcStatus {
                pid: st.launcher_pid,
                alive: true.into(),
                ..ProcStatus::default()
            };
            processes.push(self.process(host, "launcher", &launcher, now));
            for p in &st.procs[..(st.n_procs as usize).min(MAX_PROCS)] {
                processes.push(self.process(host, p.name(), p, now));
            }
        }
        // Processes that report but that no launcher lists (a graph's launcher not heard yet).
        for (host, name) in self.seen.keys() {
            if !processes.iter().any(|p| &p.host == host && &p.name == name)
                && let Some(r) = self.report(host, name, 0, now)
            {
                let p = ProcStatus {
                    pid: r.pid,
                    alive: true.into(),
                    ..ProcStatus::default()
                };
                processes.push(self.process(host, name, &p, now));
            }
        }
        let links = self
            .link
            .values()
            .map(|(_, l)| LinkView {
                host: l.host().to_string(),
                peer: l.peer().to_string(),
                up: l.up.is_yes(),
                rtt_median_us: l.rtt_median_us,
                rtt_p99_us: l.rtt_p99_us,
                downs: l.downs,
                since_ms: l.since_ms,
            })
            .collect();
        Snapshot {
            graph: self.graph.clone(),
            hosts,
            processes,
            topics: self.topics(now),
            links,
            robots,
        }
    }

    /// One process as its launcher lists it, with its report's figures when it has a fresh one.
    fn process(&self, host: &str, name: &str, p: &ProcStatus, now: Instant) -> ProcView {
        let r = (p.pid != 0)
            .then(|| self.report(host, name, p.pid, now))
            .flatten();
        let mut state = p.state_text();
        let reported = self
            .seen
            .contains_key(&(host.to_string(), name.to_string()));
        if state == "up" && r.is_none() && reported {
            state = "silent".into();
        }
        ProcView {
            host: host.to_string(),
            name: name.to_string(),
            pid: p.pid,
            state,
            restarts: p.restarts,
            cpu_pct: r.map(|r| r.cpu_pct),
            rss_kib: r.map(|r| r.rss_kib),
            step: r.map(|r| r.step).filter(|s| *s > 0),
            hop: r.filter(|r| r.hops > 0).map(|r| HopView {
                p50_us: r.hop_p50_us,
                p99_us: r.hop_p99_us,
                run_p50_us: r.run_p50_us,
                run_p99_us: r.run_p99_us,
                count_1s: r.hops_1s,
            }),
            wait: r.map(|r| r.wait().to_string()).filter(|w| !w.is_empty()),
        }
    }

    /// Every topic of a fresh report: its writers and readers and their counts.
    fn topics(&self, now: Instant) -> Vec<TopicView> {
        let several = self.parts.len() > 1 || self.parts.keys().any(|h| !h.is_empty());
        let mut topics: BTreeMap<String, TopicView> = BTreeMap::new();
        for ((host, name), kept) in &self.seen {
            let (Some((at, newest)), Some((_, oldest))) = (kept.back(), kept.front()) else {
                continue;
            };
            if now.duration_since(*at) >= STALE {
                continue;
            }
            let who = if several {
                format!("{host}/{name}")
            } else {
                name.clone()
            };
            let span_s = newest.uptime_ms.saturating_sub(oldest.uptime_ms) as f64 / 1000.0;
            for p in newest.ports() {
                let t = topics
                    .entry(p.topic().to_string())
                    .or_insert_with(|| TopicView {
                        topic: p.topic().to_string(),
                        writers: Vec::new(),
                        readers: Vec::new(),
                        msgs_per_s: None,
                        deepest: 0,
                        buffer: 0,
                        missed: 0,
                    });
                if p.writes.is_yes() {
                    t.writers.push(who.clone());
                    let before = oldest
                        .ports()
                        .iter()
                        .find(|o| o.topic() == p.topic() && o.writes.is_yes())
                        .map_or(0, |o| o.count);
                    if span_s > 0.0 {
                        let rate = p.count.saturating_sub(before) as f64 / span_s;
                        *t.msgs_per_s.get_or_insert(0.0) += rate;
                    }
                } else {
                    t.readers.push(who.clone());
                    if p.deepest >= t.deepest {
                        t.deepest = p.deepest;
                        t.buffer = p.buffer;
                    }
                    t.missed += p.missed;
                }
            }
        }
        topics.into_values().collect()
    }
}
