//! A swap of the body while the graph runs: the one body stopped, the other started from the
//! next step, the maps and the Q-learner untouched — or the request refused with why.

use super::GRACE;
use crate::launch;
use crate::plan::Plan;
use crate::step_log::StepLog;
use crate::supervise::{Slot, State};
use crate::swap_relay::SwapRelay;
use somnav_node::Events;
use somnav_node::Role;
use somnav_node::payload::BodyKind;
use somnav_node::payload::{SwapReply, SwapRequest};
use somnav_node::swap::SwapServer;
use std::time::Instant;

/// Answers a swap request: stops the body and starts the other from the next step.
fn swap(
    req: &SwapRequest,
    slots: &mut [Slot],
    plan: &Plan,
    log: &StepLog,
    events: &Events,
) -> Result<SwapReply, String> {
    let done = log.step();
    let refuse = |why: String| {
        events.warn(done, &why);
        Ok(SwapReply::refused(done, &why))
    };
    // A fleet's robot is named; the lone robot is not.
    let robot = req.robot();
    let robots: Vec<String> = slots
        .iter()
        .filter(|s| s.role == Role::BODY)
        .filter_map(|s| s.planned.robot())
        .collect();
    match robot {
        None if !robots.is_empty() => {
            return refuse(format!(
                "swap to {}: name the fleet's robot to swap (somnav swap ROBOT {}; robots: {})",
                req.body.name(),
                req.body.name(),
                robots.join(", ")
            ));
        }
        Some(r) if !robots.iter().any(|o| o == r) => {
            return refuse(if robots.is_empty() {
                format!("swap of robot {r:?}: the graph has one robot; swap it without a name")
            } else {
                format!(
                    "swap of robot {r:?}: no such robot (robots: {})",
                    robots.join(", ")
                )
            });
        }
        _ => {}
    }
    let Some(slot) = slots
        .iter_mut()
        .find(|s| s.role == Role::BODY && s.planned.robot().as_deref() == robot)
    else {
        return Ok(SwapReply::refused(done, "the graph has no body"));
    };
    if let (Some(r), State::Gone) = (robot, &slot.state) {
        return refuse(format!(
            "swap of robot {r}: it left the fleet (its body was given up for good), and a run \
             does not take it back; start the graph again to drive it"
        ));
    }
    let want = req.body;
    if !want.is_known() {
        return refuse(format!("swap to body {}: no such body", want.0));
    }
    if want == slot.body {
        return refuse(format!("swap to {}: it is the body already", want.name()));
    }
    if want == BodyKind::REPLAY || slot.body == BodyKind::REPLAY {
        return refuse(format!(
            "swap {} → {} refused: a replay feeds a recorded run from its start to its end, \
             it is not swapped in or out",
            slot.body.name(),
            want.name()
        ));
    }
    let target = robot.map_or_else(
        || want.name().to_string(),
        |r| format!("{}-{r}", want.name()),
    );
    if let Some(m) = plan.unswappable.get(&target) {
        return refuse(format!("swap to {target} refused: {m}"));
    }
    let from = slot.name().to_string();
    // The robot's next step (a fleet's robots each count their own).
    let first = log.newest_of(robot) + 1;
    let text = format!(
        "swap: {from} → {target} at step {done} (asked by pid {}); the maps keep what they \
         learnt",
        req.from_pid
    );
    events.info(done, &text);
    eprintln!("\rsomnav: swap {from} → {target} at step {done}");
    if let State::Up(child) = &mut slot.state {
        launch::stop(child, Instant::now() + GRACE);
    }
    let before = slot.body;
    start_body(slot, want, first, plan).map_err(|e| {
        let f = format!("cannot start {} for the swap: {e}", want.name());
        events.error(done, &f);
        f
    })?;
    slot.swapped_from = Some(before);
    Ok(SwapReply::done(first, &text))
}

/// Puts the plan's node of `body` into the body's `slot`, going on from step `first`.
pub(super) fn start_body(
    slot: &mut Slot,
    body: BodyKind,
    first: u64,
    plan: &Plan,
) -> anyhow::Result<()> {
    let robot = slot.planned.robot();
    let Some(p) = plan.body_of(robot.as_deref(), body) else {
        anyhow::bail!("the plan has no node of {}", body.name());
    };
    let child = launch::start(p, false, first)?;
    *slot = Slot::up(p.clone(), child);
    Ok(())
}

/// Answers the swap requests that came (or relays them to the host that runs the body); why
/// the run must end, if a swap failed in a way it cannot go on from.
pub(super) fn serve_swaps(
    swaps: &SwapServer,
    relay: Option<&mut SwapRelay>,
    slots: &mut [Slot],
    plan: &Plan,
    log: &StepLog,
    events: &Events,
) -> anyhow::Result<Option<String>> {
    let mut swap_failed = None;
    let mut answer = |req: &SwapRequest| {
        swap(req, slots, plan, log, events).unwrap_or_else(|f| {
            swap_failed = Some(f.clone());
            SwapReply::refused(log.step(), &f)
        })
    };
    match relay {
        Some(r) if !r.runs_body => r.relay(swaps, log.step(), events)?,
        Some(r) => {
            swaps.serve_one(&mut answer)?;
            r.serve(&mut answer)?;
        }
        None => {
            swaps.serve_one(&mut answer)?;
        }
    }
    Ok(swap_failed)
}
