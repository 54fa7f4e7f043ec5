//! The simulated body of somnav: a Khepera-sized disc robot with wedge IR sensors (the
//! paper's three or the Khepera's eight) in a world of walls ([`somnav_world`]), the four moves of the paper with collision detection,
//! and the `sim` process's task.
//!
//! The body has no IPC, so the experiment runner and the process graph run the same code.

pub mod body;
pub mod fleet;
pub mod grid;
pub mod robot;
pub mod task;
pub mod world_change;

pub use body::{Body, Outcome, Pose};
pub use robot::RobotSpec;
pub use somnav_world::{World, WorldError};
pub use world_change::WORLD;
