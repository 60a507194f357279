//! Recorded datasets through the estimator: Victoria Park (GTSAM's planar format) end to end,
//! mjslam's plain format, and clear errors for malformed files.

mod common;

use std::path::Path;
use std::process::Command;

use mjslam::geometry::Pose2;
use mjslam::log::dataset::{self, Event};
use mjslam::run::NoSink;
use mjslam::scenario::SlamSettings;
use mjslam::truth::{ObservationTruth, TrueMap};

/// The estimator over a dataset; returns it before `finish`.
fn run(data: &dataset::Dataset) -> mjslam::Estimator {
    let mut est = mjslam::Estimator::new(
        Pose2::default(),
        &SlamSettings::default(),
        &TrueMap::default(),
    );
    let mut odo = Pose2::default();
    est.on_odometry(0, None, odo, odo);
    for e in &data.events {
        match e {
            Event::Odometry(d) => {
                odo = odo.oplus(&Pose2::new(d.dx, d.dy, d.dtheta));
                est.on_odometry(d.stamp_ns, Some(d), odo, odo);
            }
            Event::Scan(s) => {
                let t = ObservationTruth {
                    stamp_ns: s.stamp_ns,
                    marks: vec![None; s.marks.len()],
                    lines: Vec::new(),
                };
                est.on_scan(s.stamp_ns, Some(s.clone()), None, t, &mut NoSink);
            }
        }
    }
    est
}

fn victoria_park() -> std::path::PathBuf {
    common::repo().join("../shared/data/victoria_park.txt")
}

#[test]
fn victoria_park_maps_every_tree_once_with_a_symmetric_psd_covariance() {
    let data = dataset::read(&victoria_park()).unwrap();
    let odometry = data
        .events
        .iter()
        .filter(|e| matches!(e, Event::Odometry(_)))
        .count();
    let sightings: usize = data
        .events
        .iter()
        .map(|e| match e {
            Event::Scan(s) => s.marks.len(),
            Event::Odometry(_) => 0,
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
    let o = Command::new(env!("CARGO_BIN_EXE_mjslam"))
        .args(["replay", "--dataset"])
        .arg(victoria_park())
        .arg("--out")
        .arg(&out)
        .args(["--linearization", "fej"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("151 features (0 landmarks mapped more than once)"),
        "{stdout}"
    );
    let map = std::fs::read_to_string(out.join("map.csv")).unwrap();
    assert_eq!(map.lines().count(), 1 + 151);
    let tum = mjslam::eval::tum::read_tum(&out.join("slam.tum")).unwrap();
    assert_eq!(tum.len(), 6969);
    let png = image::open(out.join("slam.png")).unwrap();
    assert_eq!((png.width(), png.height()), (1000, 1000));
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
            "positive diagonal",
        ),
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
}
