//! The estimator's record of one SLAM step: the estimate after it (pose, covariance, the map),
//! what became of each observation, and the step's metrics. It is what the logs carry on
//! `/slam/step` and what a replay reproduces bit for bit.

use serde::{Deserialize, Serialize};

use crate::geometry::{FeatureKind, Pose2, mat2, sigma_major};
use crate::msg::Outcome;

/// One SLAM step (one scan).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Step {
    /// Time of the scan, ns.
    pub stamp_ns: u64,
    /// The robot's pose after the step's updates, in the map frame (m, rad).
    pub pose: Pose2,
    /// Row-major 3×3 (x, y, θ).
    pub pose_covariance: [[f64; 3]; 3],
    /// The map after the step, in order of creation. (On `/slam/step` only on the map's
    /// schedule, `log::MapSchedule`: absent in between.)
    #[serde(default)]
    pub features: Vec<FeatureEstimate>,
    /// What became of each observation of the scan: marks first, then lines.
    pub associations: Vec<Association>,
    /// The step's figures against the truth and its own uncertainty.
    pub metrics: StepMetrics,
}

/// One feature of the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct FeatureEstimate {
    /// A number that stays with the feature while others come and go.
    pub uid: u64,
    /// `point` (x, y) or `line` (ρ, φ).
    pub kind: FeatureKind,
    /// The mean: (x, y) of a point, m; (ρ, φ) of a line, m and rad, in the map frame.
    pub mean: [f64; 2],
    /// Its covariance, row-major 2×2 in the order of `mean`.
    pub covariance: [[f64; 2]; 2],
    /// How many observations were associated with it so far.
    pub observations: u32,
    /// Seen `min_observations` times: takes part in updates.
    pub confirmed: bool,
    /// The identity it was created with (known correspondence; in localization the true
    /// line's name).
    pub label: Option<String>,
    /// Lines: the span seen along the line (coordinates along `(−sin φ, cos φ)`).
    pub extent: Option<[f64; 2]>,
    /// Poles of uncertain radius (`[marks] radius_std`): the radius offset from the one the
    /// detector assumes and its σ, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius_offset: Option<[f64; 2]>,
}

impl FeatureEstimate {
    /// Its 1-σ uncertainty: for a point the position's (major axis), for a line the ρ's, m.
    pub fn sigma(&self) -> f64 {
        match self.kind {
            FeatureKind::Point => sigma_major(&mat2(&self.covariance)),
            FeatureKind::Line => self.covariance[0][0].max(0.0).sqrt(),
        }
    }
}

/// What became of one observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Association {
    /// The observation's kind: a mark (`point`) or a `line`.
    pub kind: FeatureKind,
    /// Index of the observation in its scan's list.
    pub index: usize,
    /// The decision, with the feature it concerns.
    pub outcome: Outcome,
    /// D² = νᵀS⁻¹ν at association time: to the feature it went to, or to the nearest feature
    /// when it was dropped or started a new one (none: no feature to compare with). The update's
    /// own NIS, at the estimate of the moment, is in the outcome.
    pub d2: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
/// What one step shows about the estimate: its error against the truth (where the run has one), its uncertainty, its map.
pub struct StepMetrics {
    /// SLAM position error against the truth at this step, m.
    pub position_error: f64,
    /// SLAM heading error, rad.
    pub heading_error: f64,
    /// SLAM pose error against the truth: estimate − truth in x (m), y (m) and θ (rad, wrapped).
    /// (Absent from logs written before it existed: read as zeros.)
    #[serde(default)]
    pub pose_error: [f64; 3],
    /// Robot position σ (major axis) after the step, m.
    pub robot_sigma: f64,
    /// Robot position σ before the step's updates (after prediction), m.
    pub robot_sigma_before: f64,
    /// Every feature's σ before the step's updates (features of earlier steps only), as
    /// `(uid, σ)`; see [`FeatureEstimate::sigma`]. (On `/slam/step` with the map only.)
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub feature_sigma_before: Vec<(u64, f64)>,
    /// Mean NIS of this step's updates (none: null).
    pub nis: Option<f64>,
    /// Features in the map after the step.
    pub map_size: usize,
    /// NEES of the pose against the truth, `eᵀ P⁻¹ e` (3 dof; none while P is singular, at the
    /// start).
    pub nees: Option<f64>,
}

impl StepMetrics {
    /// The same metrics without the per-feature σ (which is O(n)): what the record and the
    /// log's steps between map records keep.
    pub fn without_feature_sigma(&self) -> Self {
        Self {
            position_error: self.position_error,
            heading_error: self.heading_error,
            pose_error: self.pose_error,
            robot_sigma: self.robot_sigma,
            robot_sigma_before: self.robot_sigma_before,
            feature_sigma_before: Vec::new(),
            nis: self.nis,
            map_size: self.map_size,
            nees: self.nees,
        }
    }
}
