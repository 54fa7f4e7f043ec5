//! The end of a run: the control loop stopped body first, the logger given the time to catch
//! up and close the recording, the recorder last, the viewer closed, and what each process's
//! end means for what was recorded.

use super::{GRACE, LoggerWatch, StepLog, close_grace, stop};
use crate::launch::{self, LaunchArgs};
use crate::supervise::{Slot, State};
use somnav_node::Events;
use somnav_node::Role;
use somnav_node::payload::LoggerStats;
use somnav_node::viewer::SpawnedViewer;
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::time::{Duration, Instant};

/// How the checkpoints in `state` compare, byte for byte, with those a recorded run ended
/// with (in `recorded`), as one line.
pub fn final_checkpoints(state: &Path, recorded: &Path) -> String {
    let Ok(rd) = std::fs::read_dir(recorded) else {
        return format!(
            "the recording has no final checkpoints ({} is missing: its recorder was killed \
             or ran without a state folder), so they cannot be compared",
            recorded.display()
        );
    };
    let mut names: Vec<String> = rd
        .flatten()
        .filter(|e| somnav_node::checkpoint::is_checkpoint(&e.file_name()))
        .filter_map(|e| e.file_name().into_string().ok())
        .collect();
    names.sort();
    let (mut same, mut differ) = (Vec::new(), Vec::new());
    for n in &names {
        match (
            std::fs::read(recorded.join(n)),
            std::fs::read(state.join(n)),
        ) {
            (Ok(a), Ok(b)) if a == b => same.push(n.as_str()),
            _ => differ.push(n.as_str()),
        }
    }
    if differ.is_empty() && !same.is_empty() {
        format!(
            "the final checkpoints equal the recorded run's byte for byte ({})",
            same.join(", ")
        )
    } else if names.is_empty() {
        format!("the recording's {} holds no checkpoint", recorded.display())
    } else {
        format!(
            "the final checkpoints differ from the recorded run's: {} (in {}; equal: {})",
            differ.join(", "),
            recorded.display(),
            if same.is_empty() {
                "none".into()
            } else {
                same.join(", ")
            }
        )
    }
}

/// Stops the control loop (body first), lets the logger catch up with the last step, stops
/// it, closes the viewer it spawned, and reports how each process ended; what went wrong
/// with the recording, if anything (a failure of the run).
pub(super) fn shut_down(
    args: &LaunchArgs,
    slots: &mut [Slot],
    log: &mut StepLog,
    logged: &mut LoggerWatch,
    events: &Events,
    started: Instant,
) -> anyhow::Result<Option<String>> {
    let secs = started.elapsed().as_secs_f64();
    let done = log.step();
    events.info(done, &format!("the graph stops after {done} steps"));
    let unsaved = stop_loop(slots, events, done);
    let has_logger = logger_catches_up(slots, logged, events, done)?;
    // The observers in their declared stop order, the lowest rank last: the recorder
    // records the others' last words (the logger's tally too).
    let mut observers = Vec::new();
    for role in crate::declared::topology().observers().into_iter().rev() {
        observers.extend(stop(slots, |s| s.role == role, close_grace()));
    }
    // The logger's last count, sent after its last frame: iceoryx2 keeps a connection that
    // holds data past its publisher's end, so it is read here though the logger is gone.
    if has_logger {
        logged.update()?;
    }
    say_counts(log, slots, has_logger.then_some(logged), secs);
    let failure = observers_end(observers).or(unsaved);
    close_viewer(&args.state_dir);
    Ok(failure)
}

/// Stops the processes of the loop. One that fails at the stop could not save what it
/// learnt (its reason, with where its last good checkpoint is, is above): the run fails with
/// it.
fn stop_loop(slots: &mut [Slot], events: &Events, done: u64) -> Option<String> {
    let nodes: Vec<String> = slots
        .iter()
        .filter(|s| s.role == Role::NODE)
        .map(|s| s.name().to_string())
        .collect();
    let mut unsaved = None;
    let graph = crate::declared::topology();
    for (name, status) in stop(slots, |s| !graph.observes(s.role), GRACE) {
        match status {
            Some(s) if s.success() => {}
            // Ours handle SIGTERM and exit by themselves; a program of the user's that dies of
            // it (the default) stopped as asked. A [[node]] is beside the graph: its end is
            // said, and fails nothing.
            Some(s) if s.signal() == Some(libc::SIGTERM) || nodes.contains(&name) => {
                events.info(done, &format!("{name} ended with {s} at the stop"));
            }
            Some(s) => {
                let f = format!("{name} exited with {s} at the stop (its reason is above)");
                events.error(done, &f);
                unsaved.get_or_insert(f);
            }
            None => events.warn(done, &format!("{name} did not stop in time and was killed")),
        }
    }
    unsaved
}

/// Waits (5 s at most) for the logger to record up to step `done`, restarting one that is
/// down so the recording ends whole; whether the graph has a logger.
fn logger_catches_up(
    slots: &mut [Slot],
    logged: &mut LoggerWatch,
    events: &Events,
    done: u64,
) -> anyhow::Result<bool> {
    let Some(l) = slots.iter_mut().find(|s| s.role == Role::LOGGER) else {
        return Ok(false);
    };
    // A logger that died and waits out its restart backoff is started now: it gives the
    // segment its predecessor left cut its footer, so the recording ends whole.
    if l.restarting() || l.exited().is_some() {
        let from = logged.total().last_step + 1;
        match launch::start(&l.planned, true, from) {
            Ok(child) => {
                l.state = State::Up(child);
                events.info(done, "restarted the logger for the end of the recording");
            }
            Err(e) => events.warn(done, &format!("cannot restart the logger: {e}")),
        }
    }
    // Stopped only once it has the run's steps, so its last count (read after its exit)
    // holds them all.
    let deadline = Instant::now() + Duration::from_secs(5);
    while logged.total().last_step < done && Instant::now() < deadline && l.alive() {
        if let Some(s) = logged.inbox.recv_timeout(Duration::from_millis(50))? {
            logged.last = s;
        }
    }
    Ok(true)
}

/// The run's counts on stderr: steps, rate, restarts, gaps, garbage, and what the logger
/// recorded (if the graph has one).
fn say_counts(log: &StepLog, slots: &[Slot], logged: Option<&mut LoggerWatch>, secs: f64) {
    let done = log.step();
    eprintln!(
        "\rsomnav: graph step {done} after {secs:.1} s ({:.0} steps/s), {} restarts; the \
         launcher saw {} steps, missed {} in {} gaps",
        log.rows as f64 / secs,
        slots.iter().map(|s| s.supervisor.total).sum::<u32>(),
        log.rows,
        log.missing,
        log.gap_rows,
    );
    if log.refused > 0 {
        eprintln!(
            "somnav: {} actions were garbage (an action index past the four moves, a NaN, an \
             unknown body or flag, a step from the past): not counted as steps; the motor's \
             event log says which",
            log.refused
        );
    }
    if let Some(logged) = logged {
        for line in logger_counts(&logged.total(), logged.restarts, done, log.robots()) {
            eprintln!("{line}");
        }
    }
}

/// What the logger recorded of a run of `done` steps, from its counts `t` over every
/// segment, and a warning if its recording ends before the run's last frame. A fleet's
/// `robots` (none: one robot) are counted robot step by robot step, to the step all reached.
fn logger_counts(t: &LoggerStats, restarts: u32, done: u64, robots: usize) -> Vec<String> {
    let what = match robots {
        0 => format!("the frames of {} steps", t.steps),
        n => format!("the frames of {n} robots, {} robot steps,", t.steps),
    };
    let mut lines = vec![format!(
        "somnav: the logger recorded {what} and missed {} (to step {}), and missed {} \
         decisions; it was restarted {restarts} times (each goes on in the recording's next \
         segment)",
        t.gaps, t.last_step, t.decisions_missed
    )];
    // The graph's last frame is of step done + 1 (the one after the last move).
    if t.last_step < done {
        lines.push(format!(
            "somnav: warning: the recording ends at step {}: the frames of steps {}..={} are \
             not in it (the logger fell behind, was stopped, or stopped recording)",
            t.last_step,
            t.last_step + 1,
            done + 1
        ));
    }
    lines
}

/// How the logger and the recorder ended: what their recordings may lack, if either failed.
fn observers_end(ends: Vec<(String, Option<std::process::ExitStatus>)>) -> Option<String> {
    let mut failure = None;
    for (name, status) in ends {
        let what = if name == "recorder" {
            "the raw recording"
        } else {
            "the recording"
        };
        let f = match status {
            Some(s) if s.success() => continue,
            Some(s) if name == "recorder" => {
                format!("{name} exited with {s}: {what} may lack its last messages")
            }
            Some(s) => format!("{name} exited with {s}: {what} may lack its end"),
            None => format!(
                "{name} did not stop in time and was killed: the recording lacks its end \
                 (`rerun rrd verify` says so; `rerun rrd optimize` rewrites what it holds)"
            ),
        };
        eprintln!("somnav: {f}");
        failure = Some(f);
    }
    failure
}

/// Ends the viewer the logger spawned for this run, unless the config keeps it open.
pub(super) fn close_viewer(state_dir: &Path) {
    let Some(v) = SpawnedViewer::load(state_dir) else {
        return;
    };
    if v.keep {
        if v.alive() {
            eprintln!(
                "somnav: the viewer (pid {}) stays open at {} ([logger] keep_viewer); close it \
                 when done",
                v.pgid, v.url
            );
        }
        let _ = std::fs::remove_file(SpawnedViewer::path(state_dir));
    } else if !v.close(state_dir, GRACE) {
        eprintln!("somnav: the viewer (pid {}) did not end", v.pgid);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(steps: u64, gaps: u64, last_step: u64) -> LoggerStats {
        LoggerStats {
            steps,
            gaps,
            last_step,
            decisions_missed: 0,
        }
    }

    #[test]
    fn a_recording_that_ends_before_the_run_is_warned_of_with_the_frames_it_lacks() {
        // A logger stopped to the end: 36 171 frames seen (3 143 of them missed) of 45 905.
        let lines = logger_counts(&stats(33_028, 3_143, 36_171), 0, 45_905, 0);
        assert_eq!(lines.len(), 2, "{lines:?}");
        assert!(
            lines[0].contains("recorded the frames of 33028 steps and missed 3143 (to step 36171)"),
            "{}",
            lines[0]
        );
        assert!(
            lines[1]
                .contains("the recording ends at step 36171: the frames of steps 36172..=45906"),
            "{}",
            lines[1]
        );
    }

    #[test]
    fn a_recording_to_the_runs_last_step_is_not_warned_of() {
        // Up to step 20 000, or to the frame after the last move, 20 001.
        for last in [20_000, 20_001] {
            let lines = logger_counts(&stats(last, 0, last), 1, 20_000, 0);
            assert_eq!(lines.len(), 1, "{lines:?}");
            assert!(lines[0].contains("restarted 1 times"), "{}", lines[0]);
        }
    }

    #[test]
    fn a_fleets_frames_are_counted_robot_step_by_robot_step() {
        // Four robots to step 2 001: 8 004 frames.
        let lines = logger_counts(&stats(8_004, 0, 2_001), 0, 2_000, 4);
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(
            lines[0]
                .contains("the frames of 4 robots, 8004 robot steps, and missed 0 (to step 2001)"),
            "{}",
            lines[0]
        );
    }
}
