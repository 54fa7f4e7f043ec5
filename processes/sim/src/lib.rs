//! The simulated body of somnav: a 2-D world of walls, a Khepera-sized disc robot with three
//! wedge IR sensors, and the four moves of the paper with collision detection.
//!
//! This is the library half of the `sim` process; it has no IPC, so the experiment runner and
//! the process graph run the same code.

pub mod body;
pub mod geometry;
pub mod grid;
pub mod world;

pub use body::{Body, Outcome, Pose, RobotSpec};
pub use world::{World, WorldError};
