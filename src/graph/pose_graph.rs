//! The SE(2) pose graph: poses joined by relative-pose edges (odometry, scan matches, loop
//! closures), solved by Levenberg–Marquardt on the sparse normal equations.
//!
//! An edge from pose a to pose b measures `u`, b in a's frame, with information Ω; its residual
//! is GTSAM's `BetweenFactor<Pose2>`'s, `e = Log(u⁻¹ ⊕ (a⁻¹ ⊕ b))`
//! ([`crate::geometry::between_residual`], with its Jacobians). The cost is
//! `F = Σ ρ(eᵀ Ω e)`, ρ the identity or, for a robust edge, Huber's at `k²`
//! (`ρ(q) = q` below k², `2k√q − k²` above), by iteratively reweighted least squares. The first
//! pose is fixed (it anchors the map frame); the others move by world-frame increments
//! ([`crate::geometry::retract`]). Each iteration builds `H = Σ Jᵀ W J` and `g = Σ Jᵀ W e` on
//! the poses' 3 × 3 blocks, orders H by approximate minimum degree (the `amd` crate, SuiteSparse's
//! AMD) and factors `H + λ diag(H)` by sparse Cholesky (`nalgebra-sparse`); a step that lowers F
//! is taken and λ shrinks, one that does not is refused and λ grows.
//!
//! The marginal covariance of a pose is the 3 × 3 block of H⁻¹ at the solution (H undamped):
//! three solves with the factor.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, Matrix3, Vector3};
use nalgebra_sparse::{CscMatrix, factorization::CscCholesky};

use crate::geometry::{Pose2, between_residual, retract};

/// A relative-pose measurement between two poses.
#[derive(Debug, Clone, PartialEq)]
pub struct Edge {
    /// The pose it is measured from.
    pub from: usize,
    /// The pose it measures.
    pub to: usize,
    /// `to` in `from`'s frame.
    pub measured: Pose2,
    /// Its information (the inverse covariance, in the residual's tangent space).
    pub information: Matrix3<f64>,
    /// Whether Huber's kernel bounds its influence (a loop closure may be wrong).
    pub robust: bool,
}

/// Why the graph could not be solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraphError {
    /// An edge names a pose the graph does not have.
    #[error("edge {edge}: pose {pose} does not exist (the graph has {poses})")]
    NoSuchPose {
        /// The edge's index.
        edge: usize,
        /// The pose it names.
        pose: usize,
        /// The poses there are.
        poses: usize,
    },
    /// The system is singular: some pose is not tied to the first by edges that fix it.
    #[error("the pose graph is singular: a pose is not fixed by its edges")]
    Singular,
}

/// What an optimization did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solved {
    /// The cost before and after.
    pub initial_cost: f64,
    /// The cost after.
    pub final_cost: f64,
    /// Iterations taken (steps tried, accepted or not).
    pub iterations: usize,
}

/// Poses and the edges between them.
#[derive(Debug, Clone, Default)]
pub struct PoseGraph {
    /// The poses, the first fixed.
    pub poses: Vec<Pose2>,
    /// The edges.
    pub edges: Vec<Edge>,
    /// Huber's k for robust edges, in σ (default 3).
    pub huber: f64,
}

/// The sparse normal equations on the free poses (1 …): 3 × 3 blocks by (row, column).
struct Normal {
    blocks: BTreeMap<(usize, usize), Matrix3<f64>>,
    g: Vec<Vector3<f64>>,
    cost: f64,
}

impl PoseGraph {
    /// A graph with the first pose `start`.
    pub fn new(start: Pose2) -> Self {
        Self {
            poses: vec![start],
            edges: Vec::new(),
            huber: 3.0,
        }
    }

    /// Adds a pose (its initial value); returns its index.
    pub fn add_pose(&mut self, pose: Pose2) -> usize {
        self.poses.push(pose);
        self.poses.len() - 1
    }

    /// The cost `F` at the current poses.
    pub fn cost(&self) -> f64 {
        self.edges
            .iter()
            .map(|e| {
                let (r, _, _) = between_residual(&self.poses[e.from], &self.poses[e.to], &e.measured);
                let q = (r.transpose() * e.information * r)[(0, 0)];
                self.rho(q, e.robust).0
            })
            .sum()
    }

    /// ρ(q) and the IRLS weight ρ'(q).
    fn rho(&self, q: f64, robust: bool) -> (f64, f64) {
        let k2 = self.huber * self.huber;
        if robust && q > k2 {
            let s = q.sqrt();
            (2.0 * self.huber * s - k2, self.huber / s)
        } else {
            (q, 1.0)
        }
    }

    fn check(&self) -> Result<(), GraphError> {
        for (k, e) in self.edges.iter().enumerate() {
            for pose in [e.from, e.to] {
                if pose >= self.poses.len() {
                    return Err(GraphError::NoSuchPose {
                        edge: k,
                        pose,
                        poses: self.poses.len(),
                    });
                }
            }
        }
        Ok(())
    }

    /// The normal equations at the current poses (the free ones: index k − 1 for pose k).
    fn linearize(&self) -> Normal {
        let n = self.poses.len() - 1;
        let mut blocks: BTreeMap<(usize, usize), Matrix3<f64>> = BTreeMap::new();
        let mut g = vec![Vector3::zeros(); n];
        let mut cost = 0.0;
        for k in 0..n {
            blocks.insert((k, k), Matrix3::zeros());
        }
        for e in &self.edges {
            let (r, ja, jb) = between_residual(&self.poses[e.from], &self.poses[e.to], &e.measured);
            let q = (r.transpose() * e.information * r)[(0, 0)];
            let (value, weight) = self.rho(q, e.robust);
            cost += value;
            let w = e.information * weight;
            let free = [(e.from, ja), (e.to, jb)];
            for &(i, ji) in &free {
                let Some(a) = i.checked_sub(1) else { continue };
                g[a] += ji.transpose() * w * r;
                for &(j, jj) in &free {
                    let Some(b) = j.checked_sub(1) else { continue };
                    *blocks.entry((a, b)).or_insert_with(Matrix3::zeros) += ji.transpose() * w * jj;
                }
            }
        }
        Normal { blocks, g, cost }
    }

    /// Levenberg–Marquardt for at most `iterations` steps, until F falls by less than a
    /// billionth of itself.
    pub fn optimize(&mut self, iterations: usize) -> Result<Solved, GraphError> {
        self.check()?;
        let initial_cost = self.cost();
        if self.poses.len() < 2 {
            return Ok(Solved {
                initial_cost,
                final_cost: initial_cost,
                iterations: 0,
            });
        }
        let mut lambda = 1e-4;
        let mut normal = self.linearize();
        let mut taken = 0;
        for _ in 0..iterations {
            taken += 1;
            let step = solve(&normal, lambda)?;
            let before = self.poses.clone();
            for (k, d) in step.iter().enumerate() {
                self.poses[k + 1] = retract(&before[k + 1], &(-d));
            }
            let cost = self.cost();
            if cost < normal.cost {
                let decrease = normal.cost - cost;
                lambda = (lambda / 10.0).max(1e-12);
                normal = self.linearize();
                if decrease <= 1e-9 * normal.cost.max(1e-300) {
                    break;
                }
            } else {
                self.poses = before;
                lambda *= 10.0;
                if lambda > 1e12 {
                    break;
                }
            }
        }
        Ok(Solved {
            initial_cost,
            final_cost: self.cost(),
            iterations: taken,
        })
    }

    /// The marginal covariance of pose `k` at the current poses (the first pose's is zero: it
    /// is fixed).
    pub fn marginal(&self, k: usize) -> Result<Matrix3<f64>, GraphError> {
        self.check()?;
        if k == 0 || k >= self.poses.len() {
            return Ok(Matrix3::zeros());
        }
        let normal = self.linearize();
        let cols = solve_columns(&normal, k - 1)?;
        Ok(cols)
    }

    /// Half the gradient of F with respect to the free poses' world-frame increments,
    /// `g = Σ Jᵀ ρ'(q) Ω e` (for the tests: against finite differences of [`Self::cost`]).
    pub fn gradient(&self) -> Vec<Vector3<f64>> {
        self.linearize().g
    }

    /// The information matrix of the free poses, dense (for the tests: the marginals against
    /// its inverse).
    pub fn dense_information(&self) -> DMatrix<f64> {
        let normal = self.linearize();
        let n = normal.g.len();
        let mut h = DMatrix::zeros(3 * n, 3 * n);
        for (&(a, b), blk) in &normal.blocks {
            h.fixed_view_mut::<3, 3>(3 * a, 3 * b).copy_from(blk);
        }
        h
    }
}

/// The system's matrix, `H + λ diag(H)`, ordered by AMD: the CSC matrix (full, symmetric) in
/// the permuted order, and the permutation (`perm[new] = old` scalar index).
fn ordered(normal: &Normal, lambda: f64) -> Result<(CscMatrix<f64>, Vec<usize>), GraphError> {
    let n = 3 * normal.g.len();
    // The scalar pattern, column by column (rows sorted), for AMD.
    let mut columns: Vec<BTreeMap<usize, f64>> = vec![BTreeMap::new(); n];
    for (&(a, b), blk) in &normal.blocks {
        for i in 0..3 {
            for j in 0..3 {
                let mut v = blk[(i, j)];
                if a == b && i == j {
                    v += lambda * v.abs().max(1e-9);
                }
                columns[3 * b + j].insert(3 * a + i, v);
            }
        }
    }
    let mut ap = vec![0i64];
    let mut ai = Vec::new();
    for c in &columns {
        ai.extend(c.keys().map(|&r| r as i64));
        ap.push(ai.len() as i64);
    }
    let (perm, inverse, _) =
        amd::order(n as i64, &ap, &ai, &amd::Control::default()).map_err(|_| GraphError::Singular)?;
    let perm: Vec<usize> = perm.iter().map(|&p| p as usize).collect();
    let inverse: Vec<usize> = inverse.iter().map(|&p| p as usize).collect();
    let mut permuted: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for (old_col, c) in columns.iter().enumerate() {
        for (&old_row, &v) in c {
            permuted[inverse[old_col]].push((inverse[old_row], v));
        }
    }
    let mut offsets = vec![0usize];
    let (mut rows, mut values) = (Vec::new(), Vec::new());
    for c in &mut permuted {
        c.sort_by_key(|&(r, _)| r);
        rows.extend(c.iter().map(|&(r, _)| r));
        values.extend(c.iter().map(|&(_, v)| v));
        offsets.push(rows.len());
    }
    let matrix = CscMatrix::try_from_csc_data(n, n, offsets, rows, values)
        .map_err(|_| GraphError::Singular)?;
    Ok((matrix, perm))
}

/// The step `(H + λ diag H)⁻¹ g`, per free pose.
fn solve(normal: &Normal, lambda: f64) -> Result<Vec<Vector3<f64>>, GraphError> {
    let (matrix, perm) = ordered(normal, lambda)?;
    let chol = CscCholesky::factor(&matrix).map_err(|_| GraphError::Singular)?;
    let n = perm.len();
    let mut b = DMatrix::zeros(n, 1);
    for (new, &old) in perm.iter().enumerate() {
        b[(new, 0)] = normal.g[old / 3][old % 3];
    }
    let x = chol.solve(&b);
    let mut out = vec![Vector3::zeros(); n / 3];
    for (new, &old) in perm.iter().enumerate() {
        out[old / 3][old % 3] = x[(new, 0)];
    }
    Ok(out)
}

/// The 3 × 3 block of H⁻¹ of free pose `k`: H X = E_k for its three unit columns.
fn solve_columns(normal: &Normal, k: usize) -> Result<Matrix3<f64>, GraphError> {
    let (matrix, perm) = ordered(normal, 0.0)?;
    let chol = CscCholesky::factor(&matrix).map_err(|_| GraphError::Singular)?;
    let n = perm.len();
    let mut inverse = vec![0; n];
    for (new, &old) in perm.iter().enumerate() {
        inverse[old] = new;
    }
    let mut b = DMatrix::zeros(n, 3);
    for j in 0..3 {
        b[(inverse[3 * k + j], j)] = 1.0;
    }
    let x = chol.solve(&b);
    let mut out = Matrix3::zeros();
    for i in 0..3 {
        for j in 0..3 {
            out[(i, j)] = x[(inverse[3 * k + i], j)];
        }
    }
    Ok(0.5 * (out + out.transpose()))
}
