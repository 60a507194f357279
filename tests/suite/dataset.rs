//! Recorded datasets through the estimator: Victoria Park (GTSAM's planar format) end to end,
//! mjslam's plain format, and clear errors for malformed files.

use crate::common;

use std::path::Path;

use mjslam::geometry::Pose2;
use mjslam::replay::dataset::{filter, settings};
use mjslam::run::Event;
use mjslam::source::dataset;

/// The estimator over a dataset by the product's own path (`dataset::filter` with the
/// dataset settings `mjslam replay --dataset` uses); returns it before `finish`.
fn run(data: &dataset::Dataset) -> mjslam::Harness {
    filter(data, &settings(None), Path::new("the dataset"))
        .expect("the dataset filters")
        .estimator
}

fn victoria_park() -> std::path::PathBuf {
    common::repo().join("data/victoria_park.txt")
}

#[test]
fn victoria_park_maps_every_tree_once_with_a_symmetric_psd_covariance() {
    let data = dataset::read(&victoria_park()).unwrap();
    let odometry = data
        .events
        .iter()
        .filter(|e| matches!(e, Event::Odometry(o) if o.delta.is_some()))
        .count();
    let sightings: usize = data
        .events
        .iter()
        .map(|e| match e {
            Event::Marks(s) => s.marks.len(),
            _ => 0,
        })
        .sum();
    // What the file holds (data/README.md): 6968 odometry records, 3640 sightings of 151 trees.
    assert_eq!(
        (odometry, sightings, data.landmarks.len()),
        (6968, 3640, 151)
    );
    let est = run(&data);
    let p = est.slam().ekf().covariance().clone_owned();
    assert_eq!(p.nrows(), 3 + 2 * 151);
    assert!(p.iter().all(|v| v.is_finite()));
    assert_eq!((&p - p.transpose()).abs().max(), 0.0, "P is symmetric");
    let least = p.clone().symmetric_eigenvalues().min();
    assert!(
        least > 0.0,
        "P is positive definite: least eigenvalue {least:e}"
    );
    let rec = est.finish();
    assert_eq!(
        rec.slam.len(),
        6969,
        "one pose per odometry record, and the start"
    );
    let mut labels: Vec<&str> = rec
        .final_map()
        .iter()
        .filter_map(|f| f.label.as_deref())
        .collect();
    labels.sort_unstable();
    let n = labels.len();
    labels.dedup();
    assert_eq!((n, labels.len()), (151, 151), "every tree once");
    assert!(
        rec.slam
            .iter()
            .all(|p| p.x.is_finite() && p.y.is_finite() && p.theta.is_finite())
    );
}

#[test]
fn replay_dataset_writes_map_trajectories_and_figure() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("vp");
    let o = common::mjslam()
        .args(["replay", "--dataset"])
        .arg(victoria_park())
        .arg("--out")
        .arg(&out)
        .args(["--linearization", "fej", "--batch", "--huber", "3"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    common::assert_ok(&o);
    assert!(
        stdout.contains("151 features (0 landmarks mapped more than once)"),
        "{stdout}"
    );
    // The batch solution of the same data: every tree, and the whole trajectory.
    assert!(
        stdout.contains("EKF map vs batch     151 landmarks"),
        "{stdout}"
    );
    let batch = std::fs::read_to_string(out.join("batch_map.csv")).unwrap();
    assert_eq!(batch.lines().count(), 1 + 151);
    let batch_tum = mjslam::eval::tum::read_tum(&out.join("batch.tum")).unwrap();
    assert_eq!(batch_tum.len(), 6969);
    let map = std::fs::read_to_string(out.join("map.csv")).unwrap();
    assert_eq!(map.lines().count(), 1 + 151);
    let tum = mjslam::eval::tum::read_tum(&out.join("slam.tum")).unwrap();
    assert_eq!(tum.len(), 6969);
    let png = image::open(out.join("slam.png")).unwrap();
    assert_eq!((png.width(), png.height()), (1000, 1000));
}

/// `slam.tum` holds each pose after its sightings' update, not the prediction before it: an
/// increment 0.1 m too long with a loose covariance, then a precise sighting of a known tree,
/// puts the second pose back within 1 cm of where it is (the prediction is 0.1 m off).
#[test]
fn a_dataset_replay_writes_the_updated_poses() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("mine.txt");
    // The tree at (3, 0.5): seen from (0.5, 0) after an exact increment, then from (1, 0) after
    // one that claims 0.6 m.
    let sighting = |x: f64| {
        let (dx, dy) = (3.0 - x, 0.5f64);
        (dx.hypot(dy), dy.atan2(dx))
    };
    let (r1, b1) = sighting(0.5);
    let (r2, b2) = sighting(1.0);
    std::fs::write(
        &data,
        format!(
            "# mjslam dataset 1\nODOM 1 0.5 0 0  1e-8 0 0 1e-8 0 1e-8\nRB 1 {r1} {b1} 1e-8 0 1e-8 tree\n\
             ODOM 2 0.6 0 0  0.09 0 0 1e-8 0 1e-8\nRB 2 {r2} {b2} 1e-8 0 1e-8 tree\n"
        ),
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = common::mjslam()
        .args(["replay", "--dataset"])
        .arg(&data)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    common::assert_ok(&o);
    let tum = mjslam::eval::tum::read_tum(&out.join("slam.tum")).unwrap();
    let (t, last) = tum.last().copied().unwrap();
    assert!((t - 2.0).abs() < 1e-9, "{tum:?}");
    assert!(
        (last.x - 1.0).abs() < 0.01 && last.y.abs() < 0.01,
        "{last:?}"
    );
    let odometry = mjslam::eval::tum::read_tum(&out.join("odometry.tum")).unwrap();
    assert!(
        (odometry.last().unwrap().1.x - 1.1).abs() < 1e-9,
        "{odometry:?}"
    );
}

#[test]
fn mjslam_format_maps_a_landmark_where_it_is() {
    // Straight ahead at 0.5 m a step, a landmark at (4, 1) seen with exact ranges and bearings
    // and a small stated noise: it is mapped within 1 mm of where it is.
    let mut text = String::from("# mjslam dataset 1\n");
    let mut pose = Pose2::default();
    for k in 1..=6 {
        pose = pose.oplus(&Pose2::new(0.5, 0.0, 0.0));
        text += &format!("ODOM {k} 0.5 0 0  1e-6 0 0 1e-6 0 1e-8\n");
        let (dx, dy) = (4.0 - pose.x, 1.0 - pose.y);
        text += &format!(
            "RB {k} {} {} 1e-4 0 1e-6 tree\n",
            dx.hypot(dy),
            dy.atan2(dx)
        );
    }
    let data = dataset::parse(&text, Path::new("mine.txt")).unwrap();
    assert_eq!(data.landmarks.len(), 1);
    let rec = run(&data).finish();
    let m = &rec.final_map()[0];
    assert_eq!(m.label.as_deref(), Some("tree"));
    assert!(
        (m.mean[0] - 4.0).hypot(m.mean[1] - 1.0) < 1e-3,
        "{:?}",
        m.mean
    );
}

#[test]
fn malformed_datasets_are_one_line_errors_naming_file_and_line() {
    for (text, expect) in [
        (
            "ODOMETRY 0 1 0.1 0 0 0.0001 0 0 4e-06 0 4e-06\nODOMETRY 1 2 0.1 nan 0 0.0001 0 0 4e-06 0 4e-06\n",
            "bad.txt:2",
        ),
        (
            "ODOMETRY 0 1 0.1 0 0 0.0001 0.5 0.5 4e-06 0 4e-06\n",
            "unrecognized covariance layout",
        ),
        ("LANDMARK 3 5 1 2 0.4 0 0.4\n", "latest pose 0"),
        ("FOO 1 2\n", "expected ODOMETRY, LANDMARK or BR"),
        (
            "# mjslam dataset 1\nODOM 1 0.1 0 0 1 0 0 1 0 1\nRB 0.5 1 0 1 0 1\n",
            "do not decrease",
        ),
        (
            "# mjslam dataset 1\nRB 1 2 0 -1 0 1 a\n",
            "covariance: expected a symmetric positive-definite",
        ),
        (
            "# mjslam dataset 1\nRB 1 2 0 1 2 1 a\n",
            "covariance: expected a symmetric positive-definite",
        ),
        (
            "# mjslam dataset 1\nODOM 1 1e308 0 0 1 0 0 1 0 1\n",
            "bad.txt:2: `ODOM 1 1e308 0 0 1 0 0 1 0 1`: dx: expected a number within ±100.0 m, found 1e308",
        ),
        (
            "# mjslam dataset 1\nRB 1 3e5 0 1 0 1 a\n",
            "range: expected a number in [0, 1000.0] m, found 300000.0",
        ),
        (
            "ODOMETRY 0 1 0.1 0 -7e99 0.0001 0 0 4e-06 0 4e-06\n",
            "dtheta: expected",
        ),
        ("BR 0 5 0.1 1e300 0.1 0.1\n", "bad.txt:1"),
        ("", "no ODOMETRY"),
    ] {
        let e = dataset::parse(text, Path::new("bad.txt")).unwrap_err();
        let msg = format!("{e:#}");
        assert!(
            msg.contains(expect) && msg.contains("bad.txt"),
            "{text:?}: {msg}"
        );
        assert_eq!(msg.lines().count(), 1, "{msg}");
    }
    // The error is typed: the file, the line and the field a program can act on.
    let e = dataset::parse(
        "# mjslam dataset 1\nODOM 1 0.1 0 0 1 0 0 1 0 1\nODOM 2 1e308 0 0 1 0 0 1 0 1\n",
        Path::new("bad.txt"),
    )
    .unwrap_err();
    assert_eq!(e.file, Path::new("bad.txt"));
    assert!(
        matches!(&e.place, mjslam::source::Place::Line { number: 3, text } if text.starts_with("ODOM 2 1e308")),
        "{:?}",
        e.place
    );
    assert!(
        matches!(&*e.problem, mjslam::source::Problem::Invalid(i) if i.field == "dx" && i.found == "1e308"),
        "{:?}",
        e.problem
    );
    let missing = dataset::read(Path::new("no/such/dataset.txt")).unwrap_err();
    assert!(
        matches!(&*missing.problem, mjslam::source::Problem::Read(io) if io.kind() == std::io::ErrorKind::NotFound)
            && missing.to_string().starts_with("no/such/dataset.txt: "),
        "{missing}"
    );
}

/// Landmarks of the synthetic datasets below: 12 round the origin at 16 and 24 m.
fn circle_marks() -> Vec<(f64, f64)> {
    (0..12)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 12.0;
            let r = if i % 2 == 0 { 16.0 } else { 24.0 };
            (r * a.cos(), r * a.sin())
        })
        .collect()
}

/// A robot on a 20 m circle (400 increments of 0.3 m) past [`circle_marks`], sighted within
/// 8 m, drawn from the stated noise (seeded); with `outliers`, every 50th sighting is 5 m off
/// in range (50 σ). Returns the start, the increments and the scans.
fn circle_dataset(
    seed: u64,
    outliers: bool,
) -> (
    Pose2,
    Vec<mjslam::msg::OdometryDelta>,
    Vec<mjslam::msg::PointScan>,
) {
    use mjslam::msg::{OdometryDelta, PointObs, PointScan};
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let marks = circle_marks();
    let (sx, sy, st, sr, sb) = (0.02, 0.01, 0.005, 0.1, 0.01);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let n01 = Normal::new(0.0, 1.0).unwrap();
    let step = Pose2::new(0.3, 0.0, 0.3 / 20.0);
    let mut truth = Pose2::new(20.0, 0.0, std::f64::consts::FRAC_PI_2);
    let start = truth;
    let (mut odo, mut scans) = (Vec::new(), Vec::new());
    let mut sightings = 0usize;
    for k in 0..400u64 {
        truth = truth.oplus(&step);
        odo.push(OdometryDelta {
            start_ns: k,
            stamp_ns: k + 1,
            dx: step.x + sx * n01.sample(&mut rng),
            dy: step.y + sy * n01.sample(&mut rng),
            dtheta: step.theta + st * n01.sample(&mut rng),
            covariance: [
                [sx * sx, 0.0, 0.0],
                [0.0, sy * sy, 0.0],
                [0.0, 0.0, st * st],
            ],
        });
        let mut obs = Vec::new();
        for (j, m) in marks.iter().enumerate() {
            let (dx, dy) = (m.0 - truth.x, m.1 - truth.y);
            let range = dx.hypot(dy);
            if range < 8.0 {
                sightings += 1;
                let gross = if outliers && sightings.is_multiple_of(50) {
                    5.0
                } else {
                    0.0
                };
                obs.push(PointObs {
                    range: range + gross + sr * n01.sample(&mut rng),
                    bearing: mjslam::geometry::wrap_angle(
                        dy.atan2(dx) - truth.theta + sb * n01.sample(&mut rng),
                    ),
                    covariance: [[sr * sr, 0.0], [0.0, sb * sb]],
                    id: Some(format!("l{j}")),
                    shared: None,
                    radius_gain: None,
                });
            }
        }
        scans.push(PointScan {
            stamp_ns: k + 1,
            sensor: Pose2::default(),
            marks: obs,
        });
    }
    (start, odo, scans)
}

fn inputs<'a>(
    odo: &'a [mjslam::msg::OdometryDelta],
    scans: &'a [mjslam::msg::PointScan],
) -> Vec<mjslam::slam::batch::Input<'a>> {
    use mjslam::slam::batch::Input;
    odo.iter()
        .zip(scans)
        .flat_map(|(o, s)| [Input::Odometry(o), Input::Scan(s)])
        .collect()
}

/// The batch least squares on data drawn from its own noise model ([`circle_dataset`]). Over 20
/// seeded datasets the cost at the solution is χ² with its degrees of freedom (mean of cost/dof
/// within 3% of 1), and the solved landmarks lie within their own covariance of the truth
/// (landmark ANEES inside its 95% band for 240 values of 2 dof).
#[test]
fn batch_least_squares_is_consistent_on_its_own_noise_model() {
    let marks = circle_marks();
    let (mut cost_ratio, mut nees, mut count) = (0.0, 0.0, 0usize);
    for seed in 0..20u64 {
        let (start, odo, scans) = circle_dataset(seed, false);
        let sol = mjslam::slam::batch::solve(start, &inputs(&odo, &scans)).expect("solvable");
        assert!(
            sol.iterations < 20 && sol.stop == mjslam::slam::batch::Stop::Converged,
            "seed {seed}: {} after {} iterations",
            sol.stop,
            sol.iterations
        );
        cost_ratio += sol.cost / sol.dof as f64 / 20.0;
        for (id, (m, c)) in &sol.landmarks {
            let j: usize = id[1..].parse().unwrap();
            let e = nalgebra::Vector2::new(m.x - marks[j].0, m.y - marks[j].1);
            nees += (e.transpose() * c.try_inverse().unwrap() * e)[(0, 0)];
            count += 1;
        }
    }
    // Measured (2026-12-22, Levenberg–Marquardt): cost/dof 0.992, landmark ANEES 1.95 over
    // 240; 4–5 iterations, every one converged.
    assert!((cost_ratio - 1.0).abs() < 0.03, "cost / dof {cost_ratio}");
    let anees = nees / count as f64;
    let (lo, hi) = mjslam::eval::consistency::band(2, count, 0.95);
    assert!(
        (lo..=hi).contains(&anees),
        "landmark ANEES {anees} outside [{lo}, {hi}]"
    );
}

/// With gross outliers (every 50th sighting 5 m off in range, the noise otherwise the same
/// draws), the Huber cost keeps the map where the clean data put it, while plain least squares
/// is pulled off: over 10 seeded datasets, the RMS distance of the landmarks from the clean
/// solution's is under a third of least squares' with Huber (k = 3).
#[test]
fn huber_batch_resists_gross_outliers() {
    use mjslam::slam::batch::{Solution, solve, solve_robust};
    let apart = |a: &Solution, b: &Solution| {
        let s: f64 = a
            .landmarks
            .iter()
            .map(|(id, (m, _))| (m - b.landmarks[id].0).norm_squared())
            .sum();
        (s / a.landmarks.len() as f64).sqrt()
    };
    let (mut plain, mut robust) = (0.0, 0.0);
    for seed in 0..10u64 {
        let (start, odo, scans) = circle_dataset(seed, false);
        let clean = solve(start, &inputs(&odo, &scans)).expect("solvable");
        let (start, odo, scans) = circle_dataset(seed, true);
        let input = inputs(&odo, &scans);
        plain += apart(&solve(start, &input).expect("solvable"), &clean) / 10.0;
        robust += apart(
            &solve_robust(start, &input, Some(3.0)).expect("solvable"),
            &clean,
        ) / 10.0;
    }
    // Measured (2026-12-15): 0.084 m with Huber, 0.943 m with least squares.
    assert!(
        robust < plain / 3.0,
        "Huber {robust} m vs least squares {plain} m"
    );
}
