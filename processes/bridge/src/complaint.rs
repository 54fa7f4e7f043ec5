//! A failure that may repeat on every turn of the bridge's loop (a peer gone, a service torn
//! down under the link) said once, then at most once per period with how many were left
//! unsaid: the launcher's log names it without filling with copies.

use std::time::{Duration, Instant};

/// One kind of failure's last saying and the count since.
#[derive(Debug)]
pub struct Complaint {
    every: Duration,
    said: Option<Instant>,
    unsaid: u64,
}

impl Complaint {
    /// Says a failure at most once per `every`.
    pub fn new(every: Duration) -> Self {
        Self {
            every,
            said: None,
            unsaid: 0,
        }
    }

    /// The line to print for a failure `what` at `now`, or `None` if one was said within the
    /// period (then it is counted into the next line).
    pub fn line(&mut self, what: &str, now: Instant) -> Option<String> {
        if self
            .said
            .is_some_and(|t| now.saturating_duration_since(t) < self.every)
        {
            self.unsaid += 1;
            return None;
        }
        let line = match self.unsaid {
            0 => what.to_string(),
            n => format!("{what} (and {n} more times since it was last said)"),
        };
        self.said = Some(now);
        self.unsaid = 0;
        Some(line)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_repeated_failure_is_said_once_per_period_with_the_count_left_unsaid() {
        let t0 = Instant::now();
        let s = Duration::from_secs;
        let mut c = Complaint::new(s(10));
        assert_eq!(
            c.line("propagation failed", t0).as_deref(),
            Some("propagation failed")
        );
        assert_eq!(c.line("propagation failed", t0 + s(1)), None);
        assert_eq!(c.line("propagation failed", t0 + s(9)), None);
        assert_eq!(
            c.line("propagation failed", t0 + s(10)).as_deref(),
            Some("propagation failed (and 2 more times since it was last said)")
        );
        // Quiet for a period, then once more: said plainly.
        assert_eq!(
            c.line("propagation failed", t0 + s(30)).as_deref(),
            Some("propagation failed")
        );
    }
}
