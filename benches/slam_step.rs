//! One SLAM step of the forest (scenarios/forest.toml) at n mapped trunks: the odometry of one
//! lidar period (10 predictions at 100 Hz) and a scan of 8 unidentified marks, associated by
//! nearest neighbour against all n and used in one batched update.
//!
//! `cargo bench --bench slam_step`.

use mjslam::geometry::Pose2;
use mjslam::msg::{OdometryDelta, PointObs, PointScan};
use mjslam::slam::{AssociationMethod, Gates, Params, Slam};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn main() {
    divan::main();
}

const R: [[f64; 2]; 2] = [[1e-4, 0.0], [0.0, 1e-5]];

fn params() -> Params {
    let gates = Gates {
        accept: 9.21,
        new: 27.6,
        min_observations: 1,
    };
    // The defaults (Jacobian initialization, 1 s timeout, standard linearization, nearest
    // neighbour, batched update) with these gates.
    Params {
        points: gates,
        lines: gates,
        ..mjslam::harness::params(&Default::default())
    }
}

/// Marks on a 2 m grid round the origin, n of them, as seen from there.
fn marks(n: usize) -> Vec<[f64; 2]> {
    let side = (n as f64).sqrt().ceil() as usize;
    (0..n)
        .map(|i| {
            let (a, b) = ((i % side) as f64, (i / side) as f64);
            [
                2.0 * (a - side as f64 / 2.0) + 0.5,
                2.0 * (b - side as f64 / 2.0) + 0.5,
            ]
        })
        .collect()
}

fn scan(stamp_ns: u64, pose: &Pose2, of: &[[f64; 2]], rng: &mut ChaCha8Rng) -> PointScan {
    scan_with(stamp_ns, pose, of, rng, None)
}

/// [`scan`], each detection with `gain` (poles of uncertain radius: `[marks] radius_std`).
fn scan_with(
    stamp_ns: u64,
    pose: &Pose2,
    of: &[[f64; 2]],
    rng: &mut ChaCha8Rng,
    gain: Option<mjslam::msg::RadiusGain>,
) -> PointScan {
    PointScan {
        stamp_ns,
        sensor: Pose2::default(),
        marks: of
            .iter()
            .map(|m| {
                let (dx, dy) = (m[0] - pose.x, m[1] - pose.y);
                PointObs {
                    range: dx.hypot(dy) + rng.random_range(-0.005..0.005),
                    bearing: dy.atan2(dx) - pose.theta + rng.random_range(-0.001..0.001),
                    covariance: R,
                    id: None,
                    shared: None,
                    radius_gain: gain,
                }
            })
            .collect(),
    }
}

/// A filter that has mapped `n` marks (all seen once from the origin, then once more), each
/// with a radius offset when `gain` is given.
fn filter(n: usize, gain: Option<mjslam::msg::RadiusGain>) -> (Slam, Vec<[f64; 2]>) {
    let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
    let all = marks(n);
    let mut slam = Slam::new(Pose2::default(), params());
    for (t, chunk) in all.chunks(8).enumerate() {
        slam.observe_points(&scan_with(
            t as u64,
            &Pose2::default(),
            chunk,
            &mut rng,
            gain,
        ));
    }
    (slam, all)
}

/// The forest's radius gain: 1.3 in range, 3 mm of radius spread.
const GAIN: mjslam::msg::RadiusGain = mjslam::msg::RadiusGain {
    gain: [1.3, 0.0],
    prior_std: 0.003,
};

fn odometry(k: u64) -> OdometryDelta {
    OdometryDelta {
        start_ns: k * 10_000_000,
        stamp_ns: (k + 1) * 10_000_000,
        dx: 0.005,
        dy: 0.0,
        dtheta: 0.0,
        covariance: [[1e-8, 0.0, 0.0], [0.0, 1e-8, 0.0], [0.0, 0.0, 1e-8]],
    }
}

#[divan::bench(args = [100, 500, 1000], sample_count = 20)]
fn slam_step(bencher: divan::Bencher, n: usize) {
    step(bencher, n, None);
}

/// [`slam_step`] with every mark's radius offset in the state (3 + 3n components).
#[divan::bench(args = [100, 500, 1000], sample_count = 20)]
fn slam_step_with_radius_offsets(bencher: divan::Bencher, n: usize) {
    step(bencher, n, Some(GAIN));
}

/// One step: 10 predictions, then a scan of the 8 marks nearest the robot.
fn step(bencher: divan::Bencher, n: usize, gain: Option<mjslam::msg::RadiusGain>) {
    let (base, all) = filter(n, gain);
    // The 8 marks nearest the robot.
    let mut near = all.clone();
    near.sort_by(|a, b| a[0].hypot(a[1]).total_cmp(&b[0].hypot(b[1])));
    near.truncate(8);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    bencher
        .with_inputs(|| base.clone())
        .bench_local_refs(|slam| {
            for k in 0..10 {
                slam.predict(&odometry(k));
            }
            let pose = Pose2::new(0.05, 0.0, 0.0);
            slam.observe_points(&scan_with(1_000_000_000, &pose, &near, &mut rng, gain))
        });
}

/// JCBB's bad case: 16 unidentified marks on a 0.3 m grid seen with a pose uncertain by
/// ~0.5 m, each 0.12 m off in its own direction, so every observation is individually
/// compatible with several features but few sets are jointly compatible and the search runs
/// long (at most `slam::jcbb::MAX_NODES` nodes, then the best set found). Candidates come from
/// the new-feature gate (here χ²₂'s 0.9999 quantile, the lab's). With `iterations` 1 the
/// linearized joint test, with 5 the relinearized one (`jcbb::joint_d2_iterated`). Reports the
/// node count once, then times the whole step.
#[divan::bench(sample_count = 10, args = [1, 5])]
fn jcbb_worst_case_step(bencher: divan::Bencher, iterations: u32) {
    let grid: Vec<[f64; 2]> = (0..36)
        .map(|i| [1.0 + 0.3 * (i % 6) as f64, -0.75 + 0.3 * (i / 6) as f64])
        .collect();
    let mut params = params();
    params.association = AssociationMethod::Jcbb;
    params.points.new = 18.42;
    params.iterations = iterations;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut base = Slam::new(Pose2::default(), params);
    for chunk in grid.chunks(6) {
        base.observe_points(&scan(0, &Pose2::default(), chunk, &mut rng));
    }
    // A wide pose uncertainty, as after a long unobserved turn.
    let wide = OdometryDelta {
        covariance: [[0.25, 0.0, 0.0], [0.0, 0.25, 0.0], [0.0, 0.0, 0.05]],
        ..odometry(0)
    };
    base.predict(&wide);
    // Each seen 0.1 m off its mark in its own direction: individually compatible with its mark
    // and its neighbours, jointly with few, so the bound cuts little.
    let seen: Vec<[f64; 2]> = grid
        .iter()
        .step_by(2)
        .take(16)
        .enumerate()
        .map(|(i, m)| {
            let a = i as f64 * 2.4;
            [m[0] + 0.12 * a.cos(), m[1] + 0.12 * a.sin()]
        })
        .collect();
    let mut probe = base.clone();
    probe.observe_points(&scan(1, &Pose2::new(0.005, 0.0, 0.0), &seen, &mut rng));
    eprintln!(
        "jcbb worst case, {iterations} iteration(s): {} nodes for one scan of {} marks",
        probe.jcbb_nodes(),
        seen.len()
    );
    bencher
        .with_inputs(|| base.clone())
        .bench_local_refs(|slam| {
            slam.observe_points(&scan(
                1,
                &Pose2::new(0.005, 0.0, 0.0),
                &seen,
                &mut rng.clone(),
            ))
        });
}
