//! A process's report of itself ([`ProcStats`], topic `proc_stats`) for `somnav top`: a few
//! counters per message kept by its ports ([`PortCount`]), the hop of the step into it
//! ([`Hops`]), and its CPU and memory from `/proc/self`, sent four times a second by
//! [`crate::Node::report`] from the serve loop (or any loop of the process's own).

use crate::payload::{Flag, PortStats, ProcStats};
use hdrhistogram::Histogram;
use iceoryx2::port::publisher::Publisher;
use std::cell::Cell;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// How often a process reports: the monitor refreshes at 4 Hz.
pub const REPORT_EVERY: Duration = Duration::from_millis(250);

/// A hop longer than this is not one (a replayed frame carries the stamp of its recording).
pub const LONGEST_HOP: Duration = Duration::from_secs(10);

/// The counts of one port, shared by the port and its node's report.
#[derive(Debug)]
pub struct PortCount {
    topic: &'static str,
    writes: bool,
    buffer: u32,
    count: Cell<u64>,
    missed: Cell<u64>,
    deepest: Cell<u32>,
    /// Messages taken since the buffer was last found empty.
    run: Cell<u32>,
    last_step: Cell<Option<u64>>,
}

impl PortCount {
    /// The counts of a port on `topic`, a writer's or a reader's with `buffer` slots.
    pub fn new(topic: &'static str, writes: bool, buffer: usize) -> PortCount {
        PortCount {
            topic,
            writes,
            buffer: u32::try_from(buffer).unwrap_or(u32::MAX),
            count: Cell::new(0),
            missed: Cell::new(0),
            deepest: Cell::new(0),
            run: Cell::new(0),
            last_step: Cell::new(None),
        }
    }

    /// A message sent.
    pub fn sent(&self) {
        self.count.set(self.count.get() + 1);
    }

    /// A message taken, of step `step` if it belongs to one: a step after the next one
    /// expected counts the ones between as missed.
    pub fn took(&self, step: Option<u64>) {
        self.count.set(self.count.get() + 1);
        let run = self.run.get().saturating_add(1);
        self.run.set(run);
        self.deepest.set(self.deepest.get().max(run));
        if let Some(s) = step {
            if let Some(last) = self.last_step.get()
                && s > last + 1
            {
                self.missed.set(self.missed.get() + (s - last - 1));
            }
            self.last_step.set(Some(s));
        }
    }

    /// The buffer was found empty.
    pub fn empty(&self) {
        self.run.set(0);
    }

    /// The newest step taken (or none yet).
    pub fn last_step(&self) -> Option<u64> {
        self.last_step.get()
    }

    /// As the report carries it, with the topic's `readers` now (a writer's; 0 else).
    pub fn stats(&self, readers: usize) -> PortStats {
        let mut p = PortStats {
            writes: Flag::from(self.writes),
            buffer: if self.writes { 0 } else { self.buffer },
            count: self.count.get(),
            missed: self.missed.get(),
            deepest: self.deepest.get(),
            readers: u32::try_from(readers).unwrap_or(u32::MAX),
            ..PortStats::default()
        };
        p.set_topic(self.topic);
        p
    }
}

/// How a duration spreads, over the whole run and over the last whole second: a process's
/// hops, or the time between its outputs.
pub struct Spread {
    run: Histogram<u64>,
    current: Histogram<u64>,
    last: Option<Histogram<u64>>,
    second_began: Instant,
}

/// A histogram of nanoseconds from 1 ns to [`LONGEST_HOP`], to 2 significant digits (1 %).
fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, LONGEST_HOP.as_nanos() as u64, 2)
        .unwrap_or_else(|_| unreachable!("fixed, valid bounds"))
}

/// The median and 99th percentile of `h`, µs (zeros with nothing recorded).
fn p50_p99_us(h: &Histogram<u64>) -> (f32, f32) {
    if h.is_empty() {
        return (0.0, 0.0);
    }
    let us = |q: f64| h.value_at_quantile(q) as f32 / 1000.0;
    (us(0.5), us(0.99))
}

impl Spread {
    /// None yet, the first second beginning at `now`.
    pub fn new(now: Instant) -> Spread {
        Spread {
            run: histogram(),
            current: histogram(),
            last: None,
            second_began: now,
        }
    }

    /// A duration of `ns` nanoseconds (0, or one beyond [`LONGEST_HOP`], is left out).
    pub fn record(&mut self, ns: u64) {
        if ns == 0 || ns > LONGEST_HOP.as_nanos() as u64 {
            return;
        }
        let _ = self.run.record(ns);
        let _ = self.current.record(ns);
    }

    /// Ends the second at `now` once it is a second old: the figures of the last second are
    /// then its.
    pub fn roll(&mut self, now: Instant) {
        if now.duration_since(self.second_began) >= Duration::from_secs(1) {
            let done = std::mem::replace(&mut self.current, histogram());
            self.last = Some(done);
            self.second_began = now;
        }
    }

    /// The last whole second's median and p99, µs, and how many (the second so far before
    /// one ended).
    pub fn second(&self) -> (f32, f32, u64) {
        let h = self.last.as_ref().unwrap_or(&self.current);
        let (p50, p99) = p50_p99_us(h);
        (p50, p99, h.len())
    }

    /// The whole run's median and p99, µs, and how many.
    pub fn run(&self) -> (f32, f32, u64) {
        let (p50, p99) = p50_p99_us(&self.run);
        (p50, p99, self.run.len())
    }
}

/// CPU time of this process so far, ns, from `/proc/self/stat` (0 where it cannot be read).
pub fn cpu_ns() -> u64 {
    let ticks = std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| cpu_ticks(&s))
        .unwrap_or(0);
    // SAFETY: sysconf only reads a system constant.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as u64;
    ticks.saturating_mul(1_000_000_000) / hz
}

/// User plus system time, in clock ticks, from a `/proc/<pid>/stat` line: fields 14 and 15,
/// counted after the command's closing parenthesis (a command may hold spaces).
pub fn cpu_ticks(stat: &str) -> Option<u64> {
    let rest = &stat[stat.rfind(')')? + 1..];
    let mut f = rest.split_whitespace().skip(11);
    let utime: u64 = f.next()?.parse().ok()?;
    let stime: u64 = f.next()?.parse().ok()?;
    Some(utime + stime)
}

/// Resident memory of this process, KiB, from `/proc/self/statm` (0 where it cannot be read).
pub fn rss_kib() -> u64 {
    // SAFETY: sysconf only reads a system constant.
    let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) }.max(1) as u64;
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| resident_pages(&s))
        .map_or(0, |p| p * page / 1024)
}

/// The resident pages of a `/proc/<pid>/statm` line (its second field).
pub fn resident_pages(statm: &str) -> Option<u64> {
    statm.split_whitespace().nth(1)?.parse().ok()
}

/// CPU use over about the last second, from the CPU time sampled at each report.
#[derive(Debug, Default)]
pub struct CpuWindow {
    samples: VecDeque<(Instant, u64)>,
}

impl CpuWindow {
    /// Takes the CPU time `cpu_ns` at `now`; the percent of one core since the oldest sample
    /// within the last second (0 with one sample).
    pub fn take(&mut self, now: Instant, cpu_ns: u64) -> f32 {
        self.samples.push_back((now, cpu_ns));
        while self.samples.len() > 2
            && self
                .samples
                .get(1)
                .is_some_and(|(t, _)| now.duration_since(*t) >= Duration::from_secs(1))
        {
            self.samples.pop_front();
        }
        let Some(&(t0, c0)) = self.samples.front() else {
            return 0.0;
        };
        let wall = now.duration_since(t0).as_nanos() as f64;
        if wall <= 0.0 {
            return 0.0;
        }
        (cpu_ns.saturating_sub(c0) as f64 / wall * 100.0) as f32
    }
}

/// The ports of a report, in the order they opened, the first
/// [`crate::payload::MAX_PORTS`].
pub fn fill_ports<'a>(r: &mut ProcStats, ports: impl Iterator<Item = PortStats> + 'a) {
    let mut n = 0;
    for (slot, p) in r.ports.iter_mut().zip(ports) {
        *slot = p;
        n += 1;
    }
    r.n_ports = n;
}

/// A writer's way to count its topic's readers at report time.
pub type Readers = Box<dyn Fn() -> usize>;

/// What a node keeps for its reports: its ports' counts, its hops, the newest step, and the
/// publisher of the reports (opened at the first; none if it cannot be: reports are best
/// effort and never stop the process).
pub struct Report {
    started: Instant,
    next: Instant,
    number: u64,
    ports: Vec<(std::rc::Rc<PortCount>, Option<Readers>)>,
    hops: Spread,
    periods: Spread,
    last_output: Option<Instant>,
    step: u64,
    wait: String,
    cpu: CpuWindow,
    out: Option<Option<Publisher<iceoryx2::service::ipc::Service, ProcStats, ()>>>,
}

impl Report {
    /// Nothing counted yet, at `now`.
    pub fn new(now: Instant) -> Report {
        Report {
            started: now,
            next: now,
            number: 0,
            ports: Vec::new(),
            hops: Spread::new(now),
            periods: Spread::new(now),
            last_output: None,
            step: 0,
            wait: String::new(),
            cpu: CpuWindow::default(),
            out: None,
        }
    }

    /// Counts a port (a writer's with the way to count its readers).
    pub fn port(&mut self, count: std::rc::Rc<PortCount>, readers: Option<Readers>) {
        self.ports.push((count, readers));
    }

    /// An output sent at `now`, of step `step` if it belongs to one, `hop` ns after the
    /// input it answers was sent (if it answers one with a stamp).
    pub fn output(&mut self, now: Instant, hop: Option<u64>, step: Option<u64>) {
        if let Some(ns) = hop {
            self.hops.record(ns);
        }
        if let Some(last) = self.last_output.replace(now) {
            self.periods
                .record(u64::try_from(now.duration_since(last).as_nanos()).unwrap_or(u64::MAX));
        }
        if let Some(s) = step {
            self.step(s);
        }
    }

    /// The newest step the process took or sent.
    pub fn step(&mut self, step: u64) {
        self.step = self.step.max(step);
    }

    /// How the process waits for its input.
    pub fn wait(&mut self, label: String) {
        self.wait = label;
    }

    /// Whether a report is due at `now`.
    pub fn due(&self, now: Instant) -> bool {
        now >= self.next
    }

    /// The report at `now` of the process `name` on `host`.
    pub fn build(&mut self, now: Instant, host: &str, name: &str) -> ProcStats {
        self.hops.roll(now);
        self.periods.roll(now);
        let cpu_ns = cpu_ns();
        let mut r = ProcStats {
            number: self.number,
            step: self.step,
            uptime_ms: now.duration_since(self.started).as_millis() as u64,
            cpu_ns,
            cpu_pct: self.cpu.take(now, cpu_ns),
            rss_kib: rss_kib(),
            pid: std::process::id(),
            ..ProcStats::default()
        };
        r.set_names(host, name, &self.wait);
        let hops_1s;
        (r.hop_p50_us, r.hop_p99_us, hops_1s) = self.hops.second();
        r.hops_1s = u32::try_from(hops_1s).unwrap_or(u32::MAX);
        (r.run_p50_us, r.run_p99_us, r.hops) = self.hops.run();
        (r.period_p50_us, r.period_p99_us, _) = self.periods.second();
        fill_ports(
            &mut r,
            self.ports
                .iter()
                .map(|(c, readers)| c.stats(readers.as_ref().map_or(0, |f| f()))),
        );
        r
    }

    /// Sends the report due at `now`, opening its publisher with `open` the first time.
    pub fn send(
        &mut self,
        now: Instant,
        host: &str,
        name: &str,
        open: impl FnOnce() -> Option<Publisher<iceoryx2::service::ipc::Service, ProcStats, ()>>,
    ) {
        self.next = now + REPORT_EVERY;
        let r = self.build(now, host, name);
        if let Some(p) = self.out.get_or_insert_with(open) {
            let _ = p.send_copy(r);
        }
        self.number += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reader_counts_what_it_took_the_steps_it_missed_and_its_deepest_backlog() {
        let c = PortCount::new("percept", false, 16);
        // Steps 1, 2 in a row (two waiting), then empty, then 5 (3 and 4 never came), 6.
        c.took(Some(1));
        c.took(Some(2));
        c.empty();
        c.took(Some(5));
        c.empty();
        c.took(Some(6));
        let s = c.stats(0);
        assert_eq!((s.count, s.missed, s.deepest, s.buffer), (4, 2, 2, 16));
        assert_eq!(s.topic(), "percept");
        assert!(!s.writes.is_yes());
        // A step going back (a restart from a checkpoint) is no miss.
        c.took(Some(3));
        c.took(Some(4));
        assert_eq!(c.stats(0).missed, 2);
        assert_eq!(c.stats(0).deepest, 3);
    }

    #[test]
    fn a_writer_counts_what_it_sent_and_carries_its_readers() {
        let c = PortCount::new("action", true, 16);
        c.sent();
        c.sent();
        let s = c.stats(3);
        assert_eq!((s.count, s.readers, s.buffer), (2, 3, 0));
        assert!(s.writes.is_yes());
    }

    #[test]
    fn a_spread_gives_the_median_and_p99_of_the_last_second_and_of_the_run() {
        let t0 = Instant::now();
        let mut h = Spread::new(t0);
        // 1..=100 µs: median 50 µs, p99 99 µs (to 1 %).
        for us in 1..=100u64 {
            h.record(us * 1000);
        }
        // Too long to be a hop: left out.
        h.record(11_000_000_000);
        let (p50, p99, n) = h.second();
        assert_eq!((n, h.run().2), (100, 100));
        assert!((p50 - 50.0).abs() <= 0.5, "{p50}");
        assert!((p99 - 99.0).abs() <= 1.0, "{p99}");
        // A second later, ten hops of 200 µs: the last second is theirs, the run has all
        // (110 hops, the 55th of them 55 µs).
        h.roll(t0 + Duration::from_millis(1000));
        for _ in 0..10 {
            h.record(200_000);
        }
        h.roll(t0 + Duration::from_millis(2000));
        let (p50, _, n) = h.second();
        assert_eq!(n, 10);
        assert!((p50 - 200.0).abs() <= 2.0, "{p50}");
        let (run_p50, _, run_n) = h.run();
        assert_eq!(run_n, 110);
        assert!((run_p50 - 55.0).abs() <= 0.6, "{run_p50}");
    }

    #[test]
    fn a_report_carries_the_hops_the_time_between_outputs_and_the_newest_step() {
        let t0 = Instant::now();
        let mut r = Report::new(t0);
        // Outputs 100 µs apart, each 40 µs after its input was sent; the first has no input.
        r.output(t0, None, Some(1));
        for i in 1..=10u32 {
            r.output(
                t0 + Duration::from_micros(100) * i,
                Some(40_000),
                Some(u64::from(i) + 1),
            );
        }
        let s = r.build(t0 + Duration::from_millis(1), "", "q-learner");
        assert_eq!(
            (s.hops, s.hops_1s, s.step, s.name()),
            (10, 10, 11, "q-learner")
        );
        assert!((s.hop_p50_us - 40.0).abs() <= 0.4, "{}", s.hop_p50_us);
        assert!(
            (s.period_p50_us - 100.0).abs() <= 1.0,
            "{}",
            s.period_p50_us
        );
        assert_eq!(s.pid, std::process::id());
    }

    #[test]
    fn cpu_time_is_read_after_the_command_even_with_spaces_and_parentheses_in_it() {
        // pid (comm) state ppid pgrp session tty tpgid flags minflt cminflt majflt cmajflt
        // utime stime ...
        let stat = "4242 (somnav (x) y) S 1 4242 4242 0 -1 4194560 100 0 0 0 250 50 0 0 20 0";
        assert_eq!(cpu_ticks(stat), Some(300));
        assert_eq!(cpu_ticks("garbage"), None);
        assert_eq!(resident_pages("1000 250 30 1 0 80 0"), Some(250));
        assert_eq!(resident_pages(""), None);
        // This process has used some CPU and holds some memory.
        assert!(rss_kib() > 0);
    }

    #[test]
    fn cpu_use_is_the_cpu_time_over_the_wall_time_of_about_the_last_second() {
        let t0 = Instant::now();
        let mut w = CpuWindow::default();
        assert_eq!(w.take(t0, 0), 0.0);
        // 125 ms of CPU in 250 ms: 50 %.
        assert!((w.take(t0 + Duration::from_millis(250), 125_000_000) - 50.0).abs() < 1e-3);
        // Then idle for 1.25 s: only the samples of the last second count, 0 %.
        for i in 2..=6 {
            let pct = w.take(t0 + Duration::from_millis(250 * i), 125_000_000);
            if i == 6 {
                assert_eq!(pct, 0.0);
            }
        }
    }
}
