//! A fleet's simulated robots in their worlds: each at its own start, those sharing a world
//! clear of each other. The checks a fleet's tables need a world for (the rest are
//! `somnav_node::fleet::check`'s).

use crate::{Body, RobotSpec, World};
use somnav_interfaces::Stream;
use somnav_node::fleet::StartPose;
use somnav_world::StartSpec;
use somnav_world::geometry::P2;

/// One simulated robot of a fleet before it has a body: its world, where it starts in it,
/// and whether the world is the fleet's shared one (then it senses and collides with the
/// other robots in it).
#[derive(Debug, Clone)]
pub struct Placed {
    /// Its world: the fleet's, or its own (`world` in its table).
    pub world: World,
    /// Its start; none: the world's `[start]`.
    pub start: Option<StartPose>,
    /// Whether `world` is the shared one.
    pub shared: bool,
}

impl Placed {
    /// Its world with its start put in, for [`Body::new`].
    pub fn world(&self) -> World {
        let mut w = self.world.clone();
        if let Some(s) = self.start {
            w.start = StartSpec {
                x: s.x,
                y: s.y,
                heading_deg: s.heading_deg,
            };
        }
        w
    }

    /// Where its centre starts.
    pub fn centre(&self) -> P2 {
        let s = self.world().start;
        P2::new(s.x, s.y)
    }
}

/// The bodies of robots `placed` (in the fleet's order), each with its own noise stream
/// (robot 0's the run's, [`Stream::seed_of`]). Refused, with the index of the robot at
/// fault and the fix, if a start is not free in its world or two robots of the shared world
/// start on each other.
pub fn bodies(
    placed: &[Placed],
    spec: &RobotSpec,
    seed: u64,
) -> Result<Vec<Body>, (usize, String)> {
    let mut out = Vec::with_capacity(placed.len());
    for (i, p) in placed.iter().enumerate() {
        let body = Body::new(p.world(), spec.clone(), Stream::World.seed_of(seed, i))
            .map_err(|e| (i, e.message))?;
        if p.shared {
            let c = p.centre();
            if let Some((j, d)) = placed[..i]
                .iter()
                .enumerate()
                .filter(|(_, o)| o.shared)
                .map(|(j, o)| (j, (o.centre() - c).norm()))
                .find(|(_, d)| *d < 2.0 * spec.radius)
            {
                return Err((
                    i,
                    format!(
                        "it starts at ({}, {}), {d:.2} cm from robot {}'s start: two bodies of \
                         radius {} cm overlap there; start them at least {} cm apart",
                        c.x,
                        c.y,
                        j + 1,
                        spec.radius,
                        2.0 * spec.radius
                    ),
                ));
            }
        }
        out.push(body);
    }
    Ok(out)
}

/// Where another robot is seen at `p`: as its frame carries its pose (`f32`), so the robots
/// of a graph and of one process see each other at the same places, bit for bit.
pub fn as_framed(p: P2) -> P2 {
    P2::new(f64::from(p.x as f32), f64::from(p.y as f32))
}

/// The centres robot `k` sees of the others, where they stood at the step's start (`at`, in
/// the fleet's order): every robot of the shared world but itself, none for a robot in a world
/// of its own ([`Body::set_others`]). In the graph, each body has the others where their last
/// frames put them; in one process, where they were before any of them moved: the same.
pub fn others<'a>(at: &'a [P2], shared: &'a [bool], k: usize) -> impl Iterator<Item = P2> + 'a {
    at.iter()
        .enumerate()
        .filter(move |&(j, _)| shared[k] && j != k && shared[j])
        .map(|(_, c)| *c)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arena() -> World {
        World::parse(
            "name = \"arena\"\nouter = [[0, 0], [100, 0], [100, 100], [0, 100], [0, 0]]\n\
             [start]\nx = 50.0\ny = 50.0\nheading_deg = 0.0\n",
            std::path::Path::new("arena.toml"),
        )
        .unwrap()
    }

    fn at(x: f64, y: f64) -> Placed {
        Placed {
            world: arena(),
            start: Some(StartPose {
                x,
                y,
                heading_deg: 0.0,
            }),
            shared: true,
        }
    }

    #[test]
    fn robots_start_at_their_own_places_clear_of_walls_and_of_each_other() {
        let spec = RobotSpec::default();
        let b = bodies(&[at(20.0, 20.0), at(40.0, 20.0)], &spec, 1).unwrap();
        assert_eq!(b[1].pose().pos, P2::new(40.0, 20.0));
        // Two starts closer than two radii: the second is at fault.
        let (i, m) =
            bodies(&[at(20.0, 20.0), at(30.0, 20.0), at(23.0, 20.0)], &spec, 1).unwrap_err();
        assert_eq!(i, 2);
        assert!(m.contains("3.00 cm from robot 1's start"), "{m}");
        // In worlds of their own they do not meet.
        let mut own = at(23.0, 20.0);
        own.shared = false;
        assert!(bodies(&[at(20.0, 20.0), own], &spec, 1).is_ok());
        // A start in the outer wall.
        let (i, m) = bodies(&[at(20.0, 20.0), at(1.0, 20.0)], &spec, 1).unwrap_err();
        assert_eq!(i, 1);
        assert!(m.contains("is not free"), "{m}");
        // Without a start, the world's.
        let mut w = at(0.0, 0.0);
        w.start = None;
        assert_eq!(w.centre(), P2::new(50.0, 50.0));
    }

    #[test]
    fn robot_zero_is_the_lone_robot_and_the_others_have_their_own_noise() {
        let spec = RobotSpec::default();
        let b = bodies(&[at(20.0, 20.0), at(40.0, 20.0)], &spec, 7).unwrap();
        let lone = Body::new(at(20.0, 20.0).world(), spec.clone(), Stream::World.seed(7)).unwrap();
        assert_eq!(b[0].state(), lone.state());
        assert_ne!(b[0].state().noise, b[1].state().noise);
    }

    #[test]
    fn each_sees_the_others_where_they_stand() {
        let spec = RobotSpec::default();
        let mut b = bodies(&[at(50.0, 50.0), at(58.0, 50.0), at(20.0, 80.0)], &spec, 1).unwrap();
        let free = b[0].readings_exact()[1];
        let at: Vec<P2> = b.iter().map(|b| b.pose().pos).collect();
        let shared = [true, true, false];
        assert_eq!(others(&at, &shared, 0).collect::<Vec<_>>(), [at[1]]);
        assert_eq!(others(&at, &shared, 1).collect::<Vec<_>>(), [at[0]]);
        // Robot 3 is in a world of its own: nobody sees it, it sees nobody.
        assert_eq!(others(&at, &shared, 2).count(), 0);
        b[0].set_others(others(&at, &shared, 0));
        assert!(
            b[0].readings_exact()[1] < free,
            "robot 2 is ahead of robot 1"
        );
    }
}
