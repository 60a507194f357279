//! The MuJoCo world: composes the world and the robot, steps physics, applies wheel commands,
//! exposes ground truth and casts the lidar's rays.

pub mod mjcf;
mod world;

pub use world::{GroundTruth, RayHit, SimError, WallFace, World};
