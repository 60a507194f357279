//! Batch least squares over a whole recording of odometry and identified range–bearing
//! sightings: the smoothing solution the filter's final map is compared with (issue 12's
//! Victoria Park check).
//!
//! Unknowns: the poses x₁ … x_N after each increment (x₀, the start, is held fixed: the gauge)
//! and the landmarks l_j. The cost is
//!
//! ```text
//! F = Σ_k ‖(⊖x_{k−1} ⊕ x_k) − u_k‖²_{Q_k⁻¹}  +  Σ_s ‖z_s − h(x_{k(s)}, l_{j(s)})‖²_{R_s⁻¹}
//! ```
//!
//! with u_k, Q_k the increments and their covariance, h the filter's own range–bearing model
//! ([`super::point::observe`], the same sensor pose) and angles wrapped. Gauss–Newton: the
//! normal equations `[A B; Bᵀ C] (δx, δl) = (g_x, g_l)` have a block-tridiagonal pose block A
//! (each increment ties two consecutive poses) and a block-diagonal landmark block C, so they
//! are solved by the Schur complement onto the landmarks, `S = C − Bᵀ A⁻¹ B` (2M × 2M, dense),
//! with A⁻¹ applied by a block-tridiagonal Cholesky factorization (block Thomas algorithm,
//! O(N) per right-hand side). A step that raises F is halved (up to 20 times); the iterations
//! stop at [`MAX_ITERATIONS`] or when F falls by less than [`CONVERGED`] of itself. The landmarks'
//! marginal covariance is `S⁻¹` at the solution, and `F` there is χ² with (residuals −
//! unknowns) degrees of freedom if the noise model is right.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector, Matrix2, Matrix2x3, Matrix3, SMatrix, Vector2, Vector3};

use super::point;
use crate::geometry::{Pose2, mat2, wrap_angle};
use crate::msg::{OdometryDelta, PointScan};

/// Gauss–Newton stops after this many iterations, or once a step lowers F by less than
/// [`CONVERGED`] of itself.
pub const MAX_ITERATIONS: usize = 100;
pub const CONVERGED: f64 = 1e-7;

/// One message of the recording, in order: a scan's sightings are taken at the pose reached by
/// the increments before it.
#[derive(Debug, Clone, Copy)]
pub enum Input<'a> {
    Odometry(&'a OdometryDelta),
    Scan(&'a PointScan),
}

/// The smoothing solution.
#[derive(Debug, Clone)]
pub struct Solution {
    /// x₀ … x_N.
    pub poses: Vec<Pose2>,
    /// Each landmark's id, position and marginal covariance.
    pub landmarks: BTreeMap<String, (Vector2<f64>, Matrix2<f64>)>,
    /// The cost F at the solution and its degrees of freedom (residuals − unknowns).
    pub cost: f64,
    pub dof: usize,
    /// Gauss–Newton iterations taken.
    pub iterations: usize,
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
}

struct Odo {
    u: Vector3<f64>,
    info: Matrix3<f64>,
}

struct Sighting {
    pose: usize,
    landmark: usize,
    sensor: Pose2,
    z: Vector2<f64>,
    info: Matrix2<f64>,
}

/// The relative pose ⊖a ⊕ b and its Jacobians with respect to a and b.
fn between(a: &Pose2, b: &Pose2) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let (s, c) = a.theta.sin_cos();
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let v = Vector3::new(
        c * dx + s * dy,
        -s * dx + c * dy,
        wrap_angle(b.theta - a.theta),
    );
    #[rustfmt::skip]
    let ja = Matrix3::new(
        -c, -s, -s * dx + c * dy,
         s, -c, -c * dx - s * dy,
        0.0, 0.0, -1.0,
    );
    #[rustfmt::skip]
    let jb = Matrix3::new(
         c,   s, 0.0,
        -s,   c, 0.0,
        0.0, 0.0, 1.0,
    );
    (v, ja, jb)
}

fn retract(p: &Pose2, d: &Vector3<f64>) -> Pose2 {
    Pose2::new(p.x + d.x, p.y + d.y, wrap_angle(p.theta + d.z))
}

/// Solves the recording by batch least squares from the odometry's dead reckoning (and each
/// landmark's first sighting) as the starting point, with `start` as x₀.
pub fn solve(start: Pose2, inputs: &[Input<'_>]) -> Result<Solution, BatchError> {
    solve_robust(start, inputs, None)
}

/// [`solve`] with a Huber cost when `huber` is given: a residual whose Mahalanobis length
/// e = √(rᵀ Ω r) exceeds k = `huber` costs 2k·e − k² instead of e² (linear, not quadratic, in
/// its size), by iteratively reweighted least squares (its Ω scaled by k/e at each iteration;
/// Huber 1964, e.g. Hartley & Zisserman §A6.8). `cost` is then the Huber cost.
pub fn solve_robust(
    start: Pose2,
    inputs: &[Input<'_>],
    huber: Option<f64>,
) -> Result<Solution, BatchError> {
    let mut odo = Vec::new();
    let mut sightings = Vec::new();
    let mut ids: BTreeMap<String, usize> = BTreeMap::new();
    let mut poses = vec![start];
    let mut landmarks: Vec<Vector2<f64>> = Vec::new();
    for input in inputs {
        match input {
            Input::Odometry(d) => {
                let info = mat2_3(&d.covariance)
                    .try_inverse()
                    .filter(|m| m.iter().all(|v| v.is_finite()))
                    .ok_or(BatchError::BadOdometryCovariance)?;
                let u = Vector3::new(d.dx, d.dy, d.dtheta);
                let last = *poses.last().expect("the start");
                poses.push(last.oplus(&Pose2::new(u.x, u.y, u.z)));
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
                    if j == landmarks.len() {
                        landmarks.push(point::invert(&x, &scan.sensor, &z).0);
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
    let (n, m) = (poses.len() - 1, landmarks.len());
    let mut cost = total_cost(&poses, &landmarks, &odo, &sightings, huber);
    let mut iterations = 0;
    let mut s_matrix = DMatrix::zeros(2 * m, 2 * m);
    for _ in 0..MAX_ITERATIONS {
        iterations += 1;
        let (dx, dl, s) = step(&poses, &landmarks, &odo, &sightings, huber)?;
        s_matrix = s;
        let mut scale = 1.0;
        let mut accepted = false;
        for _ in 0..20 {
            let trial_poses: Vec<Pose2> = std::iter::once(poses[0])
                .chain((1..=n).map(|k| retract(&poses[k], &(dx[k - 1] * scale))))
                .collect();
            let trial_landmarks: Vec<Vector2<f64>> = (0..m)
                .map(|j| landmarks[j] + dl.fixed_rows::<2>(2 * j) * scale)
                .collect();
            let c = total_cost(&trial_poses, &trial_landmarks, &odo, &sightings, huber);
            if c <= cost {
                poses = trial_poses;
                landmarks = trial_landmarks;
                let done = (cost - c) <= CONVERGED * cost.max(1.0);
                cost = c;
                accepted = !done;
                break;
            }
            scale *= 0.5;
        }
        if !accepted {
            break;
        }
    }
    let cov = s_matrix.cholesky().ok_or(BatchError::Singular)?.inverse();
    let landmarks = ids
        .into_iter()
        .map(|(id, j)| {
            let c = cov.fixed_view::<2, 2>(2 * j, 2 * j).into_owned();
            (id, (landmarks[j], 0.5 * (c + c.transpose())))
        })
        .collect();
    let residuals = 3 * odo.len() + 2 * sightings.len();
    Ok(Solution {
        poses,
        landmarks,
        cost,
        dof: residuals.saturating_sub(3 * n + 2 * m),
        iterations,
    })
}

fn mat2_3(c: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| c[i][j])
}

fn odo_residual(a: &Pose2, b: &Pose2, o: &Odo) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let (v, ja, jb) = between(a, b);
    let mut r = v - o.u;
    r.z = wrap_angle(r.z);
    (r, ja, jb)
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

fn total_cost(
    poses: &[Pose2],
    landmarks: &[Vector2<f64>],
    odo: &[Odo],
    sightings: &[Sighting],
    huber: Option<f64>,
) -> f64 {
    let a: f64 = odo
        .iter()
        .enumerate()
        .map(|(k, o)| {
            let r = odo_residual(&poses[k], &poses[k + 1], o).0;
            rho((r.transpose() * o.info * r)[(0, 0)], huber)
        })
        .sum();
    let b: f64 = sightings
        .iter()
        .map(|s| {
            let r = sighting_residual(&poses[s.pose], &landmarks[s.landmark], s).0;
            rho((r.transpose() * s.info * r)[(0, 0)], huber)
        })
        .sum();
    a + b
}

type Block = Matrix3<f64>;

/// One Gauss–Newton step: the pose increments (x₁ … x_N), the landmark increments, and the
/// Schur complement S at the current point.
#[allow(clippy::type_complexity)]
fn step(
    poses: &[Pose2],
    landmarks: &[Vector2<f64>],
    odo: &[Odo],
    sightings: &[Sighting],
    huber: Option<f64>,
) -> Result<(Vec<Vector3<f64>>, DVector<f64>, DMatrix<f64>), BatchError> {
    let (n, m) = (poses.len() - 1, landmarks.len());
    // Normal equations, pose k ↦ unknown k − 1 (x₀ is fixed). diag[k], upper[k] = A_{k,k+1}.
    let mut diag = vec![Block::zeros(); n];
    let mut upper = vec![Block::zeros(); n.saturating_sub(1)];
    let mut gx = vec![Vector3::zeros(); n];
    let mut c = vec![Matrix2::zeros(); m];
    let mut gl = vec![Vector2::zeros(); m];
    // B: per pose unknown, its (landmark, 3×2 block) couplings.
    let mut b: Vec<BTreeMap<usize, SMatrix<f64, 3, 2>>> = vec![BTreeMap::new(); n];
    for (k, o) in odo.iter().enumerate() {
        let (r, ja, jb) = odo_residual(&poses[k], &poses[k + 1], o);
        // Huber's IRLS weight scales the residual's information (1 without Huber).
        let info = o.info * weight((r.transpose() * o.info * r)[(0, 0)], huber);
        // Unknowns k − 1 (pose k, absent for k = 0) and k (pose k + 1).
        if k > 0 {
            diag[k - 1] += ja.transpose() * info * ja;
            upper[k - 1] += ja.transpose() * info * jb;
            gx[k - 1] -= ja.transpose() * info * r;
        }
        diag[k] += jb.transpose() * info * jb;
        gx[k] -= jb.transpose() * info * r;
    }
    for s in sightings {
        let (r, hx, hl) = sighting_residual(&poses[s.pose], &landmarks[s.landmark], s);
        let info = s.info * weight((r.transpose() * s.info * r)[(0, 0)], huber);
        let j = s.landmark;
        c[j] += hl.transpose() * info * hl;
        gl[j] -= hl.transpose() * info * r;
        if s.pose > 0 {
            let k = s.pose - 1;
            diag[k] += hx.transpose() * info * hx;
            gx[k] -= hx.transpose() * info * r;
            *b[k].entry(j).or_insert_with(SMatrix::zeros) += hx.transpose() * info * hl;
        }
    }
    // Block-tridiagonal Cholesky of A: L_k L_kᵀ = diag_k − W_{k−1}ᵀ W_{k−1}, with
    // W_{k−1} = L_{k−1}⁻¹ upper_{k−1} the sub-diagonal block of the factor (transposed).
    let mut l = Vec::with_capacity(n);
    let mut w: Vec<Block> = Vec::with_capacity(n.saturating_sub(1));
    for k in 0..n {
        let mut d = diag[k];
        if k > 0 {
            d -= w[k - 1].transpose() * w[k - 1];
        }
        let lk = d.cholesky().ok_or(BatchError::Singular)?.l();
        if k + 1 < n {
            let wk = lk
                .solve_lower_triangular(&upper[k])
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
            for (&j, blk) in &b[k] {
                r.fixed_view_mut::<3, 2>(0, 2 * j).copy_from(blk);
            }
            r.fixed_view_mut::<3, 1>(0, 2 * m).copy_from(&gx[k]);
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
        s.fixed_view_mut::<2, 2>(2 * j, 2 * j).copy_from(&c[j]);
        g.fixed_rows_mut::<2>(2 * j).copy_from(&gl[j]);
    }
    for k in 0..n {
        for (&j, blk) in &b[k] {
            let t = blk.transpose() * &rhs[k];
            let mut rows = s.rows_mut(2 * j, 2);
            rows -= t.columns(0, 2 * m);
            let mut gr = g.rows_mut(2 * j, 2);
            gr -= t.column(2 * m);
        }
    }
    let s = 0.5 * (&s + s.transpose());
    let dl = s.clone().cholesky().ok_or(BatchError::Singular)?.solve(&g);
    // δx = A⁻¹ g_x − A⁻¹ B δl.
    let dx = (0..n)
        .map(|k| {
            let a_inv_b = rhs[k].columns(0, 2 * m);
            Vector3::from_iterator(rhs[k].column(2 * m).iter().copied()) - a_inv_b * &dl
        })
        .collect();
    Ok((dx, dl, s))
}

#[cfg(test)]
mod tests {
    use super::*;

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
