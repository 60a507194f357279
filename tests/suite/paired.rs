//! The paired comparison (`eval::paired`) on synthetic samples, where the answer is known.

use mjslam::eval::paired::compare;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// Twenty seeds, as `mjslam eval` runs by default for a comparison.
const RUNS: usize = 20;

/// A shared per-seed effect (what the seed does to both estimators) with each estimator's own
/// noise on top, `shift` added to `a`'s.
fn pair(rng: &mut rand_chacha::ChaCha8Rng, shift: f64) -> (Vec<f64>, Vec<f64>) {
    let seed_effect = Normal::new(0.05, 0.02).unwrap();
    let own = Normal::new(0.0, 0.002).unwrap();
    (0..RUNS)
        .map(|_| {
            let s = seed_effect.sample(rng);
            (s + own.sample(rng) + shift, s + own.sample(rng))
        })
        .unzip()
}

#[test]
fn a_known_difference_is_detected_and_its_interval_holds_it() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    // a is 4 mm worse on every seed; the seeds' own spread (20 mm) is five times that, so
    // only a paired comparison sees it.
    let (a, b) = pair(&mut rng, 0.004);
    let p = compare(&a, &b, 7).expect("20 pairs");
    assert_eq!(p.runs, RUNS);
    assert!(p.detected(), "{p:?}");
    assert!(p.interval.0 < 0.004 && 0.004 < p.interval.1, "{p:?}");
    assert!(p.interval.1 - p.interval.0 < 0.003, "{p:?}");
    let v = p.verdict("ATE", "fastslam", "ekf", (1e3, "mm"));
    assert!(v.starts_with("fastslam higher ATE than ekf: +"), "{v}");
    let v = compare(&b, &a, 7)
        .unwrap()
        .verdict("ATE", "ekf", "fastslam", (1e3, "mm"));
    assert!(v.starts_with("ekf lower ATE than fastslam: -"), "{v}");
}

#[test]
fn equal_distributions_give_no_difference_in_about_95_percent_of_trials() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let trials = 200;
    let quiet = (0..trials)
        .filter(|&k| {
            let (a, b) = pair(&mut rng, 0.0);
            let p = compare(&a, &b, k).unwrap();
            if !p.detected() {
                assert!(
                    p.verdict("ATE", "a", "b", (1e3, "mm"))
                        .starts_with("ATE: no difference detected between a and b ("),
                    "{p:?}"
                );
            }
            !p.detected()
        })
        .count();
    // Binomial(200, 0.95): 190 ± 3.1; the percentile bootstrap covers a little under 95% with
    // 20 pairs, so the band is [0.90, 0.99] (about ±3 σ).
    let share = quiet as f64 / trials as f64;
    assert!((0.90..=0.99).contains(&share), "{quiet} of {trials}");
}

#[test]
fn pairs_without_both_values_are_left_out() {
    let a = [1.0, f64::NAN, 3.0, 4.0];
    let b = [0.5, 2.0, f64::INFINITY, 3.5];
    let p = compare(&a, &b, 0).unwrap();
    assert_eq!(p.runs, 2);
    assert!(
        (p.mean - 0.5).abs() < 1e-15 && p.interval == (0.5, 0.5),
        "{p:?}"
    );
    assert!(compare(&[1.0], &[2.0], 0).is_none());
}
