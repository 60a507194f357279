//! The messages at the seams between stages: plain, serializable structs stamped in integer
//! nanoseconds of simulated time. They are what the hardware layer gives (what a real robot's
//! drivers would), what the logs record and what a replay feeds back into the estimator.

use serde::{Deserialize, Serialize};

/// Cumulative encoder counts of both wheels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct WheelTicks {
    pub stamp_ns: u64,
    pub left: i64,
    pub right: i64,
}

/// The robot's motion between two encoder readings, in the robot frame at the earlier reading,
/// with its covariance (row-major 3×3, order Δx, Δy, Δθ; m and rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct OdometryDelta {
    /// Time of the earlier reading.
    pub start_ns: u64,
    /// Time of the later reading.
    pub stamp_ns: u64,
    pub dx: f64,
    pub dy: f64,
    pub dtheta: f64,
    pub covariance: [[f64; 3]; 3],
}

/// One planar lidar scan, its first beam measured at `stamp_ns`, beam `i` at
/// `stamp_ns + i · time_increment` (as `sensor_msgs/LaserScan`; 0: all beams at once).
///
/// Beam `i` points at `angle_min + i · angle_increment` in the lidar frame (counter-clockwise,
/// rad), or at `angles[i]` in a de-skewed scan. `ranges[i]` is the distance to the first surface
/// in m, `+inf` when nothing was hit between `range_min` and `range_max`, and `NaN` when the
/// return was lost (a dropout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct LaserScan {
    pub stamp_ns: u64,
    pub angle_min: f64,
    pub angle_increment: f64,
    pub range_min: f64,
    pub range_max: f64,
    pub ranges: Vec<f64>,
    /// Time between beams, s (0: an instant scan).
    #[serde(default)]
    pub time_increment: f64,
    /// Time between scans, s (0: unknown).
    #[serde(default)]
    pub scan_time: f64,
    /// Each beam's bearing when it is not `angle_min + i · angle_increment`: a scan de-skewed
    /// into the lidar's frame at one instant (`perception::deskew`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub angles: Option<Vec<f64>>,
}

impl LaserScan {
    /// An instant scan (all beams at `stamp_ns`) on the regular grid.
    pub fn instant(
        stamp_ns: u64,
        angle_min: f64,
        angle_increment: f64,
        range_min: f64,
        range_max: f64,
        ranges: Vec<f64>,
    ) -> Self {
        Self {
            stamp_ns,
            angle_min,
            angle_increment,
            range_min,
            range_max,
            ranges,
            time_increment: 0.0,
            scan_time: 0.0,
            angles: None,
        }
    }

    /// Bearing of beam `i` in the lidar frame, rad.
    pub fn angle(&self, i: usize) -> f64 {
        match &self.angles {
            Some(a) => a[i],
            None => self.angle_min + i as f64 * self.angle_increment,
        }
    }

    /// When beam `i` was measured, ns.
    pub fn beam_time_ns(&self, i: usize) -> u64 {
        self.stamp_ns + (i as f64 * self.time_increment * 1e9).round() as u64
    }
}

/// Left and right wheel angular-velocity commands, rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
pub struct WheelCommand {
    pub left: f64,
    pub right: f64,
}

/// One mark (pole) seen in a scan: range and bearing of its centre in the sensor frame, with
/// their covariance (row-major 2×2, order range, bearing; m and rad).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct PointObs {
    pub range: f64,
    pub bearing: f64,
    pub covariance: [[f64; 2]; 2],
    /// The mark's identity when marks are distinguishable (the lecture's "different colours");
    /// `None` when correspondence is unknown.
    pub id: Option<String>,
    /// In a de-skewed scan, the error this observation shares with the scan's others.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shared: Option<SharedError>,
    /// How the detection depends on the pole's radius (`[marks] radius_std` set; `None`
    /// otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius_gain: Option<RadiusGain>,
}

/// How a pole's detection moves with its radius: a pole δ thicker than the detector assumes
/// is reported at `(range, bearing) − gain · δ` from where one of the assumed radius would be.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RadiusGain {
    /// `∂(range, bearing)/∂r` of the fitted centre at the assumed radius r, (1, rad/m).
    pub gain: [f64; 2],
    /// The spread (σ) of the poles' radii about the assumed one, m: the prior of each pole's
    /// radius offset.
    pub prior_std: f64,
}

/// The part of an observation's error a de-skewed scan's observations share: the odometry's
/// error δ(t) from the scan's first beam to time `t`, a random walk, enters observation `j` as
/// `g_j δ(t_j)` (`t_j` its beams' mean time). Two observations' errors are then correlated:
///
/// ```text
/// cov(g_i δ(t_i), g_j δ(t_j)) = g_i Σ(min(t_i, t_j)) g_jᵀ,    Σ(t) = cov δ(t)
/// ```
///
/// and their joint update takes that as the off-diagonal block of the measurement noise
/// ([`crate::slam::Ekf::update_batch`]). The observation's own covariance already holds
/// `g_j Σ(t_j) g_jᵀ`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct SharedError {
    /// `t_j` after the scan's first beam, ns.
    pub after_ns: u64,
    /// `g_j`: how the odometry's error (x, y, θ in the robot frame at the first beam) moves the
    /// observation (row-major 2×3).
    pub g: [[f64; 3]; 2],
    /// `Σ(t_j)`, row-major 3×3.
    pub sigma: [[f64; 3]; 3],
}

impl SharedError {
    /// The cross-covariance of this observation's error with `other`'s (2×2, row-major).
    pub fn cross(&self, other: &SharedError) -> [[f64; 2]; 2] {
        use nalgebra::{Matrix2x3, Matrix3};
        let earlier = if self.after_ns <= other.after_ns {
            self
        } else {
            other
        };
        let g = |e: &SharedError| Matrix2x3::from_fn(|r, c| e.g[r][c]);
        let sigma = Matrix3::from_fn(|r, c| earlier.sigma[r][c]);
        let m = g(self) * sigma * g(other).transpose();
        [[m[(0, 0)], m[(0, 1)]], [m[(1, 0)], m[(1, 1)]]]
    }
}

/// The marks found in one scan, taken at `stamp_ns` by a sensor at `sensor` in the robot frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct PointScan {
    pub stamp_ns: u64,
    pub sensor: crate::geometry::Pose2,
    pub marks: Vec<PointObs>,
}

/// One line extracted from a scan, in the sensor frame: `{p : p · (cos α, sin α) = ρ}` with
/// ρ ≥ 0, covariance row-major 2×2 (order ρ, α; m and rad), and the segment's end points
/// (the first and last of its returns projected on the line), m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct LineObs {
    pub rho: f64,
    pub alpha: f64,
    pub covariance: [[f64; 2]; 2],
    pub start: [f64; 2],
    pub end: [f64; 2],
    /// In a de-skewed scan, the error this observation shares with the scan's others.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shared: Option<SharedError>,
}

/// The lines found in one scan, taken at `stamp_ns` by a sensor at `sensor` in the robot frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct LineScan {
    pub stamp_ns: u64,
    pub sensor: crate::geometry::Pose2,
    pub lines: Vec<LineObs>,
}

/// What the estimator made of one observation. `feature` is the feature's uid, a number that
/// stays with a feature while others come and go.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case", tag = "decision")]
pub enum Outcome {
    /// Associated with the feature and used in an update with this NIS (νᵀS⁻¹ν).
    Updated { feature: u64, nis: f64 },
    /// Associated with a feature not yet confirmed (`min_observations`): counted, not used.
    Counted { feature: u64 },
    /// Started a new feature.
    New { feature: u64 },
    /// Associated with the feature, but the update was refused: its innovation covariance S was
    /// not positive definite. Nothing changed.
    Rejected { feature: u64 },
    /// Points: between the association gate and the new-feature gate, or lost a contest for a
    /// feature to a closer observation of the same scan. Lines: between the line gates.
    /// Localization: matched no map line.
    Dropped,
}

impl Outcome {
    /// The uid of the feature the observation went to, if any.
    pub fn feature(&self) -> Option<u64> {
        match *self {
            Outcome::Updated { feature, .. }
            | Outcome::Counted { feature }
            | Outcome::New { feature }
            | Outcome::Rejected { feature } => Some(feature),
            Outcome::Dropped => None,
        }
    }
}
