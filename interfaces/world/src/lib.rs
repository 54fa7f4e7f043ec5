//! The worlds the robot lives in: world files (walls, obstacles, a start pose) with their
//! checks, and the plane geometry they are made of. The simulator moves a body through them,
//! the Khepera emulator reads its proximity sensors from them, the logger draws them and the
//! report traces robots in them, so they are a crate of their own, without IPC.

pub mod geometry;
pub mod mover;
pub mod world;

pub use mover::{Mover, Shape};
pub use world::{StartSpec, World, WorldError, WorldText};
