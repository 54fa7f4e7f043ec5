//! Supervision: one [`Slot`] per process (its role, its child, its restart policy, whether it
//! is up, waiting to restart, or gone) and the watch on a graph that stopped stepping
//! ([`StallWatch`]). The policy itself is [`crate::restart`].

use crate::plan::PlannedNode;
use crate::restart::Supervisor;
use somnav_node::Role;
use somnav_node::payload::BodyKind;
use std::process::{Child, ExitStatus};
use std::time::{Duration, Instant};

/// Where a process is.
#[derive(Debug)]
pub enum State {
    /// Running.
    Up(Child),
    /// Exited; to be started again (from its checkpoint) at this time.
    RestartAt(Instant),
    /// Ended for good without ending the run (a logger that failed, a fleet's robot given
    /// up).
    Gone,
}

/// One process of the graph as the launcher keeps it: its node of the plan, which every
/// start and restart of it starts again.
#[derive(Debug)]
pub struct Slot {
    /// Its node of the plan.
    pub planned: PlannedNode,
    /// Its role.
    pub role: Role,
    /// Which body it is, for the body's slot (the other slots ignore it).
    pub body: BodyKind,
    /// Up, restarting or gone.
    pub state: State,
    /// Its restart policy and count.
    pub supervisor: Supervisor,
    /// For a body swapped in: the body it replaced, which takes over again if this one gives
    /// up (a robot that never answered) — a failed swap goes back, it does not end the run.
    pub swapped_from: Option<BodyKind>,
}

impl Slot {
    /// A slot for the running `child` of the plan's node `planned`.
    pub fn up(planned: PlannedNode, child: Child) -> Slot {
        Slot {
            role: planned.kind.role,
            body: planned.kind.body,
            state: State::Up(child),
            supervisor: Supervisor::new(planned.restart),
            swapped_from: None,
            planned,
        }
    }

    /// Its process name (`sim`, `q-learner`, a `[[node]]`'s name, ...).
    pub fn name(&self) -> &str {
        &self.planned.node.name
    }

    /// The name it owns live keys under (the plan's `live.owners`): a `[[node]]`'s name,
    /// else its role's (`body`, whichever body it is).
    pub fn owner(&self) -> String {
        if self.role == Role::NODE {
            return self.name().to_string();
        }
        let seat = self
            .planned
            .robot()
            .map(|name| somnav_node::fleet::Seat { index: 0, name });
        somnav_node::fleet::owner_name(self.role.name(), seat.as_ref())
    }

    /// Its pid while it runs, else 0.
    pub fn pid(&self) -> u32 {
        match &self.state {
            State::Up(c) => c.id(),
            _ => 0,
        }
    }

    /// Whether it runs now.
    pub fn alive(&mut self) -> bool {
        match &mut self.state {
            State::Up(c) => matches!(c.try_wait(), Ok(None)),
            _ => false,
        }
    }

    /// Its exit status, if it was up and has exited since the last look.
    pub fn exited(&mut self) -> Option<ExitStatus> {
        match &mut self.state {
            State::Up(c) => c.try_wait().ok().flatten(),
            _ => None,
        }
    }

    /// Whether it waits for a restart that is due at `now`.
    pub fn due(&self, now: Instant) -> bool {
        matches!(self.state, State::RestartAt(t) if t <= now)
    }

    /// Whether it waits for a restart at all.
    pub fn restarting(&self) -> bool {
        matches!(self.state, State::RestartAt(_))
    }
}

/// Watches the graph's progress: a graph whose processes all run but whose steps stopped (a
/// process stopped or hung, one waiting for readers that never came, a body that cannot move)
/// is reported once, and again when it moves on.
#[derive(Debug, Clone)]
pub struct StallWatch {
    after: Duration,
    last: Instant,
    warned: bool,
}

impl StallWatch {
    /// Reports a stall once no step has completed for `after`, counting from `now`.
    pub fn new(after: Duration, now: Instant) -> Self {
        StallWatch {
            after,
            last: now,
            warned: false,
        }
    }

    /// A step completed at `now`; if a stall had been reported, how long it lasted.
    pub fn progress(&mut self, now: Instant) -> Option<Duration> {
        let stalled = self.warned.then(|| now.duration_since(self.last));
        self.last = now;
        self.warned = false;
        stalled
    }

    /// How long no step has completed, at `now`.
    pub fn stalled_for(&self, now: Instant) -> Duration {
        now.saturating_duration_since(self.last)
    }

    /// Whether the stall is to be reported now (once per stall).
    pub fn check(&mut self, now: Instant) -> bool {
        let due = !self.warned && now.duration_since(self.last) >= self.after;
        self.warned |= due;
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stall_is_reported_once_and_its_end_with_its_length() {
        let t = Instant::now();
        let s = Duration::from_secs;
        let mut w = StallWatch::new(s(10), t);
        assert!(!w.check(t + s(9)));
        assert_eq!(w.progress(t + s(9)), None, "no stall: nothing to report");
        assert!(!w.check(t + s(18)));
        assert!(w.check(t + s(19)), "10 s without a step");
        assert!(!w.check(t + s(30)), "once per stall");
        assert_eq!(w.progress(t + s(31)), Some(s(22)));
        assert!(!w.check(t + s(40)));
        assert!(w.check(t + s(41)), "a new stall is reported again");
    }
}
