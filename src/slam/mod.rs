//! EKF SLAM: the filter ([`ekf`]), the feature models ([`point`], [`line`](mod@line)) and data
//! association.
//!
//! The estimator sees only messages ([`crate::msg`]) and its own [`Params`]: odometry
//! increments to predict with, and observations of features to associate, update with and grow
//! the map from. Correspondence is known exactly when an observation carries an id.
//!
//! [`Slam`] is split by concern: this file holds its settings and the filter's front (start,
//! prediction, what the estimator reads back); `association.rs` pairs a scan's observations
//! with features (known ids, nearest neighbour, JCBB); `fusion.rs` updates with the matches,
//! adds new features, confirms, drops and fuses them; `linearize.rs` the innovation and
//! Jacobians of one pairing under the filter's linearization.

pub mod batch;
pub mod fastslam;
pub mod ekf;
pub mod jcbb;
pub mod line;
pub mod point;

mod association;
mod fusion;
mod linearize;

use nalgebra::{Matrix2, Matrix3, Vector2};

use crate::geometry::Pose2;
use crate::msg::OdometryDelta;
pub use ekf::{
    Ekf, FeatureKind, Initialization, Innovation, Linearization, NewFeature, UpdateError,
};

/// How one kind of feature is associated and confirmed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gates {
    /// The nearest feature is associated when its D² = νᵀS⁻¹ν is below this.
    pub accept: f64,
    /// An unmatched observation starts a new feature only when its least D² is above this;
    /// between the two it is dropped as ambiguous (equal to `accept`: every unmatched
    /// observation is new, the lab's rule).
    pub new: f64,
    /// Observations (the first sighting included) a feature needs before it takes part in
    /// updates (the lab's min_observations; 0 and 1 both mean at once).
    pub min_observations: u32,
}

/// The estimator's settings, in its own terms (built from a scenario's `[slam]` table at the
/// edge, in `harness/builtin.rs`).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub points: Gates,
    pub lines: Gates,
    /// How a new feature's covariance is initialized.
    pub initialization: Initialization,
    /// Features not yet confirmed that go unseen this long are dropped, ns.
    pub unconfirmed_timeout_ns: u64,
    /// Where the Jacobians are evaluated.
    pub linearization: Linearization,
    /// How marks without ids are associated.
    pub association: AssociationMethod,
    /// How a scan's accepted observations update the filter.
    pub update: Update,
    /// Identified marks whose D² is above this are dropped as outliers (None: all are used).
    pub identified_gate: Option<f64>,
    /// Two point features whose difference's D² is under this are fused (None: the points'
    /// association gate).
    pub duplicate_gate: Option<f64>,
    /// Iterations of a scan's batch update (1: the EKF; more: the iterated EKF, see
    /// `Slam::run_batch`) and of JCBB's joint test ([`jcbb::joint_d2_iterated`]).
    pub iterations: u32,
}

/// A scan's deferred updates: (the observation's place in the scan, feature index, its
/// linearization, the measurement and the sensor's mounting, for relinearization).
type Pending = Vec<(usize, usize, Innovation, Vector2<f64>, Pose2)>;

/// How the accepted observations of one scan update the filter.
///
/// Association decides per observation in both; in [`Update::Batch`] every decision is taken
/// against the state before the scan's update, then all of them go into one
/// `Ekf::update_batch` (stacked H, one pass over P), and new features are added after it.
/// The two differ only through relinearization: the sequential update evaluates each
/// observation's Jacobians (and, for lines, its association) at the state the previous
/// observations of the scan left; for linear models they are equal.
///
/// The one enum of the setting: `[slam] update` takes it as it is.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Update {
    /// One update per scan (default).
    #[default]
    Batch,
    /// One update per observation, in the scan's order (the lecture's and the lab's loop).
    Sequential,
}

/// How observations without ids are paired with features (`[slam] association`, which takes
/// this enum as it is: `nn` or `jcbb`). A decision on one observation is an
/// `estimate::Association`.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum AssociationMethod {
    /// Each observation with its individually nearest feature under the gates (the lab's rule).
    #[default]
    #[serde(rename = "nn")]
    NearestNeighbour,
    /// Joint compatibility branch and bound over a scan's marks (`slam::jcbb`); lines stay nearest
    /// neighbour.
    Jcbb,
}

impl Params {
    /// The gates of one kind of feature.
    pub fn gates(&self, kind: FeatureKind) -> &Gates {
        match kind {
            FeatureKind::Point => &self.points,
            FeatureKind::Line => &self.lines,
        }
    }
}

/// A known line of the true map, for EKF localization.
#[derive(Debug, Clone, PartialEq)]
pub struct MapLine {
    /// `(ρ, φ)` in the world frame.
    pub line: Vector2<f64>,
    pub label: Option<String>,
    /// Span along the line, for display.
    pub extent: [f64; 2],
}

/// The SLAM front and back end together: association policy around an [`Ekf`].
#[derive(Debug, Clone)]
pub struct Slam {
    ekf: Ekf,
    params: Params,
    /// EKF localization: the map is fixed, never grown.
    localization: bool,
    /// Uids of unconfirmed features dropped since the last [`Self::take_removed`].
    removed: Vec<u64>,
    /// `(fused, into)` uid pairs since the last [`Self::take_fused`].
    fused: Vec<(u64, u64)>,
    /// Per observation of the last `observe_*` call: D² to the feature it was associated with,
    /// or to the nearest one when it was not.
    last_d2: Vec<Option<f64>>,
    /// JCBB's search nodes so far.
    jcbb_nodes: std::cell::Cell<u64>,
    /// [`Linearization::Ideal`]: the true marks by label (simulation only).
    true_marks: std::collections::BTreeMap<String, Vector2<f64>>,
    /// New features not made because the state would have outgrown [`MAX_STATE`].
    refused_for_size: u64,
}

pub use crate::msg::limits::MAX_STATE;

impl Slam {
    /// A filter at `start`, known exactly (the map's frame is the start's frame).
    pub fn new(start: Pose2, params: Params) -> Self {
        let mut ekf = Ekf::new(start, Matrix3::zeros());
        ekf.set_linearization(params.linearization);
        Self {
            ekf,
            params,
            localization: false,
            removed: Vec::new(),
            fused: Vec::new(),
            last_d2: Vec::new(),
            jcbb_nodes: std::cell::Cell::new(0),
            true_marks: Default::default(),
            refused_for_size: 0,
        }
    }

    /// EKF localization from here on: the same filter with the map fixed to `map` (zero
    /// covariance, never grown), put in after any motion-model states
    /// ([`Self::add_motion_states`]), which go in before the first feature.
    pub fn localize_on(&mut self, map: &[MapLine]) {
        let slam = self;
        slam.localization = true;
        for l in map {
            let i = slam.ekf.augment(
                NewFeature {
                    kind: FeatureKind::Line,
                    label: l.label.clone(),
                    value: l.line,
                    gx: nalgebra::Matrix2x3::zeros(),
                    gz: Matrix2::zeros(),
                    r: Matrix2::zeros(),
                    radius: None,
                },
                Initialization::Fixed,
            );
            slam.ekf.set_observations(i, u32::MAX);
            slam.ekf.touch(i, 0, Some(l.extent));
        }
    }

    /// New features refused so far because the state would have outgrown [`MAX_STATE`].
    pub fn refused_for_size(&self) -> u64 {
        self.refused_for_size
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    /// True if feature `i` has been seen often enough to take part in updates.
    pub fn confirmed(&self, i: usize) -> bool {
        let f = &self.ekf.features()[i];
        f.observations >= self.params.gates(f.kind).min_observations.max(1)
    }

    pub fn ekf(&self) -> &Ekf {
        &self.ekf
    }

    pub fn pose(&self) -> Pose2 {
        self.ekf.pose()
    }

    /// [`Linearization::Ideal`] (simulation only): the true pose at the end of the next
    /// prediction, and the true marks by label; the Jacobians are evaluated there.
    pub fn set_truth(
        &mut self,
        pose: Pose2,
        marks: impl IntoIterator<Item = (String, Vector2<f64>)>,
    ) {
        self.ekf.set_true_pose(pose);
        self.true_marks.extend(marks);
    }

    pub fn predict(&mut self, delta: &OdometryDelta) {
        self.ekf.predict(delta);
    }

    /// The motion model's states into the state ([`Ekf::add_motion_states`]).
    pub fn add_motion_states(&mut self, variances: &[f64]) {
        self.ekf.add_motion_states(variances);
    }

    /// The prediction with a motion-state-dependent increment ([`Ekf::predict_with_states`]).
    pub fn predict_with_states(
        &mut self,
        u: &Pose2,
        q: &Matrix3<f64>,
        du_dc: &nalgebra::DMatrix<f64>,
        q_c: &[f64],
    ) {
        self.ekf.predict_with_states(u, q, du_dc, q_c);
    }

    /// The uids of unconfirmed features dropped since the last call.
    pub fn take_removed(&mut self) -> Vec<u64> {
        std::mem::take(&mut self.removed)
    }

    /// Per observation of the last `observe_points` / `observe_lines`: D² = νᵀS⁻¹ν at
    /// association time to the feature it went to, or to the nearest when it was dropped or
    /// started a new one (none: no feature to compare with).
    pub fn last_d2(&self) -> &[Option<f64>] {
        &self.last_d2
    }

    /// `(fused, into)` uid pairs of duplicate features fused since the last call.
    pub fn take_fused(&mut self) -> Vec<(u64, u64)> {
        std::mem::take(&mut self.fused)
    }
}

/// A detection's radius gain as the linearization takes it.
fn gain(g: Option<crate::msg::RadiusGain>) -> Option<Vector2<f64>> {
    g.map(|g| Vector2::from(g.gain))
}

/// One observation as the association steps use it.
struct Obs<'a> {
    kind: FeatureKind,
    stamp_ns: u64,
    sensor: &'a Pose2,
    z: Vector2<f64>,
    r: Matrix2<f64>,
    /// Lines: the segment's end points in the sensor frame.
    ends: Option<[[f64; 2]; 2]>,
    /// The error it shares with the scan's other observations (a de-skewed scan).
    shared: Option<crate::msg::SharedError>,
    /// Poles: how the detection moves with the pole's radius ([`crate::msg::RadiusGain`]).
    gain: Option<crate::msg::RadiusGain>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Choice {
    Match(usize, f64),
    New,
    Ambiguous,
}

#[cfg(test)]
mod tests;
