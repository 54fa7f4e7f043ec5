//! Who owns each live table: the processes a change of its keys is ordered to, and waited
//! for.

use super::SEATED;
use crate::graph_config::External;
use std::collections::BTreeMap;

/// Each live table (or key) and the processes that own it: by role as their crates declare
/// it ([`crate::declared::live_owners`]) — a fleet's robot's body and motor each by its own
/// name (`body-a`) — and each `[[node]]` its own table of `keys`.
pub(super) fn live_owners(
    externals: &BTreeMap<String, External>,
    fleet: &[somnav_node::fleet::FleetRobot],
) -> BTreeMap<String, Vec<String>> {
    let mut owners: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for (table, roles) in crate::declared::live_owners() {
        let names = owners.entry(table.to_string()).or_default();
        for r in roles {
            if fleet.is_empty() || !SEATED.contains(&r) {
                names.push(r.name().to_string());
                continue;
            }
            // A robot in a world of its own takes no change of world (its simulator does not
            // own the key): the fleet's shared world is the one changed.
            let takes = |robot: &somnav_node::fleet::FleetRobot| {
                table != somnav_sim::WORLD.name || robot.world.is_none()
            };
            names.extend(
                fleet
                    .iter()
                    .enumerate()
                    .filter(|(_, robot)| takes(robot))
                    .map(|(k, robot)| {
                        let seat = somnav_node::fleet::Seat {
                            index: k as u32,
                            name: robot.name.clone(),
                        };
                        somnav_node::fleet::owner_name(r.name(), Some(&seat))
                    }),
            );
        }
    }
    for (name, _) in externals
        .iter()
        .filter(|(_, e)| e.node && !e.keys.is_empty())
    {
        owners.entry(name.clone()).or_default().push(name.clone());
    }
    owners
}
