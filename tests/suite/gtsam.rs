//! GTSAM as the oracle of the batch least squares (issue 34): Victoria Park solved by GTSAM
//! 4.3.0's Levenberg–Marquardt (PyPI `gtsam`, pinned in scripts/requirements-test.txt, its
//! graph built by its own loader `load2D`) and by `mjslam replay --dataset … --batch`.

use std::collections::BTreeMap;

use mjslam::geometry::Pose2;
use mjslam::slam::batch::Problem;
use mjslam::source::dataset;
use nalgebra::Vector2;

use crate::common;

/// A map.csv's points by label (its layout: `mjslam::outputs`).
fn read_map(path: &std::path::Path) -> BTreeMap<String, Vector2<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("kind,uid,label,x_or_rho,y_or_phi,cov_00,cov_01,cov_11,observations,confirmed")
    );
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f[0], "point", "{l}");
            (
                f[2].to_owned(),
                Vector2::new(f[3].parse().unwrap(), f[4].parse().unwrap()),
            )
        })
        .collect()
}

fn read_poses(path: &std::path::Path) -> Vec<Pose2> {
    mjslam::eval::tum::read_tum(path)
        .unwrap()
        .into_iter()
        .map(|(_, p)| p)
        .collect()
}

fn number(line: &str, after: &str) -> f64 {
    let rest = &line[line
        .find(after)
        .unwrap_or_else(|| panic!("{after:?} in {line}"))
        + after.len()..];
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .unwrap_or(rest.len());
    rest[..end]
        .parse()
        .unwrap_or_else(|_| panic!("a number after {after:?} in {line}"))
}

/// The same problem, the same optimum, and the filter held to it:
/// - mjslam's cost function (F, χ²) equals twice GTSAM's graph error to 1e-9 relative, at the
///   filter's estimate (far from the optimum: error 1.3e7) and at GTSAM's solution;
/// - mjslam's solution from the filter's estimate has GTSAM's optimal error to 1e-6 relative,
///   by either cost function, and its landmarks are within 1 cm RMS of GTSAM's;
/// - the start from dead reckoning does not reach that optimum in 100 iterations (nor does
///   GTSAM's from there: error 1.05e5), and the summary says so;
/// - the filter (the observability-constrained EKF, the dataset default) against the optimum,
///   computed by the oracle script (numpy, not mjslam): measured 2026-12-22 at 1.467 m RMS,
///   0.963 m after a rigid alignment, 140 of the optimum's 151 trees (93%) inside its own 95%
///   ellipses (issue 34's target: ≤ 2 m, ≥ 80%), held to ±0.05 m and ±3 trees, and printed
///   so by the summary.
#[test]
fn victoria_park_batch_reaches_gtsams_optimum_and_the_filter_is_held_to_it() {
    let vp = common::repo().join("data/victoria_park.txt");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path();
    let o = common::mjslam()
        .args(["replay", "--dataset"])
        .arg(&vp)
        .arg("--batch")
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    common::assert_ok(&o);
    let g = common::python(
        "gtsam_batch.py",
        &[
            &vp,
            &out.join("slam.tum"),
            &out.join("map.csv"),
            &out.join("batch.tum"),
            &out.join("batch_map.csv"),
        ],
    );
    assert_eq!(g["gtsam"], "4.3.0");
    let error = g["error"].as_f64().unwrap();
    assert_eq!(g["constraint_error"].as_f64(), Some(0.0), "x0 held");

    let data = dataset::read(&vp).unwrap();
    let inputs = mjslam::replay::dataset::batch_inputs(&data.events);
    let problem = Problem::new(Pose2::default(), &inputs).unwrap();
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs();

    // The same function, far from the optimum and at it.
    let start = 0.5
        * problem
            .cost(
                &read_poses(&out.join("slam.tum")),
                &read_map(&out.join("map.csv")),
            )
            .unwrap();
    let initial = g["initial_error"].as_f64().unwrap();
    assert!(
        initial > 1e6,
        "the filter's estimate is far from the optimum: {initial}"
    );
    assert!(
        rel(start, initial) < 1e-9,
        "at the filter's estimate: ours {start}, GTSAM {initial}"
    );
    let gtsam_poses: Vec<Pose2> = g["poses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            let v: Vec<f64> = p
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            Pose2::new(v[0], v[1], v[2])
        })
        .collect();
    let gtsam_landmarks: BTreeMap<String, Vector2<f64>> = g["landmarks"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(id, m)| {
            (
                id.clone(),
                Vector2::new(m[0].as_f64().unwrap(), m[1].as_f64().unwrap()),
            )
        })
        .collect();
    assert_eq!((gtsam_poses.len(), gtsam_landmarks.len()), (6969, 151));
    let at_gtsam = 0.5 * problem.cost(&gtsam_poses, &gtsam_landmarks).unwrap();
    assert!(
        rel(at_gtsam, error) < 1e-9,
        "at GTSAM's solution: ours {at_gtsam}, GTSAM {error}"
    );

    // Our solution: GTSAM's optimum.
    let ours_landmarks = read_map(&out.join("batch_map.csv"));
    let ours = 0.5
        * problem
            .cost(&read_poses(&out.join("batch.tum")), &ours_landmarks)
            .unwrap();
    let gtsam_at_ours = g["error_at_ours"].as_f64().unwrap();
    assert!(
        rel(ours, error) < 1e-6,
        "ours {ours} vs GTSAM's optimum {error}"
    );
    assert!(
        rel(gtsam_at_ours, error) < 1e-6,
        "GTSAM's error at ours {gtsam_at_ours} vs {error}"
    );
    let rms = (gtsam_landmarks
        .iter()
        .map(|(id, m)| (ours_landmarks[id] - m).norm_squared())
        .sum::<f64>()
        / 151.0)
        .sqrt();
    assert!(rms < 0.01, "landmarks {rms} m RMS from GTSAM's");

    // The two starts, as the summary reports them.
    let line = |start: &str| {
        stdout
            .lines()
            .find(|l| l.starts_with("batch least squares") && l.contains(start))
            .unwrap_or_else(|| panic!("a batch line {start:?} in {stdout}"))
            .to_owned()
    };
    let filter = line("from the filter's estimate");
    assert!(filter.contains("estimate: converged after"), "{filter}");
    assert!(
        rel(number(&filter, "cost ") / 2.0, error) < 1e-4,
        "{filter}"
    );
    let dr = line("from dead reckoning");
    assert!(dr.contains("dead reckoning: not converged"), "{dr}");
    assert!(number(&dr, "cost ") > 10.0 * 2.0 * error, "{dr}");

    // The filter against the optimum.
    let f = &g["filter_vs_optimum"];
    let (frms, faligned, inside) = (
        f["rms"].as_f64().unwrap(),
        f["rms_aligned"].as_f64().unwrap(),
        f["inside_own_95"].as_f64().unwrap() * 151.0,
    );
    assert!((frms - 1.467).abs() < 0.05, "RMS {frms} m");
    assert!((faligned - 0.963).abs() < 0.05, "aligned {faligned} m");
    assert!((inside - 140.0).abs() <= 3.0, "{inside} of 151 inside");
    let summary = stdout
        .lines()
        .find(|l| l.starts_with("EKF map vs batch"))
        .unwrap();
    assert!(
        summary.contains(&format!(
            "RMS {frms:.3} m ({faligned:.3} m after a rigid alignment)"
        )) && summary.contains(&format!(
            "inside the EKF's 95% ellipse {:.0}%",
            100.0 * inside / 151.0
        )),
        "{summary}"
    );
}
