//! Same seed, same run; another seed, other noise.

use crate::common;

use mjslam::mission::Mission;

fn record(seed: u64) -> common::Recorder {
    let mut s = common::scenario("two_rows.toml");
    s.scenario.duration = 20.0;
    s.scenario.seed = seed;
    let mut rec = common::Recorder::default();
    Mission::new(s).unwrap().run(&mut rec).unwrap();
    rec
}

/// Scans compare with NaN (a dropout) equal to NaN.
fn same_scans(a: &common::Recorder, b: &common::Recorder) -> bool {
    a.scans.len() == b.scans.len()
        && a.scans.iter().zip(&b.scans).all(|(x, y)| {
            x.stamp_ns == y.stamp_ns
                && x.ranges
                    .iter()
                    .zip(&y.ranges)
                    .all(|(p, q)| p.to_bits() == q.to_bits())
        })
}

#[test]
fn same_seed_same_run_other_seed_other_noise() {
    let a = record(7);
    let b = record(7);
    assert!(!a.ticks.is_empty() && !a.scans.is_empty());
    assert_eq!(a.ticks, b.ticks);
    assert_eq!(a.truth, b.truth);
    assert!(same_scans(&a, &b));

    let c = record(8);
    assert_ne!(
        a.ticks, c.ticks,
        "encoder noise does not depend on the seed"
    );
    assert!(
        !same_scans(&a, &c),
        "lidar noise does not depend on the seed"
    );
}
