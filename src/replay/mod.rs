//! Replays: the estimator fed from a recording instead of the simulator, by the same calls as
//! a mission feeds it (`Estimator::odometry`, `Estimator::on_scan`; the scans through
//! `perception::front`). An mjslam MCAP log ([`mcap`]: bit for bit the online estimate, with
//! the recorded settings), a ROS 2 bag from any robot ([`bag`]), a recorded dataset
//! ([`dataset`]).

pub mod bag;
pub mod dataset;
pub mod mcap;

use std::path::Path;

/// What a recording is, by its first bytes: a ROS 2 bag (an MCAP of profile `ros2`), another
/// MCAP (an mjslam log), or neither. Reads from where `file` stands.
pub fn is_ros2_bag(file: &mut std::fs::File) -> bool {
    crate::source::ros2::profile_of(file).as_deref() == Some("ros2")
}

/// The file's stem, for naming a replay's output folder and figure.
pub fn stem(path: &Path) -> String {
    path.file_stem()
        .unwrap_or_default()
        .to_string_lossy()
        .into_owned()
}
