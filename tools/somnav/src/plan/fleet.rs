//! A fleet's nodes: each robot its body and its motor, named for it and told its seat.

use super::LaunchArgs;
use somnav_node::Role;
use somnav_node::args::NodePlan;
use somnav_node::fleet::{FleetRobot, Seat};
use somnav_node::payload::BodyKind;

/// The roles each robot of a fleet has a process of its own in: its body and its motor.
pub const SEATED: [Role; 2] = [Role::BODY, Role::MOTOR];

impl LaunchArgs {
    /// The config's `[[fleet]]` robots, as its tables hold them (checked by the spec); none
    /// for one robot.
    pub fn fleet(&self) -> Vec<FleetRobot> {
        self.tables
            .get("fleet")
            .and_then(|v| serde_json::from_value(v.clone()).ok())
            .unwrap_or_default()
    }

    /// The node of robot `index` of the fleet in `role` (its body or its motor): the
    /// role's node, named for the robot (`sim-a`, `motor-a`), told its seat.
    pub fn seated_node(
        &self,
        role: Role,
        index: usize,
        robot: &FleetRobot,
        resume: bool,
    ) -> NodePlan {
        let body = if role == Role::BODY {
            robot.body
        } else {
            BodyKind::SIM
        };
        let mut n = self.node(role, body, resume, 1);
        n.name = format!("{}-{}", role.process_name(body), robot.name);
        let seat = Seat {
            index: index as u32,
            name: robot.name.clone(),
        };
        n.params.insert(
            somnav_node::fleet::SEAT.into(),
            serde_json::to_value(seat).unwrap_or_default(),
        );
        n
    }
}
