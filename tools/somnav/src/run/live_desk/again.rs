//! Orders sent again: to an owner that restarted (it takes the order again, or answers with
//! its step), and to one whose APPLIED the launcher did not hear once the graph had passed the
//! change's step (an APPLIED lost in a burst must not cost the change its row); and the run's
//! last call for them before its processes stop.

use super::{LiveDesk, Taken};
use crate::step_log::StepLog;
use crate::supervise::Slot;
use somnav_node::Events;
use somnav_node::payload::LiveKind;
use std::time::{Duration, Instant};

/// How often an order goes again to a restarted owner until it answers.
const RESEND_EVERY: Duration = Duration::from_millis(300);

/// The most orders sent again in one round: a flood of them would overflow the owners'
/// inboxes (256 deep) and be lost in turn.
const RESEND_AT_ONCE: usize = 32;

/// How long after the graph has passed a change's step an owner's APPLIED may still be on
/// its way before the launcher asks again (the answer of an order sent again is the step it
/// applied from): an APPLIED lost in a burst (the launcher takes thousands of decisions in
/// one go, the `change` inbox holds 256) must not cost the change its row.
pub(super) const CONFIRM_AFTER: Duration = Duration::from_millis(500);

/// How often an owner is asked again before its row is given up as missing.
const CONFIRM_TRIES: u32 = 20;

/// How long the run's end waits for the APPLIED answers still due ([`LiveDesk::settle`]).
const SETTLE: Duration = Duration::from_secs(3);

/// Why an order goes again to an owner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Again {
    /// The owner restarted: it takes the order again, or answers with its step.
    Restarted,
    /// The graph passed the step and the owner's APPLIED was not heard: it says its step.
    Unheard,
}

impl Taken {
    /// The owners whose APPLIED is due and was not heard: none before the graph has passed
    /// its step by two (the motor, after the decision, takes it a step later).
    fn unheard(&self, newest: u64) -> Vec<String> {
        if newest < self.change.at.saturating_add(2) {
            return Vec::new();
        }
        self.owners
            .iter()
            .filter(|o| !self.applied_by.contains(o))
            .cloned()
            .collect()
    }
}

impl LiveDesk {
    /// At the run's end, before its processes stop: the owners of each change the graph has
    /// passed whose APPLIED was not heard are asked again at once, for up to [`SETTLE`], so
    /// no row of `changes.csv` is missing for want of time.
    pub(in crate::run) fn settle(
        &mut self,
        log: &mut StepLog,
        events: &Events,
    ) -> anyhow::Result<()> {
        let by = Instant::now() + SETTLE;
        loop {
            let newest = log.newest();
            let open = self
                .taken
                .iter()
                .any(|t| t.confirms <= CONFIRM_TRIES && !t.unheard(newest).is_empty());
            if !open || Instant::now() >= by {
                return Ok(());
            }
            while let Some(m) = self.inbox.try_recv()? {
                if matches!(
                    m.kind,
                    LiveKind::QUEUED | LiveKind::APPLIED | LiveKind::REFUSED
                ) {
                    self.heard_answer(&m, log, events)?;
                }
            }
            let now = Instant::now();
            self.confirm_unheard(now, newest, Duration::ZERO, events);
            self.send_again(now)?;
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// A process of this host with a new pid restarted: the orders of the keys it owns go to
    /// it again until it answers each (one it applied before its checkpoint it knows, and
    /// answers with its step; one queued, or applied after, it takes again).
    pub(super) fn watch_restarts(&mut self, slots: &[Slot]) {
        for s in slots {
            let (name, pid) = (s.owner(), s.pid());
            if pid == 0 {
                continue;
            }
            let before = self.pids.insert(name.clone(), pid);
            if before.is_some_and(|b| b != pid) {
                for t in self.taken.iter().filter(|t| t.owners.contains(&name)) {
                    self.resend
                        .retain(|(id, who, _)| (*id, who) != (t.id, &name));
                    self.resend.push((t.id, name.clone(), Again::Restarted));
                }
            }
        }
    }

    /// The owners of each change the graph has passed whose APPLIED was not heard within
    /// [`CONFIRM_AFTER`]: asked again (an owner answers an order it applied with its step);
    /// after [`CONFIRM_TRIES`] the row is given up, said in the event log.
    pub(super) fn confirm_unheard(
        &mut self,
        now: Instant,
        newest: u64,
        after: Duration,
        events: &Events,
    ) {
        for t in &mut self.taken {
            let unheard = t.unheard(newest);
            if unheard.is_empty() {
                continue;
            }
            let since = *t.due_since.get_or_insert(now);
            let asked = self.resend.iter().any(|(id, ..)| *id == t.id);
            if asked || now.duration_since(since) < after {
                continue;
            }
            if t.confirms >= CONFIRM_TRIES {
                if t.confirms == CONFIRM_TRIES {
                    t.confirms += 1;
                    events.warn(
                        newest,
                        &format!(
                            "the {} never said from which step it applied {} (asked {} \
                             times): its row of changes.csv is missing",
                            unheard.join(" and the "),
                            t.change,
                            CONFIRM_TRIES
                        ),
                    );
                }
                continue;
            }
            t.confirms += 1;
            t.due_since = Some(now);
            for o in unheard {
                self.resend.push((t.id, o, Again::Unheard));
            }
        }
    }

    /// Sends each order an owner has not answered yet, every 300 ms (a restarted owner's port
    /// opens once it has read its plan), at most [`RESEND_AT_ONCE`] a round.
    pub(super) fn send_again(&mut self, now: Instant) -> anyhow::Result<()> {
        if self.resend.is_empty() || now.duration_since(self.last_resend) < RESEND_EVERY {
            return Ok(());
        }
        self.last_resend = now;
        let mut sent = Vec::new();
        for (id, ..) in &self.resend {
            if sent.len() == RESEND_AT_ONCE {
                break;
            }
            if let (false, Some(t)) = (sent.contains(id), self.taken.iter().find(|t| t.id == *id)) {
                self.out.send(t.order)?;
                sent.push(*id);
            }
        }
        Ok(())
    }
}
