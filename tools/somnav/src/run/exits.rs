//! One round of supervision: every process that exited is judged by its restart policy (and
//! by its place in the graph), and every restart that is due is started.

use super::LoggerWatch;
use super::swaps::start_body;
use crate::launch::{self, LaunchArgs};
use crate::plan::Plan;
use crate::restart::Verdict;
use crate::step_log::StepLog;
use crate::supervise::{Slot, State};
use somnav_node::Events;
use somnav_node::Role;
use somnav_node::args::EXIT_GAVE_UP;
use somnav_node::payload::BodyKind;
use std::process::ExitStatus;
use std::time::Instant;

/// What the supervision of one round found.
pub(super) enum Outcome {
    /// All is well (restarts may be pending).
    Running,
    /// A process ended as its policy allows: the run ends.
    Done,
    /// The run fails.
    Failed(String),
    /// A fleet's robot left for good (its body gave up): the others go on without it.
    RobotGone(String),
}

/// What a round's supervision works with: the run's arguments, where the graph is, and where
/// it says what it did.
pub(super) struct Round<'a> {
    pub plan: &'a Plan,
    pub args: &'a LaunchArgs,
    pub log: &'a StepLog,
    pub events: &'a Events,
}

/// Looks at every slot: exits are judged by their restart policy, due restarts are started.
pub(super) fn supervise(slots: &mut [Slot], r: &Round, logged: &mut LoggerWatch) -> Outcome {
    let now = Instant::now();
    for s in slots.iter_mut() {
        let judged = match s.exited() {
            Some(status) => on_exit(s, status, r, logged, now),
            None if s.due(now) => restart(s, r, logged),
            None => Outcome::Running,
        };
        if !matches!(judged, Outcome::Running) {
            return judged;
        }
    }
    Outcome::Running
}

/// A process exited with `status`: restarted later, let go, or the run ends (cleanly or not).
fn on_exit(
    s: &mut Slot,
    status: ExitStatus,
    r: &Round,
    logged: &mut LoggerWatch,
    now: Instant,
) -> Outcome {
    let done = r.log.step();
    // A process that gave up (a robot that never answered) is not restarted; a body swapped
    // in hands back to the one it replaced.
    if status.code() == Some(i32::from(EXIT_GAVE_UP)) {
        return match s.swapped_from {
            Some(back) => swap_back(s, back, status, r),
            None if s.role == Role::BODY && s.planned.robot().is_some() => {
                robot_gone(s, "gave up (its reason is above)", status, r)
            }
            None => failed(
                r,
                format!(
                    "{} gave up ({status}): its reason is above and in the event log; a \
                     restart would not help",
                    s.name()
                ),
            ),
        };
    }
    match s.supervisor.on_exit(status.success(), now) {
        Verdict::Restart(wait) => {
            if s.role == Role::LOGGER {
                logged.retire();
            }
            r.events.warn(
                done,
                &format!(
                    "{} exited ({status}) at step {done}; restart {} in {} ms",
                    s.name(),
                    s.supervisor.total,
                    wait.as_millis()
                ),
            );
            s.state = State::RestartAt(now + wait);
            Outcome::Running
        }
        // A [[node]] of the user's is beside the graph: the graph goes on without it.
        Verdict::Done | Verdict::GiveUp(_) if s.role == Role::NODE => {
            let f = format!(
                "[[node]] {} exited ({status}); the run goes on without it",
                s.name()
            );
            if status.success() {
                r.events.info(done, &f);
            } else {
                eprintln!("\rsomnav: {f}");
                r.events.error(done, &f);
            }
            s.state = State::Gone;
            Outcome::Running
        }
        // Without its observers the graph goes on: what was recorded stays on disk.
        Verdict::Done | Verdict::GiveUp(_) if crate::declared::topology().observes(s.role) => {
            let f = format!(
                "the {} exited ({status}); the run goes on without it, what it recorded \
                 stays on disk",
                s.name()
            );
            eprintln!("\rsomnav: {f}");
            r.events.error(done, &f);
            s.state = State::Gone;
            Outcome::Running
        }
        Verdict::Done => ended(s, status, r),
        Verdict::GiveUp(why) if s.role == Role::BODY && s.planned.robot().is_some() => {
            robot_gone(s, &why, status, r)
        }
        Verdict::GiveUp(why) => failed(r, format!("{} exited ({status}): {why}", s.name())),
    }
}

/// A fleet's robot's body is given up for good (`why`): in realtime the robot leaves the
/// fleet — marked gone, its steps missing to the end — and the others go on; a lockstep
/// fleet, whose every step waits for each robot, cannot, and the run ends saying so.
fn robot_gone(s: &mut Slot, why: &str, status: ExitStatus, r: &Round) -> Outcome {
    let robot = s.planned.robot().unwrap_or_default();
    if r.plan.mode == somnav_node::config::Mode::Lockstep {
        return failed(
            r,
            format!(
                "{} exited ({status}): {why}; robot {robot} is given up for good, and a \
                 lockstep fleet waits for each robot at every step: run the fleet in realtime \
                 (mode = \"realtime\") for the others to go on without a robot given up",
                s.name()
            ),
        );
    }
    let f = format!(
        "{} exited ({status}): {why}; robot {robot} leaves the fleet at step {} (its steps \
         are missing from there), the others go on learning",
        s.name(),
        r.log.newest_of(Some(&robot))
    );
    eprintln!("\rsomnav: {f}");
    r.events.error(r.log.step(), &f);
    s.state = State::Gone;
    Outcome::RobotGone(robot)
}

/// A process of the loop ends by itself only where its work ends (a replay at its
/// recording's end): one that exits before the run's last step, though it succeeded, ends the
/// run short.
fn ended(s: &Slot, status: ExitStatus, r: &Round) -> Outcome {
    let done = r.log.step();
    match r.args.last_step.filter(|&n| done < n) {
        Some(n) if s.body != BodyKind::REPLAY || s.role != Role::BODY => failed(
            r,
            format!(
                "{} exited ({status}) at step {done} of {n}: a process of the control loop \
                 runs until the launcher stops it, so the run ends short (a program of yours \
                 in a role's place must not end by itself)",
                s.name()
            ),
        ),
        _ => {
            r.events.info(
                done,
                &format!("{} exited ({status}): the run ends", s.name()),
            );
            Outcome::Done
        }
    }
}

/// A body swapped in gave up: the one it replaced comes back, and the maps keep what they
/// learnt.
fn swap_back(s: &mut Slot, back: BodyKind, status: ExitStatus, r: &Round) -> Outcome {
    // Step newest + 1 was the failed body's and never happened: it stays a gap, so no Q
    // update spans the failed swap (the same body, the next step number would close the
    // pending transition across it).
    let first = r.log.newest_of(s.planned.robot().as_deref()) + 2;
    let f = format!(
        "{} gave up ({status}) after the swap: its reason is above; back to {} from step \
         {first} (step {} never happened), the maps keep what they learnt",
        s.name(),
        back.name(),
        first - 1
    );
    r.events.error(r.log.step(), &f);
    match start_body(s, back, first, r.plan) {
        Ok(()) => Outcome::Running,
        Err(e) => failed(
            r,
            format!(
                "cannot start {} again after the failed swap: {e}",
                back.name()
            ),
        ),
    }
}

/// A restart that is due: the process started again from its checkpoint.
fn restart(s: &mut Slot, r: &Round, logged: &LoggerWatch) -> Outcome {
    // A restarted logger goes on in the next segment, from the step after the last its
    // predecessor recorded.
    let from = logged.total().last_step + 1;
    let started = launch::start(&s.planned, true, from);
    match started {
        Ok(child) => {
            s.state = State::Up(child);
            r.events.info(
                r.log.step(),
                &format!(
                    "restarted {} (pid {}) from its checkpoint",
                    s.name(),
                    s.pid()
                ),
            );
            Outcome::Running
        }
        Err(e) => failed(r, format!("cannot restart {}: {e}", s.name())),
    }
}

/// The run fails for `why`, which goes into the event log.
fn failed(r: &Round, why: String) -> Outcome {
    r.events.error(r.log.step(), &why);
    Outcome::Failed(why)
}
