//! Two estimators compared run by run: each metric's per-seed differences, their mean with a
//! bootstrap 95% interval, and a plain verdict.
//!
//! The runs are paired: run k of both estimators had the same seed, so the same world, the
//! same noise and the same route, and the difference `a_k − b_k` removes what the seed did to
//! both. The interval is the percentile bootstrap of the mean difference (Efron & Tibshirani,
//! *An Introduction to the Bootstrap*, 1993, §13.3): the differences resampled with
//! replacement [`RESAMPLES`] times, from a seeded generator, so a report is the same every time
//! it is made. A difference is *detected* when the interval excludes 0; otherwise the verdict
//! is "no difference detected", which is not a proof that there is none.

use rand::{Rng, SeedableRng};

/// Bootstrap resamples per interval.
pub const RESAMPLES: usize = 10_000;

/// The paired comparison of one metric between estimators `a` and `b`.
#[derive(Debug, Clone, PartialEq)]
pub struct Paired {
    /// Seeds compared (runs both estimators have the metric for).
    pub runs: usize,
    /// The mean of `a_k − b_k`.
    pub mean: f64,
    /// The bootstrap 95% interval of that mean: 2.5th and 97.5th percentiles.
    pub interval: (f64, f64),
}

impl Paired {
    /// Whether the interval excludes 0.
    pub fn detected(&self) -> bool {
        self.interval.0 > 0.0 || self.interval.1 < 0.0
    }

    /// The verdict in words: `ekf lower ATE than fastslam: -4.1 mm [-5.0, -3.2]` or `ATE: no
    /// difference detected between ekf and fastslam (+0.3 mm [-0.8, +1.2])`. `unit` scales
    /// and names the numbers (e.g. `(1e3, "mm")` for metres shown in mm).
    pub fn verdict(&self, metric: &str, a: &str, b: &str, (scale, unit): (f64, &str)) -> String {
        let (m, lo, hi) = (
            self.mean * scale,
            self.interval.0 * scale,
            self.interval.1 * scale,
        );
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        // Huge differences (an inconsistent estimator's NEES) in powers of ten.
        let f = |x: f64| {
            if x.abs() >= 1e5 {
                format!("{x:+.2e}")
            } else {
                format!("{x:+.1}")
            }
        };
        let numbers = format!("{}{unit} [{}, {}]", f(m), f(lo), f(hi));
        if !self.detected() {
            format!("{metric}: no difference detected between {a} and {b} ({numbers})")
        } else if self.mean < 0.0 {
            format!("{a} lower {metric} than {b}: {numbers}")
        } else {
            format!("{a} higher {metric} than {b}: {numbers}")
        }
    }
}

/// Compares `a` and `b`, run k of one with run k of the other; `seed` seeds the bootstrap.
/// None when fewer than 2 pairs have finite values in both (pairs where either is not finite,
/// a metric a run does not have, are left out).
pub fn compare(a: &[f64], b: &[f64], seed: u64) -> Option<Paired> {
    let d: Vec<f64> = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(x, y)| x - y)
        .collect();
    if d.len() < 2 {
        return None;
    }
    let n = d.len();
    let mean = d.iter().sum::<f64>() / n as f64;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut means: Vec<f64> = (0..RESAMPLES)
        .map(|_| (0..n).map(|_| d[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| means[((q * RESAMPLES as f64) as usize).min(RESAMPLES - 1)];
    Some(Paired {
        runs: n,
        mean,
        interval: (at(0.025), at(0.975)),
    })
}
