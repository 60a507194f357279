//! The EKF's update: the innovation's covariance and gate, the sequential update and the
//! batched one over a scan's observations.

use nalgebra::{DMatrix, DVector, Matrix2};

use super::*;

impl Ekf {
    /// The innovation covariance `S = H P Hᵀ + R` of a measurement of feature `i`, from the pose
    /// and feature blocks only: O(1).
    pub fn innovation_covariance(&self, i: usize, inn: &Innovation) -> Matrix2<f64> {
        let j = self.features[i].index;
        let prr = self.p.fixed_view::<3, 3>(0, 0);
        let prm = self.p.fixed_view::<3, 2>(0, j);
        let pmm = self.p.fixed_view::<2, 2>(j, j);
        let hprm = inn.hx * prm * inn.hm.transpose();
        let mut s = inn.hx * prr * inn.hx.transpose()
            + hprm
            + hprm.transpose()
            + inn.hm * pmm * inn.hm.transpose()
            + inn.r;
        if self.features[i].radius {
            // δ's row and column of H = [Hx Hm hd].
            let d = j + 2;
            let pd = self.p.fixed_view::<1, 3>(d, 0) * inn.hx.transpose()
                + self.p.fixed_view::<1, 2>(d, j) * inn.hm.transpose();
            let cross = inn.hd * pd;
            s += cross + cross.transpose() + inn.hd * inn.hd.transpose() * self.p[(d, d)];
        }
        0.5 * (s + s.transpose())
    }

    /// The squared Mahalanobis distance `νᵀ S⁻¹ ν` of a measurement of feature `i`, or `None`
    /// when S is not invertible.
    pub fn mahalanobis2(&self, i: usize, inn: &Innovation) -> Option<f64> {
        let s = self.innovation_covariance(i, inn);
        let s_inv = s.try_inverse()?;
        Some((inn.nu.transpose() * s_inv * inn.nu)[(0, 0)])
    }

    /// The EKF update with a measurement of feature `i` (lecture, seed 000, and lab, seed 001,
    /// the update step):
    ///
    /// ```text
    /// S = H P Hᵀ + R,   K = P Hᵀ S⁻¹,   x ← x + K ν,   P ← P − K S Kᵀ = P − K (P Hᵀ)ᵀ
    /// ```
    ///
    /// H is zero but for the pose block `Hx` and feature `i`'s block `Hm`, so `P Hᵀ` and `K`
    /// take O(n), and the covariance update is one O(n²) pass over the upper triangle,
    /// mirrored; never the dense `(I − K H) P`, which is O(n³). Returns the normalized
    /// innovation squared (NIS) `νᵀ S⁻¹ ν`, or an error (and changes nothing) when S is not
    /// positive definite.
    pub fn update(&mut self, i: usize, inn: &Innovation) -> Result<f64, UpdateError> {
        let j = self.features[i].index;
        let n = self.x.len();
        let pht = self.pht(i, inn);
        let mut s =
            inn.hx * pht.fixed_view::<3, 2>(0, 0) + inn.hm * pht.fixed_view::<2, 2>(j, 0) + inn.r;
        if self.features[i].radius {
            s += inn.hd * pht.fixed_view::<1, 2>(j + 2, 0);
        }
        let s = 0.5 * (s + s.transpose());
        let not_pd = UpdateError::NotPositiveDefinite {
            s00: s[(0, 0)],
            s01: s[(0, 1)],
            s11: s[(1, 1)],
        };
        // A symmetric 2×2 matrix is positive definite iff its leading minors are positive.
        if !(s[(0, 0)] > 0.0 && s.determinant() > 0.0) {
            return Err(not_pd);
        }
        let s_inv = s.try_inverse().ok_or(not_pd)?;
        let s_inv = 0.5 * (s_inv + s_inv.transpose());
        let nis = (inn.nu.transpose() * s_inv * inn.nu)[(0, 0)];
        let k = &pht * s_inv; // n × 2
        self.x += &k * inn.nu;
        self.x[2] = wrap_angle(self.x[2]);
        // P −= K (P Hᵀ)ᵀ  (= K S Kᵀ), upper triangle then mirrored.
        for c in 0..n {
            let (a0, a1) = (pht[(c, 0)], pht[(c, 1)]);
            for r in 0..=c {
                self.p[(r, c)] -= k[(r, 0)] * a0 + k[(r, 1)] * a1;
            }
        }
        self.mirror_upper_triangle();
        self.normalize_feature_blocks();
        Ok(nis)
    }

    /// `P Hᵀ` (n × 2) of a measurement of feature `i`: `P[:, pose] Hxᵀ + P[:, j..j+2] Hmᵀ`
    /// (`+ P[:, j+2] hdᵀ` with a radius offset). O(n).
    pub(super) fn pht(
        &self,
        i: usize,
        inn: &Innovation,
    ) -> nalgebra::OMatrix<f64, nalgebra::Dyn, nalgebra::U2> {
        let f = &self.features[i];
        let (j, n) = (f.index, self.x.len());
        let mut pht = self.p.view((0, 0), (n, 3)) * inn.hx.transpose()
            + self.p.view((0, j), (n, 2)) * inn.hm.transpose();
        if f.radius {
            pht += self.p.view((0, j + 2), (n, 1)) * inn.hd.transpose();
        }
        pht
    }

    /// The EKF update with several measurements at once (features `obs[a].0`, each measured
    /// once): the stacked `H` (2k × n, zero but for each row pair's pose and feature blocks),
    ///
    /// ```text
    /// S = H P Hᵀ + R (2k × 2k),   K = P Hᵀ S⁻¹,   x ← x + K ν,   P ← P − K (P Hᵀ)ᵀ
    /// ```
    ///
    /// where R is block-diagonal but for measurements that share part of their noise
    /// ([`Innovation::shared`], a de-skewed scan's odometry error: block (a, b) is
    /// `g_a Σ(min(t_a, t_b)) g_bᵀ`, see [`crate::msg::SharedError`]; the sequential update cannot
    /// take these and ignores them), with `P Hᵀ` built block by block in O(n k) and the covariance update one pass over the
    /// upper triangle of P, mirrored. It equals the sequential updates of the same linearized
    /// measurements; it differs from [`Self::update`] applied one after the other only through
    /// the relinearization between them. Returns each measurement's NIS against its own block
    /// of S (as the sequential update reports it before its own update), or an error (and
    /// changes nothing) when S is not positive definite.
    pub fn update_batch(&mut self, obs: &[(usize, Innovation)]) -> Result<Vec<f64>, UpdateError> {
        if obs.is_empty() {
            return Ok(Vec::new());
        }
        let (wt, lnu, nis) = self.batch_terms(obs)?;
        let n = self.x.len();
        self.x += wt.tr_mul(&lnu);
        self.x[2] = wrap_angle(self.x[2]);
        let w = wt.transpose();
        self.p.view_mut((0, 0), (n, n)).gemm(-1.0, &w, &wt, 1.0);
        self.normalize_feature_blocks();
        Ok(nis)
    }

    /// The state increment `K ν` that [`Self::update_batch`] would add, changing nothing (an
    /// iterate of the iterated EKF).
    pub fn batch_increment(
        &self,
        obs: &[(usize, Innovation)],
    ) -> Result<DVector<f64>, UpdateError> {
        if obs.is_empty() {
            return Ok(DVector::zeros(self.x.len()));
        }
        let (wt, lnu, _) = self.batch_terms(obs)?;
        Ok(wt.tr_mul(&lnu))
    }

    /// Replaces the state (pose and features) and keeps the covariance: the iterated EKF's
    /// relinearization point, set and restored around [`Self::batch_increment`].
    pub fn set_state(&mut self, x: DVector<f64>) {
        assert_eq!(x.len(), self.x.len(), "the state keeps its size");
        self.x = x;
    }

    /// `W = P Hᵀ L⁻ᵀ` (as `Wᵀ`, 2k × n), `L⁻¹ ν` and each measurement's NIS, with `S = L Lᵀ`.
    pub(super) fn batch_terms(&self, obs: &[(usize, Innovation)]) -> Result<BatchTerms, UpdateError> {
        let k = obs.len();
        let n = self.x.len();
        let mut pht = DMatrix::zeros(n, 2 * k);
        for (a, (i, inn)) in obs.iter().enumerate() {
            pht.columns_mut(2 * a, 2).copy_from(&self.pht(*i, inn));
        }
        let mut s = DMatrix::zeros(2 * k, 2 * k);
        let mut nu = DVector::zeros(2 * k);
        for (a, (i, inn)) in obs.iter().enumerate() {
            let j = self.features[*i].index;
            let radius = self.features[*i].radius;
            nu.fixed_rows_mut::<2>(2 * a).copy_from(&inn.nu);
            for (b, (_, other)) in obs.iter().enumerate() {
                let col = pht.columns(2 * b, 2);
                let mut sab = inn.hx * col.fixed_rows::<3>(0) + inn.hm * col.fixed_rows::<2>(j);
                if radius {
                    sab += inn.hd * col.fixed_rows::<1>(j + 2);
                }
                if a == b {
                    sab += inn.r;
                } else if let (Some(sa), Some(sb)) = (&inn.shared, &other.shared) {
                    // Correlated noise: the error the two share.
                    sab += crate::geometry::mat2(&sa.cross(sb));
                }
                s.fixed_view_mut::<2, 2>(2 * a, 2 * b).copy_from(&sab);
            }
        }
        let s = 0.5 * (&s + s.transpose());
        let not_pd = UpdateError::NotPositiveDefinite {
            s00: s[(0, 0)],
            s01: s[(0, 1)],
            s11: s[(1, 1)],
        };
        let chol = s.clone().cholesky().ok_or(not_pd)?;
        let nis = (0..k)
            .map(|a| {
                let saa = s.fixed_view::<2, 2>(2 * a, 2 * a).into_owned();
                let v = nu.fixed_rows::<2>(2 * a).into_owned();
                saa.try_inverse()
                    .map_or(f64::INFINITY, |inv| (v.transpose() * inv * v)[(0, 0)])
            })
            .collect();
        // With S = L Lᵀ and W = P Hᵀ L⁻ᵀ (n × 2k): K ν = W (L⁻¹ ν) and K S Kᵀ = W Wᵀ, a
        // symmetric rank-2k downdate done as one matrix product over P (matrixmultiply's
        // kernel: every entry sums the same products in the same order as its mirror, so P
        // stays exactly symmetric and needs no mirroring pass).
        let l = chol.l();
        let wt = l.solve_lower_triangular(&pht.transpose()).ok_or(not_pd)?; // 2k × n
        let lnu = l.solve_lower_triangular(&nu).ok_or(not_pd)?;
        Ok((wt, lnu, nis))
    }
}
