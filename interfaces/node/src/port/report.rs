//! A node's reports of itself ([`ProcStats`]): what the serve loop tells it of each output,
//! how it waits, and the report it sends four times a second from that loop.

use super::Node;
use crate::payload::ProcStats;
use crate::wait::Wait;
use std::time::Instant;

impl Node {
    /// Sends this process's report of itself ([`ProcStats`]) if one is due (every
    /// [`crate::stats::REPORT_EVERY`]): the serve loop calls it each turn, a process with a
    /// loop of its own from that loop. Best effort: a report that cannot be sent is skipped.
    pub fn report(&self) {
        let now = Instant::now();
        let mut r = self.report.borrow_mut();
        if !r.due(now) {
            return;
        }
        r.send(now, self.host(), self.name(), || {
            self.pubsub::<ProcStats>()
                .ok()?
                .publisher_builder()
                .create()
                .ok()
        });
    }

    /// An output of the serve loop sent now, of step `step`, `hop` ns after the input it
    /// answers was sent: the hop into this process, its share of the step.
    pub fn output(&self, hop: Option<u64>, step: Option<u64>) {
        self.report.borrow_mut().output(Instant::now(), hop, step);
    }

    /// How this process waits for its input, for its reports.
    pub fn set_wait(&self, wait: &Wait) {
        self.report.borrow_mut().wait(wait.label());
    }
}
