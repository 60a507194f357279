//! The EKF SLAM state: the robot pose followed by 2-parameter features in order of creation,
//! with a dense symmetric covariance (docs/src/architecture.md, "Estimator rules"). A pole whose radius is
//! uncertain (`[marks] radius_std`) carries a third component after its position, its radius
//! offset δ from the radius the detector assumes ([`Feature::radius`]).
//!
//! The model-specific parts (what h is, how a feature is created) live in the feature modules;
//! this file only knows that every measurement touches the pose block and one feature block.

use nalgebra::{DMatrix, DMatrixView, DVector, Matrix2, Matrix2x3, Matrix3, Vector2};
use thiserror::Error;

pub use crate::geometry::FeatureKind;
use crate::geometry::{Pose2, mat3, wrap_angle};
use crate::msg::OdometryDelta;

mod features;
mod update;

/// Why an update was refused (the filter is left unchanged).
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum UpdateError {
    /// The innovation covariance S = H P Hᵀ + R is not positive definite: P has lost its
    /// positive definiteness, or R is degenerate.
    #[error(
        "the innovation covariance is not positive definite (S = [[{s00:e}, {s01:e}], [{s01:e}, {s11:e}]])"
    )]
    NotPositiveDefinite { s00: f64, s01: f64, s11: f64 },
}

/// Where the filter's Jacobians are evaluated (Huang, Mourikis & Roumeliotis: "Analysis and
/// improvement of the consistency of extended Kalman filter based SLAM", ICRA 2008, for FEJ;
/// "Observability-based rules for designing consistent EKF SLAM estimators", IJRR 29(5) 2010,
/// for OC). The estimate itself is the usual EKF estimate in all three; only the Jacobians
/// differ.
///
/// Planar SLAM has three unobservable directions, a global translation and rotation of robot
/// and map together: with the robot at `p = (x, y)`, a point at `m`, a line at `(ρ, φ)`, the
/// columns of
///
/// ```text
/// N_R = [I₂  J p; 0 1],   N_point = [I₂  J m],   N_line = [[cos φ, sin φ, 0], [0, 0, 1]],
/// J = [[0, −1], [1, 0]]
/// ```
///
/// (`Ekf::null_space`). A consistent linearization keeps them unobservable: `Φ_k N_k = N_{k+1}`
/// and `H_k N_k = 0`. The standard EKF evaluates Φ at the updated pose and H at the propagated
/// pose and the current feature estimate, so neither holds, and the filter gains information
/// along the rotation it cannot have: it turns overconfident over long missions.
///
/// The one enum of the setting: `[slam] linearization` (serde, the scenario's schema) and
/// `replay --dataset --linearization` (clap, which does not offer `ideal`: a dataset has no
/// truth) take it as it is.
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
    clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum Linearization {
    /// Every Jacobian at the latest estimate (the lecture's and the lab's EKF).
    #[default]
    #[value(help = "every Jacobian at the latest estimate")]
    Standard,
    /// First-estimates Jacobians (FEJ-EKF, Huang et al. 2008): the motion Jacobian's heading column
    /// from the propagated positions, `J (p̂_{k+1|k} − p̂_{k|k−1})` instead of `J (p̂_{k+1|k} −
    /// p̂_{k|k})`; the measurement Jacobians at the robot's propagated pose `x̂_{k|k−1}` and at
    /// each feature's first estimate (kept beside it); a new feature's pose Jacobian at the
    /// propagated pose. Then `Φ_k N_k = N_{k+1}` and `H_k N_k = 0` with N at the propagated robot
    /// positions and the features' first estimates.
    #[value(help = "first-estimates Jacobians (FEJ-EKF, Huang et al. 2008)")]
    Fej,
    /// Observability-constrained (OC-EKF, Huang et al. 2010): Φ as in FEJ, and each measurement
    /// Jacobian `H = [Hx Hm]` taken at the latest estimate and replaced by the closest one
    /// (Frobenius norm) with `H N = 0`, `H* = H (I − N (Nᵀ N)⁻¹ Nᵀ)`, N built as for FEJ. The
    /// projection form of the IJRR paper's rule (as in Hesch et al., "Consistency analysis and
    /// improvement of vision-aided inertial navigation", T-RO 2014), which keeps H nearer the
    /// latest estimate than FEJ does.
    #[value(help = "observability-constrained (OC-EKF, Huang et al. 2010)")]
    Oc,
    /// The papers' "ideal EKF" reference, for simulation only: every Jacobian at the true
    /// state, the estimate itself the usual one. FEJ's equations with the true poses in place
    /// of the propagated ones (`Φ`'s heading column `J (p_{k+1} − p_k)` and `J2⊕` at the true
    /// poses, `H` and `G` at the true pose) and the true landmark in place of a feature's first
    /// estimate, where the filter is told it (`Ekf::set_true_pose`, the feature's `first`);
    /// features whose truth is unknown keep their first estimate.
    #[value(skip)]
    Ideal,
}

/// What the filter knows about one feature besides its state block.
#[derive(Debug, Clone, PartialEq)]
pub struct Feature {
    pub kind: FeatureKind,
    /// Index of its first state component (see [`Ekf::feature_index`]).
    pub(crate) index: usize,
    /// How many times it has been observed, its first sighting included.
    pub observations: u32,
    /// The identity it was created with, when correspondences are known.
    pub label: Option<String>,
    /// A number that stays with the feature while others come and go.
    pub uid: u64,
    /// When it was last observed, ns.
    pub last_seen_ns: u64,
    /// For lines: the span seen along the line, as coordinates along its direction
    /// `(−sin φ, cos φ)`, m (for display).
    pub extent: Option<[f64; 2]>,
    /// Its first estimate, where [`Linearization::Fej`] evaluates its Jacobians (re-expressed
    /// when a line's state flips to keep ρ ≥ 0).
    pub first: Vector2<f64>,
    /// Points: the state holds the pole's radius offset δ (m, from the radius the detector
    /// assumes) at `index + 2`, after its position. δ is the same in every frame, so it adds
    /// nothing to the unobservable directions ([`Ekf::null_space`]'s rows for it are zero).
    pub radius: bool,
}

impl Feature {
    /// How many state components it has: 2, or 3 with a radius offset.
    pub fn dim(&self) -> usize {
        2 + usize::from(self.radius)
    }
}

/// How a new feature's covariance is initialized.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Initialization {
    /// The lab's augmentation: the new block and its cross-covariances come from the inverse
    /// observation model's Jacobians, `P_nn = Gx P_rr Gxᵀ + Gz R Gzᵀ`, `P_n· = Gx P_r·`.
    Jacobian,
    /// The lecture's shortcut: the inverse model's mean, an uncorrelated block of this variance
    /// (m² or rad²) on the diagonal.
    LargeVariance(f64),
    /// A known, exact feature (the true map of EKF localization): zero covariance, which no
    /// update changes.
    Fixed,
}

/// A linearized measurement of one feature: innovation, Jacobians, noise.
#[derive(Debug, Clone, Copy)]
pub struct Innovation {
    /// `z − h(x̂)`, angles wrapped.
    pub nu: Vector2<f64>,
    /// `∂h/∂pose`.
    pub hx: Matrix2x3<f64>,
    /// `∂h/∂feature` (its position or line parameters).
    pub hm: Matrix2<f64>,
    /// `∂h/∂δ`, the feature's radius offset ([`Feature::radius`]; ignored without one): minus
    /// the detection's `radius_gain`.
    pub hd: Vector2<f64>,
    /// Measurement noise covariance.
    pub r: Matrix2<f64>,
    /// The part of the noise shared with the other measurements of one scan (a de-skewed
    /// scan's odometry error), for the cross-covariances of [`Ekf::update_batch`].
    pub shared: Option<crate::msg::SharedError>,
}

/// A feature to add: its value `m = g(x, z)` from the inverse observation model, with
/// `gx = ∂g/∂pose`, `gz = ∂g/∂z` and the measurement's noise `r`.
#[derive(Debug, Clone)]
pub struct NewFeature {
    pub kind: FeatureKind,
    pub label: Option<String>,
    pub value: Vector2<f64>,
    pub gx: Matrix2x3<f64>,
    pub gz: Matrix2<f64>,
    pub r: Matrix2<f64>,
    /// A pole of uncertain radius: the detection's radius gain `s` (`∂z/∂r`) and the prior
    /// variance of its radius offset δ, m². The state gets δ (mean 0) after the position, and
    /// the position, `g(x, z + s δ)`, its share: `P_mδ = Gz s σ²`.
    pub radius: Option<(Vector2<f64>, f64)>,
}

#[derive(Debug, Clone)]
pub struct Ekf {
    x: DVector<f64>,
    /// The covariance P is the leading n × n block (n = `x.len()`) of this buffer, which grows
    /// by doubling its capacity: a new feature does not reallocate and copy P each time.
    p: DMatrix<f64>,
    features: Vec<Feature>,
    next_uid: u64,
    linearization: Linearization,
    /// The pose after the latest prediction, before any update: `x̂_{k|k−1}` (the true pose
    /// for [`Linearization::Ideal`]).
    propagated: Pose2,
    /// [`Linearization::Ideal`]: the true pose at the end of the coming prediction.
    true_pose: Option<Pose2>,
    /// How many states of the motion model follow the pose ([`Ekf::add_motion_states`]).
    motion_states: usize,
}

/// The capacity P's buffer grows to from `current` when the state needs `needed`
/// components: about double, padded off multiples of 64 (see [`padded`]), and never past
/// [`crate::msg::limits::MAX_STATE`] plus that padding (the state itself stops there).
pub fn grown_capacity(current: usize, needed: usize) -> usize {
    let limit = padded(crate::msg::limits::MAX_STATE);
    padded((2 * current).max(needed).max(16))
        .min(limit)
        .max(needed)
}

/// `c` rounded up to a multiple of 8 components (64 bytes, a cache line), and 8 more when that
/// is a multiple of 64: the column stride of P in bytes is then never a multiple of 512, so a
/// pass along a row of P (one element per column) spreads over the cache's sets. Power-of-two
/// strides (the buffer's doubling from 16 gave 512, 1024, 2048 components) put every element
/// of such a pass in one set of a set-associative cache and evict each other: the mirror pass
/// of the sequential update took 1.31 ms at stride 1024 against 0.35 ms at stride 800 for a
/// state of 767 (issue "Victoria Park against GTSAM", measured in `benches/ekf.rs`).
pub fn padded(c: usize) -> usize {
    let c = c.div_ceil(8) * 8;
    if c.is_multiple_of(64) { c + 8 } else { c }
}

/// What [`Ekf::update_batch`] and [`Ekf::batch_increment`] share: `Wᵀ` (2k × n), `L⁻¹ ν` and
/// each measurement's NIS.
type BatchTerms = (DMatrix<f64>, DVector<f64>, Vec<f64>);

impl Ekf {
    /// A filter that starts at `pose` with covariance `p0` and an empty map.
    pub fn new(pose: Pose2, p0: Matrix3<f64>) -> Self {
        let mut p = DMatrix::zeros(3, 3);
        p.copy_from(&p0);
        Self {
            x: DVector::from_vec(vec![pose.x, pose.y, pose.theta]),
            p,
            features: Vec::new(),
            next_uid: 0,
            linearization: Linearization::Standard,
            propagated: pose,
            true_pose: None,
            motion_states: 0,
        }
    }

    /// Chooses where the Jacobians are evaluated (before the first prediction).
    pub fn set_linearization(&mut self, l: Linearization) {
        self.linearization = l;
    }

    pub fn linearization(&self) -> Linearization {
        self.linearization
    }

    /// The pose after the latest prediction, before the updates that followed: `x̂_{k|k−1}`
    /// (for [`Linearization::Ideal`], the true pose then).
    pub fn propagated_pose(&self) -> Pose2 {
        self.propagated
    }

    /// [`Linearization::Ideal`]: the true pose at the end of the next prediction (simulation
    /// only; ignored by the other linearizations).
    pub fn set_true_pose(&mut self, pose: Pose2) {
        self.true_pose = Some(pose);
    }

    /// Sets feature `i`'s linearization point: its true value for [`Linearization::Ideal`].
    pub fn set_first(&mut self, i: usize, value: Vector2<f64>) {
        self.features[i].first = value;
    }

    /// The unobservable directions as the FEJ and OC Jacobians see them (see
    /// [`Linearization`]): `N_R` at the propagated robot position and `N_m` of feature `i` at
    /// its first estimate.
    pub fn null_space(&self, i: usize) -> (Matrix3<f64>, Matrix2x3<f64>) {
        let p = self.propagated;
        #[rustfmt::skip]
        let nr = Matrix3::new(
            1.0, 0.0, -p.y,
            0.0, 1.0,  p.x,
            0.0, 0.0,  1.0,
        );
        let f = &self.features[i];
        let m = f.first;
        #[rustfmt::skip]
        let nm = match f.kind {
            FeatureKind::Point => Matrix2x3::new(
                1.0, 0.0, -m.y,
                0.0, 1.0,  m.x,
            ),
            FeatureKind::Line => {
                let (s, c) = m.y.sin_cos();
                Matrix2x3::new(
                    c,   s,   0.0,
                    0.0, 0.0, 1.0,
                )
            }
        };
        (nr, nm)
    }

    pub fn pose(&self) -> Pose2 {
        Pose2::new(self.x[0], self.x[1], self.x[2])
    }

    pub fn state(&self) -> &DVector<f64> {
        &self.x
    }

    /// The covariance P (n × n, a view of the filter's buffer).
    pub fn covariance(&self) -> DMatrixView<'_, f64> {
        let n = self.x.len();
        self.p.view((0, 0), (n, n))
    }

    /// How many state components P's buffer holds without growing.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))] // for the tests
    pub fn capacity(&self) -> usize {
        self.p.nrows()
    }

    /// P's lower triangle from its upper one: the last pass of an update, which writes the upper
    /// triangle only. A walk along rows of the buffer (one element per column), so its cost
    /// depends on the buffer's column stride ([`padded`]).
    pub fn mirror_upper_triangle(&mut self) {
        let n = self.x.len();
        self.p
            .view_mut((0, 0), (n, n))
            .fill_lower_triangle_with_upper_triangle();
    }

    /// Moves P into a buffer of `capacity` components (at least the state's size): the same
    /// filter, another layout (its column stride). For benchmarks of the layout; the filter
    /// itself grows its buffer by [`grown_capacity`].
    pub fn set_capacity(&mut self, capacity: usize) {
        assert!(
            capacity >= self.x.len(),
            "a buffer of {capacity} for a state of {}",
            self.x.len()
        );
        // What the old buffer holds of the state (`augment` grows the state first).
        let n = self.x.len().min(self.p.nrows());
        let mut p = DMatrix::zeros(capacity, capacity);
        p.view_mut((0, 0), (n, n))
            .copy_from(&self.p.view((0, 0), (n, n)));
        self.p = p;
    }

    pub fn features(&self) -> &[Feature] {
        &self.features
    }

    /// The index in the state of feature `i`'s first component.
    pub fn feature_index(&self, i: usize) -> usize {
        self.features[i].index
    }

    /// The state block of feature `i`.
    pub fn feature(&self, i: usize) -> Vector2<f64> {
        let j = self.features[i].index;
        Vector2::new(self.x[j], self.x[j + 1])
    }

    /// The covariance block of feature `i`.
    pub fn feature_covariance(&self, i: usize) -> Matrix2<f64> {
        let j = self.features[i].index;
        self.p.fixed_view::<2, 2>(j, j).into_owned()
    }

    /// The covariance of the pose.
    pub fn pose_covariance(&self) -> Matrix3<f64> {
        self.p.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// Prediction by compounding the odometry increment, `x⁺ = x ⊕ u` (lab, seed 001, the
    /// motion model: `x_k = x_{k−1} ⊕ u_k`, `P = J1⊕ P J1⊕ᵀ + J2⊕ Q J2⊕ᵀ` on the pose block):
    /// `P_rr ← J1 P_rr J1ᵀ + J2 Q J2ᵀ`, `P_rm ← J1 P_rm`. O(n): the map is untouched.
    pub fn predict(&mut self, delta: &OdometryDelta) {
        let u = Pose2::new(delta.dx, delta.dy, delta.dtheta);
        let q = mat3(&delta.covariance);
        self.predict_with(&u, &q);
    }

    /// The prediction `x ⊕ u` with the pose Jacobian Φ_R the filter's [`Linearization`] uses
    /// and the increment's `J2⊕`.
    pub fn motion_jacobians(&self, u: &Pose2) -> (Pose2, Matrix3<f64>, Matrix3<f64>) {
        let (next, mut j1, mut j2) = self.pose().compose(u);
        if self.linearization == Linearization::Ideal
            && let Some(truth) = self.true_pose
        {
            // From the true pose before (the last propagated one, which Ideal keeps true) to
            // the true pose after.
            let (_, _, true_j2) = self.propagated.compose(u);
            j2 = true_j2;
            j1[(0, 2)] = -(truth.y - self.propagated.y);
            j1[(1, 2)] = truth.x - self.propagated.x;
        } else if self.linearization != Linearization::Standard {
            // Φ's heading column J (p̂_{k+1|k} − p̂_{k|k−1}): from the propagated positions.
            j1[(0, 2)] = -(next.y - self.propagated.y);
            j1[(1, 2)] = next.x - self.propagated.x;
        }
        (next, j1, j2)
    }

    /// The pose moved by `u` (`x ⊕ u`) and the propagated pose kept for the linearization;
    /// the Jacobians `J1`, `J2` the covariance's propagation uses.
    fn advance(&mut self, u: &Pose2) -> (Matrix3<f64>, Matrix3<f64>) {
        let (next, j1, j2) = self.motion_jacobians(u);
        self.propagated = match (self.linearization, self.true_pose) {
            (Linearization::Ideal, Some(truth)) => truth,
            _ => next,
        };
        self.x[0] = next.x;
        self.x[1] = next.y;
        self.x[2] = next.theta;
        (j1, j2)
    }

    /// [`Self::predict`] with the increment and its covariance given directly.
    pub fn predict_with(&mut self, u: &Pose2, q: &Matrix3<f64>) {
        let (j1, j2) = self.advance(u);
        let prr = self.p.fixed_view::<3, 3>(0, 0).into_owned();
        let new_rr = j1 * prr * j1.transpose() + j2 * q * j2.transpose();
        self.p
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&symmetrize3(&new_rr));
        let n = self.x.len();
        if n > 3 {
            let prm = j1 * self.p.view((0, 3), (3, n - 3));
            self.p.view_mut((0, 3), (3, n - 3)).copy_from(&prm);
            self.p
                .view_mut((3, 0), (n - 3, 3))
                .copy_from(&prm.transpose());
        }
    }

    /// Puts `variances.len()` states of the motion model (a gyro's bias and scale factor) into
    /// the state right after the pose (indices 3, 4, …), with mean 0, the given variances and
    /// no correlation: before any feature (whose indices then start after them).
    pub fn add_motion_states(&mut self, variances: &[f64]) {
        assert!(
            self.x.len() == 3 && self.features.is_empty(),
            "the motion model's states go in before any feature"
        );
        let k = variances.len();
        let mut x = vec![self.x[0], self.x[1], self.x[2]];
        x.extend(std::iter::repeat_n(0.0, k));
        self.x = DVector::from_vec(x);
        if self.p.nrows() < 3 + k {
            self.set_capacity(padded(3 + k));
        }
        for (i, v) in variances.iter().enumerate() {
            self.p.row_mut(3 + i).fill(0.0);
            self.p.column_mut(3 + i).fill(0.0);
            self.p[(3 + i, 3 + i)] = *v;
        }
        self.motion_states = k;
    }

    /// The motion model's states (estimate, variance each), if any.
    pub fn motion_states(&self) -> Vec<(f64, f64)> {
        (3..3 + self.motion_states)
            .map(|i| (self.x[i], self.p[(i, i)]))
            .collect()
    }

    /// The prediction with an increment that depends on the motion model's states `c` (a
    /// gyro's bias and scale factor): `x⁺ = x ⊕ u(c)`, `u` evaluated at the estimate,
    /// `∂u/∂c = du_dc` (3 × k), the increment's covariance `q` given `c`, and the states'
    /// random walks over the step `q_c` (k): `Φ = [[J1, J2·∂u/∂c], [0, I]]` on the pose and
    /// `c`, `P_cc' ← Φ P_cc' Φᵀ + diag(J2 Q J2ᵀ, q_c)` on that block, `P_·m ← Φ P_·m` (the map
    /// untouched). O(n).
    pub fn predict_with_states(
        &mut self,
        u: &Pose2,
        q: &Matrix3<f64>,
        du_dc: &DMatrix<f64>,
        q_c: &[f64],
    ) {
        let k = self.motion_states;
        assert!(
            k > 0 && du_dc.shape() == (3, k) && q_c.len() == k,
            "predict_with_states: {k} motion states, ∂u/∂c {:?}, {} random walks",
            du_dc.shape(),
            q_c.len()
        );
        let (j1, j2) = self.advance(u);
        let r = 3 + k;
        let mut phi = DMatrix::<f64>::identity(r, r);
        phi.view_mut((0, 0), (3, 3)).copy_from(&j1);
        phi.view_mut((0, 3), (3, k)).copy_from(&(j2 * du_dc));
        let block = self.p.view((0, 0), (r, r)).into_owned();
        let mut new = &phi * block * phi.transpose();
        let jq = j2 * q * j2.transpose();
        for i in 0..3 {
            for j in 0..3 {
                new[(i, j)] += jq[(i, j)];
            }
        }
        for (i, v) in q_c.iter().enumerate() {
            new[(3 + i, 3 + i)] += v;
        }
        let new = 0.5 * (&new + new.transpose());
        self.p.view_mut((0, 0), (r, r)).copy_from(&new);
        let n = self.x.len();
        if n > r {
            let rows = phi.rows(0, 3).into_owned();
            let prm = rows * self.p.view((0, r), (r, n - r));
            self.p.view_mut((0, r), (3, n - r)).copy_from(&prm);
            self.p
                .view_mut((r, 0), (n - r, 3))
                .copy_from(&prm.transpose());
        }
    }
}

fn symmetrize3(m: &Matrix3<f64>) -> Matrix3<f64> {
    0.5 * (m + m.transpose())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mark(ekf: &mut Ekf, k: usize) {
        let (s, c) = (k as f64 * 0.7).sin_cos();
        ekf.augment(
            NewFeature {
                kind: FeatureKind::Point,
                label: None,
                value: Vector2::new(3.0 * c, 3.0 * s),
                gx: Matrix2x3::new(1.0, 0.0, -3.0 * s, 0.0, 1.0, 3.0 * c),
                gz: Matrix2::new(c, -3.0 * s, s, 3.0 * c),
                r: Matrix2::new(1e-3, 0.0, 0.0, 1e-4),
                radius: None,
            },
            Initialization::Jacobian,
        );
        ekf.predict_with(
            &Pose2::new(0.1, 0.0, 0.05),
            &Matrix3::from_diagonal_element(1e-4),
        );
    }

    /// The prediction with motion states (a gyro's bias and scale factor) is the textbook EKF
    /// prediction written out densely over the whole state: `x⁺ = f(x)`,
    /// `P⁺ = F P Fᵀ + G Q Gᵀ + diag(0, q_c, 0)` with `F = ∂f/∂x` (identity but for the pose
    /// rows: `[J1, J2·∂u/∂c, 0]`) and `G = [J2; 0]`; to 1e-12, on a state with three marks
    /// whose cross-covariances with the pose and the motion states are not zero.
    #[test]
    fn the_prediction_with_motion_states_is_the_dense_ekf_prediction() {
        let mut ekf = Ekf::new(
            Pose2::new(0.3, -0.2, 0.4),
            Matrix3::new(1e-3, 2e-4, 1e-4, 2e-4, 2e-3, -3e-4, 1e-4, -3e-4, 4e-3),
        );
        ekf.add_motion_states(&[1e-6, 4e-6]);
        for k in 0..3 {
            mark(&mut ekf, k);
        }
        // Correlate the motion states with the rest: one prediction with them in the loop.
        let du_dc = DMatrix::from_row_slice(3, 2, &[0.01, -0.02, 0.03, 0.01, -0.01, 0.2]);
        ekf.predict_with_states(
            &Pose2::new(0.05, 0.01, 0.1),
            &Matrix3::from_diagonal_element(1e-5),
            &du_dc,
            &[1e-9, 0.0],
        );
        let n = ekf.state().len();
        assert_eq!(n, 3 + 2 + 3 * 2);
        let p0 = ekf.covariance().into_owned();
        let x0 = ekf.state().clone();
        let u = Pose2::new(0.2, -0.03, 0.15);
        let q = Matrix3::new(2e-5, 1e-6, 0.0, 1e-6, 3e-6, 1e-7, 0.0, 1e-7, 5e-6);
        let du_dc = DMatrix::from_row_slice(3, 2, &[-0.02, 0.05, 0.04, -0.01, -0.03, 0.15]);
        let q_c = [2e-9, 1e-12];
        ekf.predict_with_states(&u, &q, &du_dc, &q_c);
        let (next, j1, j2) = Pose2::new(x0[0], x0[1], x0[2]).compose(&u);
        let mut f = DMatrix::<f64>::identity(n, n);
        f.view_mut((0, 0), (3, 3)).copy_from(&j1);
        f.view_mut((0, 3), (3, 2)).copy_from(&(j2 * &du_dc));
        let mut g = DMatrix::<f64>::zeros(n, 3);
        g.view_mut((0, 0), (3, 3)).copy_from(&j2);
        let mut expected = &f * &p0 * f.transpose() + &g * q * g.transpose();
        expected[(3, 3)] += q_c[0];
        expected[(4, 4)] += q_c[1];
        let got = ekf.covariance().into_owned();
        assert!(
            (&got - &expected).abs().max() < 1e-12,
            "largest difference {:e}",
            (&got - &expected).abs().max()
        );
        assert_eq!(
            [ekf.state()[0], ekf.state()[1], ekf.state()[2]],
            [next.x, next.y, next.theta]
        );
        assert_eq!(ekf.state().rows(3, n - 3), x0.rows(3, n - 3));
        assert_eq!(ekf.motion_states().len(), 2);
    }

    #[test]
    fn the_covariance_buffer_grows_by_doubling_and_removal_equals_dropping_rows_and_columns() {
        let mut ekf = Ekf::new(Pose2::default(), Matrix3::from_diagonal_element(1e-3));
        let mut capacities = vec![ekf.capacity()];
        for k in 0..100 {
            mark(&mut ekf, k);
            if ekf.capacity() != *capacities.last().unwrap() {
                capacities.push(ekf.capacity());
            }
        }
        // 203 components in buffers of 3, 16, 32, then doubled and padded off multiples of 64
        // (64 → 72, 144, 288): five growths for 100 features.
        assert_eq!(capacities, vec![3, 16, 32, 72, 144, 288]);
        assert!(capacities.iter().all(|c| !(8 * c).is_multiple_of(512)));
        let n = ekf.state().len();
        assert_eq!(ekf.covariance().shape(), (n, n));
        // Removing feature 40 is dropping its rows and columns, exactly; then a new feature
        // written over the freed space starts from zeros, not from what was there.
        let before = ekf.covariance().clone_owned();
        let j = ekf.feature_index(40);
        ekf.remove(40);
        let expected = before.remove_rows(j, 2).remove_columns(j, 2);
        assert_eq!(ekf.covariance().clone_owned(), expected);
        let mut fresh = Ekf::new(Pose2::default(), Matrix3::zeros());
        fresh.x = ekf.x.clone();
        fresh.p = expected;
        fresh.features = ekf.features.clone();
        mark(&mut ekf, 7);
        mark(&mut fresh, 7);
        assert_eq!(
            ekf.covariance().clone_owned(),
            fresh.covariance().clone_owned()
        );
    }

    /// A pole of uncertain radius at `k`'s place, as [`mark`] but with a radius offset.
    fn pole(ekf: &mut Ekf, k: usize, gain: Vector2<f64>) -> (Matrix2x3<f64>, Matrix2<f64>) {
        let (s, c) = (k as f64 * 0.7).sin_cos();
        let gx = Matrix2x3::new(1.0, 0.0, -3.0 * s, 0.0, 1.0, 3.0 * c);
        let gz = Matrix2::new(c, -3.0 * s, s, 3.0 * c);
        ekf.augment(
            NewFeature {
                kind: FeatureKind::Point,
                label: None,
                value: Vector2::new(3.0 * c, 3.0 * s),
                gx,
                gz,
                r: Matrix2::new(1e-3, 0.0, 0.0, 1e-4),
                radius: Some((gain, 9e-6)),
            },
            Initialization::Jacobian,
        );
        (gx, gz)
    }

    #[test]
    fn radius_offsets_augment_update_and_remove_as_the_dense_formulas_say() {
        let mut ekf = Ekf::new(Pose2::default(), Matrix3::from_diagonal_element(1e-3));
        for k in 0..6 {
            if k % 2 == 0 {
                mark(&mut ekf, k);
            } else {
                let gain = Vector2::new(1.2 + 0.05 * k as f64, 0.01);
                let before = ekf.covariance().clone_owned();
                let (gx, gz) = pole(&mut ekf, k, gain);
                // Augmentation: J diag(P, R, σ²) Jᵀ with the new components (g(x, z + s δ), δ).
                let n = before.nrows();
                let mut big = DMatrix::zeros(n + 3, n + 3);
                big.view_mut((0, 0), (n, n)).copy_from(&before);
                big.fixed_view_mut::<2, 2>(n, n)
                    .copy_from(&Matrix2::new(1e-3, 0.0, 0.0, 1e-4));
                big[(n + 2, n + 2)] = 9e-6;
                let mut jac = DMatrix::zeros(n + 3, n + 3);
                jac.view_mut((0, 0), (n, n)).fill_with_identity();
                jac.fixed_view_mut::<2, 3>(n, 0).copy_from(&gx);
                jac.fixed_view_mut::<2, 2>(n, n).copy_from(&gz);
                jac.fixed_view_mut::<2, 1>(n, n + 2).copy_from(&(gz * gain));
                jac[(n + 2, n + 2)] = 1.0;
                let expected = &jac * big * jac.transpose();
                let got = ekf.covariance().clone_owned();
                assert!(
                    (&got - &expected).amax() < 1e-15,
                    "augmentation off by {}",
                    (&got - &expected).amax()
                );
            }
        }
        assert_eq!(ekf.state().len(), 3 + 3 * 2 + 3 * 3);
        assert_eq!(
            (0..6).map(|i| ekf.feature_index(i)).collect::<Vec<_>>(),
            vec![3, 5, 8, 10, 13, 15]
        );
        // A batch of measurements of poles 1 and 3 and mark 2, against the dense textbook
        // update with H's δ columns; and the sequential update of one of them.
        let inn = |i: usize, k: f64| Innovation {
            nu: Vector2::new(0.01 * k, -0.002 * k),
            hx: Matrix2x3::new(-0.8, -0.6, 0.1 * k, 0.2, -0.27, -1.0),
            hm: Matrix2::new(0.8, 0.6, -0.2 * k, 0.27),
            hd: if ekf.features()[i].radius {
                Vector2::new(-1.25, -0.01 * k)
            } else {
                Vector2::zeros()
            },
            r: Matrix2::new(1e-6, 0.0, 0.0, 1e-6),
            shared: None,
        };
        let obs = vec![(1, inn(1, 1.0)), (2, inn(2, 2.0)), (3, inn(3, 3.0))];
        let n = ekf.state().len();
        let (x0, p0) = (ekf.state().clone(), ekf.covariance().clone_owned());
        let mut h = DMatrix::zeros(2 * obs.len(), n);
        let mut r = DMatrix::zeros(2 * obs.len(), 2 * obs.len());
        let mut nu = DVector::zeros(2 * obs.len());
        for (a, (i, o)) in obs.iter().enumerate() {
            let f = &ekf.features()[*i];
            h.fixed_view_mut::<2, 3>(2 * a, 0).copy_from(&o.hx);
            h.fixed_view_mut::<2, 2>(2 * a, f.index).copy_from(&o.hm);
            if f.radius {
                h.fixed_view_mut::<2, 1>(2 * a, f.index + 2)
                    .copy_from(&o.hd);
            }
            r.fixed_view_mut::<2, 2>(2 * a, 2 * a).copy_from(&o.r);
            nu.fixed_rows_mut::<2>(2 * a).copy_from(&o.nu);
        }
        let dense = |h: &DMatrix<f64>, r: &DMatrix<f64>, nu: &DVector<f64>| {
            let s = h * &p0 * h.transpose() + r;
            let k = &p0 * h.transpose() * s.clone().try_inverse().unwrap();
            let mut x = &x0 + &k * nu;
            x[2] = wrap_angle(x[2]);
            (x, &p0 - &k * s * k.transpose())
        };
        let (x_dense, p_dense) = dense(&h, &r, &nu);
        let mut batch = ekf.clone();
        batch.update_batch(&obs).unwrap();
        assert!((batch.state() - &x_dense).amax() < 1e-12);
        assert!((batch.covariance() - &p_dense).amax() < 1e-12);
        let (x1, p1) = dense(
            &h.rows(0, 2).into_owned(),
            &r.view((0, 0), (2, 2)).into_owned(),
            &nu.rows(0, 2).into_owned(),
        );
        let mut one = ekf.clone();
        let nis = one.update(1, &obs[0].1).unwrap();
        assert!((one.state() - &x1).amax() < 1e-12);
        assert!((one.covariance() - &p1).amax() < 1e-12);
        let s1 = h.rows(0, 2) * &p0 * h.rows(0, 2).transpose() + r.view((0, 0), (2, 2));
        let s1 = Matrix2::from_fn(|a, b| s1[(a, b)]);
        assert!((ekf.innovation_covariance(1, &obs[0].1) - s1).amax() < 1e-15);
        let nis_dense = (obs[0].1.nu.transpose() * s1.try_inverse().unwrap() * obs[0].1.nu)[(0, 0)];
        assert!((nis - nis_dense).abs() < 1e-9 * nis_dense);
        // Removing pole 3 drops its three rows and columns; the later features move up by 3.
        let before = ekf.covariance().clone_owned();
        let j = ekf.feature_index(3);
        assert_eq!(ekf.radius_offset(3), Some((0.0, 9e-6)));
        ekf.remove(3);
        assert_eq!(
            ekf.covariance().clone_owned(),
            before.remove_rows(j, 3).remove_columns(j, 3)
        );
        assert_eq!(ekf.feature_index(3), 10);
        assert_eq!(ekf.feature_index(4), 12);
    }
}
