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
