//! Where one robot's entities go. A lone robot keeps the entities every recording had
//! (`world/robot`, `sensors/ir/left`, `q/values`); a fleet's robot `a` has its own below the
//! world (`world/robots/a`, its heading, trail and collisions) and its series one level below
//! the lone robot's (`sensors/ir/left/a`, `q/values/a`, `metrics/collisions/a`), so the views
//! of a lone robot's series show a fleet's every robot. A robot in a world of its own is drawn
//! in that world (`worlds/e/walls`, `worlds/e/robot`, its trail and collisions), not on the
//! shared world's walls.

/// Where one robot's entities go.
#[derive(Debug, Clone, PartialEq)]
pub struct Paths {
    /// The fleet's name of the robot; none for a lone robot.
    name: Option<String>,
    /// Whether it drives in a world of its own (`worlds/<name>`).
    own_world: bool,
}

impl Paths {
    /// The lone robot's: the entities of every recording before fleets.
    pub fn lone() -> Paths {
        Paths {
            name: None,
            own_world: false,
        }
    }

    /// A fleet's robot `name`'s, in the shared world.
    pub fn of(name: &str) -> Paths {
        Paths {
            name: Some(name.to_string()),
            own_world: false,
        }
    }

    /// A fleet's robot `name`'s, in a world of its own.
    pub fn of_own(name: &str) -> Paths {
        Paths {
            name: Some(name.to_string()),
            own_world: true,
        }
    }

    /// The robot's pose: the entity whose rows are the frames a recording holds.
    pub fn robot(&self) -> String {
        match &self.name {
            None => "world/robot".into(),
            Some(n) if self.own_world => format!("worlds/{n}/robot"),
            Some(n) => format!("world/robots/{n}"),
        }
    }

    /// The walls of its world of its own, if it has one.
    pub fn own_walls(&self) -> Option<String> {
        self.name
            .as_ref()
            .filter(|_| self.own_world)
            .map(|n| format!("worlds/{n}/walls"))
    }

    /// Its heading arrow.
    pub fn heading(&self) -> String {
        format!("{}/heading", self.robot())
    }

    /// Its trail, and its collisions (the paper's Fig. 2).
    pub fn trail(&self) -> String {
        self.beside("trail")
    }

    /// Where it collided.
    pub fn collisions(&self) -> String {
        self.beside("collisions")
    }

    fn beside(&self, what: &str) -> String {
        match &self.name {
            None => format!("world/{what}"),
            Some(n) if self.own_world => format!("worlds/{n}/{what}"),
            Some(n) => format!("world/robots/{n}/{what}"),
        }
    }

    /// One of the robot's series (`q/values`, a sensor): the lone robot's path, a fleet's
    /// robot's below it.
    pub fn series(&self, path: &str) -> String {
        match &self.name {
            None => path.to_string(),
            Some(n) => format!("{path}/{n}"),
        }
    }

    /// Whether these are a fleet's robot's.
    pub fn in_fleet(&self) -> bool {
        self.name.is_some()
    }
}
