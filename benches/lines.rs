//! Line extraction time per scan (360 and 1080 beams, the office seen from its corridor) and
//! one SLAM line step (association, updates, fusion check) against maps of 50 and 200 lines.
//!
//! `cargo bench --bench lines`.

use std::path::PathBuf;

use mjslam::geometry::FeatureKind;
use mjslam::geometry::Pose2;
use mjslam::hw::lidar::Lidar;
use mjslam::msg::{LaserScan, LineObs, LineScan, WheelCommand};
use mjslam::noise::rng as noise_rng;
use mjslam::perception::lines::LineExtractor;
use mjslam::robot::RobotDescription;
use mjslam::scenario::{self, Perturbation};
use mjslam::sim::World;
use mjslam::slam::{Slam, line};
use nalgebra::Vector2;

fn main() {
    divan::main();
}

fn office_scan(beams: u32) -> (LaserScan, scenario::Lidar) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let robot = RobotDescription::load(&root.join("models/diffbot.urdf")).expect("robot");
    let mut world = World::load(
        &root.join("models/worlds/office.xml"),
        &robot,
        &Perturbation::default(),
        0.002,
        Pose2::new(-3.0, 0.0, 0.3),
    )
    .expect("world");
    world.set_command(WheelCommand::default());
    world.step();
    let cfg = scenario::Lidar {
        beams,
        range_noise_std: 0.01,
        dropout_probability: 0.01,
        ..scenario::Lidar::default()
    };
    let mut lidar = Lidar::new(&cfg, noise_rng(1, mjslam::noise::Stream::Lidar));
    let hits = world.cast_rays(lidar.bearings(), lidar.max_range());
    (lidar.read(0, &hits), cfg)
}

#[divan::bench(args = [360, 1080], sample_count = 50)]
fn extract_lines_per_scan(bencher: divan::Bencher, beams: u32) {
    let (scan, cfg) = office_scan(beams);
    let extractor = LineExtractor::new(&scenario::Lines::default(), &cfg);
    assert!(!extractor.extract(&scan).is_empty());
    bencher.bench_local(|| extractor.extract(divan::black_box(&scan)));
}

fn slam_cfg() -> scenario::SlamSettings {
    scenario::SlamSettings {
        features: vec![FeatureKind::Line],
        line_min_observations: 0,
        ..scenario::SlamSettings::default()
    }
}

/// Lines spread in direction and distance so that none gates with another.
fn world_line(k: usize, n: usize) -> Vector2<f64> {
    let phi = -3.1 + 6.2 * k as f64 / n as f64;
    Vector2::new(1.0 + 9.0 * ((k * 7) % n) as f64 / n as f64, phi)
}

fn scan_of(slam: &Slam, lines: &[Vector2<f64>], stamp_ns: u64) -> LineScan {
    let sensor = Pose2::default();
    LineScan {
        stamp_ns,
        sensor,
        lines: lines
            .iter()
            .map(|l| {
                let (z, _, _) = line::observe(&slam.pose(), &sensor, l);
                LineObs {
                    rho: z.x,
                    alpha: z.y,
                    covariance: [[1e-4, 0.0], [0.0, 1e-5]],
                    start: [0.0, 0.0],
                    end: [0.0, 1.0],
                    shared: None,
                }
            })
            .collect(),
    }
}

#[divan::bench(args = [50, 200], sample_count = 30)]
fn slam_line_step(bencher: divan::Bencher, n: usize) {
    let mut slam = Slam::new(Pose2::default(), mjslam::harness::params(&slam_cfg()));
    let all: Vec<Vector2<f64>> = (0..n).map(|k| world_line(k, n)).collect();
    for (t, chunk) in all.chunks(10).enumerate() {
        let scan = scan_of(&slam, chunk, t as u64 * 100_000_000);
        slam.observe_lines(&scan);
    }
    assert_eq!(slam.ekf().features().len(), n, "every line mapped once");
    // A step that sees 8 of the mapped lines again.
    let seen: Vec<Vector2<f64>> = (0..8).map(|k| all[k * n / 8]).collect();
    let scan = scan_of(&slam, &seen, 1_000_000_000_000);
    bencher
        .with_inputs(|| slam.clone())
        .bench_local_refs(|s| s.observe_lines(&scan));
}
