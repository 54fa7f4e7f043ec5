//! The restart policy of a process — when it is started again, how often, after what wait —
//! and the [`Supervisor`] that applies it to each exit.

use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// When the launcher restarts a process that exited.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Restart {
    /// Never: the graph stops.
    Never,
    /// After a crash or a non-zero exit.
    #[default]
    OnFailure,
    /// After any exit.
    Always,
}

/// How the launcher supervises a process: its `[processes.<name>]` (or `[[node]]`) table's
/// policy, as the plan holds it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RestartPolicy {
    /// The restart policy.
    pub restart: Restart,
    /// At most this many restarts within `window_s`; one more stops the graph.
    pub max_restarts: u32,
    /// The window for `max_restarts`, seconds.
    pub window_s: f64,
    /// Wait before the first restart, ms; doubled for each further restart in the window, to
    /// at most 2 s.
    pub backoff_ms: u64,
    /// Held a step this long without answering: killed, then restarted by the policy.
    pub hang_s: Option<f64>,
}

impl Default for RestartPolicy {
    fn default() -> Self {
        RestartPolicy {
            restart: Restart::OnFailure,
            max_restarts: 5,
            window_s: 60.0,
            backoff_ms: 100,
            hang_s: None,
        }
    }
}

/// What to do about a process that exited.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Start it again after this wait.
    Restart(Duration),
    /// It ended as its policy allows: stop the graph, without failure.
    Done,
    /// Stop the graph and report this failure.
    GiveUp(String),
}

/// The restart policy of one process, with its recent restarts.
#[derive(Debug, Clone)]
pub struct Supervisor {
    policy: RestartPolicy,
    restarts: VecDeque<Instant>,
    /// Restarts so far, in all.
    pub total: u32,
}

impl Supervisor {
    /// How long the process may hold a step before it is killed (`hang_s`).
    pub fn hang_s(&self) -> Option<f64> {
        self.policy.hang_s
    }

    /// A supervisor for a process with `policy`.
    pub fn new(policy: RestartPolicy) -> Self {
        Supervisor {
            policy,
            restarts: VecDeque::new(),
            total: 0,
        }
    }

    /// Decides about an exit at `now`; `success` is a zero exit status.
    pub fn on_exit(&mut self, success: bool, now: Instant) -> Verdict {
        let wanted = match self.policy.restart {
            Restart::Never => false,
            Restart::OnFailure => !success,
            Restart::Always => true,
        };
        if !wanted {
            return if success {
                Verdict::Done
            } else {
                Verdict::GiveUp("it failed and its restart policy does not restart it".into())
            };
        }
        let window = Duration::from_secs_f64(self.policy.window_s);
        while self
            .restarts
            .front()
            .is_some_and(|t| now.duration_since(*t) > window)
        {
            self.restarts.pop_front();
        }
        let n = self.restarts.len() as u32;
        if n >= self.policy.max_restarts {
            return Verdict::GiveUp(format!(
                "{n} restarts within {} s already (max_restarts)",
                self.policy.window_s
            ));
        }
        self.restarts.push_back(now);
        self.total += 1;
        let wait = self.policy.backoff_ms.saturating_mul(1 << n.min(16));
        Verdict::Restart(Duration::from_millis(wait.min(2000)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn policy(restart: Restart) -> RestartPolicy {
        RestartPolicy {
            restart,
            max_restarts: 3,
            window_s: 10.0,
            backoff_ms: 100,
            hang_s: None,
        }
    }

    #[test]
    fn on_failure_backs_off_and_gives_up_past_the_maximum() {
        let mut s = Supervisor::new(policy(Restart::OnFailure));
        let t = Instant::now();
        assert_eq!(
            s.on_exit(false, t),
            Verdict::Restart(Duration::from_millis(100))
        );
        assert_eq!(
            s.on_exit(false, t),
            Verdict::Restart(Duration::from_millis(200))
        );
        assert_eq!(
            s.on_exit(false, t),
            Verdict::Restart(Duration::from_millis(400))
        );
        assert!(matches!(s.on_exit(false, t), Verdict::GiveUp(_)));
        // Outside the window the count starts over.
        let later = t + Duration::from_secs(11);
        assert_eq!(
            s.on_exit(false, later),
            Verdict::Restart(Duration::from_millis(100))
        );
        assert_eq!(s.total, 4);
        // A clean exit is the end, not a failure.
        assert_eq!(s.on_exit(true, later), Verdict::Done);
    }

    #[test]
    fn never_and_always() {
        let t = Instant::now();
        let mut never = Supervisor::new(policy(Restart::Never));
        assert!(matches!(never.on_exit(false, t), Verdict::GiveUp(_)));
        assert_eq!(never.on_exit(true, t), Verdict::Done);
        let mut always = Supervisor::new(policy(Restart::Always));
        assert!(matches!(always.on_exit(true, t), Verdict::Restart(_)));
    }

    #[test]
    fn backoff_is_capped_at_2_s() {
        let mut s = Supervisor::new(RestartPolicy {
            max_restarts: 100,
            ..policy(Restart::OnFailure)
        });
        let t = Instant::now();
        let mut last = Duration::ZERO;
        for _ in 0..10 {
            if let Verdict::Restart(d) = s.on_exit(false, t) {
                last = d;
            }
        }
        assert_eq!(last, Duration::from_secs(2));
    }
}
