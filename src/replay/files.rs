//! What a replay asks of a file before it knows the file's kind: is it a ROS 2 bag, and its
//! name for the outputs.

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
