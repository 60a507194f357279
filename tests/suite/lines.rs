//! Line extraction on MuJoCo ray-cast scans of known walls: every long enough visible face found
//! once and accurately, no segment across two walls, degenerate scans handled, and a covariance
//! that matches the scatter of the fit over many noisy scans.

use crate::common;

use mjslam::geometry::{Pose2, wrap_angle};
use mjslam::hw::lidar::Lidar;
use mjslam::msg::{LaserScan, WheelCommand};
use mjslam::noise::rng as noise_rng;
use mjslam::perception::lines::LineExtractor;
use mjslam::scenario::{self, Perturbation};
use mjslam::sim::World;
use mjslam::truth::TrueFace;

fn settle(world: &mut World) {
    world.set_command(WheelCommand::default());
    for _ in 0..100 {
        world.step();
    }
}

/// The sensor's world pose.
fn sensor_pose(world: &World) -> Pose2 {
    let robot = common::robot();
    world.truth().pose.oplus(&Pose2::new(
        robot.lidar_position[0],
        robot.lidar_position[1],
        robot.lidar_yaw,
    ))
}

/// A face in the sensor frame: (ρ, α) normalized, and its end points.
type SensorFace = (f64, f64, [f64; 2], [f64; 2]);

fn face_in_sensor(face: &TrueFace, s: &Pose2) -> SensorFace {
    let (face_rho, face_phi) = face.line();
    let (sp, cp) = face_phi.sin_cos();
    let rho = face_rho - (s.x * cp + s.y * sp);
    let (rho, alpha, _) = mjslam::geometry::normalize_line(rho, face_phi - s.theta);
    let (inv, _) = s.inverse();
    (
        rho,
        alpha,
        inv.transform_point(face.start),
        inv.transform_point(face.end),
    )
}

fn dist_point_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

#[test]
fn office_walls_found_once_accurately_and_never_bridged() {
    let robot = common::robot();
    let s = common::scenario("office.toml");
    let lidar_cfg = scenario::Lidar::default(); // noise off
    let line_cfg = scenario::Lines::default();
    let extractor = LineExtractor::new(&line_cfg, &lidar_cfg);
    let mut checked = 0;
    for start in [
        Pose2::new(-5.0, 0.0, 0.0),
        Pose2::new(0.0, 0.0, 1.0),
        Pose2::new(3.0, 2.7, -2.0),
        Pose2::new(-3.0, 2.7, 0.4),
        Pose2::new(0.0, -2.5, 3.1),
        Pose2::new(3.5, -2.5, -3.1),
    ] {
        let mut world = World::load(
            &s.world_path,
            &robot,
            &Perturbation::default(),
            0.002,
            start,
        )
        .unwrap();
        settle(&mut world);
        let mut lidar = Lidar::new(&lidar_cfg, noise_rng(0, mjslam::noise::Stream::Lidar));
        let hits = world.cast_rays(lidar.bearings(), lidar.max_range());
        let scan = lidar.read(world.time_ns(), &hits);
        let segments = extractor.extract(&scan);
        let sp = sensor_pose(&world);
        let faces: Vec<(TrueFace, SensorFace)> = world
            .wall_faces()
            .into_iter()
            .map(|(_, f)| {
                let fs = face_in_sensor(&f, &sp);
                (f, fs)
            })
            .collect();
        // The face each return lies on.
        let on_face = |i: usize| -> Option<usize> {
            let r = scan.ranges[i];
            if !r.is_finite() {
                return None;
            }
            let p = [r * scan.angle(i).cos(), r * scan.angle(i).sin()];
            faces
                .iter()
                .position(|(_, (_, _, a, b))| dist_point_segment(p, *a, *b) < 1e-3)
        };
        // No segment bridges two walls: both its ends lie on one face.
        for seg in &segments {
            let host = faces.iter().position(|(_, (_, _, a, b))| {
                dist_point_segment(seg.obs.start, *a, *b) < 0.02
                    && dist_point_segment(seg.obs.end, *a, *b) < 0.02
            });
            assert!(
                host.is_some(),
                "from {start:?}: segment {:?}–{:?} lies on no single face",
                seg.obs.start,
                seg.obs.end
            );
        }
        // Every visible stretch of a face, long and dense enough, is found once, accurately.
        let n = scan.ranges.len();
        let labels: Vec<Option<usize>> = (0..n).map(on_face).collect();
        let mut i = 0;
        while i < n {
            let Some(f) = labels[i] else {
                i += 1;
                continue;
            };
            let mut j = i;
            while j + 1 < n && labels[j + 1] == Some(f) {
                j += 1;
            }
            let pt = |k: usize| {
                let r = scan.ranges[k];
                [r * scan.angle(k).cos(), r * scan.angle(k).sin()]
            };
            let span = (pt(j)[0] - pt(i)[0]).hypot(pt(j)[1] - pt(i)[1]);
            let dense = (i..j).all(|k| {
                let (a, b) = (pt(k), pt(k + 1));
                (a[0] - b[0]).hypot(a[1] - b[1]) < 0.5 * line_cfg.range_gap
            });
            let count = j - i + 1;
            // Stretches that touch the scan's seam at ±π are skipped (split by the beam order).
            if dense
                && i > 0
                && j < n - 1
                && count >= line_cfg.min_points as usize + 4
                && span > line_cfg.min_length + 0.2
            {
                let (_, (rho, alpha, _, _)) = &faces[f];
                let matching: Vec<_> = segments
                    .iter()
                    .filter(|seg| {
                        seg.beams.iter().filter(|&&b| (i..=j).contains(&b)).count() > count / 2
                    })
                    .collect();
                assert_eq!(
                    matching.len(),
                    1,
                    "from {start:?}: face {} (beams {i}–{j}) found {} times",
                    faces[f].0.name,
                    matching.len()
                );
                let o = &matching[0].obs;
                assert!(
                    (o.rho - rho).abs() < 0.005,
                    "from {start:?}: {} ρ {} vs {rho}",
                    faces[f].0.name,
                    o.rho
                );
                assert!(
                    wrap_angle(o.alpha - alpha).abs() < 0.2f64.to_radians(),
                    "from {start:?}: {} α {} vs {alpha}",
                    faces[f].0.name,
                    o.alpha
                );
                checked += 1;
            }
            i = j + 1;
        }
    }
    assert!(checked >= 15, "only {checked} faces checked");
}

#[test]
fn degenerate_scans_give_no_lines() {
    let extractor = LineExtractor::new(&scenario::Lines::default(), &scenario::Lidar::default());
    let scan = |ranges: Vec<f64>| LaserScan {
        stamp_ns: 0,
        angle_min: -std::f64::consts::PI,
        angle_increment: std::f64::consts::TAU / ranges.len().max(1) as f64,
        range_min: 0.05,
        range_max: 8.0,
        ranges,
        time_increment: 0.0,
        scan_time: 0.0,
        angles: None,
    };
    assert!(extractor.extract(&scan(vec![])).is_empty());
    assert!(
        extractor
            .extract(&scan(vec![f64::INFINITY; 360]))
            .is_empty()
    );
    assert!(extractor.extract(&scan(vec![f64::NAN; 360])).is_empty());
    // A single return, and all returns at one point.
    let mut one = vec![f64::INFINITY; 360];
    one[10] = 2.0;
    assert!(extractor.extract(&scan(one)).is_empty());
}

/// One wall, x = 2 (its face towards the robot), 6 m long.
const ONE_WALL: &str = include_str!("../worlds/one_wall.xml");

#[test]
fn extraction_covariance_matches_the_scatter_of_500_scans() {
    let robot = common::robot();
    let (_dir, path) = common::temp_file("one_wall.xml", ONE_WALL);
    let mut world = World::load(
        &path,
        &robot,
        &Perturbation::default(),
        0.002,
        Pose2::new(0.0, 0.0, 0.3),
    )
    .unwrap();
    settle(&mut world);
    let lidar_cfg = scenario::Lidar {
        range_noise_std: 0.01,
        ..scenario::Lidar::default()
    };
    // Floors off: this checks the propagation itself.
    let line_cfg = scenario::Lines {
        rho_std: 1e-9,
        alpha_std: 1e-9,
        ..scenario::Lines::default()
    };
    let extractor = LineExtractor::new(&line_cfg, &lidar_cfg);
    let mut lidar = Lidar::new(&lidar_cfg, noise_rng(11, mjslam::noise::Stream::Lidar));
    let hits = world.cast_rays(lidar.bearings(), lidar.max_range());
    let (mut fits, mut predicted) = (Vec::new(), [0.0; 2]);
    for _ in 0..500 {
        let scan = lidar.read(0, &hits);
        let segs = extractor.extract(&scan);
        assert_eq!(segs.len(), 1, "one wall, one line");
        let o = &segs[0].obs;
        fits.push([o.rho, o.alpha]);
        predicted[0] += o.covariance[0][0] / 500.0;
        predicted[1] += o.covariance[1][1] / 500.0;
    }
    for k in 0..2 {
        let mean = fits.iter().map(|f| f[k]).sum::<f64>() / 500.0;
        let var = fits.iter().map(|f| (f[k] - mean).powi(2)).sum::<f64>() / 499.0;
        let ratio = var / predicted[k];
        eprintln!("{}: empirical/predicted variance {ratio:.3}", ["ρ", "α"][k]);
        assert!(
            (0.8..=1.2).contains(&ratio),
            "{}: empirical variance {var:e}, predicted {:e} (ratio {ratio:.3})",
            ["ρ", "α"][k],
            predicted[k]
        );
    }
}

#[test]
fn the_residual_test_keeps_straight_walls_and_drops_bent_ones() {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let lidar = scenario::Lidar {
        range_noise_std: 0.01,
        ..scenario::Lidar::default()
    };
    let tested = scenario::Lines {
        residual_confidence: 0.99,
        ..scenario::Lines::default()
    };
    let (with, without) = (
        LineExtractor::new(&tested, &lidar),
        LineExtractor::new(&scenario::Lines::default(), &lidar),
    );
    // Beams over ±30° at a wall x = 2 + bow·|y| (a 4 cm bow over ±1.15 m stays under the 6 cm
    // split distance, so it comes out as one segment), 1 cm range noise, 200 seeded scans each.
    let scans = |bow: f64, seed: u64| -> Vec<LaserScan> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 0.01).unwrap();
        (0..200)
            .map(|_| {
                let n = 360;
                let inc = std::f64::consts::TAU / n as f64;
                let ranges = (0..n)
                    .map(|i| {
                        let a = -std::f64::consts::PI + i as f64 * inc;
                        if a.abs() > 30f64.to_radians() {
                            return f64::INFINITY;
                        }
                        // Intersect the beam with x = 2 + bow |y| (y = x tan a).
                        let t = a.tan().abs();
                        let x = 2.0 / (1.0 - bow * t);
                        x / a.cos() + noise.sample(&mut rng)
                    })
                    .collect();
                LaserScan {
                    stamp_ns: 0,
                    angle_min: -std::f64::consts::PI,
                    angle_increment: inc,
                    range_min: 0.05,
                    range_max: 8.0,
                    ranges,
                    time_increment: 0.0,
                    scan_time: 0.0,
                    angles: None,
                }
            })
            .collect()
    };
    let kept = |x: &LineExtractor, scans: &[LaserScan]| {
        scans.iter().filter(|s| x.extract(s).len() == 1).count()
    };
    let straight = scans(0.0, 1);
    let bent = scans(0.035, 2);
    assert_eq!(kept(&without, &straight), 200);
    assert_eq!(
        kept(&without, &bent),
        200,
        "the bow is under the split distance"
    );
    // At 99% a straight wall fails 1% of the time: keep at least 96% (binomial, p ≈ 1e-3).
    let k = kept(&with, &straight);
    assert!(k >= 192, "straight walls kept {k}/200");
    let b = kept(&with, &bent);
    assert!(b <= 20, "bent walls kept {b}/200");
}
