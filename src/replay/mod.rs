//! Replays: the estimator fed from a recording instead of the simulator, by the same calls as
//! a mission feeds it (`Estimator::odometry`, `Estimator::on_scan`; the scans through
//! `perception::front`). An mjslam MCAP log ([`mcap`]: bit for bit the online estimate, with
//! the recorded settings), a ROS 2 bag from any robot ([`bag`]), a recorded dataset
//! ([`dataset`]).

pub mod bag;
pub mod dataset;
mod files;
pub mod mcap;

pub use files::*;
