//! Where a replay's inputs come from, each source read in time order as the run's events
//! ([`crate::run::Event`], the one vocabulary of a run): a ROS 2 bag from any robot ([`ros2`]:
//! odometry poses, raw scans, IMU readings), a recorded dataset in text ([`dataset`]: odometry
//! and sightings), an mjslam MCAP log ([`mcap`], which also holds the truth and the recorded
//! estimate). Every error is an [`Error`] that names the file, the place in it and what
//! was expected.

pub mod dataset;
mod error;
pub mod mcap;
pub mod ros2;

pub use error::*;
