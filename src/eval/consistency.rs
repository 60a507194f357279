//! Consistency over Monte Carlo runs: the average NEES per time step across N runs and the χ²
//! band it should lie in (Bar-Shalom, Li & Kirubarajan, "Estimation with Applications to
//! Tracking and Navigation", 2001, §5.4.2).
//!
//! For a consistent filter the NEES `εₖ = eₖᵀ Pₖ⁻¹ eₖ` of one run is χ² with `d` degrees of freedom
//! (the state's dimension), so over N independent runs `N · ε̄ₖ` is χ² with `N d`:
//!
//! ```text
//! ε̄ₖ = (1/N) Σᵢ εᵢₖ ∈ [ χ²⁻¹(α/2; N d) / N ,  χ²⁻¹(1 − α/2; N d) / N ]   with probability 1 − α
//! ```
//!
//! e.g. [2.36, 3.72] for the pose (d = 3) over N = 50 runs at 95%. Consecutive steps of one run
//! are correlated, so the fraction of steps inside the band is a summary, not a test of
//! independent samples.

use statrs::distribution::{ChiSquared, ContinuousCDF};

/// The two-sided band of the average of `runs` χ² values with `dof` degrees of freedom each,
/// holding it with probability `confidence` (0.95: the 2.5% and 97.5% quantiles).
///
/// ```
/// use mjslam::eval::consistency::band;
/// let (lo, hi) = band(3, 50, 0.95);
/// assert!((lo - 2.36).abs() < 0.005 && (hi - 3.72).abs() < 0.005);
/// ```
pub fn band(dof: u32, runs: usize, confidence: f64) -> (f64, f64) {
    let k = f64::from(dof) * runs as f64;
    let chi2 = ChiSquared::new(k).expect("positive degrees of freedom");
    let tail = 0.5 * (1.0 - confidence);
    (
        chi2.inverse_cdf(tail) / runs as f64,
        chi2.inverse_cdf(1.0 - tail) / runs as f64,
    )
}

/// Mean and variance of a χ² value with `dof` degrees of freedom given that it is below `gate`:
/// the NIS of updates that had to pass an association gate (the values above it were not
/// updates). From E[x^m · 1(x < g)] = E[x^m] · F_{k+2m}(g) for χ²_k (its density times x^m is
/// the χ²_{k+2m} density times k(k+2)…(k+2m−2)):
///
/// ```text
/// E[x | x < g]  = k · F_{k+2}(g) / F_k(g)
/// E[x² | x < g] = k (k+2) · F_{k+4}(g) / F_k(g)
/// ```
///
/// with F_k the χ²_k distribution function. A gate at the 99% quantile of χ²₂ (9.21) gives a mean
/// of 1.907, not 2.
///
/// ```
/// use mjslam::eval::consistency::gated_moments;
/// let (mean, var) = gated_moments(2, f64::INFINITY);
/// assert!((mean - 2.0).abs() < 1e-12 && (var - 4.0).abs() < 1e-9);
/// ```
pub fn gated_moments(dof: u32, gate: f64) -> (f64, f64) {
    let k = f64::from(dof);
    let f = |d: f64| {
        if gate.is_finite() {
            ChiSquared::new(d)
                .expect("positive degrees of freedom")
                .cdf(gate)
        } else {
            1.0
        }
    };
    let below = f(k);
    let mean = k * f(k + 2.0) / below;
    let square = k * (k + 2.0) * f(k + 4.0) / below;
    (mean, square - mean * mean)
}

/// The two-sided band of the mean of `count` independent χ² values with `dof` degrees of
/// freedom each, every one of them below `gate` ([`gated_moments`]), with probability
/// `confidence`: the normal approximation `μ ± z σ/√count` (the exact [`band`] when there is no
/// gate). Meant for the thousands of updates of an evaluation, where the normal approximation is
/// good.
pub fn gated_band(dof: u32, count: usize, gate: Option<f64>, confidence: f64) -> (f64, f64) {
    let Some(gate) = gate else {
        return band(dof, count, confidence);
    };
    let (mean, var) = gated_moments(dof, gate);
    let z = statrs::distribution::Normal::standard().inverse_cdf(0.5 + 0.5 * confidence);
    let half = z * (var / count.max(1) as f64).sqrt();
    (mean - half, mean + half)
}

/// The average over runs at every step: `runs[i][k]` is run i's value at step k; steps beyond the
/// shortest run are left out (every average is over all N runs).
pub fn average(runs: &[Vec<f64>]) -> Vec<f64> {
    let steps = runs.iter().map(Vec::len).min().unwrap_or(0);
    (0..steps)
        .map(|k| runs.iter().map(|r| r[k]).sum::<f64>() / runs.len() as f64)
        .collect()
}

/// The fraction of `values` inside `[lo, hi]` (0 for none).
pub fn fraction_inside(values: &[f64], (lo, hi): (f64, f64)) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    values.iter().filter(|v| (lo..=hi).contains(*v)).count() as f64 / values.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// For 2 dof χ² is exponential with mean 2, whose truncated moments have closed forms:
    /// E[x | x < g] = 2 − g e^(−g/2) / (1 − e^(−g/2)), and E[x² | x < g] by parts.
    #[test]
    fn gated_moments_match_the_truncated_exponential() {
        for p in [0.5, 0.9, 0.99, 0.9999] {
            let g = -2.0 * (1.0f64 - p).ln();
            let q = (-g / 2.0).exp();
            let mean = 2.0 - g * q / (1.0 - q);
            let square = (8.0 - (g * g + 4.0 * g + 8.0) * q) / (1.0 - q);
            let (m, v) = gated_moments(2, g);
            assert!((m - mean).abs() < 1e-9, "p = {p}: mean {m} vs {mean}");
            assert!(
                (v - (square - mean * mean)).abs() < 1e-9,
                "p = {p}: variance {v}"
            );
        }
        let (m, _) = gated_moments(2, 9.2103);
        assert!((m - 1.9070).abs() < 5e-4, "the 99% gate's mean {m}");
    }

    /// 200 000 draws of χ²₂ kept below the 99% gate: their mean lies in the gated band, and not
    /// in the ungated one.
    #[test]
    fn gated_band_holds_a_gated_sample() {
        let gate = ChiSquared::new(2.0).expect("2 dof").inverse_cdf(0.99);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let chi2 = rand_distr::ChiSquared::new(2.0).expect("2 dof");
        let kept: Vec<f64> = (0..200_000)
            .map(|_| chi2.sample(&mut rng))
            .filter(|x| *x < gate)
            .collect();
        let mean = kept.iter().sum::<f64>() / kept.len() as f64;
        let (lo, hi) = gated_band(2, kept.len(), Some(gate), 0.95);
        assert!((lo..=hi).contains(&mean), "{mean} outside [{lo}, {hi}]");
        let (lo, hi) = gated_band(2, kept.len(), None, 0.95);
        assert!(
            !(lo..=hi).contains(&mean),
            "{mean} inside the ungated [{lo}, {hi}]"
        );
    }
    use nalgebra::{Matrix3, Vector3};
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    /// N runs of T steps whose errors are drawn from the covariance `p` they report as
    /// `reported`: the NEES of each.
    fn nees_runs(
        runs: usize,
        steps: usize,
        p: Matrix3<f64>,
        reported: Matrix3<f64>,
    ) -> Vec<Vec<f64>> {
        let l = p.cholesky().expect("positive definite").l();
        let inv = reported.try_inverse().expect("invertible");
        (0..runs)
            .map(|i| {
                // One independent generator per run (seed = run index).
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(i as u64);
                (0..steps)
                    .map(|_| {
                        let z = Vector3::from_fn(|_, _| StandardNormal.sample(&mut rng));
                        let e = l * z;
                        (e.transpose() * inv * e)[(0, 0)]
                    })
                    .collect()
            })
            .collect()
    }

    fn covariance() -> Matrix3<f64> {
        Matrix3::new(4e-4, 1e-4, 0.0, 1e-4, 2e-4, 2e-5, 0.0, 2e-5, 1e-4)
    }

    #[test]
    fn honest_covariances_keep_the_anees_in_its_band() {
        let runs = nees_runs(50, 400, covariance(), covariance());
        let inside = fraction_inside(&average(&runs), band(3, 50, 0.95));
        // 95% expected; independent steps here, so the fraction is binomial around it.
        assert!(inside >= 0.90, "{inside}");
    }

    #[test]
    fn half_the_covariance_leaves_the_band() {
        // A positive control: reporting half the true covariance doubles the NEES (6, not 3).
        let runs = nees_runs(50, 400, covariance(), 0.5 * covariance());
        let anees = average(&runs);
        let inside = fraction_inside(&anees, band(3, 50, 0.95));
        assert!(inside < 0.05, "{inside}");
        let mean = anees.iter().sum::<f64>() / anees.len() as f64;
        assert!((mean - 6.0).abs() < 0.2, "{mean}");
    }

    #[test]
    fn the_average_is_over_all_runs_and_stops_at_the_shortest() {
        let a = average(&[vec![1.0, 2.0, 3.0], vec![3.0, 4.0]]);
        assert_eq!(a, vec![2.0, 3.0]);
        assert_eq!(fraction_inside(&a, (1.5, 2.5)), 0.5);
    }
}
