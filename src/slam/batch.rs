//! Batch least squares over a whole recording of odometry and identified range–bearing
//! sightings: the smoothing solution the filter's final map is compared with.
//!
//! Unknowns: the poses x₁ … x_N after each increment (x₀, the start, is held fixed: the gauge)
//! and the landmarks l_j. The cost is the χ² of every residual,
//!
//! ```text
//! F = Σ_k ‖Log(u_k⁻¹ ⊕ (x_{k−1}⁻¹ ⊕ x_k))‖²_{Q_k⁻¹}  +  Σ_s ‖h(x_{k(s)}, l_{j(s)}) − z_s‖²_{R_s⁻¹}
//! ```
//!
//! the factor graph GTSAM's `load2D` builds from the same file: the odometry residual is
//! GTSAM's `BetweenFactor<Pose2>` (SE(2)'s logarithm of the measured increment's inverse
//! composed with the estimated one; u_k, Q_k the increment and its covariance), the sighting's
//! its `BearingRangeFactor` (h the filter's own range–bearing model [`super::point::observe`],
//! bearing wrapped). GTSAM reports `error = F / 2` ([`Solution::error`]); `tests/suite/gtsam.rs`
//! checks that the two are the same function to 1e-9.
//!
//! **Levenberg–Marquardt** (damping λ·I as GTSAM's default; λ updated by the gain ratio ρ of
//! the actual to the predicted decrease, Nielsen's rule, Madsen, Nielsen & Tingleff 2004,
//! §3.2). Each damped system `[A + λI, B; Bᵀ, C + λI] (δx, δl) = (g_x, g_l)` has a block-
//! tridiagonal pose block A (each increment ties two consecutive poses) and a block-diagonal
//! landmark block C, so it is solved by the Schur complement onto the landmarks,
//! `S = C − Bᵀ A⁻¹ B` (2M × 2M, dense), with A⁻¹ applied by a block-tridiagonal Cholesky
//! factorization (block Thomas algorithm, O(N) per right-hand side).
//!
//! **Stopping rule** ([`Stop`]): converged when an accepted step lowers F by less than
//! [`CONVERGED`] of F; stalled when no step lowers F even with the damping at [`MAX_LAMBDA`]
//! (a minimum to within rounding, or a start it cannot leave); otherwise it gives up after
//! [`MAX_ITERATIONS`] linearizations. The landmarks' marginal covariance is the undamped `S⁻¹`
//! at the solution, and F there is χ² with (residuals − unknowns) degrees of freedom if the
//! noise model is right.
//!
//! Levenberg–Marquardt finds a local minimum: the start matters. [`Start::Given`] starts from
//! an estimate (the filter's); [`Start::DeadReckoning`] from the odometry alone and each
//! landmark's first sighting.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector, Matrix2, Matrix2x3, Matrix3, SMatrix, Vector2, Vector3};

use super::point;
use crate::geometry::{Pose2, between_residual, mat2, retract, wrap_angle};
#[cfg(test)]
use crate::geometry::between;
use crate::msg::{OdometryDelta, PointScan};

/// The iterations stop after this many linearizations (an outcome of [`Stop::MaxIterations`]).
pub const MAX_ITERATIONS: usize = 100;
/// An accepted step that lowers F by less than this fraction of F ends the iterations.
pub const CONVERGED: f64 = 1e-10;
/// The damping λ (of λ·I) starts here, GTSAM's `lambdaInitial` …
pub const INITIAL_LAMBDA: f64 = 1e-5;
/// … and a linearization whose damped steps all raise F up to this λ ends the iterations.
pub const MAX_LAMBDA: f64 = 1e16;

/// One message of the recording, in order: a scan's sightings are taken at the pose reached by
/// the increments before it.
#[derive(Debug, Clone, Copy)]
pub enum Input<'a> {
    Odometry(&'a OdometryDelta),
    Scan(&'a PointScan),
}

/// Where the iterations start.
#[derive(Debug, Clone, Copy)]
pub enum Start<'a> {
    /// The odometry's dead reckoning from the start pose, each landmark at its first sighting.
    DeadReckoning,
    /// x₀ … x_N (x₀ is the gauge and is kept) and landmarks by id; a landmark missing from
    /// the map starts at its first sighting.
    Given {
        poses: &'a [Pose2],
        landmarks: &'a BTreeMap<String, Vector2<f64>>,
    },
}

/// Why the iterations ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stop {
    /// An accepted step lowered F by less than [`CONVERGED`] of F.
    Converged,
    /// No step lowered F, even damped to [`MAX_LAMBDA`].
    Stalled,
    /// [`MAX_ITERATIONS`] linearizations.
    MaxIterations,
}

impl std::fmt::Display for Stop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Stop::Converged => "converged",
            Stop::Stalled => "stalled (no step lowers the cost)",
            Stop::MaxIterations => "not converged (iteration limit)",
        })
    }
}

/// The smoothing solution.
#[derive(Debug, Clone)]
pub struct Solution {
    /// x₀ … x_N.
    pub poses: Vec<Pose2>,
    /// Each landmark's id, position and marginal covariance.
    pub landmarks: BTreeMap<String, (Vector2<f64>, Matrix2<f64>)>,
    /// The cost F (χ²; with Huber, its robust cost) at the solution and its degrees of freedom
    /// (residuals − unknowns).
    pub cost: f64,
    pub dof: usize,
    /// The cost at the start.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))] // read by the tests
    pub initial_cost: f64,
    /// Linearizations (accepted steps, and the last one tried).
    pub iterations: usize,
    /// Why the iterations ended.
    pub stop: Stop,
}

#[cfg_attr(not(feature = "internals"), allow(dead_code))] // for the tests
impl Solution {
    /// GTSAM's `NonlinearFactorGraph::error` of the same graph: F / 2.
    pub fn error(&self) -> f64 {
        0.5 * self.cost
    }
}

/// Why the batch could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BatchError {
    #[error("no odometry increment to build a trajectory from")]
    NoOdometry,
    #[error("a sighting has no landmark id (the batch needs known correspondence)")]
    NoId,
    #[error("an increment's covariance is not positive definite")]
    BadOdometryCovariance,
    #[error("a sighting's covariance is not positive definite")]
    BadSightingCovariance,
    #[error("the normal equations are not positive definite (a landmark seen too little?)")]
    Singular,
    #[error("the start has {given} poses; the recording has {expected} (x₀ … x_N)")]
    StartLength { given: usize, expected: usize },
    #[error("the start is not finite (pose {0})")]
    StartNotFinite(usize),
}

struct Odo {
    u: Pose2,
    info: Matrix3<f64>,
}

struct Sighting {
    pose: usize,
    landmark: usize,
    sensor: Pose2,
    z: Vector2<f64>,
    info: Matrix2<f64>,
}

/// A recording as a least-squares problem: its residuals, and its dead-reckoning start.
pub struct Problem {
    odo: Vec<Odo>,
    sightings: Vec<Sighting>,
    ids: BTreeMap<String, usize>,
    /// x₀ … x_N by dead reckoning.
    dead_reckoning: Vec<Pose2>,
    /// Each landmark at its first sighting from the dead-reckoning pose.
    first_seen: Vec<Vector2<f64>>,
}

fn mat3(c: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| c[i][j])
}

/// The odometry residual Log(u⁻¹ ⊕ (a⁻¹ ⊕ b)) (GTSAM's `BetweenFactor<Pose2>`) and its
/// Jacobians with respect to a and b ([`between_residual`]).
fn odo_residual(a: &Pose2, b: &Pose2, o: &Odo) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    between_residual(a, b, &o.u)
}

fn sighting_residual(
    x: &Pose2,
    l: &Vector2<f64>,
    s: &Sighting,
) -> (Vector2<f64>, Matrix2x3<f64>, Matrix2<f64>) {
    let (h, hx, hl) = point::observe(x, &s.sensor, l);
    let mut r = h - s.z;
    r.y = wrap_angle(r.y);
    (r, hx, hl)
}

/// The cost of a residual of squared Mahalanobis length q: q, or Huber's above k².
fn rho(q: f64, huber: Option<f64>) -> f64 {
    match huber {
        Some(k) if q > k * k => 2.0 * k * q.sqrt() - k * k,
        _ => q,
    }
}

/// The IRLS weight of a residual of squared Mahalanobis length q: 1, or k/e above k.
fn weight(q: f64, huber: Option<f64>) -> f64 {
    match huber {
        Some(k) if q > k * k => k / q.sqrt(),
        _ => 1.0,
    }
}

/// Solves the recording by batch least squares from the odometry's dead reckoning (and each
/// landmark's first sighting) as the starting point, with `start` as x₀.
#[cfg_attr(not(feature = "internals"), allow(dead_code))] // the tests' reference
pub fn solve(start: Pose2, inputs: &[Input<'_>]) -> Result<Solution, BatchError> {
    solve_robust(start, inputs, None)
}

/// [`solve`] with a Huber cost when `huber` is given: a residual whose Mahalanobis length
/// e = √(rᵀ Ω r) exceeds k = `huber` costs 2k·e − k² instead of e² (linear, not quadratic, in
/// its size), by iteratively reweighted least squares (its Ω scaled by k/e at each iteration;
/// Huber 1964, e.g. Hartley & Zisserman §A6.8). `cost` is then the Huber cost.
#[cfg_attr(not(feature = "internals"), allow(dead_code))] // the tests' reference
pub fn solve_robust(
    start: Pose2,
    inputs: &[Input<'_>],
    huber: Option<f64>,
) -> Result<Solution, BatchError> {
    Problem::new(start, inputs)?.solve(Start::DeadReckoning, huber)
}

impl Problem {
    /// The residuals of a recording whose first pose is `start`.
    pub fn new(start: Pose2, inputs: &[Input<'_>]) -> Result<Self, BatchError> {
        let mut odo = Vec::new();
        let mut sightings = Vec::new();
        let mut ids: BTreeMap<String, usize> = BTreeMap::new();
        let mut poses = vec![start];
        let mut first_seen: Vec<Vector2<f64>> = Vec::new();
        for input in inputs {
            match input {
                Input::Odometry(d) => {
                    let info = mat3(&d.covariance)
                        .try_inverse()
                        .filter(|m| m.iter().all(|v| v.is_finite()))
                        .ok_or(BatchError::BadOdometryCovariance)?;
                    let u = Pose2::new(d.dx, d.dy, d.dtheta);
                    let last = *poses.last().expect("the start");
                    poses.push(last.oplus(&u));
                    odo.push(Odo { u, info });
                }
                Input::Scan(scan) => {
                    let x = *poses.last().expect("the start");
                    for m in &scan.marks {
                        let id = m.id.clone().ok_or(BatchError::NoId)?;
                        let z = Vector2::new(m.range, m.bearing);
                        let info = mat2(&m.covariance)
                            .try_inverse()
                            .filter(|i| i.iter().all(|v| v.is_finite()))
                            .ok_or(BatchError::BadSightingCovariance)?;
                        let next = ids.len();
                        let j = *ids.entry(id).or_insert(next);
                        if j == first_seen.len() {
                            first_seen.push(point::invert(&x, &scan.sensor, &z).0);
                        }
                        sightings.push(Sighting {
                            pose: poses.len() - 1,
                            landmark: j,
                            sensor: scan.sensor,
                            z,
                            info,
                        });
                    }
                }
            }
        }
        if odo.is_empty() {
            return Err(BatchError::NoOdometry);
        }
        Ok(Problem {
            odo,
            sightings,
            ids,
            dead_reckoning: poses,
            first_seen,
        })
    }

    /// x₀ … x_N by dead reckoning.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))] // for the tests
    pub fn dead_reckoning(&self) -> &[Pose2] {
        &self.dead_reckoning
    }

    /// The landmarks' ids.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))] // for the tests
    pub fn landmark_ids(&self) -> impl Iterator<Item = &str> {
        self.ids.keys().map(String::as_str)
    }

    /// Residuals minus unknowns.
    pub fn dof(&self) -> usize {
        let residuals = 3 * self.odo.len() + 2 * self.sightings.len();
        residuals.saturating_sub(3 * self.odo.len() + 2 * self.first_seen.len())
    }

    /// F (least squares: χ²) at poses x₀ … x_N and landmarks by id (a landmark missing from
    /// `landmarks` is taken at its first sighting).
    #[cfg_attr(not(feature = "internals"), allow(dead_code))] // for the tests
    pub fn cost(
        &self,
        poses: &[Pose2],
        landmarks: &BTreeMap<String, Vector2<f64>>,
    ) -> Result<f64, BatchError> {
        let (poses, landmarks) = self.start(Start::Given { poses, landmarks })?;
        Ok(self.total_cost(&poses, &landmarks, None))
    }

    fn start(&self, start: Start<'_>) -> Result<(Vec<Pose2>, Vec<Vector2<f64>>), BatchError> {
        match start {
            Start::DeadReckoning => Ok((self.dead_reckoning.clone(), self.first_seen.clone())),
            Start::Given { poses, landmarks } => {
                if poses.len() != self.dead_reckoning.len() {
                    return Err(BatchError::StartLength {
                        given: poses.len(),
                        expected: self.dead_reckoning.len(),
                    });
                }
                if let Some(k) = poses
                    .iter()
                    .position(|p| !(p.x.is_finite() && p.y.is_finite() && p.theta.is_finite()))
                {
                    return Err(BatchError::StartNotFinite(k));
                }
                let mut l = self.first_seen.clone();
                for (id, &j) in &self.ids {
                    if let Some(m) = landmarks
                        .get(id)
                        .filter(|m| m.iter().all(|v| v.is_finite()))
                    {
                        l[j] = *m;
                    }
                }
                let mut p = poses.to_vec();
                for q in &mut p {
                    q.theta = wrap_angle(q.theta);
                }
                Ok((p, l))
            }
        }
    }

    /// Levenberg–Marquardt from `start` (see the module's doc), least squares or Huber's cost.
    pub fn solve(&self, start: Start<'_>, huber: Option<f64>) -> Result<Solution, BatchError> {
        let (mut poses, mut landmarks) = self.start(start)?;
        let n = poses.len() - 1;
        let initial_cost = self.total_cost(&poses, &landmarks, huber);
        let mut cost = initial_cost;
        let mut lambda = INITIAL_LAMBDA;
        let mut nu = 2.0;
        let mut iterations = 0;
        let mut stop = Stop::MaxIterations;
        'outer: while iterations < MAX_ITERATIONS {
            iterations += 1;
            let normal = self.linearize(&poses, &landmarks, huber);
            loop {
                let (dx, dl, predicted) = normal.solve(lambda)?;
                let trial_poses: Vec<Pose2> = std::iter::once(poses[0])
                    .chain((1..=n).map(|k| retract(&poses[k], &dx[k - 1])))
                    .collect();
                let trial_landmarks: Vec<Vector2<f64>> = landmarks
                    .iter()
                    .enumerate()
                    .map(|(j, l)| l + dl.fixed_rows::<2>(2 * j))
                    .collect();
                let c = self.total_cost(&trial_poses, &trial_landmarks, huber);
                if c < cost {
                    // Nielsen's update from the gain ratio.
                    let rho = (cost - c) / predicted.max(f64::MIN_POSITIVE);
                    lambda *= (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
                    nu = 2.0;
                    let done = cost - c < CONVERGED * cost;
                    poses = trial_poses;
                    landmarks = trial_landmarks;
                    cost = c;
                    if done {
                        stop = Stop::Converged;
                        break 'outer;
                    }
                    break;
                }
                lambda *= nu;
                nu *= 2.0;
                if lambda > MAX_LAMBDA {
                    stop = Stop::Stalled;
                    break 'outer;
                }
            }
        }
        let s = self.linearize(&poses, &landmarks, huber).schur(0.0)?.s;
        let cov = s.cholesky().ok_or(BatchError::Singular)?.inverse();
        let landmarks = self
            .ids
            .iter()
            .map(|(id, &j)| {
                let c = cov.fixed_view::<2, 2>(2 * j, 2 * j).into_owned();
                (id.clone(), (landmarks[j], 0.5 * (c + c.transpose())))
            })
            .collect();
        Ok(Solution {
            poses,
            landmarks,
            cost,
            dof: self.dof(),
            initial_cost,
            iterations,
            stop,
        })
    }

    fn total_cost(&self, poses: &[Pose2], landmarks: &[Vector2<f64>], huber: Option<f64>) -> f64 {
        let a: f64 = self
            .odo
            .iter()
            .enumerate()
            .map(|(k, o)| {
                let r = odo_residual(&poses[k], &poses[k + 1], o).0;
                rho((r.transpose() * o.info * r)[(0, 0)], huber)
            })
            .sum();
        let b: f64 = self
            .sightings
            .iter()
            .map(|s| {
                let r = sighting_residual(&poses[s.pose], &landmarks[s.landmark], s).0;
                rho((r.transpose() * s.info * r)[(0, 0)], huber)
            })
            .sum();
        a + b
    }

    /// The normal equations at the current point.
    fn linearize(&self, poses: &[Pose2], landmarks: &[Vector2<f64>], huber: Option<f64>) -> Normal {
        let (n, m) = (poses.len() - 1, landmarks.len());
        let mut e = Normal {
            diag: vec![Block::zeros(); n],
            upper: vec![Block::zeros(); n.saturating_sub(1)],
            gx: vec![Vector3::zeros(); n],
            c: vec![Matrix2::zeros(); m],
            gl: vec![Vector2::zeros(); m],
            b: vec![BTreeMap::new(); n],
        };
        for (k, o) in self.odo.iter().enumerate() {
            let (r, ja, jb) = odo_residual(&poses[k], &poses[k + 1], o);
            // Huber's IRLS weight scales the residual's information (1 without Huber).
            let info = o.info * weight((r.transpose() * o.info * r)[(0, 0)], huber);
            // Unknowns k − 1 (pose k, absent for k = 0) and k (pose k + 1).
            if k > 0 {
                e.diag[k - 1] += ja.transpose() * info * ja;
                e.upper[k - 1] += ja.transpose() * info * jb;
                e.gx[k - 1] -= ja.transpose() * info * r;
            }
            e.diag[k] += jb.transpose() * info * jb;
            e.gx[k] -= jb.transpose() * info * r;
        }
        for s in &self.sightings {
            let (r, hx, hl) = sighting_residual(&poses[s.pose], &landmarks[s.landmark], s);
            let info = s.info * weight((r.transpose() * s.info * r)[(0, 0)], huber);
            let j = s.landmark;
            e.c[j] += hl.transpose() * info * hl;
            e.gl[j] -= hl.transpose() * info * r;
            if s.pose > 0 {
                let k = s.pose - 1;
                e.diag[k] += hx.transpose() * info * hx;
                e.gx[k] -= hx.transpose() * info * r;
                *e.b[k].entry(j).or_insert_with(SMatrix::zeros) += hx.transpose() * info * hl;
            }
        }
        e
    }
}

type Block = Matrix3<f64>;

/// The normal equations `[A B; Bᵀ C] (δx, δl) = (g_x, g_l)`, g the negative gradient of F/2.
struct Normal {
    /// A's diagonal blocks (pose k ↦ unknown k − 1; x₀ is fixed) and upper[k] = A_{k,k+1}.
    diag: Vec<Block>,
    upper: Vec<Block>,
    gx: Vec<Vector3<f64>>,
    /// C's diagonal blocks.
    c: Vec<Matrix2<f64>>,
    gl: Vec<Vector2<f64>>,
    /// B: per pose unknown, its (landmark, 3×2 block) couplings.
    b: Vec<BTreeMap<usize, SMatrix<f64, 3, 2>>>,
}

/// The damping: λ times the identity, GTSAM's default (`diagonalDamping = false`). On
/// Victoria Park it does better than Marquardt's λ·diag(H), which damps the stiff odometry
/// directions as much as the soft ones: from the filter's estimate 11 iterations instead of 19,
/// from dead reckoning a cost of 3.4e5 after 200 iterations instead of 6.5e7
/// (docs/src/results/victoria-park.md).
fn damped<const D: usize>(block: &SMatrix<f64, D, D>, lambda: f64) -> SMatrix<f64, D, D> {
    block + SMatrix::<f64, D, D>::identity() * lambda
}

/// The damped system reduced onto the landmarks.
struct Reduced {
    /// S = (C + λD_C) − Bᵀ (A + λD_A)⁻¹ B and the reduced right-hand side g_l − Bᵀ A⁻¹ g_x.
    s: DMatrix<f64>,
    g: DVector<f64>,
    /// (A + λD_A)⁻¹ [B | g_x], per pose unknown (3 × (2M + 1)).
    a_inv: Vec<DMatrix<f64>>,
}

impl Normal {
    /// The step of the system damped by λ, and the decrease of F the linearized model
    /// predicts for it: 2δᵀg − δᵀHδ, which is δᵀg + λ·δᵀδ since (H + λI)δ = g.
    #[allow(clippy::type_complexity)]
    fn solve(&self, lambda: f64) -> Result<(Vec<Vector3<f64>>, DVector<f64>, f64), BatchError> {
        let red = self.schur(lambda)?;
        let m = self.c.len();
        let dl = red.s.cholesky().ok_or(BatchError::Singular)?.solve(&red.g);
        // δx = A⁻¹ g_x − A⁻¹ B δl.
        let dx: Vec<Vector3<f64>> = red
            .a_inv
            .iter()
            .map(|r| {
                Vector3::from_iterator(r.column(2 * m).iter().copied()) - r.columns(0, 2 * m) * &dl
            })
            .collect();
        let mut gain = 0.0;
        let mut length = 0.0;
        for (k, d) in dx.iter().enumerate() {
            gain += d.dot(&self.gx[k]);
            length += d.norm_squared();
        }
        for j in 0..m {
            let d = dl.fixed_rows::<2>(2 * j);
            gain += d.dot(&self.gl[j]);
            length += d.norm_squared();
        }
        Ok((dx, dl, gain + lambda * length))
    }

    /// The system damped by λ, reduced onto the landmarks.
    fn schur(&self, lambda: f64) -> Result<Reduced, BatchError> {
        let (n, m) = (self.diag.len(), self.c.len());
        // Block-tridiagonal Cholesky of A + λD: L_k L_kᵀ = diag_k − W_{k−1}ᵀ W_{k−1}, with
        // W_{k−1} = L_{k−1}⁻¹ upper_{k−1} the sub-diagonal block of the factor (transposed).
        let mut l = Vec::with_capacity(n);
        let mut w: Vec<Block> = Vec::with_capacity(n.saturating_sub(1));
        for k in 0..n {
            let mut d = damped(&self.diag[k], lambda);
            if k > 0 {
                d -= w[k - 1].transpose() * w[k - 1];
            }
            let lk = d.cholesky().ok_or(BatchError::Singular)?.l();
            if k + 1 < n {
                let wk = lk
                    .solve_lower_triangular(&self.upper[k])
                    .ok_or(BatchError::Singular)?;
                w.push(wk);
            }
            l.push(lk);
        }
        // A⁻¹ [B | g_x]: forward (L y = rhs) then backward (Lᵀ x = y), block by block.
        let cols = 2 * m + 1;
        let mut rhs: Vec<DMatrix<f64>> = (0..n)
            .map(|k| {
                let mut r = DMatrix::zeros(3, cols);
                for (&j, blk) in &self.b[k] {
                    r.fixed_view_mut::<3, 2>(0, 2 * j).copy_from(blk);
                }
                r.fixed_view_mut::<3, 1>(0, 2 * m).copy_from(&self.gx[k]);
                r
            })
            .collect();
        for k in 0..n {
            if k > 0 {
                let prev = rhs[k - 1].clone();
                rhs[k] -= w[k - 1].transpose() * prev;
            }
            rhs[k] = l[k]
                .solve_lower_triangular(&rhs[k])
                .ok_or(BatchError::Singular)?;
        }
        for k in (0..n).rev() {
            if k + 1 < n {
                let next = rhs[k + 1].clone();
                rhs[k] -= w[k] * next;
            }
            rhs[k] = l[k]
                .transpose()
                .solve_upper_triangular(&rhs[k])
                .ok_or(BatchError::Singular)?;
        }
        // S = C − Bᵀ A⁻¹ B and the reduced gradient g_l − Bᵀ A⁻¹ g_x.
        let mut s = DMatrix::zeros(2 * m, 2 * m);
        let mut g = DVector::zeros(2 * m);
        for j in 0..m {
            s.fixed_view_mut::<2, 2>(2 * j, 2 * j)
                .copy_from(&damped(&self.c[j], lambda));
            g.fixed_rows_mut::<2>(2 * j).copy_from(&self.gl[j]);
        }
        for (row, r) in self.b.iter().zip(&rhs) {
            for (&j, blk) in row {
                let t = blk.transpose() * r;
                let mut rows = s.rows_mut(2 * j, 2);
                rows -= t.columns(0, 2 * m);
                let mut gr = g.rows_mut(2 * j, 2);
                gr -= t.column(2 * m);
            }
        }
        let s = 0.5 * (&s + s.transpose());
        Ok(Reduced { s, g, a_inv: rhs })
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    /// The odometry residual against GTSAM's `Pose2::Logmap` written out (V(θ)⁻¹ t from
    /// V = [[sin θ/θ, −(1 − cos θ)/θ], [(1 − cos θ)/θ, sin θ/θ]]), and its Jacobians against
    /// central differences, for headings either side of 0 and near ±π.
    #[test]
    fn odometry_residual_is_gtsams_logmap_with_matching_jacobians() {
        let u = Pose2::new(0.4, -0.1, 0.3);
        let o = Odo {
            u,
            info: Matrix3::identity(),
        };
        for (a, b) in [
            (Pose2::new(0.3, -1.2, 0.7), Pose2::new(0.9, -0.8, 1.1)),
            (Pose2::new(0.3, -1.2, 0.7), Pose2::new(2.1, 0.4, -2.5)),
            (Pose2::new(-4.0, 2.0, -3.0), Pose2::new(-3.7, 1.9, 2.9)),
            (Pose2::new(1.0, 1.0, 0.2), Pose2::new(1.0, 1.0, 0.5 + 1e-6)),
            (Pose2::new(1.0, 1.0, 0.2), Pose2::new(1.3, 0.95, 0.5 - 3e-5)),
        ] {
            let (r, ja, jb) = odo_residual(&a, &b, &o);
            // The reference: e = u⁻¹ ⊕ (a⁻¹ ⊕ b), then GTSAM's closed form (Pose2.cpp):
            // θ/((c − 1)² + s²) · R(π/2) (R(θ)ᵀ t − t), exact but for its rounding (~1e-11 at
            // θ = 1e-6, where 1 − cos θ cancels).
            let e = u.inverse().0.oplus(&a.inverse().0.oplus(&b));
            let th = wrap_angle(e.theta);
            let want = if th.abs() < 1e-10 {
                Vector3::new(e.x, e.y, th)
            } else {
                let (s, c) = th.sin_cos();
                let q = Vector2::new(c * e.x + s * e.y - e.x, -s * e.x + c * e.y - e.y);
                let k = th / ((c - 1.0).powi(2) + s * s);
                Vector3::new(-k * q.y, k * q.x, th)
            };
            assert!(
                (r - want).norm() < 1e-9 * (1.0 + want.norm()),
                "{a:?} {b:?}: {r} vs {want}"
            );
            let h = 1e-6;
            for i in 0..3 {
                let mut d = Vector3::zeros();
                d[i] = h;
                let f = |a: &Pose2, b: &Pose2| odo_residual(a, b, &o).0;
                let da = (f(&retract(&a, &d), &b) - f(&retract(&a, &(-d)), &b)) / (2.0 * h);
                let db = (f(&a, &retract(&b, &d)) - f(&a, &retract(&b, &(-d)))) / (2.0 * h);
                assert!(
                    (da - ja.column(i)).norm() < 1e-7,
                    "∂/∂a_{i}: {da} vs {}",
                    ja.column(i)
                );
                assert!(
                    (db - jb.column(i)).norm() < 1e-7,
                    "∂/∂b_{i}: {db} vs {}",
                    jb.column(i)
                );
            }
        }
    }

    /// `between`'s Jacobians against central differences.
    #[test]
    fn between_jacobians_match_finite_differences() {
        let (a, b) = (Pose2::new(0.3, -1.2, 0.7), Pose2::new(2.1, 0.4, -2.5));
        let (_, ja, jb) = between(&a, &b);
        let h = 1e-6;
        // Central differences of `between` as one argument is perturbed along e.
        let diff = |f: &dyn Fn(&Vector3<f64>) -> Vector3<f64>, e: Vector3<f64>| {
            let (p, q) = (f(&e), f(&(-e)));
            let mut d = (p - q) / (2.0 * h);
            d.z = wrap_angle(p.z - q.z) / (2.0 * h);
            d
        };
        for i in 0..3 {
            let mut e = Vector3::zeros();
            e[i] = h;
            let da = diff(&|e| between(&retract(&a, e), &b).0, e);
            let db = diff(&|e| between(&a, &retract(&b, e)).0, e);
            assert!(
                (da - ja.column(i)).norm() < 1e-7,
                "∂/∂a_{i}: {da} vs {}",
                ja.column(i)
            );
            assert!(
                (db - jb.column(i)).norm() < 1e-7,
                "∂/∂b_{i}: {db} vs {}",
                jb.column(i)
            );
        }
    }
}
