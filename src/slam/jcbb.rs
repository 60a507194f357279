//! Joint compatibility branch and bound (Neira & Tardós, "Data association in stochastic mapping
//! using the joint compatibility test", IEEE T-RA 17(6), 2001).
//!
//! Nearest neighbour pairs each observation with its individually closest feature, so when
//! features are closer together than the pose uncertainty spreads their predictions (a row of
//! poles after a long turn) it can pair a whole scan off by one. JCBB instead searches for the
//! largest set of pairings `H = {(i, jᵢ)}` that is *jointly* compatible: the stacked innovation
//! `ν_H` with its full covariance `S_H = H_H P H_Hᵀ + R_H` (which carries the correlation through
//! the common pose error) passes
//!
//! ```text
//! D²_H = ν_Hᵀ S_H⁻¹ ν_H < χ²(2|H|, p)
//! ```
//!
//! at the probability p of the individual (association) gate. Branches: observation i paired
//! with each feature not yet used that passes the wider new-feature gate individually (the
//! candidates: a pole whose own gate a large correction would move it into), or left unpaired;
//! a branch is cut when even pairing every remaining observation could not beat the best set
//! found (fewer pairings, or as many with a larger D²). Worst case exponential in the scan's observations: the search stops
//! after [`MAX_NODES`] nodes and keeps the best set found by then.
//!
//! With the iterated EKF (`[slam] iterations` N > 1) the test is relinearized as the update is
//! ([`joint_d2_iterated`]): D²_H is νᵀS⁻¹ν at the set's own Gauss–Newton estimate, the MAP cost
//! of the set at its fixed point, instead of at the prior, whose one linearization misplaces
//! the predictions when the pose is uncertain by more than the poles' spacing.

use nalgebra::{DMatrix, DVector, Matrix2, Matrix2x3, Matrix3, Matrix3x2, Vector2, Vector3};
use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::{Ekf, Innovation, point};
use crate::geometry::{Pose2, wrap_angle};

/// The most search nodes per scan with the linearized test (the cost bound; see the module's
/// doc). The relinearized test ([`joint_d2_iterated`]) linearizes up to N + 1 times a node, and
/// gets MAX_NODES / (N + 1) nodes.
pub const MAX_NODES: usize = 200_000;

/// One candidate pairing: observation, feature, and its linearization at the prior; `z` is the
/// observation (range, bearing) for the relinearized test ([`joint_d2_iterated`]).
#[derive(Debug, Clone, Copy)]
pub struct Candidate {
    pub obs: usize,
    pub feature: usize,
    pub inn: Innovation,
    pub z: Vector2<f64>,
}

/// How the joint test is evaluated: linearized once at the prior (`iterations` 1, the paper's
/// test), or at the set's own Gauss–Newton estimate after up to `iterations` relinearizations
/// ([`joint_d2_iterated`]), seen from `sensor` (the lidar in the robot frame).
#[derive(Debug, Clone, Copy)]
pub struct JointTest {
    pub iterations: usize,
    pub sensor: Pose2,
}

/// The result: for each observation its feature (None: unpaired), the joint D², and how many
/// nodes the search visited.
#[derive(Debug, Clone, PartialEq)]
pub struct Hypothesis {
    pub pairs: Vec<Option<usize>>,
    pub d2: f64,
    pub nodes: usize,
}

/// The χ²(dof) quantile at probability `p`.
fn chi2(dof: usize, p: f64) -> f64 {
    ChiSquared::new(dof as f64)
        .expect("positive degrees of freedom")
        .inverse_cdf(p)
}

/// The joint D² of a set of pairings, or None when S_H is not positive definite.
pub fn joint_d2(ekf: &Ekf, set: &[Candidate]) -> Option<f64> {
    let k = set.len();
    if k == 0 {
        return Some(0.0);
    }
    let p = ekf.covariance();
    let mut nu = DVector::zeros(2 * k);
    let mut s = DMatrix::zeros(2 * k, 2 * k);
    // H_a P H_bᵀ over the pose block and the two feature blocks.
    let block = |a: &Candidate, b: &Candidate| {
        let (ia, ib) = (ekf.feature_index(a.feature), ekf.feature_index(b.feature));
        let prr = p.fixed_view::<3, 3>(0, 0);
        let prb = p.fixed_view::<3, 2>(0, ib);
        let par = p.fixed_view::<2, 3>(ia, 0);
        let pab = p.fixed_view::<2, 2>(ia, ib);
        a.inn.hx * prr * b.inn.hx.transpose()
            + a.inn.hx * prb * b.inn.hm.transpose()
            + a.inn.hm * par * b.inn.hx.transpose()
            + a.inn.hm * pab * b.inn.hm.transpose()
    };
    for (x, a) in set.iter().enumerate() {
        nu.fixed_rows_mut::<2>(2 * x).copy_from(&a.inn.nu);
        for (y, b) in set.iter().enumerate().skip(x) {
            let mut sab = block(a, b);
            if x == y {
                sab += a.inn.r;
            }
            s.fixed_view_mut::<2, 2>(2 * x, 2 * y).copy_from(&sab);
            s.fixed_view_mut::<2, 2>(2 * y, 2 * x)
                .copy_from(&sab.transpose());
        }
    }
    let chol = s.cholesky()?;
    let w = chol.solve(&nu);
    Some(nu.dot(&w))
}

/// The joint D² of a set of point pairings at its own estimate: the minimum over the pose and
/// the set's features `y` (their marginal prior `ŷ`, `P_y` from the filter) of
///
/// ```text
/// C(y) = (y − ŷ)ᵀ P_y⁻¹ (y − ŷ) + Σⱼ (zⱼ − h(y))ᵀ Rⱼ⁻¹ (zⱼ − h(y))
/// ```
///
/// found by Gauss–Newton in the iterated EKF's form (Bell & Cathey 1993): linearized at yᵢ
/// (the true, standard Jacobians Jᵢ), `νᵢ = z − h(yᵢ) − Jᵢ (ŷ − yᵢ)`, `Sᵢ = Jᵢ P_y Jᵢᵀ + R`,
/// `yᵢ₊₁ = ŷ + P_y Jᵢᵀ Sᵢ⁻¹ νᵢ`. At the fixed point `νᵀ S⁻¹ ν = C(y*)`, so the result is the
/// linearized test of [`joint_d2`] taken at the set's own estimate instead of at the prior:
/// after `iterations` steps (or fewer once a step moves y by less than 1e-7), at the last
/// iterate. For a linear h the two are the same; under the hypothesis C is χ²(2|H|) as that is.
/// Where the pose is off by a good fraction of the ranges (a return after a long stretch out of
/// sight: 0.5 m at 1.5 m), the prior's linearization misplaces the predictions by more than the
/// sensor's noise (the range of a pole abeam is second order in an along-track error) and the
/// right set fails the linearized test; at its own estimate it does not (README of 18f6fbd "JCBB").
/// Everything by 2×2 and 2×3 blocks of P, as [`joint_d2`]: O(k²) a step for k pairings. None
/// when S is not positive definite.
#[cfg_attr(not(feature = "internals"), allow(dead_code))] // the tests' reference
pub fn joint_d2_iterated(
    ekf: &Ekf,
    set: &[Candidate],
    sensor: &Pose2,
    iterations: usize,
) -> Option<f64> {
    relinearized(ekf, set, sensor, iterations, None).map(|(d2, ..)| d2)
}

/// The pose and the set's features at an iterate.
type Estimate = (Vector3<f64>, Vec<Vector2<f64>>);

/// [`joint_d2_iterated`] started at `start` (the pose and the first features' estimates, e.g.
/// a subset's, the rest at the prior; None: all at the prior); also returns the last iterate.
fn relinearized(
    ekf: &Ekf,
    set: &[Candidate],
    sensor: &Pose2,
    iterations: usize,
    start: Option<&Estimate>,
) -> Option<(f64, Estimate)> {
    let k = set.len();
    if k == 0 {
        return Some((
            0.0,
            (ekf.state().fixed_rows::<3>(0).into_owned(), Vec::new()),
        ));
    }
    let (x, p) = (ekf.state(), ekf.covariance());
    let idx: Vec<usize> = set.iter().map(|c| ekf.feature_index(c.feature)).collect();
    let pose0 = Vector3::new(x[0], x[1], x[2]);
    let m0: Vec<Vector2<f64>> = idx.iter().map(|&j| Vector2::new(x[j], x[j + 1])).collect();
    let prr: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into_owned();
    let prm: Vec<Matrix3x2<f64>> = idx
        .iter()
        .map(|&j| p.fixed_view::<3, 2>(0, j).into_owned())
        .collect();
    let pmm: Vec<Vec<Matrix2<f64>>> = idx
        .iter()
        .map(|&a| {
            idx.iter()
                .map(|&b| p.fixed_view::<2, 2>(a, b).into_owned())
                .collect()
        })
        .collect();
    let (mut pose, mut m) = (pose0, m0.clone());
    if let Some((p, ms)) = start {
        pose = *p;
        m[..ms.len()].copy_from_slice(ms);
    }
    let mut hx = vec![Matrix2x3::zeros(); k];
    let mut hm = vec![Matrix2::zeros(); k];
    let mut nu = DVector::zeros(2 * k);
    let mut s = DMatrix::zeros(2 * k, 2 * k);
    let mut converged = false;
    for i in 0..=iterations {
        // Linearized at yᵢ, the innovation of the step from ŷ.
        let at = Pose2 {
            x: pose.x,
            y: pose.y,
            theta: pose.z,
        };
        let dp = Vector3::new(
            pose.x - pose0.x,
            pose.y - pose0.y,
            wrap_angle(pose.z - pose0.z),
        );
        for (j, c) in set.iter().enumerate() {
            let (h, hxj, hmj) = point::observe(&at, sensor, &m[j]);
            let r = Vector2::new(c.z.x - h.x, wrap_angle(c.z.y - h.y));
            let mut v = r + hxj * dp + hmj * (m[j] - m0[j]);
            v.y = wrap_angle(v.y);
            nu.fixed_rows_mut::<2>(2 * j).copy_from(&v);
            hx[j] = hxj;
            hm[j] = hmj;
        }
        for a in 0..k {
            for b in a..k {
                let mut sab = hx[a] * prr * hx[b].transpose()
                    + hx[a] * prm[b] * hm[b].transpose()
                    + hm[a] * prm[a].transpose() * hx[b].transpose()
                    + hm[a] * pmm[a][b] * hm[b].transpose();
                if a == b {
                    sab += set[a].inn.r;
                }
                s.fixed_view_mut::<2, 2>(2 * a, 2 * b).copy_from(&sab);
                s.fixed_view_mut::<2, 2>(2 * b, 2 * a)
                    .copy_from(&sab.transpose());
            }
        }
        let chol = s.clone().cholesky()?;
        let w = chol.solve(&nu);
        if i == iterations || converged {
            return Some((nu.dot(&w), (pose, m)));
        }
        // yᵢ₊₁ = ŷ + P_y Jᵀ w, with Jᵀ w by blocks.
        let gr: Vector3<f64> = (0..k)
            .map(|j| hx[j].transpose() * w.fixed_rows::<2>(2 * j))
            .sum();
        let gm: Vec<Vector2<f64>> = (0..k)
            .map(|j| hm[j].transpose() * w.fixed_rows::<2>(2 * j))
            .collect();
        let mut next_pose = pose0 + prr * gr;
        for j in 0..k {
            next_pose += prm[j] * gm[j];
        }
        next_pose.z = wrap_angle(next_pose.z);
        let next_m: Vec<Vector2<f64>> = (0..k)
            .map(|a| {
                let mut v = m0[a] + prm[a].transpose() * gr;
                for b in 0..k {
                    v += pmm[a][b] * gm[b];
                }
                v
            })
            .collect();
        let moved = (next_pose - pose).amax().max(
            next_m
                .iter()
                .zip(&m)
                .map(|(a, b)| (a - b).amax())
                .fold(0.0, f64::max),
        );
        converged = moved < 1e-7;
        pose = next_pose;
        m = next_m;
    }
    unreachable!("the loop returns at i = iterations")
}

/// The best jointly compatible hypothesis over `observations` observations, given each one's
/// individually compatible candidates (`candidates[i]`, any order) and the gate probability `p`.
pub fn associate(ekf: &Ekf, candidates: &[Vec<Candidate>], p: f64, test: &JointTest) -> Hypothesis {
    struct Search<'a> {
        ekf: &'a Ekf,
        candidates: &'a [Vec<Candidate>],
        test: &'a JointTest,
        /// χ²(2m, p) for sets of m = 1 … pairings (the quantile is an iterative solve).
        gates: Vec<f64>,
        /// Relinearized test: the estimate of each set on the current path.
        estimates: Vec<Estimate>,
        max_nodes: usize,
        best: Vec<Candidate>,
        best_d2: f64,
        current: Vec<Candidate>,
        used: Vec<usize>,
        nodes: usize,
    }
    impl Search<'_> {
        fn better(&self, n: usize, d2: f64) -> bool {
            n > self.best.len() || (n == self.best.len() && d2 < self.best_d2)
        }
        fn run(&mut self, i: usize, d2: f64) {
            self.nodes += 1;
            if self.nodes > self.max_nodes {
                return;
            }
            if i == self.candidates.len() {
                if self.better(self.current.len(), d2) {
                    self.best = self.current.clone();
                    self.best_d2 = d2;
                }
                return;
            }
            for c in &self.candidates[i] {
                if self.used.contains(&c.feature) {
                    continue;
                }
                self.current.push(*c);
                // Relinearized: started from the parent set's estimate (the same fixed point,
                // in fewer steps).
                let joint = if self.test.iterations > 1 {
                    relinearized(
                        self.ekf,
                        &self.current,
                        &self.test.sensor,
                        self.test.iterations,
                        self.estimates.last(),
                    )
                    .map(|(d2, y)| {
                        self.estimates.push(y);
                        d2
                    })
                } else {
                    joint_d2(self.ekf, &self.current)
                };
                let pushed = self.test.iterations > 1 && joint.is_some();
                let gate = self.gates[self.current.len() - 1];
                if let Some(jd2) = joint.filter(|&v| v < gate) {
                    self.used.push(c.feature);
                    self.run(i + 1, jd2);
                    self.used.pop();
                }
                if pushed {
                    self.estimates.pop();
                }
                self.current.pop();
            }
            // Leave observation i unpaired, if the rest could still beat the best.
            let remaining = self.candidates.len() - i - 1;
            if self.current.len() + remaining >= self.best.len() {
                self.run(i + 1, d2);
            }
        }
    }
    let mut s = Search {
        ekf,
        candidates,
        test,
        gates: (1..=candidates.len()).map(|m| chi2(2 * m, p)).collect(),
        estimates: Vec::new(),
        max_nodes: if test.iterations > 1 {
            MAX_NODES / (test.iterations + 1)
        } else {
            MAX_NODES
        },
        best: Vec::new(),
        best_d2: f64::INFINITY,
        current: Vec::new(),
        used: Vec::new(),
        nodes: 0,
    };
    s.run(0, 0.0);
    let mut pairs = vec![None; candidates.len()];
    for c in &s.best {
        pairs[c.obs] = Some(c.feature);
    }
    Hypothesis {
        pairs,
        d2: if s.best.is_empty() { 0.0 } else { s.best_d2 },
        nodes: s.nodes,
    }
}
