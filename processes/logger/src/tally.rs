//! Which events of the graph's log came, each recorded once, and which never did.
//!
//! An event may come twice (a restarted reader gets its writer's last events again; a bridge
//! resends what crossed no link during an outage) and may never come (sent while the link was
//! down, past what the bridge keeps). Every event carries its writer (host, pid) and the
//! writer's count of its events ([`somnav_node::payload::EventKey`]), so both are exact.

use somnav_node::payload::EventKey;
use std::collections::{BTreeMap, BTreeSet};
use std::ops::RangeInclusive;

/// The numbers one writer's events came with.
#[derive(Debug, Default)]
struct Numbers {
    /// Every number below this came.
    below: u32,
    /// Numbers at or above `below` that came (out of order: a gap before them).
    above: BTreeSet<u32>,
    /// The writer as people read it (`motor@robot`).
    sender: String,
}

impl Numbers {
    fn take(&mut self, n: u32) -> bool {
        if n < self.below || !self.above.insert(n) {
            return false;
        }
        while self.above.remove(&self.below) {
            self.below += 1;
        }
        true
    }
}

/// Events that never came from one writer: its numbers `numbers`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Missing {
    /// The writer (`motor@robot`).
    pub sender: String,
    /// Its process id.
    pub pid: u32,
    /// The numbers that never came.
    pub numbers: RangeInclusive<u32>,
}

impl Missing {
    /// The line the recording keeps of it.
    pub fn text(&self) -> String {
        let (a, b) = (self.numbers.start(), self.numbers.end());
        let which = if a == b {
            format!("event #{a}")
        } else {
            format!("events #{a}-#{b}")
        };
        format!(
            "{which} of {} (pid {}) never reached the logger: sent while no link carried them \
             and no longer kept by a bridge; that writer's log is incomplete there",
            self.sender, self.pid
        )
    }
}

/// Every writer's events seen so far.
#[derive(Debug, Default)]
pub struct Tally {
    writers: BTreeMap<(String, u32), Numbers>,
    /// Copies not recorded again.
    pub duplicates: u64,
}

impl Tally {
    /// Whether the event `key` of `sender` comes for the first time (record it) or again.
    pub fn first_time(&mut self, key: &EventKey, sender: &str) -> bool {
        let w = self
            .writers
            .entry((key.host.clone(), key.pid))
            .or_insert_with(|| Numbers {
                sender: sender.to_string(),
                ..Numbers::default()
            });
        let new = w.take(key.number);
        if !new {
            self.duplicates += 1;
        }
        new
    }

    /// The events that never came: each writer's numbers below the highest that came.
    pub fn missing(&self) -> Vec<Missing> {
        let mut out = Vec::new();
        for ((_, pid), w) in &self.writers {
            let mut from = w.below;
            for &n in &w.above {
                if n > from {
                    out.push(Missing {
                        sender: w.sender.clone(),
                        pid: *pid,
                        numbers: from..=n - 1,
                    });
                }
                from = n + 1;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(host: &str, pid: u32, number: u32) -> EventKey {
        EventKey {
            host: host.into(),
            pid,
            number,
        }
    }

    #[test]
    fn each_event_is_recorded_once_and_the_gaps_are_named() {
        let mut t = Tally::default();
        // motor@robot sends 0..=6; 2, 3 and 5 never come, 1 comes twice, late ones out of order.
        for n in [0, 1, 4, 1, 6] {
            t.first_time(&key("robot", 7, n), "motor@robot");
        }
        assert_eq!(t.duplicates, 1);
        // The same numbers of another writer (another pid, or the same pid on another host)
        // are other events.
        assert!(t.first_time(&key("robot", 8, 4), "motor@robot"));
        assert!(t.first_time(&key("learner", 7, 4), "q-learner@learner"));
        assert_eq!(
            t.missing(),
            vec![
                Missing {
                    sender: "q-learner@learner".into(),
                    pid: 7,
                    numbers: 0..=3
                },
                Missing {
                    sender: "motor@robot".into(),
                    pid: 7,
                    numbers: 2..=3
                },
                Missing {
                    sender: "motor@robot".into(),
                    pid: 7,
                    numbers: 5..=5
                },
                Missing {
                    sender: "motor@robot".into(),
                    pid: 8,
                    numbers: 0..=3
                },
            ]
        );
        // The late ones fill the gaps: nothing is missing any more.
        for n in [2, 3, 5, 3] {
            t.first_time(&key("robot", 7, n), "motor@robot");
        }
        assert_eq!(t.duplicates, 2);
        assert!(
            t.missing()
                .iter()
                .all(|m| m.pid != 7 || m.sender != "motor@robot")
        );
        let m = &t.missing()[0];
        assert_eq!(
            &m.text()[..47],
            "events #0-#3 of q-learner@learner (pid 7) never"
        );
        assert!(
            Missing {
                numbers: 5..=5,
                ..m.clone()
            }
            .text()
            .starts_with("event #5 of")
        );
    }
}
