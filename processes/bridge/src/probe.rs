//! The link's state, from Zenoh itself: each bridge answers queries on
//! `somnav/<graph>/link-probe/<host>`, and asks the others' once a period; an answer within the
//! period is the link up, with its round trip; none is the link down.

use somnav_node::payload::{Flag, LinkStatus};
use std::collections::VecDeque;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::query::Queryable;
use zenoh::sample::Locality;

/// Round trips kept for the median.
const KEPT: usize = 64;

/// What the probes found so far.
struct Found {
    host: String,
    peer: String,
    up: bool,
    downs: u32,
    rtt_us: u32,
    rtts: VecDeque<u32>,
    probes: u64,
    since: Instant,
}

impl Found {
    /// One probe's outcome: the first peer that answered and after how long, or none.
    fn record(&mut self, answer: Option<(String, Duration)>, now: Instant) {
        self.probes += 1;
        let up = answer.is_some();
        if up != self.up {
            if self.up {
                self.downs += 1;
            }
            self.up = up;
            self.since = now;
        }
        match answer {
            Some((peer, rtt)) => {
                self.peer = peer;
                self.rtt_us = u32::try_from(rtt.as_micros()).unwrap_or(u32::MAX);
                if self.rtts.len() == KEPT {
                    self.rtts.pop_front();
                }
                self.rtts.push_back(self.rtt_us);
            }
            None => self.rtt_us = 0,
        }
    }

    fn status(&self, now: Instant) -> LinkStatus {
        let mut sorted: Vec<u32> = self.rtts.iter().copied().collect();
        sorted.sort_unstable();
        let mut st = LinkStatus {
            up: Flag::from(self.up),
            downs: self.downs,
            rtt_us: self.rtt_us,
            rtt_median_us: sorted.get(sorted.len() / 2).copied().unwrap_or(0),
            // Nearest rank: the smallest round trip that 99 % of them do not exceed.
            rtt_p99_us: sorted
                .get((sorted.len() * 99).div_ceil(100).saturating_sub(1))
                .copied()
                .unwrap_or(0),
            probes: self.probes,
            since_ms: u64::try_from(now.duration_since(self.since).as_millis()).unwrap_or(0),
            ..LinkStatus::default()
        };
        st.set_hosts(&self.host, &self.peer);
        st
    }
}

/// The probe of one bridge: its answering queryable and its asking thread.
pub struct Probe {
    found: Arc<Mutex<Found>>,
    _answers: Queryable<()>,
}

impl Probe {
    /// Answers the peers' probes as `host` and starts probing them every `period`.
    pub fn start(
        session: &zenoh::Session,
        graph: &str,
        host: &str,
        period: Duration,
    ) -> Result<Probe, String> {
        let own = format!("somnav/{graph}/link-probe/{host}");
        let name = host.to_string();
        let answers = session
            .declare_queryable(&own)
            .allowed_origin(Locality::Remote)
            .callback(move |q| {
                let _ = q.reply(q.key_expr().clone(), name.as_str()).wait();
            })
            .wait()
            .map_err(|e| format!("cannot declare the link probe {own}: {e}"))?;
        let found = Arc::new(Mutex::new(Found {
            host: host.to_string(),
            peer: String::new(),
            up: false,
            downs: 0,
            rtt_us: 0,
            rtts: VecDeque::with_capacity(KEPT),
            probes: 0,
            since: Instant::now(),
        }));
        let session = session.clone();
        let others = format!("somnav/{graph}/link-probe/*");
        let shared = found.clone();
        std::thread::Builder::new()
            .name("link-probe".into())
            .spawn(move || {
                loop {
                    let started = Instant::now();
                    let answer = ask(&session, &others, period);
                    let now = Instant::now();
                    shared
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .record(answer, now);
                    std::thread::sleep(period.saturating_sub(now - started));
                }
            })
            .map_err(|e| format!("cannot start the link probe: {e}"))?;
        Ok(Probe {
            found,
            _answers: answers,
        })
    }

    /// The link as the last probe found it.
    pub fn status(&self) -> LinkStatus {
        self.found
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .status(Instant::now())
    }
}

/// Asks the other bridges once; the first answer within `timeout`: who and how soon.
fn ask(session: &zenoh::Session, others: &str, timeout: Duration) -> Option<(String, Duration)> {
    let sent = Instant::now();
    let replies = session
        .get(others)
        .allowed_destination(Locality::Remote)
        .timeout(timeout)
        .wait()
        .ok()?;
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.result() {
            let rtt = sent.elapsed();
            let peer = sample.payload().try_to_string().ok()?.into_owned();
            return Some((peer, rtt));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn found(t0: Instant) -> Found {
        Found {
            host: "robot".into(),
            peer: String::new(),
            up: false,
            downs: 0,
            rtt_us: 0,
            rtts: VecDeque::new(),
            probes: 0,
            since: t0,
        }
    }

    #[test]
    fn a_link_goes_up_with_an_answer_and_counts_a_down_only_after_it_was_up() {
        let t0 = Instant::now();
        let mut f = found(t0);
        // Never up yet: no answer is not a "down".
        f.record(None, t0);
        assert_eq!((f.up, f.downs), (false, 0));
        f.record(Some(("learner".into(), Duration::from_micros(900))), t0);
        f.record(Some(("learner".into(), Duration::from_micros(300))), t0);
        f.record(Some(("learner".into(), Duration::from_micros(500))), t0);
        let st = f.status(t0 + Duration::from_millis(7));
        assert_eq!(
            (st.up, st.host(), st.peer()),
            (Flag::YES, "robot", "learner")
        );
        // Last 500; median of 300, 500, 900 is 500; 4 probes; 7 ms since it came up.
        assert_eq!((st.rtt_us, st.rtt_median_us, st.probes), (500, 500, 4));
        assert_eq!(st.since_ms, 7);
        f.record(None, t0 + Duration::from_millis(10));
        let st = f.status(t0 + Duration::from_millis(10));
        assert_eq!(
            (st.up, st.downs, st.rtt_us, st.since_ms),
            (Flag::NO, 1, 0, 0)
        );
        // The peer it last saw stays named while it is down.
        assert_eq!(st.peer(), "learner");
    }

    #[test]
    fn the_median_is_of_the_last_64_round_trips() {
        let t0 = Instant::now();
        let mut f = found(t0);
        for us in 1..=100u64 {
            f.record(Some(("l".into(), Duration::from_micros(us))), t0);
        }
        // Kept 37..=100; the element at index 32 of those 64 is 69; the 99th percentile
        // (rank 64 of 64: 0.99 × 64 = 63.4, up) is 100.
        assert_eq!(f.status(t0).rtt_median_us, 69);
        assert_eq!(f.status(t0).rtt_p99_us, 100);
        let mut f = found(t0);
        for us in 1..=10u64 {
            f.record(Some(("l".into(), Duration::from_micros(us))), t0);
        }
        // Of ten, rank 10 (9.9 up): 10.
        assert_eq!(f.status(t0).rtt_p99_us, 10);
    }
}
