//! A fleet's nodes: each robot its body and its motor, named for it and told its seat.

use super::{LaunchArgs, PlannedNode};
use crate::graph_config::GraphConfig;
use crate::restart::RestartPolicy;
use somnav_node::Role;
use somnav_node::args::NodePlan;
use somnav_node::fleet::{FleetRobot, Seat};
use somnav_node::payload::BodyKind;
use std::collections::BTreeMap;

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

    /// The bodies a swap may put each robot of the fleet in — its other one: the simulator
    /// for a Khepera, its Khepera for a simulated robot with a `port` — each a node of its
    /// own (`khepera-b`), planned as `planned` plans the robot's body; and, by that node's
    /// name, why a robot has none.
    pub(super) fn fleet_swaps(
        &self,
        cfg: &GraphConfig,
        planned: &dyn Fn(NodePlan, Role, BodyKind, RestartPolicy) -> PlannedNode,
    ) -> (Vec<PlannedNode>, BTreeMap<String, String>) {
        let (mut swaps, mut unswappable) = (Vec::new(), BTreeMap::new());
        for (k, robot) in self.fleet().iter().enumerate() {
            let other = if robot.body == BodyKind::SIM {
                BodyKind::KHEPERA
            } else {
                BodyKind::SIM
            };
            let name = format!("{}-{}", other.name(), robot.name);
            if other == BodyKind::KHEPERA && robot.port.is_none() {
                unswappable.insert(
                    name,
                    format!(
                        "robot {:?} has no serial port: give its [[fleet]] table its \
                         Khepera's (port = \"/dev/ttyUSB0\")",
                        robot.name
                    ),
                );
                continue;
            }
            let swapped = FleetRobot {
                body: other,
                ..robot.clone()
            };
            let node = self.seated_node(Role::BODY, k, &swapped, false);
            swaps.push(planned(node, Role::BODY, other, cfg.process(other.name())));
        }
        (swaps, unswappable)
    }
}
