//! The estimators behind the seam (`mjslam::seam`), chosen by a scenario's `[estimator]` table,
//! in the closed loop and scored by the testbed.

mod common;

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
    use mjslam::scenario::LinearizationMode;
    let ideal = run(LinearizationMode::Ideal);
    let standard = run(LinearizationMode::Standard);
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
/// report names none, as before); dead reckoning fails two_rows' [expect] limits, as it should.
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
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("odo/report.json")).unwrap())
            .unwrap();
    assert_eq!(json[0]["estimator"], "odometry", "{json}");
    eval(&[], "ekf");
    let md = std::fs::read_to_string(dir.path().join("ekf/report.md")).unwrap();
    assert!(md.contains("2 runs. Pose ANEES"), "{md}");
    let json = std::fs::read_to_string(dir.path().join("ekf/report.json")).unwrap();
    assert!(!json.contains("\"estimator\""), "{json}");
}
