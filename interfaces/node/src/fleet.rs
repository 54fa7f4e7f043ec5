//! A fleet: several robots feeding one sensory map and one Motor Map (`[[fleet]]`). Each
//! robot has its own body and motor; the learners take every robot's frames in the fleet's
//! order, so a lockstep graph of N robots is the in-process run of N. A config without
//! `[[fleet]]` is one robot, as before: robot 0, named by its body.
//!
//! What this module checks needs no world file: names, serial ports, bodies. Whether each
//! start is free (of walls, of the other robots) is the simulator's check
//! (`somnav_sim::fleet`).

use crate::payload::BodyKind;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

pub use crate::payload::MAX_ROBOTS;

/// Where a robot starts, as a world's `[start]` says it.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StartPose {
    /// Centre x, cm.
    pub x: f64,
    /// Centre y, cm.
    pub y: f64,
    /// Heading, degrees counter-clockwise from +x.
    pub heading_deg: f64,
}

/// One `[[fleet]]` table: a robot of the fleet.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FleetRobot {
    /// Its name: the `robot` column of `metrics.csv`, its entities in the recording, what
    /// `somnav swap ROBOT` names.
    pub name: String,
    /// The body it starts in.
    #[serde(default = "sim")]
    pub body: BodyKind,
    /// Where it starts; none: the world's `[start]`.
    #[serde(default)]
    pub start: Option<StartPose>,
    /// Its serial port: a Khepera's, or the one a simulated robot is swapped to (the
    /// `[khepera]` table gives the rest of the link's settings).
    #[serde(default)]
    pub port: Option<String>,
    /// The host its body and motor run on, for a graph on several.
    #[serde(default)]
    pub host: Option<String>,
    /// A world of its own; none: the fleet's world, shared with the others (they sense and
    /// collide with each other).
    #[serde(default)]
    pub world: Option<PathBuf>,
}

/// Which robot of a fleet a robot's own processes (its body, its motor) serve: what the plan
/// gives their nodes under [`SEAT`]. None: the lone robot, robot 0.
#[derive(Debug, Clone, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Seat {
    /// The robot's index in the fleet: the `robot` of its messages.
    pub index: u32,
    /// Its name.
    pub name: String,
}

/// The key of a robot's body's and motor's parameters that holds its [`Seat`] (no key of a
/// config file).
pub const SEAT: &str = "seat";

/// The name a process of role `role` owns live keys under: the role's, and for a fleet's
/// robot `<role>-<robot>` (`body-a`, `motor-a`), so the launcher waits for every robot's
/// answer to a change, not the first.
pub fn owner_name(role: &str, seat: Option<&Seat>) -> String {
    match seat {
        Some(s) => format!("{role}-{}", s.name),
        None => role.to_string(),
    }
}

fn sim() -> BodyKind {
    BodyKind::SIM
}

/// The longest robot name: `motor-<name>` fits the 16 bytes a process's name has in the
/// status and the event log.
pub const MAX_NAME: usize = 10;

/// The longest name of a robot that may drive a Khepera (`khepera-<name>` fits 16 bytes).
pub const MAX_KHEPERA_NAME: usize = 8;

impl FleetRobot {
    /// Whether it may be a Khepera: it starts in one, or has a serial port to be swapped to
    /// one (`somnav swap ROBOT khepera`).
    pub fn may_drive_a_khepera(&self) -> bool {
        self.body == BodyKind::KHEPERA || self.port.is_some()
    }
}

/// Whether `name` can name a robot: a process name and an entity path are made of it.
fn name_fault(name: &str) -> Option<String> {
    if name.is_empty() || name.len() > MAX_NAME {
        return Some(format!(
            "name = {name:?}: a robot's name has 1 to {MAX_NAME} characters (its motor \
             process is motor-<name>)"
        ));
    }
    if !name
        .chars()
        .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        || !name.starts_with(|c: char| c.is_ascii_lowercase())
    {
        return Some(format!(
            "name = {name:?}: a robot's name is lower-case letters, digits and '_', starting \
             with a letter (it names its processes and its entities in the recording)"
        ));
    }
    if name == POOLED {
        return Some(format!(
            "name = \"{POOLED}\" names the pooled rows of all robots in metrics.csv; call \
             the robot otherwise"
        ));
    }
    None
}

/// The `robot` of `metrics.csv`'s pooled rows (all the fleet's robots): no robot's name.
pub const POOLED: &str = "all";

/// Checks a fleet's tables that need no world: at most [`MAX_ROBOTS`], each name valid and
/// its own, each serial port used once, no replay among several robots. The error gives the
/// index of the table at fault and the fix.
pub fn check(fleet: &[FleetRobot]) -> Result<(), (usize, String)> {
    if fleet.len() > MAX_ROBOTS {
        return Err((
            MAX_ROBOTS,
            format!(
                "{} robots: a fleet has at most {MAX_ROBOTS}; split it into graphs",
                fleet.len()
            ),
        ));
    }
    for (i, r) in fleet.iter().enumerate() {
        if let Some(m) = name_fault(&r.name) {
            return Err((i, m));
        }
        if let Some(j) = fleet[..i].iter().position(|o| o.name == r.name) {
            return Err((
                i,
                format!(
                    "name = {:?} is robot {}'s too: each robot of the fleet has its own name",
                    r.name,
                    j + 1
                ),
            ));
        }
        if r.body == BodyKind::REPLAY {
            return Err((
                i,
                format!(
                    "robot {:?}: body = \"replay\" replays one recorded robot; a fleet's \
                     robots are sim or khepera",
                    r.name
                ),
            ));
        }
        if r.body == BodyKind::KHEPERA && r.port.is_none() {
            return Err((
                i,
                format!(
                    "robot {:?} is a Khepera with no serial port: give it its own (port = \
                     \"/dev/ttyUSB0\")",
                    r.name
                ),
            ));
        }
        if r.may_drive_a_khepera() && r.name.len() > MAX_KHEPERA_NAME {
            return Err((
                i,
                format!(
                    "name = {:?}: a robot that may drive a Khepera has at most \
                     {MAX_KHEPERA_NAME} characters (its driver process is khepera-<name>)",
                    r.name
                ),
            ));
        }
        if let Some(p) = &r.port
            && let Some(o) = fleet[..i].iter().find(|o| o.port.as_ref() == Some(p))
        {
            return Err((
                i,
                format!(
                    "port = {p:?} is robot {:?}'s too: one serial port drives one robot; give \
                     each Khepera its own",
                    o.name
                ),
            ));
        }
    }
    Ok(())
}

/// A fleet's per-step messages (frames), as they come from its robots' processes, given on
/// in the fleet's order: step by step, robot 0 first. In lockstep every robot sends each step
/// once and waits for its answer, so the learner that takes them in this order learns the
/// same as one process stepping the robots in turn, whatever the timing: the message of step
/// t of robot k goes on once every robot before k has sent step t and every one after it step
/// t − 1. A message sent again (a robot that restarted, or waits for an answer) goes on at
/// once if the one it repeats went on, and is dropped if that one still waits.
#[derive(Debug, Clone)]
pub struct InOrder<T> {
    /// Each robot's messages waiting, by step.
    waiting: Vec<std::collections::VecDeque<(u64, T)>>,
    /// Each robot's last step given on (`first − 1` before its first).
    given: Vec<u64>,
    /// Each robot's last step taken in.
    taken: Vec<u64>,
}

impl<T> InOrder<T> {
    /// The order of `robots` robots whose first step is `first`.
    pub fn new(robots: usize, first: u64) -> InOrder<T> {
        let before = first.saturating_sub(1);
        InOrder {
            waiting: (0..robots).map(|_| Default::default()).collect(),
            given: vec![before; robots],
            taken: vec![before; robots],
        }
    }

    /// Takes robot `robot`'s message of step `step`; `false` if no robot of the fleet sent
    /// it (an index past it), or it repeats one still waiting (dropped).
    pub fn push(&mut self, robot: usize, step: u64, msg: T) -> bool {
        let Some(q) = self.waiting.get_mut(robot) else {
            return false;
        };
        if step <= self.taken[robot] && step > self.given[robot] {
            return false;
        }
        self.taken[robot] = self.taken[robot].max(step);
        q.push_back((step, msg));
        true
    }

    /// The next message to go on, with its robot, if one may: a repeat of one given, or the
    /// earliest by (step, robot) that no message still to come would precede.
    pub fn pop(&mut self) -> Option<(usize, T)> {
        let n = self.waiting.len();
        let mut best: Option<(u64, usize)> = None;
        for k in 0..n {
            let Some(&(step, _)) = self.waiting[k].front() else {
                continue;
            };
            if step <= self.given[k] {
                return self.take(k);
            }
            if best.is_none_or(|(s, _)| step < s) {
                best = Some((step, k));
            }
        }
        let (step, k) = best?;
        // Every robot before k has given step t on, every one after it step t − 1 (or has
        // it waiting, which `best` would have chosen first).
        let ready = (0..n).all(|j| {
            j == k
                || self.given[j] >= if j < k { step } else { step.saturating_sub(1) }
                || self.waiting[j]
                    .front()
                    .is_some_and(|&(s, _)| (s, j) > (step, k))
        });
        if ready { self.take(k) } else { None }
    }

    fn take(&mut self, k: usize) -> Option<(usize, T)> {
        let (step, msg) = self.waiting[k].pop_front()?;
        self.given[k] = self.given[k].max(step);
        Some((k, msg))
    }

    /// How many messages wait.
    pub fn waiting(&self) -> usize {
        self.waiting.iter().map(|q| q.len()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot(name: &str) -> FleetRobot {
        FleetRobot {
            name: name.into(),
            body: BodyKind::SIM,
            start: None,
            port: None,
            host: None,
            world: None,
        }
    }

    #[test]
    fn a_fleet_table_reads_with_its_defaults() {
        let r: FleetRobot =
            toml::from_str("name = \"a\"\nstart = { x = 10.0, y = 20.0, heading_deg = 90.0 }\n")
                .unwrap();
        assert_eq!(r.body, BodyKind::SIM);
        assert_eq!(
            r.start,
            Some(StartPose {
                x: 10.0,
                y: 20.0,
                heading_deg: 90.0
            })
        );
        assert!(toml::from_str::<FleetRobot>("name = \"a\"\nspeed = 2\n").is_err());
    }

    /// Everything that may go on now, in order.
    fn drain(o: &mut InOrder<&'static str>) -> Vec<&'static str> {
        std::iter::from_fn(|| o.pop().map(|(_, m)| m)).collect()
    }

    #[test]
    fn a_fleets_frames_go_on_step_by_step_robot_0_first_whatever_their_order() {
        let mut o = InOrder::new(3, 1);
        // Robot 2's and robot 1's frames of step 1 come first: they wait for robot 0's.
        assert!(o.push(2, 1, "c1"));
        assert!(o.push(1, 1, "b1"));
        assert_eq!(drain(&mut o), Vec::<&str>::new());
        assert!(o.push(0, 1, "a1"));
        assert_eq!(drain(&mut o), ["a1", "b1", "c1"]);
        // Robot 0 answered first sends step 2 first: it goes on (the others sent step 1).
        assert!(o.push(0, 2, "a2"));
        assert_eq!(drain(&mut o), ["a2"]);
        // Robot 2 before robot 1: it waits for robot 1's step 2.
        assert!(o.push(2, 2, "c2"));
        assert_eq!(drain(&mut o), Vec::<&str>::new());
        assert!(o.push(1, 2, "b2"));
        assert_eq!(drain(&mut o), ["b2", "c2"]);
        assert_eq!(o.waiting(), 0);
    }

    #[test]
    fn a_frame_sent_again_goes_on_if_its_first_did_and_is_dropped_if_it_waits() {
        let mut o = InOrder::new(2, 1);
        assert!(o.push(1, 1, "b1"));
        // Robot 1, unanswered, sends step 1 again: the first still waits, the repeat is dropped.
        assert!(!o.push(1, 1, "b1 again"));
        assert!(o.push(0, 1, "a1"));
        assert_eq!(drain(&mut o), ["a1", "b1"]);
        // Robot 0 restarted and shows step 1 again: given at once (the learner knows it).
        assert!(o.push(0, 1, "a1 again"));
        assert_eq!(drain(&mut o), ["a1 again"]);
        // A robot the fleet has not.
        assert!(!o.push(2, 1, "x"));
    }

    #[test]
    fn a_fleet_that_starts_later_counts_from_its_first_step() {
        let mut o = InOrder::new(2, 41);
        assert!(o.push(1, 41, "b41"));
        assert!(o.push(0, 41, "a41"));
        assert_eq!(drain(&mut o), ["a41", "b41"]);
    }

    #[test]
    fn names_are_their_own_and_ports_drive_one_robot() {
        assert!(check(&[robot("a"), robot("b_2"), robot("abcdefghij")]).is_ok());
        let (i, m) = check(&[robot("a"), robot("b"), robot("a")]).unwrap_err();
        assert_eq!(i, 2);
        assert!(m.contains("robot 1's too"), "{m}");
        for bad in ["", "A", "2a", "a-b", "a/b", "abcdefghijk", "all"] {
            let (i, m) = check(&[robot(bad)]).unwrap_err();
            assert_eq!(i, 0, "{bad}");
            assert!(m.contains("name ="), "{m}");
        }
        let mut k = [robot("a"), robot("b")];
        k[0].port = Some("/dev/ttyUSB0".into());
        k[1].port = Some("/dev/ttyUSB0".into());
        let (i, m) = check(&k).unwrap_err();
        assert_eq!(i, 1);
        assert!(m.contains("robot \"a\"'s too"), "{m}");
        let mut r = [robot("a")];
        r[0].body = BodyKind::REPLAY;
        assert!(check(&r).unwrap_err().1.contains("sim or khepera"));
        let many: Vec<FleetRobot> = (0..=MAX_ROBOTS).map(|i| robot(&format!("r{i}"))).collect();
        assert!(check(&many).unwrap_err().1.contains("at most 8"));
    }

    #[test]
    fn a_khepera_of_the_fleet_has_its_own_port_and_a_name_its_driver_can_carry() {
        let khepera = |name: &str, port: Option<&str>| FleetRobot {
            body: BodyKind::KHEPERA,
            port: port.map(Into::into),
            ..robot(name)
        };
        // Two Kheperas, each on its port, beside a simulated robot with a port to swap to.
        let mut sim = robot("abcdefgh");
        sim.port = Some("/dev/ttyUSB2".into());
        let ok = [
            khepera("b", Some("/dev/ttyUSB0")),
            khepera("c", Some("/dev/ttyUSB1")),
            sim,
        ];
        assert!(check(&ok).is_ok());
        assert!(ok[0].may_drive_a_khepera() && ok[2].may_drive_a_khepera());
        assert!(!robot("a").may_drive_a_khepera());
        // A Khepera with no port.
        let (i, m) = check(&[robot("a"), khepera("b", None)]).unwrap_err();
        assert_eq!(i, 1);
        assert!(m.contains("no serial port"), "{m}");
        // `khepera-<name>` must fit a process name: 8 characters, for a robot with a port.
        let (_, m) = check(&[khepera("abcdefghi", Some("/dev/ttyUSB0"))]).unwrap_err();
        assert!(m.contains("at most 8 characters"), "{m}");
        assert!(
            check(&[robot("abcdefghi")]).is_ok(),
            "no port: a sim for good"
        );
    }
}
