//! The estimators behind the seam (`mjslam::seam`), chosen by a scenario's `[estimator]` table,
//! in the closed loop and scored by the testbed.

use crate::common;

use mjslam::mission::Mission;
use mjslam::run::NoSink;
use mjslam::scenario::{EstimatorKind, EstimatorSettings};

/// Dead reckoning through the seam is the odometry: its path is the odometry's bit for bit, so
/// its ATE is the run's odometry ATE exactly, and its covariance is what the increments'
/// covariances propagate to — growing with the distance, never shrinking (no update).
#[test]
fn the_odometry_estimator_is_the_odometry_bit_for_bit() {
    let mut s = common::scenario("two_rows.toml");
    s.scenario.duration = 30.0;
    s.scenario.estimator = Some(EstimatorSettings::of(EstimatorKind::Odometry));
    let summary = Mission::new(s).unwrap().run(&mut NoSink).unwrap();
    let rec = summary.slam.as_ref().expect("a record");
    assert!(rec.odometry.len() > 2000, "{} samples", rec.odometry.len());
    assert_eq!(rec.slam, rec.odometry, "the paths differ");
    assert_eq!(rec.slam_ate().to_bits(), rec.odometry_ate().to_bits());
    assert!(rec.odometry_ate() > 0.005, "{} m", rec.odometry_ate());
    // No map, no association.
    let last = rec.steps.last().expect("steps");
    assert!(last.features.is_empty() && last.associations.is_empty());
    // The position σ only grows, from zero.
    let sigma: Vec<f64> = rec.steps.iter().map(|s| s.metrics.robot_sigma).collect();
    assert!(sigma.windows(2).all(|w| w[1] >= w[0]), "σ shrank");
    assert!(sigma[0] < 0.01 && *sigma.last().unwrap() > 2.0 * sigma[0].max(1e-4));
    let text = summary.to_string();
    assert!(text.contains("estimator            odometry"), "{text}");
}

/// The EKF is the estimator without the table, and names no estimator in its summary (the
/// summaries of every shipped scenario stay as they were).
#[test]
fn without_the_table_the_ekf_runs_and_its_summary_is_unchanged() {
    let mut s = common::scenario("two_rows.toml");
    s.scenario.duration = 20.0;
    let mut with_table = s.clone();
    with_table.scenario.estimator = Some(EstimatorSettings::of(EstimatorKind::Ekf));
    let a = Mission::new(s).unwrap().run(&mut NoSink).unwrap();
    let b = Mission::new(with_table).unwrap().run(&mut NoSink).unwrap();
    let (ra, rb) = (a.slam.as_ref().unwrap(), b.slam.as_ref().unwrap());
    assert_eq!(ra.slam, rb.slam);
    assert!(!ra.final_map().is_empty());
    assert!(!a.to_string().contains("estimator "), "{a}");
}

#[test]
fn an_estimator_table_without_slam_is_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(common::repo().join("scenarios/two_rows.toml")).unwrap();
    let start = text.find("[slam]").expect("two_rows has [slam]");
    let end = text[start + 1..]
        .find("\n[")
        .map_or(text.len(), |k| start + 1 + k + 1);
    let models = common::repo().join("models");
    let edited = format!(
        "{}{}\n[estimator]\nkind = \"odometry\"\n",
        &text[..start],
        &text[end..]
    )
    .replace("\"../models", &format!("\"{}", models.display()));
    let path = dir.path().join("no_slam.toml");
    std::fs::write(&path, edited).unwrap();
    let e = match mjslam::LoadedScenario::load(&path) {
        Err(e) => format!("{e:#}"),
        Ok(_) => panic!("loaded without [slam]"),
    };
    assert!(
        e.contains("no_slam.toml") && e.contains("estimator") && e.contains("[slam]"),
        "{e}"
    );
}

/// The "ideal" linearization needs the truth: through the seam it is an oracle, handed the
/// true pose by the testbed, and its summary says so. (The truth reaches it: its estimate is
/// not the standard linearization's.)
#[test]
fn the_ideal_linearization_is_an_oracle_and_its_summary_says_so() {
    let run = |linearization| {
        let mut s = common::scenario("two_rows.toml");
        s.scenario.duration = 20.0;
        s.scenario.slam.as_mut().unwrap().linearization = linearization;
        Mission::new(s).unwrap().run(&mut NoSink).unwrap()
    };
    use mjslam::scenario::Linearization;
    let ideal = run(Linearization::Ideal);
    let standard = run(Linearization::Standard);
    let (ri, rs) = (
        ideal.slam.as_ref().unwrap(),
        standard.slam.as_ref().unwrap(),
    );
    assert!(ri.oracle && !rs.oracle);
    assert_ne!(ri.slam, rs.slam, "the oracle's truth changed nothing");
    assert!(
        ideal
            .to_string()
            .contains("estimator            ekf, an ORACLE (handed the true pose): a reference"),
        "{ideal}"
    );
    assert!(!standard.to_string().contains("estimator "), "{standard}");
}

/// `--estimator` on `run` overrides the scenario's table.
#[test]
fn run_with_the_estimator_option_tests_that_estimator() {
    let dir = tempfile::tempdir().unwrap();
    let out = common::mjslam()
        .args([
            "run",
            "scenarios/two_rows.toml",
            "--duration",
            "10",
            "--estimator",
            "odometry",
        ])
        .current_dir(common::repo())
        .arg("--out")
        .arg(dir.path().join("o"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("estimator            odometry"), "{stdout}");
    assert!(stdout.contains("ratio 1.00"), "{stdout}");
}

/// `eval --estimator odometry` names the estimator in report.md and report.json (an EKF
/// report names none, as before) and shows no map or association rows; dead reckoning fails
/// two_rows' [expect] limits, as it should.
#[test]
fn eval_names_the_estimator_in_its_report() {
    let dir = tempfile::tempdir().unwrap();
    let eval = |extra: &[&str], out: &str| {
        common::mjslam()
            .args([
                "eval",
                "scenarios/two_rows.toml",
                "--runs",
                "2",
                "--duration",
                "10",
            ])
            .args(extra)
            .arg("--out")
            .arg(dir.path().join(out))
            .current_dir(common::repo())
            .output()
            .unwrap()
    };
    let o = eval(&["--estimator", "odometry"], "odo");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("ate_ratio_max"), "{stderr}");
    let md = std::fs::read_to_string(dir.path().join("odo/report.md")).unwrap();
    assert!(md.contains("2 runs of the estimator odometry."), "{md}");
    // No map, no update, no association: no zero rows that look like scores.
    for row in [
        "| map_error |",
        "| mean_nis |",
        "| precision |",
        "| wrong_associations |",
    ] {
        assert!(!md.contains(row), "{row} in {md}");
    }
    assert!(md.contains("| ate |"), "{md}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("odo/report.json")).unwrap())
            .unwrap();
    assert_eq!(json[0]["estimator"], "odometry", "{json}");
    eval(&[], "ekf");
    let md = std::fs::read_to_string(dir.path().join("ekf/report.md")).unwrap();
    assert!(md.contains("2 runs. Pose ANEES"), "{md}");
    assert!(
        md.contains("| map_error |") && md.contains("| precision |"),
        "{md}"
    );
    let json = std::fs::read_to_string(dir.path().join("ekf/report.json")).unwrap();
    assert!(!json.contains("\"estimator\""), "{json}");
}

#[allow(dead_code)]
#[path = "../../examples/own_estimator.rs"]
mod own;

/// A user's estimator through `Mission::with_estimator` (examples/own_estimator.rs, dead
/// reckoning written outside the crate): told the robot as its URDF and the scenario state it,
/// handed every raw scan, scored like a built-in: its path is the built-in `odometry`
/// estimator's bit for bit, and the summary names it.
#[test]
fn a_users_estimator_runs_in_the_loop_and_is_scored_like_the_built_ins() {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::{Arc, Mutex};

    struct Counting(own::DeadReckoning, Arc<AtomicUsize>);
    impl mjslam::seam::Estimator for Counting {
        fn odometry(&mut self, d: &mjslam::msg::OdometryDelta) {
            self.0.odometry(d)
        }
        fn laser(&mut self, s: &mjslam::msg::LaserScan) {
            self.1.fetch_add(1, Ordering::Relaxed);
            self.0.laser(s)
        }
        fn scan(
            &mut self,
            t: u64,
            m: Option<&mjslam::msg::PointScan>,
            l: Option<&mjslam::msg::LineScan>,
        ) -> mjslam::seam::ScanReport {
            self.0.scan(t, m, l)
        }
        fn pose(&self) -> mjslam::geometry::Pose2 {
            self.0.pose()
        }
        fn pose_covariance(&self) -> Option<[[f64; 3]; 3]> {
            self.0.pose_covariance()
        }
        fn map(&self) -> Vec<mjslam::estimate::FeatureEstimate> {
            self.0.map()
        }
        fn as_any(&self) -> &dyn std::any::Any {
            self
        }
    }

    let mut s = common::scenario("two_rows.toml");
    s.scenario.duration = 30.0;
    let scans = Arc::new(AtomicUsize::new(0));
    let told = Arc::new(Mutex::new(None));
    let (c, t) = (scans.clone(), told.clone());
    let mine = Mission::with_estimator(s.clone(), "my dead reckoning", move |d| {
        *t.lock().unwrap() = Some(d.clone());
        Box::new(Counting(own::DeadReckoning::new(d), c))
    })
    .unwrap()
    .run(&mut NoSink)
    .unwrap();
    s.scenario.estimator = Some(EstimatorSettings::of(EstimatorKind::Odometry));
    let builtin = Mission::new(s).unwrap().run(&mut NoSink).unwrap();
    let (a, b) = (mine.slam.as_ref().unwrap(), builtin.slam.as_ref().unwrap());
    assert!(a.slam.len() > 2000);
    assert_eq!(
        a.slam, b.slam,
        "the user's dead reckoning differs from the built-in"
    );
    assert_eq!(a.slam_ate().to_bits(), b.slam_ate().to_bits());
    assert!(
        mine.to_string()
            .contains("estimator            my dead reckoning"),
        "{mine}"
    );
    // 30 s of a 10 Hz lidar.
    let n = scans.load(Ordering::Relaxed);
    assert!((299..=301).contains(&n), "{n} raw scans");
    // What it was told: models/diffbot.urdf's wheels and track, two_rows.toml's lidar and grants.
    let d = told.lock().unwrap().clone().expect("described");
    assert_eq!(d.robot.wheel_radius, [0.05, 0.05]);
    assert!((d.robot.track - 0.30).abs() < 1e-12, "{}", d.robot.track);
    assert_eq!(d.robot.ticks_per_revolution, [2048, 2048]);
    assert_eq!(
        (d.lidar.beams, d.lidar.rate, d.lidar.range[1]),
        (360, 10.0, 8.0)
    );
    assert_eq!(d.lidar.range_noise_std, 0.01);
    assert_eq!((d.encoders.rate, d.encoders.slip_std), (100.0, 0.004));
    assert!(d.known_correspondence && d.mark_radius == Some(0.08));
    assert_eq!(d.features, [mjslam::geometry::FeatureKind::Point]);
    assert_eq!((d.start.x, d.start.y, d.start.theta), (-1.5, 2.5, 0.0));
}
