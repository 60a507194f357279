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
    pub max: f64,
    /// Fraction of the reference's positions inside the filter's own 95% ellipse
    /// (`dᵀ Σ_filter⁻¹ d < χ²₂(0.95) = 5.991`).
    pub inside_filter_95: f64,
    /// Fraction inside the 95% ellipse of the difference's covariance when the two are taken as
    /// independent (`dᵀ (Σ_filter + Σ_reference)⁻¹ d < 5.991`).
    pub inside_combined_95: f64,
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
    for f in filter.iter().filter(|f| f.kind == FeatureKind::Point) {
        let Some((m, c)) = f.label.as_ref().and_then(|l| reference.get(l)) else {
            continue;
        };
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
        inside_filter_95: inside as f64 / n as f64,
        inside_combined_95: inside_both as f64 / n as f64,
    })
}
