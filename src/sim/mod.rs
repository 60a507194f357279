//! The MuJoCo world: composes the world and the robot, steps physics, applies wheel commands,
//! exposes ground truth, casts the lidar's rays and labels detections with the truth.

mod compose;
mod error;
pub mod label;
pub mod mjcf;
mod raster;
mod world;

pub use compose::export_mjcf;
pub use error::route_mujoco_messages;
pub use label::Labeller;
pub use world::World;
