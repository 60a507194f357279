//! One map of identified point landmarks against another of the same landmarks, each with its
//! covariance: e.g. the filter's final map against a batch least-squares solution of the same
//! data (`mjslam replay --dataset … --batch`).

use std::collections::BTreeMap;

use crate::estimate::FeatureEstimate;
use crate::geometry::{FeatureKind, mat2};

/// The filter's map against a reference over the landmarks both hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapComparison {
    /// Landmarks in both maps.
    pub common: usize,
    /// RMS and largest distance between the two positions, m.
    pub rms: f64,
    /// Largest distance between the two positions, m.
    pub max: f64,
    /// RMS distance after the rigid motion (rotation and translation, least squares) that
    /// best lays the filter's map onto the reference, m: the map's shape apart from where its
    /// frame ended up.
    pub rms_aligned: f64,
    /// Fraction of the reference's positions inside the filter's own 95% ellipse
    /// (`dᵀ Σ_filter⁻¹ d < χ²₂(0.95) = 5.991`).
    pub inside_filter_95: f64,
    /// Fraction inside the 95% ellipse of the difference's covariance when the two are taken as
    /// independent (`dᵀ (Σ_filter + Σ_reference)⁻¹ d < 5.991`).
    pub inside_combined_95: f64,
}

/// The RMS of `q − (R p + t)` over the pairs (p, q) after the rotation R and translation t that
/// minimize it: R's angle is atan2(Σ p̃ × q̃, Σ p̃ · q̃) over the pairs taken about their
/// centroids, t = q̄ − R p̄ (the planar case of Umeyama 1991, without scale).
pub fn rms_after_rigid_fit(pairs: &[(nalgebra::Vector2<f64>, nalgebra::Vector2<f64>)]) -> f64 {
    if pairs.is_empty() {
        return 0.0;
    }
    let n = pairs.len() as f64;
    let pc = pairs.iter().map(|(p, _)| p).sum::<nalgebra::Vector2<f64>>() / n;
    let qc = pairs.iter().map(|(_, q)| q).sum::<nalgebra::Vector2<f64>>() / n;
    let (mut cross, mut dot) = (0.0, 0.0);
    for (p, q) in pairs {
        let (a, b) = (p - pc, q - qc);
        cross += a.x * b.y - a.y * b.x;
        dot += a.dot(&b);
    }
    let r = nalgebra::Rotation2::new(cross.atan2(dot));
    let sum: f64 = pairs
        .iter()
        .map(|(p, q)| (q - qc - r * (p - pc)).norm_squared())
        .sum();
    (sum / n).sqrt()
}

/// χ²₂'s 95% quantile, −2 ln 0.05.
const CHI2_2_95: f64 = 5.991_464_547_107_979;

/// Compares the point features of `filter` (by label) with `reference` (label → position,
/// covariance); none when they share no landmark.
pub fn compare(
    filter: &[FeatureEstimate],
    reference: &BTreeMap<String, ([f64; 2], [[f64; 2]; 2])>,
) -> Option<MapComparison> {
    let (mut n, mut sum, mut max, mut inside, mut inside_both) = (0usize, 0.0, 0.0f64, 0, 0);
    let mut pairs = Vec::new();
    for f in filter.iter().filter(|f| f.kind == FeatureKind::Point) {
        let Some((m, c)) = f.label.as_ref().and_then(|l| reference.get(l)) else {
            continue;
        };
        pairs.push((
            nalgebra::Vector2::new(f.mean[0], f.mean[1]),
            nalgebra::Vector2::new(m[0], m[1]),
        ));
        let d = nalgebra::Vector2::new(m[0] - f.mean[0], m[1] - f.mean[1]);
        let own = mat2(&f.covariance);
        let q = |s: nalgebra::Matrix2<f64>| {
            s.try_inverse()
                .map_or(f64::INFINITY, |i| (d.transpose() * i * d)[(0, 0)])
        };
        n += 1;
        sum += d.norm_squared();
        max = max.max(d.norm());
        inside += usize::from(q(own) < CHI2_2_95);
        inside_both += usize::from(q(own + mat2(c)) < CHI2_2_95);
    }
    (n > 0).then(|| MapComparison {
        common: n,
        rms: (sum / n as f64).sqrt(),
        max,
        rms_aligned: rms_after_rigid_fit(&pairs),
        inside_filter_95: inside as f64 / n as f64,
        inside_combined_95: inside_both as f64 / n as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A map that is the reference turned by 0.3 rad and moved by (5, −2), with 1 cm of
    /// noise: the fit removes the motion and leaves the noise.
    #[test]
    fn a_rigid_fit_removes_a_rotation_and_translation() {
        let r = nalgebra::Rotation2::new(0.3);
        let t = nalgebra::Vector2::new(5.0, -2.0);
        let pairs: Vec<_> = (0..40)
            .map(|i| {
                let q = nalgebra::Vector2::new((i as f64 * 1.7).sin() * 30.0, i as f64 - 20.0);
                let noise =
                    nalgebra::Vector2::new(0.01 * (i as f64).cos(), 0.01 * (i as f64 * 3.1).sin());
                (r.inverse() * (q - t) + noise, q)
            })
            .collect();
        let raw = (pairs
            .iter()
            .map(|(p, q)| (q - p).norm_squared())
            .sum::<f64>()
            / 40.0)
            .sqrt();
        let aligned = rms_after_rigid_fit(&pairs);
        assert!(raw > 5.0, "raw {raw}");
        assert!(aligned < 0.011 && aligned > 0.003, "aligned {aligned}");
    }
}
