//! The EKF's map: augmenting the state with a new feature, its bookkeeping, fusing two
//! features that are one, removing one.

use nalgebra::{DVector, Matrix2, Vector2};

use super::*;

impl Ekf {
    /// Adds a feature from the inverse observation model `m = g(x, z)` (see [`NewFeature`]):
    /// the lab's augmentation (seed 001, "state augmentation"), the state growing from 3 + 2n
    /// to 3 + 2n + 2 with
    ///
    /// ```text
    /// P_mm = Gx P_rr Gxᵀ + Gz R Gzᵀ,   P_m· = Gx P_r·   (the new block's cross-covariance
    ///                                                    with the pose and every feature)
    /// ```
    ///
    /// for [`Initialization::Jacobian`]; with a radius offset δ (prior variance σ², the
    /// detection's radius gain `s`, see [`NewFeature::radius`]) also `P_mm += σ² Gz s (Gz s)ᵀ`,
    /// `P_mδ = σ² Gz s`, `P_δδ = σ²`, δ uncorrelated with the rest. Returns its index.
    pub fn augment(&mut self, new: NewFeature, init: Initialization) -> usize {
        let NewFeature {
            kind,
            label,
            value: m,
            gx,
            gz,
            r,
            radius,
        } = new;
        let n = self.x.len();
        let d = 2 + usize::from(radius.is_some());
        let mut x = std::mem::replace(&mut self.x, DVector::zeros(0)).resize_vertically(n + d, 0.0);
        x[n] = m.x;
        x[n + 1] = m.y;
        self.x = x;
        if n + d > self.p.nrows() {
            // Double the buffer (amortized O(1) copies of P per feature).
            self.set_capacity(grown_capacity(self.p.nrows(), n + d));
        }
        let p = &mut self.p;
        // The new rows and columns (the buffer may hold a removed feature's there).
        p.view_mut((n, 0), (d, n + d)).fill(0.0);
        p.view_mut((0, n), (n + d, d)).fill(0.0);
        match init {
            Initialization::Jacobian => {
                let prr = p.fixed_view::<3, 3>(0, 0).into_owned();
                let mut pnn = gx * prr * gx.transpose() + gz * r * gz.transpose();
                let cross = gx * p.view((0, 0), (3, n)); // 2 × n
                p.view_mut((n, 0), (2, n)).copy_from(&cross);
                p.view_mut((0, n), (n, 2)).copy_from(&cross.transpose());
                if let Some((gain, var)) = radius {
                    let gs = gz * gain;
                    pnn += var * gs * gs.transpose();
                    p.fixed_view_mut::<2, 1>(n, n + 2).copy_from(&(var * gs));
                    p.fixed_view_mut::<1, 2>(n + 2, n)
                        .copy_from(&(var * gs.transpose()));
                    p[(n + 2, n + 2)] = var;
                }
                p.fixed_view_mut::<2, 2>(n, n)
                    .copy_from(&(0.5 * (pnn + pnn.transpose())));
            }
            Initialization::LargeVariance(v) => {
                p[(n, n)] = v;
                p[(n + 1, n + 1)] = v;
                if let Some((_, var)) = radius {
                    p[(n + 2, n + 2)] = var;
                }
            }
            Initialization::Fixed => {}
        }
        self.features.push(Feature {
            kind,
            index: n,
            observations: 1,
            label,
            uid: self.next_uid,
            last_seen_ns: 0,
            extent: None,
            first: m,
            radius: radius.is_some(),
        });
        self.next_uid += 1;
        self.features.len() - 1
    }

    /// Counts one more observation of feature `i`.
    pub(crate) fn count_observation(&mut self, i: usize) {
        self.features[i].observations = self.features[i].observations.saturating_add(1);
    }

    /// Sets feature `i`'s observation count.
    pub(crate) fn set_observations(&mut self, i: usize, n: u32) {
        self.features[i].observations = n;
    }

    /// Marks feature `i` as seen at `stamp_ns`, over `span` along it (lines).
    pub(crate) fn touch(&mut self, i: usize, stamp_ns: u64, span: Option<[f64; 2]>) {
        let f = &mut self.features[i];
        f.last_seen_ns = stamp_ns;
        if let Some([a, b]) = span {
            let (lo, hi) = (a.min(b), a.max(b));
            f.extent = Some(match f.extent {
                Some([l, h]) => [l.min(lo), h.max(hi)],
                None => [lo, hi],
            });
        }
    }

    /// The index of the feature with this uid.
    pub fn index_of(&self, uid: u64) -> Option<usize> {
        self.features.iter().position(|f| f.uid == uid)
    }

    /// Keeps every line in canonical form after an update: ρ ≥ 0 (a flip `(ρ, φ) → (−ρ, φ + π)`
    /// has Jacobian diag(−1, 1), so ρ's row and column of P change sign) and φ wrapped.
    pub(super) fn normalize_feature_blocks(&mut self) {
        for f in &mut self.features {
            if f.kind != FeatureKind::Line {
                continue;
            }
            let j = f.index;
            if self.x[j] < 0.0 {
                self.x[j] = -self.x[j];
                self.x[j + 1] += std::f64::consts::PI;
                let n = self.x.len();
                self.p.view_mut((j, 0), (1, n)).neg_mut();
                self.p.view_mut((0, j), (n, 1)).neg_mut();
                // The first estimate in the same chart.
                f.first = Vector2::new(-f.first.x, wrap_angle(f.first.y + std::f64::consts::PI));
            }
            self.x[j + 1] = wrap_angle(self.x[j + 1]);
        }
    }

    /// The squared Mahalanobis distance between features `i` and `j` of the same kind: the
    /// difference `d = mᵢ − mⱼ` (second component wrapped when both are lines) under its
    /// covariance `Pᵢᵢ + Pⱼⱼ − Pᵢⱼ − Pⱼᵢ`. `None` when that is singular.
    pub fn feature_distance2(&self, i: usize, j: usize) -> Option<f64> {
        let (d, c) = self.difference(i, j);
        let inv = c.try_inverse()?;
        Some((d.transpose() * inv * d)[(0, 0)])
    }

    pub(super) fn difference(&self, i: usize, j: usize) -> (Vector2<f64>, Matrix2<f64>) {
        let (a, b) = (self.features[i].index, self.features[j].index);
        let mut d = self.feature(i) - self.feature(j);
        if self.features[i].kind == FeatureKind::Line {
            d.y = wrap_angle(d.y);
        }
        let c = self.p.fixed_view::<2, 2>(a, a) + self.p.fixed_view::<2, 2>(b, b)
            - self.p.fixed_view::<2, 2>(a, b)
            - self.p.fixed_view::<2, 2>(b, a);
        (d, 0.5 * (c + c.transpose()))
    }

    /// Fuses feature `j` into feature `i` (two estimates of one landmark): an update with the
    /// exact constraint `mᵢ − mⱼ = 0` (H = [… I … −I …], R → 0), after which `j` carries no
    /// more information than `i` and is removed. O(n²). Returns false (and changes nothing)
    /// when the difference's covariance is singular.
    pub fn fuse(&mut self, i: usize, j: usize) -> bool {
        let (d, c) = self.difference(i, j);
        let s = c + Matrix2::identity() * 1e-12;
        let Some(s_inv) = s.try_inverse() else {
            return false;
        };
        let (a, b) = (self.features[i].index, self.features[j].index);
        let n = self.x.len();
        let pht = self.p.view((0, a), (n, 2)) - self.p.view((0, b), (n, 2)); // n × 2
        let k = &pht * s_inv;
        self.x -= &k * d;
        self.x[2] = wrap_angle(self.x[2]);
        for col in 0..n {
            let (a0, a1) = (pht[(col, 0)], pht[(col, 1)]);
            for row in 0..=col {
                self.p[(row, col)] -= k[(row, 0)] * a0 + k[(row, 1)] * a1;
            }
        }
        self.mirror_upper_triangle();
        let (obs, seen, extent) = {
            let fj = &self.features[j];
            (fj.observations, fj.last_seen_ns, fj.extent)
        };
        let fi = &mut self.features[i];
        fi.observations = fi.observations.saturating_add(obs);
        fi.last_seen_ns = fi.last_seen_ns.max(seen);
        if let Some([lo, hi]) = extent {
            fi.extent = Some(match fi.extent {
                Some([l, h]) => [l.min(lo), h.max(hi)],
                None => [lo, hi],
            });
        }
        self.remove(j);
        self.normalize_feature_blocks();
        true
    }

    /// Removes feature `i` from the state (its rows and columns of P), renumbering the later
    /// ones. O(n²).
    pub(crate) fn remove(&mut self, i: usize) {
        let (j, d) = (self.features[i].index, self.features[i].dim());
        let x = std::mem::replace(&mut self.x, DVector::zeros(0));
        self.x = x.remove_rows(j, d);
        // Shift the later columns, then the later rows, d places up in the buffer.
        let n = self.x.len() + d;
        let cap = self.p.nrows();
        let buf = self.p.as_mut_slice();
        buf.copy_within((j + d) * cap..n * cap, j * cap);
        for c in 0..n - d {
            buf.copy_within(c * cap + j + d..c * cap + n, c * cap + j);
        }
        self.features.remove(i);
        for f in &mut self.features[i..] {
            f.index -= d;
        }
    }

    /// Feature `i`'s radius offset δ and its variance, m and m² (None without one).
    pub fn radius_offset(&self, i: usize) -> Option<(f64, f64)> {
        let f = &self.features[i];
        f.radius
            .then(|| (self.x[f.index + 2], self.p[(f.index + 2, f.index + 2)]))
    }
}
