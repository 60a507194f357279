//! The occupancy grid's costs: the mapper's per scan (360 beams into 5 cm cells, the office's
//! room sizes), the grid's snapshot for the logs, and the scores against the true grid at the
//! end of a run. The EKF's own step is `benches/slam_step.rs`: run both in one command to set
//! them side by side, `cargo bench --bench grid --bench slam_step`.

use mjslam::geometry::Pose2;
use mjslam::grid::{GridSettings, Mapper, OccupancyGrid, score};
use mjslam::msg::LaserScan;

fn main() {
    divan::main();
}

/// A 12 m × 8 m room (walls at x = ±6, y = ±4) seen from `p` by `beams` beams, ranges to 8 m.
fn room_scan(p: Pose2, beams: usize) -> LaserScan {
    let step = std::f64::consts::TAU / beams as f64;
    let ranges = (0..beams)
        .map(|i| {
            let (s, c) = (p.theta + i as f64 * step).sin_cos();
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
            if r <= 8.0 { r } else { f64::INFINITY }
        })
        .collect();
    LaserScan::instant(0, 0.0, step, 0.05, 8.0, ranges)
}

/// The room's true grid at 5 cm, 1 m around it: the walls' cells occupied.
fn room_truth() -> OccupancyGrid {
    let mut g = OccupancyGrid::filled(0.05, [-7.0, -5.0], 280, 200, 0);
    for j in 0..200 {
        for i in 0..280 {
            let c = g.center(i, j);
            let wall = (c[0].abs() - 6.0).abs() < 0.05 && c[1].abs() <= 4.05
                || (c[1].abs() - 4.0).abs() < 0.05 && c[0].abs() <= 6.05;
            if wall {
                g.data[j * 280 + i] = 100;
            }
        }
    }
    g
}

/// A mapper on the true grid's lattice that has seen the room from three places.
fn mapped() -> Mapper {
    let mut m = Mapper::like(&GridSettings::default(), &room_truth(), 8.0);
    for p in [
        Pose2::new(-3.0, 0.5, 0.3),
        Pose2::new(0.0, 0.0, 0.0),
        Pose2::new(3.0, -1.0, 1.0),
    ] {
        m.insert(&room_scan(p, 360), &Pose2::default(), |_| p);
    }
    m
}

#[divan::bench(args = [360, 1080], sample_count = 50)]
fn insert_scan(bencher: divan::Bencher, beams: usize) {
    let pose = Pose2::new(-3.0, 0.5, 0.3);
    let scan = room_scan(pose, beams);
    let mut m = mapped();
    bencher.bench_local(|| m.insert(&scan, &Pose2::default(), |_| pose));
}

#[divan::bench(sample_count = 50)]
fn snapshot(bencher: divan::Bencher) {
    let m = mapped();
    bencher.bench_local(|| m.grid());
}

#[divan::bench(sample_count = 20)]
fn score_against_truth(bencher: divan::Bencher) {
    let (truth, grid) = (room_truth(), mapped().grid());
    bencher.bench_local(|| score(&grid, &truth, 0.1, [0.0, 0.0]));
}
