//! `[slam]`: the EKF's settings (its update, gates, correspondence and linearization).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::geometry::FeatureKind;

/// What the estimator does with its map (`[slam] mode`, and `run --mode`).
#[derive(
    Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default, JsonSchema, clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum SlamMode {
    /// Build the map while localizing in it.
    #[default]
    Slam,
    /// EKF localization on the true map of wall lines read from the world (the lab's baseline):
    /// no augmentation. Needs `features` to include `"lines"`.
    Localization,
}

/// A χ² association threshold for lines, given either way the literature does.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Gate {
    /// The gate's probability: the χ²₂ quantile at this confidence, 0–1 (0.99 → D² < 9.21).
    Probability(f64),
    /// The squared Mahalanobis distance D² itself, as the lab's "χ² = 0.7".
    D2(f64),
}

impl Gate {
    /// The threshold on D² = νᵀ S⁻¹ ν (for a probability: the χ² quantile with 2 degrees of
    /// freedom, the dimension of a point's or a line's innovation).
    ///
    /// ```
    /// use mjslam::scenario::Gate;
    /// assert_eq!(Gate::D2(0.7).d2(), 0.7);
    /// // χ²₂ has the closed form F⁻¹(p) = −2 ln(1 − p).
    /// assert!((Gate::Probability(0.99).d2() - 9.2103).abs() < 1e-4);
    /// ```
    pub fn d2(&self) -> f64 {
        match *self {
            Gate::D2(v) => v,
            Gate::Probability(p) => {
                use statrs::distribution::{ChiSquared, ContinuousCDF};
                ChiSquared::new(2.0)
                    .expect("2 degrees of freedom is a valid χ²")
                    .inverse_cdf(p)
            }
        }
    }
}

/// Whether the estimator is told which mark it sees.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Correspondence {
    /// Every mark is distinguishable (the lecture's "different colours"): the id comes with it.
    #[default]
    Known,
    /// No ids: the estimator associates by Mahalanobis distance.
    Unknown,
}

/// How a new feature's covariance is initialized.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum InitializationMode {
    /// From the inverse observation model's Jacobians, with cross-covariances (the lab).
    #[default]
    Jacobian,
    /// An uncorrelated block of `large_variance` (the lecture's shortcut, for comparison).
    LargeVariance,
}

/// What the EKF's prediction is made of (`[slam] motion`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default, JsonSchema)]
pub enum MotionMode {
    /// The wheel odometry's increments alone (the lab's).
    #[default]
    #[serde(rename = "encoders")]
    Encoders,
    /// The wheels for distance, the gyro for heading, its bias in the state (a scenario with
    /// an `[imu]`): see `estimator::GyroFusion`.
    #[serde(rename = "encoders+gyro")]
    EncodersGyro,
}

// The estimator's settings are the estimator's own enums (one per setting), taken as they are.
pub use crate::slam::{AssociationMethod, Linearization, Update};

/// A feature kind as a scenario file may spell it (the schema's view of [`FeatureKind`], whose
/// serde aliases schemars does not see).
#[derive(JsonSchema)]
#[serde(rename_all = "snake_case")]
#[allow(dead_code)]
enum FeatureName {
    /// Point marks (poles), seen by range and bearing.
    Points,
    /// Lines (walls), seen as (ρ, α).
    Lines,
    /// The same as `points`.
    Point,
    /// The same as `lines`.
    Line,
}

/// The EKF SLAM's settings (the `[slam]` table).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SlamSettings {
    /// `known` (default) or `unknown` data association.
    pub correspondence: Correspondence,
    /// Confidence of the χ² gate under which the nearest feature is accepted, 0–1 (default 0.99).
    pub association_confidence: f64,
    /// Confidence of the χ² gate above which an observation starts a new feature; between the
    /// two gates it is dropped as ambiguous, 0–1 (default 0.9999).
    pub new_feature_confidence: f64,
    /// Confidence of the χ² gate under which two point features (marks without ids) are fused
    /// as one landmark, their difference tested under its covariance, 0–1 (default: unset, the
    /// association gate). Up to `new_feature_confidence`: two features no further apart than a
    /// sighting must be to start a new one.
    pub duplicate_confidence: Option<f64>,
    /// Observations (the first sighting included) a feature needs before it takes part in
    /// updates (default 1: from its second sighting on; the lab uses 5).
    pub min_observations: u32,
    /// `jacobian` (default) or `large_variance`.
    pub initialization: InitializationMode,
    /// The EKF's prediction: `encoders` (default: the wheel odometry) or `encoders+gyro` (the
    /// wheels for distance, the IMU's gyro for heading with its bias estimated; needs an
    /// `[imu]`). Other estimators take the IMU's readings as they choose.
    pub motion: MotionMode,
    /// Where the Jacobians are evaluated: `standard` (default), `fej`, `oc`, or `ideal` (at
    /// the simulator's true state: the literature's reference, simulation only).
    pub linearization: Linearization,
    /// How marks are associated under unknown correspondence: `nn` (default, nearest
    /// neighbour) or `jcbb`.
    pub association: AssociationMethod,
    /// How a scan's accepted observations update the filter: `batch` (default, one update per
    /// scan) or `sequential` (one per observation, the lab's loop).
    pub update: Update,
    /// Iterations of each scan's update (default 1: the EKF). More make it an iterated EKF
    /// (Gauss–Newton on the scan's observations, relinearized at each iterate; Bell & Cathey
    /// 1993): it matters when one scan corrects the pose by much more than its linearization
    /// holds, as when a loop closes after a long stretch out of sight; with
    /// `association = "jcbb"` the joint compatibility test is relinearized the same way
    /// (`slam::jcbb::joint_d2_iterated`). With `update = "batch"` and
    /// `linearization = "standard"` only (`slam::Slam::run_batch`).
    pub iterations: u32,
    /// The variance of `large_variance` initialization, m² (default 100).
    pub large_variance: f64,
    /// `slam` (default) or `localization`.
    pub mode: SlamMode,
    /// The feature kinds used: `"points"` (marks), `"lines"` (walls), in the singular too
    /// (default `["point"]`).
    #[schemars(with = "Vec<FeatureName>")]
    pub features: Vec<FeatureKind>,
    /// Lines: a map line is associated when its D² is the smallest and below this gate; an
    /// unmatched line starts a new feature (the lab). `{ probability = 0.99 }` (default) or
    /// `{ d2 = 0.7 }`.
    pub line_gate: Gate,
    /// Lines: an unmatched line starts a new feature only when its least D² is above this gate;
    /// between the two gates it is dropped as ambiguous (default: unset, the lab's rule that
    /// every unmatched line is new).
    pub line_new_gate: Option<Gate>,
    /// Lines: associations (the first sighting included) a line needs before it takes part in
    /// updates (default 5, the lab's; 0 or 1 use every line at once).
    pub line_min_observations: u32,
    /// Features not yet confirmed that go unseen this long are dropped, s (default 1).
    pub unconfirmed_timeout: f64,
    /// Marks with ids (known correspondence): an identified sighting whose D² is above this
    /// gate is dropped as an outlier (a wrong id, a gross error) instead of updating the filter
    /// (default: unset, every identified sighting is used, as in simulation). For real data,
    /// e.g. `{ probability = 0.9999 }`.
    pub identified_gate: Option<Gate>,
}

impl Default for SlamSettings {
    fn default() -> Self {
        Self {
            correspondence: Correspondence::Known,
            association_confidence: 0.99,
            new_feature_confidence: 0.9999,
            duplicate_confidence: None,
            min_observations: 1,
            initialization: InitializationMode::Jacobian,
            motion: MotionMode::Encoders,
            linearization: Linearization::Standard,
            association: AssociationMethod::NearestNeighbour,
            update: Update::Batch,
            iterations: 1,
            large_variance: 100.0,
            mode: SlamMode::Slam,
            features: vec![FeatureKind::Point],
            line_gate: Gate::Probability(0.99),
            line_new_gate: None,
            line_min_observations: 5,
            unconfirmed_timeout: 1.0,
            identified_gate: None,
        }
    }
}
