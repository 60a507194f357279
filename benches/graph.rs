//! The graph SLAM's costs (src/graph/): the scan matcher per scan (360 beams against a local
//! map of a 12 m × 8 m room, the default ±0.3 m / ±0.15 rad window and a loop closure's wider
//! ±1 m / ±0.4 rad), building the local map's lookup table, and one Levenberg–Marquardt
//! optimization of a pose graph by its size (a loop of odometry edges with a closure every 50
//! poses). Set beside the EKF's step in one command: `cargo bench --bench graph --bench
//! slam_step`.

use mjslam::geometry::Pose2;
use mjslam::graph::matcher::{LocalMap, MatchSettings, Returns, match_scan};
use mjslam::graph::pose_graph::{Edge, PoseGraph};
use nalgebra::{Matrix3, Vector3};

fn main() {
    divan::main();
}

/// The room's walls (x = ±6, y = ±4) sampled every 5 mm, with their normals.
fn room_map(settings: &MatchSettings) -> LocalMap {
    let (mut points, mut normals) = (Vec::new(), Vec::new());
    for k in 0..=2400 {
        let x = -6.0 + k as f64 * 0.005;
        points.extend([[x, -4.0], [x, 4.0]]);
        normals.extend([[0.0, 1.0], [0.0, -1.0]]);
    }
    for k in 0..=1600 {
        let y = -4.0 + k as f64 * 0.005;
        points.extend([[-6.0, y], [6.0, y]]);
        normals.extend([[1.0, 0.0], [-1.0, 0.0]]);
    }
    LocalMap::new(points, normals, settings, 1.0)
}

/// 360 beams from `p` to the room's walls, as returns at the robot's origin.
fn room_scan(p: Pose2) -> Returns {
    let points: Vec<[f64; 2]> = (0..360)
        .filter_map(|i| {
            let b = (i as f64).to_radians();
            let (s, c) = (p.theta + b).sin_cos();
            let tx = if c > 0.0 {
                (6.0 - p.x) / c
            } else {
                (-6.0 - p.x) / c
            };
            let ty = if s > 0.0 {
                (4.0 - p.y) / s
            } else {
                (-4.0 - p.y) / s
            };
            let r = tx.min(ty);
            (r <= 8.0).then(|| [r * b.cos(), r * b.sin()])
        })
        .collect();
    Returns::from_sensor(&points, &Pose2::default())
}

#[divan::bench(args = [(0.3, 0.15), (1.0, 0.4)], sample_count = 30)]
fn match_360_beams(bencher: divan::Bencher, window: (f64, f64)) {
    let settings = MatchSettings {
        window: window.0,
        window_theta: window.1,
        ..MatchSettings::default()
    };
    let map = room_map(&settings);
    let truth = Pose2::new(-2.0, 0.5, 0.3);
    let scan = room_scan(truth);
    let prior = Pose2::new(-1.9, 0.45, 0.34);
    let p = Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 0.003));
    bencher.bench_local(|| match_scan(&map, &scan, prior, &p, &settings));
}

#[divan::bench(sample_count = 20)]
fn local_map_table(bencher: divan::Bencher) {
    let settings = MatchSettings::default();
    bencher.bench_local(|| room_map(&settings));
}

/// A loop of `n` poses on a circle of 0.5 m steps, odometry edges perturbed, a closure to the
/// pose 50 back every 50 poses; optimized from dead reckoning.
fn loop_graph(n: usize) -> PoseGraph {
    let step = Pose2::new(0.5, 0.0, std::f64::consts::TAU / 200.0);
    let info = Matrix3::from_diagonal(&Vector3::new(1e4, 1e4, 1e5));
    let mut g = PoseGraph::new(Pose2::default());
    let mut p = Pose2::default();
    for k in 0..n {
        let drift = Pose2::new(0.0, 0.001 * ((k % 7) as f64 - 3.0), 0.0005);
        p = p.oplus(&step).oplus(&drift);
        g.add_pose(p);
        g.edges.push(Edge {
            from: k,
            to: k + 1,
            measured: step,
            information: info,
            robust: false,
        });
        if k >= 50 && k % 50 == 0 {
            let mut m = Pose2::default();
            for _ in 0..50 {
                m = m.oplus(&step);
            }
            g.edges.push(Edge {
                from: k - 50,
                to: k,
                measured: m,
                information: info,
                robust: true,
            });
        }
    }
    g
}

#[divan::bench(args = [100, 500, 2000], sample_count = 10)]
fn optimize(bencher: divan::Bencher, n: usize) {
    bencher
        .with_inputs(|| loop_graph(n))
        .bench_local_values(|mut g| g.optimize(20).unwrap());
}
