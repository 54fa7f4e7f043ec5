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

/// Most robots a fleet may have: a Percept, an Action and a frame carry the robot's index,
/// and the learners keep a pending transition for each.
pub const MAX_ROBOTS: usize = 64;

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
    /// Its serial port, for a Khepera (else the `[khepera]` table's).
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

fn sim() -> BodyKind {
    BodyKind::SIM
}

/// Whether `name` can name a robot: a process name and an entity path are made of it.
fn name_fault(name: &str) -> Option<String> {
    if name.is_empty() || name.len() > 24 {
        return Some(format!(
            "name = {name:?}: a robot's name has 1 to 24 characters"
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

    #[test]
    fn names_are_their_own_and_ports_drive_one_robot() {
        assert!(check(&[robot("a"), robot("b_2")]).is_ok());
        let (i, m) = check(&[robot("a"), robot("b"), robot("a")]).unwrap_err();
        assert_eq!(i, 2);
        assert!(m.contains("robot 1's too"), "{m}");
        for bad in [
            "",
            "A",
            "2a",
            "a-b",
            "a/b",
            "abcdefghijklmnopqrstuvwxy",
            "all",
        ] {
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
        assert!(check(&many).unwrap_err().1.contains("at most 64"));
    }
}
