//! FastSLAM 2.0 behind the seam (`[estimator] kind = "fastslam"`), against the EKF on the same
//! seeds, and the tools around a second estimator: `--estimator` specs, replay with another
//! estimator, and `eval` with several side by side. (One particle on a linear-Gaussian toy
//! equals a Kalman filter: `src/slam/fastslam/tests.rs`.)

use crate::common;

use mjslam::eval::monte_carlo::{self, RunResult};
use mjslam::mission::Mission;
use mjslam::msg::Outcome;
use mjslam::run::{NoSink, Record};
use mjslam::scenario::{EstimatorKind, EstimatorSettings, EstimatorSpec, LoadedScenario};

fn fastslam(particles: usize) -> EstimatorSettings {
    EstimatorSettings {
        particles: Some(particles),
        ..EstimatorSettings::of(EstimatorKind::Fastslam)
    }
}

fn runs(s: &LoadedScenario, n: usize) -> Vec<RunResult> {
    let indices: Vec<usize> = (0..n).collect();
    monte_carlo::run_many(
        s,
        &indices,
        2,
        |s| Ok(Mission::new(s)?.run(&mut NoSink)?.slam.expect("a record")),
        || {},
    )
    .expect("the runs")
}

fn record(s: LoadedScenario) -> Record {
    Mission::new(s)
        .unwrap()
        .run(&mut NoSink)
        .unwrap()
        .slam
        .unwrap()
}

/// The yardstick: on two_rows with known ids, FastSLAM with 100 particles has a mean
/// ATE over 20 runs at most twice the EKF's on the same seeds, and maps every mark it saw.
#[test]
fn on_two_rows_fastslam_with_100_particles_is_within_twice_the_ekfs_ate() {
    let ekf = common::scenario("two_rows.toml");
    let mut fast = ekf.clone();
    fast.scenario.estimator = Some(fastslam(100));
    let (a, b) = (runs(&ekf, 20), runs(&fast, 20));
    let mean = |r: &[RunResult]| r.iter().map(|r| r.metrics.ate).sum::<f64>() / r.len() as f64;
    let (ate_ekf, ate_fast) = (mean(&a), mean(&b));
    assert!(
        ate_fast <= 2.0 * ate_ekf,
        "FastSLAM ATE {ate_fast:.4} m, EKF {ate_ekf:.4} m over 20 runs"
    );
    // Both beat dead reckoning by far, and FastSLAM's map is as good as the EKF's.
    let odometry = b.iter().map(|r| r.metrics.odometry_ate).sum::<f64>() / 20.0;
    assert!(
        ate_fast < 0.2 * odometry,
        "{ate_fast} against odometry {odometry}"
    );
    for r in &b {
        assert_eq!(r.metrics.wrong_associations, 0, "seed {}", r.metrics.seed);
        assert!(
            r.metrics.map_error < 0.05,
            "seed {}: {}",
            r.metrics.seed,
            r.metrics.map_error
        );
    }
}

/// Unknown correspondence on orchard: FastSLAM associates per particle by maximum likelihood;
/// the testbed scores the best particle's decisions against the simulator's labels. Every
/// update of a labelled observation is scored, right or wrong, also when the feature was
/// started by a particle that was not the best at the time (`ScanReport::started`), and the
/// wrong associations are counted: few, on 3 seeds.
#[test]
fn on_orchard_without_ids_fastslams_associations_are_scored_against_the_labels() {
    let mut s = common::scenario("orchard.toml");
    s.scenario.estimator = Some(fastslam(30));
    for seed in 1..=3 {
        let mut s = s.clone();
        s.scenario.seed = seed;
        let rec = record(s);
        let mut updates = 0;
        for (step, truth) in rec.steps.iter().zip(&rec.observation_truth) {
            for a in &step.associations {
                let labelled = truth.marks.get(a.index).is_some_and(Option::is_some);
                if matches!(a.outcome, Outcome::Updated { .. }) && labelled {
                    updates += 1;
                }
            }
        }
        let score = rec.association_score();
        assert!(score.right > 3000, "seed {seed}: {score:?}");
        assert_eq!(
            score.right + score.wrong,
            updates,
            "seed {seed}: updates left unscored: {score:?}"
        );
        assert!(
            score.wrong * 100 <= score.right,
            "seed {seed}: {} wrong of {}",
            score.wrong,
            score.right
        );
        let text = rec.to_string();
        assert!(
            text.contains("estimator            fastslam M=30"),
            "{text}"
        );
        assert!(text.contains(&format!("{} wrong", score.wrong)), "{text}");
    }
}

/// A run is deterministic, and FastSLAM's draws have a stream of their own: another
/// `[estimator] seed` changes the estimate, not the sensors.
#[test]
fn fastslam_is_deterministic_and_its_draws_do_not_touch_the_sensors() {
    let mut s = common::scenario("two_rows.toml");
    s.scenario.duration = 40.0;
    s.scenario.control.steer_by = mjslam::scenario::PoseSource::Odometry;
    s.scenario.estimator = Some(fastslam(20));
    let (a, b) = (record(s.clone()), record(s.clone()));
    assert_eq!(a.slam, b.slam, "two runs of one seed differ");
    s.scenario.estimator = Some(EstimatorSettings {
        seed: Some(99),
        ..fastslam(20)
    });
    let c = record(s);
    assert_eq!(
        a.odometry, c.odometry,
        "the estimator's seed moved the sensors"
    );
    assert_ne!(a.slam, c.slam, "the estimator's seed changed nothing");
}

/// `--estimator` specs: the names the CLI takes, and what is refused.
#[test]
fn estimator_specs_parse_and_bad_ones_say_what_is_expected() {
    let spec: EstimatorSpec = "fastslam:250".parse().unwrap();
    assert_eq!(spec.settings.kind, EstimatorKind::Fastslam);
    assert_eq!(spec.settings.particles, Some(250));
    let spec: EstimatorSpec = "ekf:fej".parse().unwrap();
    assert_eq!(spec.settings.kind, EstimatorKind::Ekf);
    assert_eq!(
        spec.linearization,
        Some(mjslam::scenario::Linearization::Fej)
    );
    for bad in ["fastslam:0", "fastslam:x", "ekf:ideal", "pf", "odometry:3"] {
        let e = bad.parse::<EstimatorSpec>().unwrap_err();
        assert!(e.contains(bad) && e.contains("expected ekf"), "{e}");
    }
    // FastSLAM maps marks only: a scenario of lines is refused naming the key.
    let o = common::mjslam()
        .args(["run", "scenarios/office.toml", "--estimator", "fastslam"])
        .current_dir(common::repo())
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("slam.features") && e.contains("fastslam"), "{e}");
    assert_eq!(e.trim().lines().count(), 1, "{e}");
}

/// `replay LOG --estimator`: any estimator on a recorded run. A FastSLAM run replayed with
/// FastSLAM is the recorded estimate bit for bit; replayed with the EKF it is the EKF's.
#[test]
fn replay_runs_another_estimator_on_a_recorded_run() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("fast.mcap");
    common::assert_ok(
        &common::mjslam()
            .args(["run", "scenarios/two_rows.toml", "--duration", "30"])
            .args(["--estimator", "fastslam:30", "--mcap"])
            .arg(&log)
            .current_dir(common::repo())
            .output()
            .unwrap(),
    );
    let replay = |extra: &[&str]| common::replay(&log, extra);
    let same = replay(&[]);
    assert!(
        same.contains("the estimate is the recorded one, bit for bit"),
        "{same}"
    );
    assert!(same.contains("fastslam M=30"), "{same}");
    let ekf = replay(&["--estimator", "ekf"]);
    assert!(
        !ekf.contains("bit for bit") && !ekf.contains("fastslam"),
        "{ekf}"
    );
    assert!(ekf.contains("ATE RMSE"), "{ekf}");
}

/// `eval --estimator A,B,C`: the estimators on the same seeds, side by side in report.md,
/// with paired comparisons whose numbers are the per-seed differences of report.json's runs;
/// the scenario's limits judge the first estimator only.
#[test]
fn eval_with_several_estimators_compares_them_on_the_same_seeds() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let o = common::mjslam()
        .args([
            "eval",
            "scenarios/two_rows.toml",
            "--runs",
            "4",
            "--duration",
            "40",
        ])
        .args(["--estimator", "ekf,fastslam:20,odometry", "--out"])
        .arg(&out)
        .current_dir(common::repo())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("comparisons.json"), "{stdout}");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("| metric | ekf | fastslam:20 | odometry |"),
        "{md}"
    );
    let reports: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let names: Vec<&str> = reports
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["estimator"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["ekf", "fastslam:20", "odometry"]);
    // The same seeds for all three.
    let seeds = |r: &serde_json::Value| -> Vec<u64> {
        r["per_run"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["seed"].as_u64().unwrap())
            .collect()
    };
    assert_eq!(seeds(&reports[0]), seeds(&reports[1]));
    assert_eq!(seeds(&reports[0]), seeds(&reports[2]));
    // Only the first is judged by [expect] (dead reckoning would fail it): the exit status
    // is the EKF's limits'.
    assert!(!reports[0]["limits"].as_array().unwrap().is_empty());
    assert!(reports[1]["limits"].as_array().unwrap().is_empty());
    assert!(reports[2]["limits"].as_array().unwrap().is_empty());
    let failed = reports[0]["limits"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|l| l["passed"] == false)
        .count();
    assert_eq!(
        o.status.code(),
        Some(if failed == 0 { 0 } else { 1 }),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let comparisons: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("comparisons.json")).unwrap())
            .unwrap();
    let ate = |k: usize| -> Vec<f64> {
        reports[k]["per_run"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["ate"].as_f64().unwrap())
            .collect()
    };
    let c = comparisons
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["a"] == "ekf" && c["b"] == "odometry" && c["metric"] == "ate")
        .expect("ekf against odometry on ATE");
    let (a, b) = (ate(0), ate(2));
    let mean = a.iter().zip(&b).map(|(x, y)| x - y).sum::<f64>() / 4.0;
    assert!((c["mean"].as_f64().unwrap() - mean).abs() < 1e-12, "{c}");
    let (lo, hi) = (
        c["interval"][0].as_f64().unwrap(),
        c["interval"][1].as_f64().unwrap(),
    );
    assert!(lo <= mean && mean <= hi, "{c}");
    assert!(
        c["verdict"]
            .as_str()
            .unwrap()
            .starts_with("ekf lower ATE than odometry"),
        "{c}"
    );
    assert!(md.contains(c["verdict"].as_str().unwrap()), "{md}");
    // Dead reckoning has no map and no associations: those are not compared with it.
    assert!(
        !comparisons
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c["b"] == "odometry"
                && (c["metric"] == "map_error" || c["metric"] == "wrong_associations"))
    );
    for png in [
        "two_rows_estimators_anees.png",
        "two_rows_estimators_ate.png",
        "two_rows_fastslam_20_anees.png",
    ] {
        let img = image::open(out.join(png)).unwrap_or_else(|e| panic!("{png}: {e}"));
        assert!(img.width() >= 1000, "{png}");
    }
}
