//! Where a replay's inputs come from, each source read as [`Input`]s in time order: a ROS 2
//! bag from any robot ([`ros2`]), a recorded dataset in text ([`dataset`]). (An mjslam MCAP
//! log, which also holds the truth and the recorded estimate, is read by
//! `replay::mcap`.) Every error names the file and the place in it.

pub mod dataset;
pub mod ros2;

use crate::msg::{LaserScan, OdometryDelta, OdometryPose, PointScan};

/// One message of a source, whatever the source.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// An odometry increment with its covariance (a dataset's odometry).
    Odometry(OdometryDelta),
    /// An odometry pose with its twist's covariance (a bag's `nav_msgs/msg/Odometry`): the
    /// increments come from consecutive poses (`hw::odometry::increments_from_poses`).
    OdometryPose(OdometryPose),
    /// A raw laser scan, for the perception front end (`perception::front`).
    Scan(LaserScan),
    /// Marks already detected, with their covariances (a dataset's sightings).
    Marks(PointScan),
}
