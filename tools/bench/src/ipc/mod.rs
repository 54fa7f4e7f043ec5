//! The graph's speed against the floor of this machine, for each way a reader may wait
//! (`[ipc] wait`): an iceoryx2 ping-pong between two processes over the same ports the graph
//! uses, then the lockstep graph (four hops: sim → map → Q → motor → sim) with each strategy,
//! bare and with the logger recording every step to a `.rrd` file; and a figure of the step
//! times.

mod cpu;
mod graph;
mod pingpong;
mod plot;

pub use pingpong::pong;

use somnav_node::wait::{Affinity, DEFAULT_SPIN_US, Relax, Strategy, Wait};
use std::path::Path;
use std::time::Duration;

/// One way of running the graph the bench compares: how its readers wait
/// (`[ipc] wait`, `spin_us`, `relax`) and where its processes run (`[ipc] affinity`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Variant {
    /// How the readers wait.
    pub wait: Wait,
    /// Where the processes run.
    pub affinity: Affinity,
}

impl Variant {
    /// The wait's label, with ` split` for `affinity = "split"`.
    pub fn label(&self) -> String {
        match self.affinity {
            Affinity::Any => self.wait.label(),
            Affinity::Split => format!("{} split", self.wait.label()),
        }
    }
}

/// A variant on the command line: a wait ([`parse_wait`]), with `/split` for the loop on a
/// core of its own.
pub fn parse_variant(s: &str) -> Result<Variant, String> {
    let (w, affinity) = match s.strip_suffix("/split") {
        Some(w) => (w, Affinity::Split),
        None => (s, Affinity::Any),
    };
    Ok(Variant {
        wait: parse_wait(w)?,
        affinity,
    })
}

/// The value of `--wait` for `w` (what [`parse_wait`] reads back).
pub fn wait_arg(w: &Wait) -> String {
    let base = match w.strategy {
        Strategy::Block => "block".to_string(),
        Strategy::Spin => "spin".to_string(),
        Strategy::Adaptive => format!("adaptive:{}", w.spin.as_micros()),
    };
    match w.relax {
        Relax::Hint if w.strategy != Strategy::Block => format!("{base}+hint"),
        _ => base,
    }
}

/// A strategy on the command line: `block`, `spin`, `adaptive[:µs]`, each optionally with
/// `+hint` (the spin-loop hint between polls instead of `sched_yield`).
pub fn parse_wait(s: &str) -> Result<Wait, String> {
    let (base, relax) = match s.strip_suffix("+hint") {
        Some(b) => (b, Relax::Hint),
        None => (s, Relax::Yield),
    };
    let (name, us) = match base.split_once(':') {
        Some((n, us)) => (
            n,
            us.parse::<u64>()
                .map_err(|_| format!("{s}: the budget after ':' is whole microseconds"))?,
        ),
        None => (base, DEFAULT_SPIN_US),
    };
    let strategy = match name {
        "block" => Strategy::Block,
        "spin" => Strategy::Spin,
        "adaptive" => Strategy::Adaptive,
        _ => return Err(format!("{s}: block, spin or adaptive[:µs], with +hint")),
    };
    Ok(Wait {
        strategy,
        spin: Duration::from_micros(us),
        relax,
    })
}

/// CPU seconds used so far by the processes `pids`, summed.
fn cpu_of(pids: &[u32]) -> f64 {
    pids.iter().filter_map(|&p| cpu::seconds(p)).sum()
}

/// Median, 99th and 99.9th percentile of `v`, sorted in place.
fn quantiles(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.99), at(0.999))
}

/// Runs the ping-pong and the lockstep graph (`n` steps; 0: neither) and the realtime graph
/// (`rt_steps` at 20 and 200 Hz) with each of `waits` (and placement) and prints the figures side by side;
/// draws the lockstep step times into `plot` if given. With `progress` the lockstep runs also hold the
/// launcher's progress watch; with `top`, the lockstep graph runs again bare and with
/// `somnav top` open on it ([`watched`]).
pub fn run(
    n: u64,
    rt_steps: u64,
    config: &Path,
    waits: &[Variant],
    progress: bool,
    top: bool,
    plot: Option<&Path>,
) -> anyhow::Result<()> {
    if n > 0 {
        lockstep(n, config, waits, progress, plot)?;
    }
    if n > 0 && top {
        watched(n, config, waits)?;
    }
    for hz in [20.0, 200.0].into_iter().filter(|_| rt_steps > 0) {
        println!(
            "realtime at {hz} Hz, {rt_steps} steps: sensor-to-motor latency (frame published → its wheel command read by a reader waiting as the body does) and each process's CPU (% of a core):"
        );
        for w in waits {
            let mut r = graph::realtime(rt_steps, hz, config, w)?;
            let (med, p99, _) = quantiles(&mut r.latencies);
            let (amed, ap99, _) = quantiles(&mut r.to_action);
            let cpu: Vec<String> = r
                .cpu
                .iter()
                .map(|(name, pc)| format!("{name} {pc:.2}"))
                .collect();
            println!(
                "  {:<22} median {med:>7.1} µs  p99 {p99:>7.1} µs  max {:>8.1} µs (to the decision: {amed:.1} / {ap99:.1}) | {}",
                w.label(),
                r.latencies.last().copied().unwrap_or(f64::NAN),
                cpu.join(", ")
            );
        }
    }
    Ok(())
}

/// The lockstep graph bare and with `somnav top` open on it, alternated twice for each wait,
/// so the monitor's cost is seen against the run-to-run spread.
fn watched(n: u64, config: &Path, waits: &[Variant]) -> anyhow::Result<()> {
    println!(
        "lockstep graph, {n} steps, bare and with `somnav top` open on it (tmux), alternated:"
    );
    println!(
        "  {:<22} {:>17} {:>17} {:>15} {:>15} {:>17}",
        "wait", "bare steps/s", "top steps/s", "bare p99 µs", "top p99 µs", "CPU s/1000 b/t"
    );
    for w in waits {
        let mut runs = Vec::new();
        for top in [false, true, false, true] {
            runs.push(graph::lockstep(n, config, w, false, false, top)?);
        }
        let p99 = |r: &mut graph::Lockstep| quantiles(&mut r.steps).1;
        let (b0, b1) = (p99(&mut runs[0]), p99(&mut runs[2]));
        let (t0, t1) = (p99(&mut runs[1]), p99(&mut runs[3]));
        println!(
            "  {:<22} {:>8.0} {:>8.0} {:>8.0} {:>8.0} {b0:>7.1} {b1:>7.1} {t0:>7.1} {t1:>7.1} {:>8.3} {:>8.3}",
            w.label(),
            runs[0].rate,
            runs[2].rate,
            runs[1].rate,
            runs[3].rate,
            (runs[0].cpu_per_1000 + runs[2].cpu_per_1000) / 2.0,
            (runs[1].cpu_per_1000 + runs[3].cpu_per_1000) / 2.0,
        );
    }
    Ok(())
}

/// The ping-pong and the lockstep runs of [`run`].
fn lockstep(
    n: u64,
    config: &Path,
    waits: &[Variant],
    progress: bool,
    plot: Option<&Path>,
) -> anyhow::Result<()> {
    println!("iceoryx2 ping-pong, 2 processes, {n} round trips (one-way hop):");
    println!(
        "  {:<22} {:>9} {:>9} {:>9} {:>18}",
        "wait", "median µs", "p99 µs", "p99.9 µs", "CPU s / 1000 trips"
    );
    // The ping-pong's two processes go where the kernel puts them: once per wait.
    for w in waits
        .iter()
        .filter(|v| v.affinity == Affinity::Any)
        .map(|v| v.wait)
    {
        let (mut hops, cpu) = pingpong::run(n, w)?;
        let (med, p99, p999) = quantiles(&mut hops);
        println!(
            "  {:<22} {med:>9.2} {p99:>9.2} {p999:>9.2} {cpu:>18.3}",
            w.label()
        );
    }
    println!(
        "lockstep graph (sim + sensory-map + q-learner + motor{}), {n} steps; then with the logger recording to a .rrd:",
        if progress {
            ", the launcher's progress watch"
        } else {
            ""
        }
    );
    println!(
        "  {:<22} {:>8} {:>9} {:>8} {:>9} {:>10} | {:>8} {:>6} {:>8} {:>10} {:>7}",
        "wait",
        "steps/s",
        "median µs",
        "p99 µs",
        "p99.9 µs",
        "CPU s/1000",
        "steps/s",
        "share",
        "p99 µs",
        "CPU s/1000",
        "missed"
    );
    let mut curves = Vec::new();
    for w in waits {
        let mut bare = graph::lockstep(n, config, w, false, progress, false)?;
        let (med, p99, p999) = quantiles(&mut bare.steps);
        let mut logged = graph::lockstep(n, config, w, true, progress, false)?;
        let (_, lp99, _) = quantiles(&mut logged.steps);
        let (recorded, gaps) = logged.logger.map_or((0, 0), |l| (l.steps, l.gaps));
        let missed = if recorded < n + 500 {
            format!("{gaps} (+{} steps unrecorded)", n + 500 - recorded)
        } else {
            gaps.to_string()
        };
        println!(
            "  {:<22} {:>8.0} {med:>9.1} {p99:>8.1} {p999:>9.1} {:>10.3} | {:>8.0} {:>5.0}% {lp99:>8.1} {:>10.3} {missed:>7}",
            w.label(),
            bare.rate,
            bare.cpu_per_1000,
            logged.rate,
            100.0 * logged.rate / bare.rate,
            logged.cpu_per_1000,
        );
        for (run, r) in [("bare", &bare), ("logged", &logged)] {
            if r.resent > 0 {
                println!(
                    "    ({run}: {} frames sent again after 250 ms without a command: a stall, in the figures above)",
                    r.resent
                );
            }
        }
        curves.push((w.label(), bare.steps));
    }
    if let Some(path) = plot {
        plot::step_times(
            path,
            &format!("Lockstep step times by wait strategy ({n} steps, 2 cores)"),
            &curves,
        )?;
        println!("step-time distributions drawn into {}", path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wait_on_the_command_line_reads_back_as_written() {
        for s in [
            "block",
            "spin",
            "spin+hint",
            "adaptive:50",
            "adaptive:200+hint",
        ] {
            assert_eq!(wait_arg(&parse_wait(s).unwrap()), s);
        }
        assert_eq!(
            parse_wait("adaptive").unwrap().spin,
            Duration::from_micros(DEFAULT_SPIN_US)
        );
        assert!(
            parse_wait("adaptive:x")
                .unwrap_err()
                .contains("microseconds")
        );
        assert!(parse_wait("fast").unwrap_err().contains("block, spin"));
    }

    #[test]
    fn quantiles_are_read_off_the_sorted_values() {
        let mut v: Vec<f64> = (1..=1001).rev().map(f64::from).collect();
        assert_eq!(quantiles(&mut v), (501.0, 991.0, 1000.0));
    }
}
