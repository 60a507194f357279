//! The process protocol: the estimator seam ([`crate::seam`]) spoken over a child process's
//! stdin and stdout, one JSON object per line, so that an estimator in any language runs in the
//! closed loop (`[estimator] kind = "process"`, `--estimator-cmd`).
//!
//! The testbed writes [`ToEstimator`] messages and the estimator answers with
//! [`FromEstimator`] ones, in lockstep:
//!
//! 1. `start` (the protocol's version and the seam's [`Description`]) → the estimator answers
//!    `hello`: its name, version, which outputs it provides and whether it wants raw scans.
//! 2. `odometry` (one per encoder reading) and, if wanted, `laser` and `imu`: no answer.
//! 3. `scan` (the scan's marks and lines, as the testbed's perception gives them) → the
//!    estimator answers `estimate`: its pose after the scan and whatever else it provides (the
//!    pose's covariance, its map, a decision per observation). The testbed waits for it (a
//!    per-step timeout) before the run goes on, so a deterministic estimator gives the same
//!    logs every time.
//! 4. `end`: the run is over; the estimator exits. A smoother (`provides.trajectory`) first
//!    answers `final`: its final trajectory (and its grid, if it sends one), from which the
//!    testbed maps the run's raw scans again.
//!
//! Between two estimates the testbed carries the last estimated pose (and covariance) forward
//! with the odometry increments since, for steering and for the logged path; the estimate of
//! the next scan replaces it. Numbers are JSON numbers (finite); angles in radians, lengths in
//! metres, times in integer nanoseconds of simulated time. `schemas/` holds the JSON Schema of
//! both message types, generated from these types (`tests/suite/schemas.rs` checks them and says how to
//! regenerate them).

use serde::{Deserialize, Serialize};

use crate::estimate::FeatureEstimate;
use crate::geometry::{FeatureKind, Pose2};
use crate::grid::OccupancyGrid;
use crate::msg::{LaserScan, LineScan, OdometryDelta, Outcome, PointScan};
use crate::seam::Description;

/// The protocol's version: the `start` message says it, the estimator's `hello` repeats it.
pub const VERSION: u32 = 1;

/// What the testbed writes to the estimator, one per line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ToEstimator {
    /// The first message: the protocol's version and what the robot's software knows.
    Start {
        /// [`VERSION`].
        protocol: u32,
        /// The robot and its sensors as the estimator may believe them.
        description: Box<Description>,
    },
    /// An odometry increment with its covariance (no answer).
    Odometry {
        /// The increment.
        delta: OdometryDelta,
    },
    /// An IMU reading, before the odometry increment that ends at or after it (a robot with
    /// an IMU, to an estimator that wants them; no answer).
    Imu {
        /// The reading.
        reading: crate::msg::Imu,
    },
    /// A raw laser scan, before its observations (only to an estimator that wants them; no
    /// answer).
    Laser {
        /// The scan as the lidar gave it.
        scan: LaserScan,
    },
    /// One scan's observations: the estimator answers with an `estimate`.
    Scan {
        /// The scan's time (the observations'), ns.
        stamp_ns: u64,
        /// The marks seen (absent when the run does not use marks).
        marks: Option<PointScan>,
        /// The lines seen (absent when the run does not use lines).
        lines: Option<LineScan>,
    },
    /// The run is over: the estimator should exit.
    End,
}

/// What the estimator writes back, one per line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum FromEstimator {
    /// The answer to `start`.
    Hello {
        /// The protocol version it speaks ([`VERSION`]).
        protocol: u32,
        /// Its name, shown in summaries and reports.
        name: String,
        /// Its version.
        #[serde(default)]
        version: String,
        /// The outputs its estimates hold beyond the pose.
        #[serde(default)]
        provides: Provides,
        /// Whether it wants the raw laser scans (`laser` messages).
        #[serde(default)]
        laser: bool,
        /// Whether it wants the IMU's readings (`imu` messages; a robot with an IMU only).
        #[serde(default)]
        imu: bool,
    },
    /// The answer to `scan`.
    Estimate(Estimate),
    /// The answer to `end`, from an estimator whose hello says it provides a `trajectory`.
    Final(Final),
}

impl FromEstimator {
    /// The message's `type`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Hello { .. } => "hello",
            Self::Estimate(_) => "estimate",
            Self::Final(_) => "final",
        }
    }
}

/// A smoother's last word: its final trajectory (and its grid).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Final {
    /// The final estimate of the poses, in time order (at most [`MAX_TRAJECTORY`]): each
    /// raw scan is mapped again from the pose at its step (interpolated between two poses).
    pub trajectory: Vec<StampedPose>,
    /// Its final grid, as in an estimate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<OccupancyGrid>,
}

/// A pose at a time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StampedPose {
    /// The time, ns.
    pub stamp_ns: u64,
    /// The pose in the map frame (m, rad).
    pub pose: Pose2,
}

/// The most poses a final trajectory may hold (a day at 100 Hz).
pub const MAX_TRAJECTORY: usize = 10_000_000;

/// Which outputs an estimator's estimates hold (what it leaves out, the reports leave out).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(deny_unknown_fields)]
pub struct Provides {
    /// The pose's 3×3 covariance (without it there is no NEES).
    #[serde(default)]
    pub covariance: bool,
    /// The map.
    #[serde(default)]
    pub map: bool,
    /// A decision per observation (without them there are no association scores).
    #[serde(default)]
    pub decisions: bool,
    /// Its own occupancy grid, in some estimates (at least one before the end): the testbed
    /// scores the last one sent and maps nothing itself.
    #[serde(default)]
    pub grid: bool,
    /// A final trajectory, in a `final` answer to `end` (a smoother's).
    #[serde(default)]
    pub trajectory: bool,
}

/// An estimate after a scan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Estimate {
    /// The pose in the map frame (m, rad).
    pub pose: Pose2,
    /// Its covariance (x, y, θ), row-major 3×3, symmetric positive semi-definite.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub covariance: Option<[[f64; 3]; 3]>,
    /// The map.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map: Option<Vec<Feature>>,
    /// What became of each observation of the scan: marks first (by their index in the scan),
    /// then lines.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decisions: Option<Vec<Decision>>,
    /// Its occupancy grid now, in `nav_msgs/OccupancyGrid`'s terms (resolution, origin,
    /// width, height, cells −1 or 0–100; at most 25 000 000 cells), when it builds one: sent as
    /// often as it likes (it stands until the next).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid: Option<OccupancyGrid>,
}

/// One feature of an estimator's map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Feature {
    /// A number that stays with the feature.
    pub id: u64,
    /// `point` (x, y) or `line` (ρ, φ).
    pub kind: FeatureKind,
    /// Its mean (m; rad for φ).
    pub mean: [f64; 2],
    /// Its covariance, row-major 2×2, symmetric positive semi-definite.
    pub covariance: [[f64; 2]; 2],
    /// The identity it was started with (known correspondence).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label: Option<String>,
}

/// The decision on one observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Decision {
    /// The observation's kind.
    pub kind: FeatureKind,
    /// Its index in its scan's list.
    pub index: usize,
    /// The decision (`updated` with the feature and the update's NIS, `counted`, `new`,
    /// `rejected` with the feature, or `dropped`).
    #[serde(flatten)]
    pub outcome: Outcome,
}

impl Feature {
    /// As the testbed's map feature.
    pub fn estimate(&self) -> FeatureEstimate {
        FeatureEstimate {
            uid: self.id,
            kind: self.kind,
            mean: self.mean,
            covariance: self.covariance,
            observations: 0,
            confirmed: true,
            label: self.label.clone(),
            extent: None,
            radius_offset: None,
        }
    }
}
