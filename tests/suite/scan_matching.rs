//! The correlative scan matcher (src/graph/matcher.rs) on synthetic scans of a known room: it
//! finds a known offset to a fraction of a cell, its covariance is honest over many noisy
//! trials (NEES in its χ² band), and in a corridor it says what it does not know.

use mjslam::geometry::Pose2;
use mjslam::graph::matcher::{LocalMap, MatchSettings, Returns, match_scan};
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// A room of 8 m × 6 m with a pillar and a cupboard: wall segments `[a, b]`, m.
fn room() -> Vec<[[f64; 2]; 2]> {
    let poly = |pts: &[[f64; 2]]| -> Vec<[[f64; 2]; 2]> {
        (0..pts.len())
            .map(|k| [pts[k], pts[(k + 1) % pts.len()]])
            .collect()
    };
    let mut walls = poly(&[[0.0, 0.0], [8.0, 0.0], [8.0, 6.0], [0.0, 6.0]]);
    walls.extend(poly(&[[5.0, 2.0], [5.6, 2.0], [5.6, 2.6], [5.0, 2.6]]));
    walls.extend(poly(&[[1.0, 4.8], [2.5, 4.8], [2.5, 6.0], [1.0, 6.0]]));
    walls
}

/// A corridor 2 m wide along x, 200 m long: nothing ends it within the lidar's reach.
fn corridor() -> Vec<[[f64; 2]; 2]> {
    vec![[[-100.0, 0.0], [100.0, 0.0]], [[-100.0, 2.0], [100.0, 2.0]]]
}

/// The walls sampled every 5 mm, with their unit normals: the map the matcher is given.
fn sampled(walls: &[[[f64; 2]; 2]]) -> LocalMap {
    let (mut points, mut normals) = (Vec::new(), Vec::new());
    for [a, b] in walls {
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = [-(b[1] - a[1]) / len, (b[0] - a[0]) / len];
        let steps = (len / 0.005).round() as usize;
        for k in 0..=steps {
            let f = k as f64 / steps as f64;
            points.push([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]);
            normals.push(n);
        }
    }
    LocalMap::new(points, normals, &MatchSettings::default(), 1.0)
}

/// 360 beams from `pose` against `walls` out to 8 m, each range with N(0, σ) noise: the
/// returns of a lidar at the robot's origin.
fn scan(
    walls: &[[[f64; 2]; 2]],
    pose: Pose2,
    sigma: f64,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Returns {
    let noise = Normal::new(0.0, sigma).unwrap();
    let mut points = Vec::new();
    for k in 0..360 {
        let bearing = (k as f64).to_radians();
        let (s, c) = (pose.theta + bearing).sin_cos();
        let mut range = f64::INFINITY;
        for [a, b] in walls {
            // pose + t (c, s) = a + u (b − a), t > 0, u in [0, 1].
            let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
            let den = c * ey - s * ex;
            if den.abs() < 1e-12 {
                continue;
            }
            let (dx, dy) = (a[0] - pose.x, a[1] - pose.y);
            let t = (dx * ey - dy * ex) / den;
            let u = (dx * s - dy * c) / den;
            if t > 0.0 && (0.0..=1.0).contains(&u) {
                range = range.min(t);
            }
        }
        if range <= 8.0 {
            let r = range + noise.sample(rng);
            points.push([r * bearing.cos(), r * bearing.sin()]);
        }
    }
    Returns::from_sensor(&points, &Pose2::default())
}

fn nees(m: &mjslam::graph::matcher::Match, truth: Pose2) -> f64 {
    let e = Vector3::new(
        m.pose.x - truth.x,
        m.pose.y - truth.y,
        mjslam::geometry::wrap_angle(m.pose.theta - truth.theta),
    );
    (e.transpose() * m.covariance.try_inverse().unwrap() * e)[(0, 0)]
}

#[test]
fn the_matcher_recovers_a_known_offset_to_a_fraction_of_a_cell() {
    let walls = room();
    let map = sampled(&walls);
    let settings = MatchSettings::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let flat = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 1.0));
    for (truth, offset) in [
        (Pose2::new(3.0, 2.5, 0.3), [0.2, -0.15, 0.08]),
        (Pose2::new(6.5, 4.0, -2.0), [-0.25, 0.22, -0.12]),
        (Pose2::new(1.5, 1.2, 3.1), [0.05, 0.28, 0.14]),
    ] {
        let points = scan(&walls, truth, 0.01, &mut rng);
        let prior = Pose2::new(
            truth.x + offset[0],
            truth.y + offset[1],
            truth.theta + offset[2],
        );
        let m = match_scan(&map, &points, prior, &flat, &settings).unwrap();
        let (dx, dy) = (m.pose.x - truth.x, m.pose.y - truth.y);
        let dtheta = mjslam::geometry::wrap_angle(m.pose.theta - truth.theta);
        // A fifth of a 3 cm cell, a tenth of a degree.
        assert!(
            dx.hypot(dy) < 0.2 * settings.resolution && dtheta.abs() < 0.1f64.to_radians(),
            "truth {truth:?}, prior offset {offset:?}: found {:?} ({dx:.4}, {dy:.4}, {dtheta:.5})",
            m.pose
        );
        assert!(m.hits > 0.95, "hits {}", m.hits);
    }
}

/// 300 trials, each from a true pose drawn in the room, the prior's mean drawn from the prior
/// around it, the ranges with 1 cm noise: the mean NEES of the posterior is inside the 95% band
/// of χ²(3·300)/300, and so is the scan-alone estimate's (the prior flattened).
#[test]
fn the_matchers_covariance_is_honest_over_many_noisy_trials() {
    let walls = room();
    let map = sampled(&walls);
    let settings = MatchSettings::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let prior_sigma: [f64; 3] = [0.05, 0.05, 0.03];
    let p = Matrix3::from_diagonal(&Vector3::new(
        prior_sigma[0].powi(2),
        prior_sigma[1].powi(2),
        prior_sigma[2].powi(2),
    ));
    let n = 300;
    let (mut with_prior, mut alone) = (0.0, 0.0);
    let unit = Normal::new(0.0, 1.0).unwrap();
    for _ in 0..n {
        let truth = Pose2::new(
            rand_distr::Uniform::new(1.0, 4.5).unwrap().sample(&mut rng),
            rand_distr::Uniform::new(0.8, 4.2).unwrap().sample(&mut rng),
            rand_distr::Uniform::new(-3.1, 3.1)
                .unwrap()
                .sample(&mut rng),
        );
        let points = scan(&walls, truth, 0.01, &mut rng);
        let prior = Pose2::new(
            truth.x + prior_sigma[0] * unit.sample(&mut rng),
            truth.y + prior_sigma[1] * unit.sample(&mut rng),
            truth.theta + prior_sigma[2] * unit.sample(&mut rng),
        );
        let m = match_scan(&map, &points, prior, &p, &settings).unwrap();
        with_prior += nees(&m, truth);
        let flat = Matrix3::from_diagonal(&Vector3::new(1e6, 1e6, 1e6));
        let m = match_scan(&map, &points, prior, &flat, &settings).unwrap();
        alone += nees(&m, truth);
    }
    let chi = ChiSquared::new(3.0 * n as f64).unwrap();
    let band = [
        chi.inverse_cdf(0.025) / n as f64,
        chi.inverse_cdf(0.975) / n as f64,
    ];
    for (what, total) in [("with the prior", with_prior), ("the scan alone", alone)] {
        let mean = total / n as f64;
        eprintln!(
            "{what}: mean NEES {mean:.3} (band [{:.3}, {:.3}])",
            band[0], band[1]
        );
        assert!(
            (band[0]..=band[1]).contains(&mean),
            "{what}: mean NEES {mean:.3} outside [{:.3}, {:.3}]",
            band[0],
            band[1]
        );
    }
}

/// In a corridor the scan fixes y and θ but says nothing of x: the scan's information along x
/// is nil, the posterior's x variance is the prior's, its y variance far below it.
#[test]
fn in_a_corridor_the_matcher_knows_it_is_lost_along_the_axis() {
    let walls = corridor();
    let map = sampled(&walls);
    let settings = MatchSettings::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let truth = Pose2::new(0.0, 0.9, 0.05);
    let points = scan(&walls, truth, 0.01, &mut rng);
    let p = Matrix3::from_diagonal(&Vector3::new(
        0.1f64.powi(2),
        0.1f64.powi(2),
        0.05f64.powi(2),
    ));
    let prior = Pose2::new(0.07, 0.95, 0.02);
    let m = match_scan(&map, &points, prior, &p, &settings).unwrap();
    let info = m.information;
    assert!(
        info[(0, 0)] < 1e-6 * info[(1, 1)],
        "information along the axis {:.3e}, across it {:.3e}",
        info[(0, 0)],
        info[(1, 1)]
    );
    assert!(
        (m.covariance[(0, 0)] / p[(0, 0)] - 1.0).abs() < 0.01,
        "x variance {:.3e}, the prior's {:.3e}",
        m.covariance[(0, 0)],
        p[(0, 0)]
    );
    assert!(
        m.covariance[(1, 1)] < 1e-3 * p[(1, 1)],
        "y variance {:.3e}",
        m.covariance[(1, 1)]
    );
    assert!((m.pose.y - truth.y).abs() < 0.003, "y {:.4}", m.pose.y);
    // Along the axis the estimate stays at the prior's x.
    assert!((m.pose.x - prior.x).abs() < 0.003, "x {:.4}", m.pose.x);
}
