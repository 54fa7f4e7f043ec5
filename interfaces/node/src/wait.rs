//! How a process waits for its next input: the graph config's `[ipc]` table. A blocked
//! reader sleeps in its listener and the kernel wakes it when the writer notifies (~45 µs a
//! hop on this machine); a polling reader sees a sample within a microsecond of its
//! publication but holds a core while it looks. In a lockstep ring the next input is due a
//! few hops after each output, so `adaptive` polls for a short budget after each message and
//! only then sleeps: a running ring never sleeps, an idle graph costs no CPU.
//!
//! Every strategy keeps the notifier/listener pair: a writer always notifies, and a reader
//! past its budget is woken as a blocking one is. (A reader that polls leaves its listener's
//! notification pending, so the writer's next `notify` is an atomic compare, no system call.)

use crate::config::Mode;
use serde::Deserialize;
use std::time::{Duration, Instant};

/// Which way a reader waits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Strategy {
    /// Sleep in the listener until notified: the least CPU, a kernel wake-up a hop.
    Block,
    /// Poll the subscriber until the timeout, relaxing between polls: the fastest hop, a
    /// core busy for as long as the process runs.
    Spin,
    /// Poll for [`IpcSpec::spin_us`] after each message, then sleep as `block` does.
    Adaptive,
}

/// What a polling reader does between two polls.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Relax {
    /// `sched_yield`: the core goes to any other runnable process of the graph first (the
    /// graph has more processes than this machine has cores).
    #[default]
    Yield,
    /// The CPU's spin-loop hint (`pause`): no system call, the core is kept.
    Hint,
}

/// The `[ipc]` table of the graph config.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IpcSpec {
    /// The strategy; by default the mode's ([`IpcSpec::resolve`]).
    pub wait: Option<Strategy>,
    /// How long `adaptive` polls after each message, µs.
    pub spin_us: Option<u64>,
    /// Between two polls.
    pub relax: Relax,
    /// Which CPUs the launcher runs each process on.
    pub affinity: Affinity,
}

/// Which CPUs the launcher runs a graph's processes on (`[ipc] affinity`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Affinity {
    /// Wherever the kernel puts them: a machine that runs more than one graph shares its
    /// cores out evenly.
    #[default]
    Any,
    /// The control loop on the first CPU the launcher may use, every other process it
    /// starts (the logger, the recorder, `[[node]]`s; not the bridge) on the others: the
    /// logger's encoding no longer takes the core a hop of the ring needs next (lockstep with
    /// the logger, 2 cores: step p99 ~50 µs instead of ~240, 40 % less CPU; `somnav-bench
    /// ipc`). Not the default: two graphs on one machine would crowd one core, and a 20 Hz
    /// `adaptive` graph polling on one core was slower.
    Split,
}

impl Affinity {
    /// The CPUs a process runs on (`in_loop`: a hop of the control loop, its declaration's
    /// [`crate::declare::Place::Loop`]), out of the launcher's `allowed` ones (in order);
    /// `None`: wherever the kernel puts it (also `split` with one CPU).
    pub fn cpus(self, in_loop: bool, allowed: &[usize]) -> Option<Vec<usize>> {
        match (self, allowed) {
            (Affinity::Any, _) | (Affinity::Split, [] | [_]) => None,
            (Affinity::Split, [first, ..]) if in_loop => Some(vec![*first]),
            (Affinity::Split, [_, rest @ ..]) => Some(rest.to_vec()),
        }
    }
}

/// `adaptive`'s budget when the config names none, µs: a lockstep ring's round trip of
/// four polled hops is ~20 µs here, so the next input comes well within it (`somnav-bench ipc`).
pub const DEFAULT_SPIN_US: u64 = 200;

/// The largest budget taken, µs: past a millisecond a spinning reader is a busy one.
pub const MAX_SPIN_US: u64 = 1000;

impl IpcSpec {
    /// How this graph's readers wait: the config's strategy, else `adaptive` in lockstep
    /// (the fastest that measured well on 2 cores) and `block` in realtime (the least CPU:
    /// at 20 Hz a step's three wake-ups are ~0.2 ms of a 50 ms period).
    pub fn resolve(&self, mode: Mode) -> Result<Wait, String> {
        let spin_us = self.spin_us.unwrap_or(DEFAULT_SPIN_US);
        if spin_us > MAX_SPIN_US {
            return Err(format!(
                "[ipc] spin_us = {spin_us}: at most {MAX_SPIN_US} (a reader polling longer is a busy one: use wait = \"spin\")"
            ));
        }
        let strategy = self.wait.unwrap_or(match mode {
            Mode::Lockstep => Strategy::Adaptive,
            Mode::Realtime => Strategy::Block,
        });
        Ok(Wait {
            strategy,
            spin: Duration::from_micros(spin_us),
            relax: self.relax,
        })
    }
}

/// A reader's resolved way of waiting (see the port's `Inbox::wait_recv`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wait {
    /// The strategy.
    pub strategy: Strategy,
    /// `adaptive`'s polling budget.
    pub spin: Duration,
    /// Between two polls.
    pub relax: Relax,
}

impl Default for Wait {
    /// Blocking: what a process that did not read the config does.
    fn default() -> Self {
        Wait {
            strategy: Strategy::Block,
            spin: Duration::from_micros(DEFAULT_SPIN_US),
            relax: Relax::Yield,
        }
    }
}

/// What one wait does: sleep in the listener until `sleep_first` (if any: a message due later
/// than a budget from now), then poll the subscriber until `poll_until`, then sleep in
/// the listener until the timeout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Phases {
    /// Sleep until then first (woken early by a message that comes early).
    pub sleep_first: Option<Instant>,
    /// Poll until then.
    pub poll_until: Instant,
}

impl Wait {
    /// The phases of a wait that begins at `now` and gives up after `timeout`, for a reader
    /// whose messages came at `cadence`.
    pub fn phases(&self, cadence: &Cadence, now: Instant, timeout: Duration) -> Phases {
        let end = now + timeout;
        let poll_only = |until: Instant| Phases {
            sleep_first: None,
            poll_until: until.min(end),
        };
        match self.strategy {
            Strategy::Block => poll_only(now),
            Strategy::Spin => poll_only(end),
            Strategy::Adaptive => {
                match cadence.due() {
                    // Realtime: sleep until a budget before it is due, and earlier by as much
                    // as this reader's timer has been waking it late; poll until half a budget
                    // after.
                    Some(due) if due > now + self.spin + cadence.lead() => Phases {
                        sleep_first: Some((due - self.spin - cadence.lead()).min(end)),
                        poll_until: (due + self.spin / 2).min(end),
                    },
                    // A ring's next message, due within the budget (or late): poll for it.
                    _ => poll_only(now + self.spin),
                }
            }
        }
    }

    /// Between two polls.
    pub fn relax(&self) {
        match self.relax {
            Relax::Yield => std::thread::yield_now(),
            Relax::Hint => std::hint::spin_loop(),
        }
    }

    /// A short name for tables: `block`, `spin`, `adaptive 200 µs`, with `+hint` for the
    /// spin-loop hint.
    pub fn label(&self) -> String {
        let relax = match (self.strategy, self.relax) {
            (Strategy::Block, _) | (_, Relax::Yield) => "",
            (_, Relax::Hint) => " +hint",
        };
        match self.strategy {
            Strategy::Block => "block".into(),
            Strategy::Spin => format!("spin{relax}"),
            Strategy::Adaptive => format!("adaptive {} µs{relax}", self.spin.as_micros()),
        }
    }
}

/// When a reader's next message is due, from the gaps between the last ones: in realtime the
/// body's frames come once a period, and each hop's input a fixed delay after them, so an
/// `adaptive` reader sleeps until just before the next one is due and polls across it
/// instead of polling after each message (which in realtime only burns CPU).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Cadence {
    last: Option<Instant>,
    period: Option<Duration>,
    /// Gaps in a row within a tenth of the period.
    steady: u32,
    /// The earliest a message has been seen at, carried forward a period at a time: a message
    /// that woke a sleeping reader is seen a wake-up late (~0.1-0.3 ms here), one found by
    /// polling within a microsecond, so the phase follows the early ones at once and the late
    /// ones only by an eighth.
    phase: Option<Instant>,
    /// How late the timer has been waking this reader (the upper envelope of the recent
    /// wake-ups, falling by a sixteenth of the gap each time): a long sleep on a virtual
    /// machine ends 0.1-0.2 ms late, which would eat the whole budget.
    lead: Duration,
}

/// Gaps in a row within a tenth of each other before a cadence is trusted.
const STEADY: u32 = 3;

/// The most a sleep is ended early for the timer's lateness: a wake-up later than this is a
/// preempted reader, not a late timer, and must not make it poll for milliseconds.
const MAX_LEAD: Duration = Duration::from_millis(1);

impl Cadence {
    /// A message came at `at`.
    pub fn arrived(&mut self, at: Instant) {
        if let Some(last) = self.last {
            let gap = at.saturating_duration_since(last);
            match self.period {
                Some(p) if gap.abs_diff(p) <= p / 10 => {
                    self.steady = self.steady.saturating_add(1);
                    // A slow mean (1/8 of the new gap) follows a drifting clock, not jitter.
                    self.period = Some((p * 7 + gap) / 8);
                }
                _ => {
                    self.steady = 0;
                    self.period = Some(gap);
                }
            }
        }
        let predicted = match (self.phase, self.period) {
            (Some(ph), Some(p)) if self.steady > 0 => Some(ph + p),
            _ => None,
        };
        self.phase = Some(match predicted {
            Some(p) if at > p => p + (at - p) / 8,
            _ => at,
        });
        self.last = Some(at);
    }

    /// A timed sleep that should have ended at `until` ended at `at`.
    pub fn woke(&mut self, until: Instant, at: Instant) {
        let late = at.saturating_duration_since(until).min(MAX_LEAD);
        self.lead = if late >= self.lead {
            late
        } else {
            self.lead - (self.lead - late) / 16
        };
    }

    /// How much earlier than planned a sleep should end, for the timer's lateness.
    pub fn lead(&self) -> Duration {
        self.lead
    }

    /// When the next message is due, once the gaps have been steady.
    pub fn due(&self) -> Option<Instant> {
        (self.steady >= STEADY)
            .then(|| Some(self.phase? + self.period?))
            .flatten()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::parse;
    use std::path::Path;

    #[derive(Deserialize, Debug)]
    struct Keys {
        #[serde(default)]
        ipc: IpcSpec,
    }

    fn ipc(text: &str) -> IpcSpec {
        parse::<Keys>(text, Path::new("g.toml")).unwrap().ipc
    }

    #[test]
    fn each_mode_has_its_default_and_the_config_overrides_it() {
        let none = ipc("");
        assert_eq!(
            none.resolve(Mode::Lockstep).unwrap().strategy,
            Strategy::Adaptive
        );
        assert_eq!(
            none.resolve(Mode::Realtime).unwrap().strategy,
            Strategy::Block
        );
        let w = ipc("[ipc]\nwait = \"spin\"\nrelax = \"hint\"\n")
            .resolve(Mode::Realtime)
            .unwrap();
        assert_eq!((w.strategy, w.relax), (Strategy::Spin, Relax::Hint));
        assert_eq!(w.label(), "spin +hint");
        let a = ipc("[ipc]\nwait = \"adaptive\"\nspin_us = 50\n")
            .resolve(Mode::Lockstep)
            .unwrap();
        assert_eq!(a.label(), "adaptive 50 µs");
    }

    #[test]
    fn a_wait_polls_for_its_strategys_share_of_the_timeout() {
        let now = Instant::now();
        let us = Duration::from_micros;
        let t = Duration::from_millis(50);
        let none = Cadence::default();
        let plan = |w: &Wait, c: &Cadence, timeout| w.phases(c, now, timeout);
        let mut w = Wait::default();
        let poll = |until| Phases {
            sleep_first: None,
            poll_until: until,
        };
        assert_eq!(plan(&w, &none, t), poll(now));
        w.strategy = Strategy::Spin;
        assert_eq!(plan(&w, &none, t), poll(now + t));
        // Adaptive without a cadence: the budget, bounded by the timeout.
        w.strategy = Strategy::Adaptive;
        assert_eq!(plan(&w, &none, t), poll(now + us(200)));
        assert_eq!(plan(&w, &none, us(30)), poll(now + us(30)));
        // A message due in 10 ms (realtime): sleep until 200 µs before, poll until 100 µs after.
        let mut c = Cadence::default();
        for k in 0..5u32 {
            c.arrived(now - Duration::from_millis(40) - Duration::from_millis(50) * (4 - k));
        }
        assert_eq!(c.due(), Some(now + Duration::from_millis(10)));
        let due = now + Duration::from_millis(10);
        assert_eq!(
            plan(&w, &c, t),
            Phases {
                sleep_first: Some(due - us(200)),
                poll_until: due + us(100)
            }
        );
        // Due within a budget: poll now, as in a ring.
        assert_eq!(
            w.phases(&c, due - us(50), t),
            Phases {
                sleep_first: None,
                poll_until: due + us(150)
            }
        );
    }

    #[test]
    fn a_reader_whose_timer_wakes_it_late_sleeps_that_much_less() {
        let now = Instant::now();
        let us = Duration::from_micros;
        let mut c = Cadence::default();
        for k in 0..5u32 {
            c.arrived(now - Duration::from_millis(40) - Duration::from_millis(50) * (4 - k));
        }
        let due = now + Duration::from_millis(10);
        // Woken 150 µs late: the lead is that, at once.
        c.woke(now, now + us(150));
        assert_eq!(c.lead(), us(150));
        // 50 µs late next: the lead falls by a sixteenth of the 100 µs gap, 143.75 µs.
        c.woke(now, now + us(50));
        assert_eq!(c.lead(), Duration::from_nanos(143_750));
        // Early counts as on time (143 750 - 143 750/16 ns); 5 ms late (preempted) as 1 ms.
        c.woke(now + us(10), now);
        assert_eq!(c.lead(), Duration::from_nanos(134_766));
        c.woke(now, now + Duration::from_millis(5));
        assert_eq!(c.lead(), MAX_LEAD);
        // The sleep before the due message ends the budget and the lead early.
        let w = Wait {
            strategy: Strategy::Adaptive,
            ..Wait::default()
        };
        assert_eq!(
            w.phases(&c, now, Duration::from_millis(50)),
            Phases {
                sleep_first: Some(due - us(200) - MAX_LEAD),
                poll_until: due + us(100)
            }
        );
    }

    #[test]
    fn a_cadence_is_trusted_after_steady_gaps_and_lost_on_a_break() {
        let t0 = Instant::now();
        let ms = Duration::from_millis;
        let mut c = Cadence::default();
        // 50 ms gaps (20 Hz) with ±2 ms of jitter: due once three gaps agree.
        for (k, at) in [0, 50, 101, 149, 200].into_iter().enumerate() {
            c.arrived(t0 + ms(at));
            assert_eq!(c.due().is_some(), k >= 4, "after {at} ms");
        }
        // The period follows the gaps slowly ((50·7 + 51)/8 = 50.125, ... ≈ 50.0 ms); the
        // phase the early arrivals (149 ms, then 199 ms + 1/8 of the 1 ms it came late).
        let due = c.due().unwrap() - (t0 + ms(200));
        assert!(due.abs_diff(ms(49)) < Duration::from_micros(200), "{due:?}");
        // A gap twice as long (a pause) is a new cadence, not yet trusted.
        c.arrived(t0 + ms(300));
        assert_eq!(c.due(), None);
        // A lockstep ring's 30 µs gaps are a cadence too: due within the spin budget.
        let mut l = Cadence::default();
        for k in 0..6u64 {
            l.arrived(t0 + Duration::from_micros(30 * k));
        }
        assert_eq!(l.due(), Some(t0 + Duration::from_micros(180)));
    }

    #[test]
    fn a_bad_ipc_table_names_the_key_and_the_fix() {
        let e = parse::<Keys>("[ipc]\nwait = \"fast\"\n", Path::new("g.toml")).unwrap_err();
        assert_eq!(e.line, Some(2));
        assert!(e.message.contains("block"), "{e}");
        let e = parse::<Keys>("[ipc]\nspin = 5\n", Path::new("g.toml")).unwrap_err();
        assert!(e.message.contains("spin"), "{e}");
        let e = ipc("[ipc]\nspin_us = 5000\n")
            .resolve(Mode::Lockstep)
            .unwrap_err();
        assert!(
            e.contains("at most 1000") && e.contains("wait = \"spin\""),
            "{e}"
        );
        let e = parse::<Keys>("[ipc]\naffinity = \"pinned\"\n", Path::new("g.toml")).unwrap_err();
        assert!(e.message.contains("split"), "{e}");
    }

    #[test]
    fn split_puts_the_loop_on_the_first_cpu_and_the_rest_on_the_others() {
        assert_eq!(ipc("").affinity, Affinity::Any);
        let split = ipc("[ipc]\naffinity = \"split\"\n").affinity;
        assert_eq!(split, Affinity::Split);
        // A hop of the loop: the first CPU; any other process: the others.
        assert_eq!(split.cpus(true, &[0, 1]), Some(vec![0]));
        assert_eq!(split.cpus(true, &[2, 5, 7]), Some(vec![2]));
        assert_eq!(Affinity::Any.cpus(true, &[0, 1]), None);
        assert_eq!(Affinity::Any.cpus(false, &[0, 1]), None);
        assert_eq!(split.cpus(false, &[0, 1]), Some(vec![1]));
        assert_eq!(split.cpus(false, &[2, 5, 7]), Some(vec![5, 7]));
        // One CPU (or none known): nothing to split.
        assert_eq!(split.cpus(true, &[3]), None);
        assert_eq!(split.cpus(false, &[]), None);
    }
}
