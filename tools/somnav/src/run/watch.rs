//! What the launcher watches while the graph runs: the pause it holds at, a stall (and the
//! process that holds the step), and the status it publishes and prints.

use super::*;

/// Whether the graph stands at one of the run's pauses (`--pause-at`) at `step`, its file
/// not there yet; says so once per pause (`said`: the last one said), on stderr and in the
/// event log.
pub(super) fn paused(args: &LaunchArgs, step: u64, said: &mut u64, events: &Events) -> bool {
    // The latest pause reached holds, if its file is not there: the earlier ones were passed.
    let Some((at, file)) = args.pause.iter().rev().find(|(at, _)| step >= *at) else {
        return false;
    };
    if file.exists() {
        return false;
    }
    if *said != *at {
        *said = *at;
        let f = format!("paused at step {at} until {} exists", file.display());
        eprintln!("\rsomnav: {f}");
        events.info(step, &f);
    }
    true
}

/// The status message of the graph now.
pub(super) fn status(
    args: &LaunchArgs,
    slots: &mut [Slot],
    bridge: Option<&Bridge>,
    log: &StepLog,
    logged: &LoggerStats,
    started: Instant,
) -> GraphStatus {
    let m = log.means();
    let done = log.step();
    let mut st = GraphStatus {
        launcher_pid: std::process::id(),
        n_procs: slots.len().min(MAX_PROCS) as u32,
        step: done,
        uptime_s: started.elapsed().as_secs_f32(),
        steps_per_s: (log.rows as f64 / started.elapsed().as_secs_f64()) as f32,
        collisions_100: m.collisions_100 as f32,
        reward_100: m.reward_mean_100 as f32,
        gaps: log.gap_rows,
        logger_steps: logged.steps,
        logger_gaps: logged.gaps,
        map_size: log.map_size,
        temperature: log.temperature,
        forward_100: m.forward_frac_100 as f32,
        ..GraphStatus::default()
    };
    let robots = log.robot_statuses();
    st.n_robots = robots.len().min(st.robots.len()) as u32;
    for (slot, r) in st.robots.iter_mut().zip(robots) {
        *slot = r;
    }
    let now = Instant::now();
    if let Some(p) = &args.part {
        st.set_host(&p.name);
    }
    for (p, s) in st.procs.iter_mut().zip(slots.iter_mut()) {
        p.set_name(s.name());
        p.pid = s.pid();
        p.restarts = s.supervisor.total;
        p.alive = s.alive().into();
        (p.state, p.restart_in_ms) = match s.state {
            State::Up(_) => (ProcStatus::UP, 0),
            State::RestartAt(t) => (
                ProcStatus::RESTARTING,
                t.saturating_duration_since(now).as_millis() as u32,
            ),
            State::Gone => (ProcStatus::GONE, 0),
        };
    }
    // The bridge is one more process of this host's part.
    if let Some(b) = bridge
        && let Some(p) = st.procs.get_mut(slots.len())
    {
        p.set_name(bridge::NAME);
        p.pid = b.pid();
        p.restarts = b.restarts();
        p.alive = (b.pid() != 0).into();
        st.n_procs += 1;
    }
    st
}

/// A graph with every process up that makes no step: a warning once the stall window
/// passes, naming the process that holds the step, and that process killed (to be restarted
/// by its policy) once it held the step for its `hang_s`.
pub(super) fn watch_stall(
    slots: &mut [Slot],
    seen: &crate::progress::Seen,
    stall: &mut StallWatch,
    stall_warn_s: f64,
    log: &StepLog,
    events: &Events,
) {
    let now = Instant::now();
    let held = seen.held().and_then(|h| {
        let i = slots.iter().position(|s| s.role == h.role)?;
        Some((h, i))
    });
    if stall.check(now) {
        // A warning goes to stderr too.
        let who = match held {
            Some((h, i)) => format!(
                "the {} (pid {}) has the {} of step {} and has not answered it",
                slots[i].name(),
                slots[i].pid(),
                h.input,
                h.step
            ),
            None => "one may be stopped or hung, waiting for readers that never came \
                     (--readers), or the body cannot move"
                .into(),
        };
        events.warn(
            log.step(),
            &format!(
                "no step for {:.1} s (last step {}) though every process runs: {who}",
                stall_warn_s,
                log.step()
            ),
        );
    }
    if let Some((h, i)) = held {
        let slot = &mut slots[i];
        let name = slot.name().to_string();
        let stalled = stall.stalled_for(now).as_secs_f64();
        if slot
            .supervisor
            .hang_s()
            .is_some_and(|limit| stalled >= limit)
            && let State::Up(child) = &mut slot.state
        {
            events.warn(
                log.step(),
                &format!(
                    "the {} (pid {}) held the {} of step {} for {stalled:.1} s without \
                     answering (hang_s): killed, to be restarted by its policy",
                    name,
                    child.id(),
                    h.input,
                    h.step
                ),
            );
            let _ = child.kill();
            // Counted again from the kill: the restart gets its own time.
            stall.progress(now);
        }
    }
}

/// Whether this launcher writes [`status_line`]: not as another host's part, whose output
/// goes line by line to the launcher that started it.
pub(super) static STATUS_LINE: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(true);

/// The terminal's status line, rewritten in place twice a second.
pub(super) fn status_line(st: &GraphStatus, slots: &[Slot]) {
    if !STATUS_LINE.load(std::sync::atomic::Ordering::Relaxed) {
        return;
    }
    let restarts: u32 = slots.iter().map(|s| s.supervisor.total).sum();
    eprint!(
        "\rstep {:>8}  {:>7.0} steps/s  collisions/100 {:5.2}  reward {:+.3}  map {:>3}  restarts {restarts}  gaps {}   ",
        st.step, st.steps_per_s, st.collisions_100, st.reward_100, st.map_size, st.gaps
    );
    let _ = std::io::stderr().flush();
}
