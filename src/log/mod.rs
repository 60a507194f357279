//! Run logs: MCAP ([`mcap`]) for Foxglove and for replay, rerun recordings ([`rrd`]), and
//! [`replay`], which re-runs the estimator from an MCAP's sensor channels alone; [`dataset`]
//! reads recorded datasets (GTSAM's planar format, and a plain one of ours) as messages.
//!
//! Every format is a [`crate::run::Sink`]; [`crate::run::Tee`] hands each message to all the
//! enabled ones, so a run without `--mcap` / `--rrd` pays nothing.

pub mod dataset;
pub mod mcap;
pub mod replay;
pub mod rrd;

use serde::{Deserialize, Serialize};

use crate::geometry::Pose2;
use crate::msg::OdometryDelta;

/// One encoder reading's odometry: the increment since the previous reading (none at the first)
/// and the odometry-only pose after it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct OdometryRecord {
    pub stamp_ns: u64,
    pub delta: Option<OdometryDelta>,
    pub pose: Pose2,
}
