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
//! at the probability p of the individual gate. Branches: observation i paired with each feature
//! individually compatible with it and not yet used, or left unpaired; a branch is cut when even
//! pairing every remaining observation could not beat the best set found (fewer pairings, or as
//! many with a larger D²). Worst case exponential in the scan's observations: the search stops
//! after [`MAX_NODES`] nodes and keeps the best set found by then.

use nalgebra::{DMatrix, DVector};
use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::{Ekf, Innovation};

/// The most search nodes per scan (the cost bound; see the module's doc).
pub const MAX_NODES: usize = 200_000;

/// One candidate pairing: observation, feature, and its linearization.
#[derive(Debug, Clone, Copy)]
pub struct Candidate {
    pub obs: usize,
    pub feature: usize,
    pub inn: Innovation,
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
fn joint_d2(ekf: &Ekf, set: &[Candidate]) -> Option<f64> {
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

/// The best jointly compatible hypothesis over `observations` observations, given each one's
/// individually compatible candidates (`candidates[i]`, any order) and the gate probability `p`.
pub fn associate(ekf: &Ekf, candidates: &[Vec<Candidate>], p: f64) -> Hypothesis {
    struct Search<'a> {
        ekf: &'a Ekf,
        candidates: &'a [Vec<Candidate>],
        p: f64,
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
            if self.nodes > MAX_NODES {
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
                let joint = joint_d2(self.ekf, &self.current);
                if let Some(jd2) = joint.filter(|&v| v < chi2(2 * self.current.len(), self.p)) {
                    self.used.push(c.feature);
                    self.run(i + 1, jd2);
                    self.used.pop();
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
        p,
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
