//! The MuJoCo world: composes the world and the robot, steps physics, applies wheel commands,
//! exposes ground truth, casts the lidar's rays and labels detections with the truth.

pub mod label;
pub mod mjcf;
mod world;

pub use label::Labeller;
pub use world::{World, export_mjcf, route_mujoco_messages};
