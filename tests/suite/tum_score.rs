//! Trajectories out (`run --tum`) and in (`score`): a run's own SLAM path scores to the run's
//! ATE, a worse one to a larger error.

use crate::common;

use std::path::Path;
use std::process::Command;

use mjslam::eval::{ate_rmse, tum};
use mjslam::geometry::Pose2;
use mjslam::log::mcap::McapSink;
use mjslam::mission::Mission;
use mjslam::run::Sink;

/// The ATE of a TUM trajectory against a log's truth, as `score` computes it.
fn score(log: &Path, trajectory: &Path) -> (f64, usize) {
    let truth = mjslam::source::mcap::true_path(log).unwrap();
    let est = tum::read_tum(trajectory).unwrap();
    let (e, t): (Vec<Pose2>, Vec<Pose2>) = tum::associate(&truth, &est, 0.01).into_iter().unzip();
    (ate_rmse(&e, &t), e.len())
}

#[test]
fn a_runs_own_trajectory_scores_to_its_ate_and_a_worse_one_higher() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    let mut s = common::scenario("two_rows.toml");
    s.scenario.duration = 30.0;
    let mut sink = McapSink::create(&log).unwrap();
    let summary = Mission::new(s).unwrap().run(&mut sink).unwrap();
    sink.finish(Some(&summary.end)).unwrap();
    let rec = summary.slam.unwrap();
    let slam = dir.path().join("slam.tum");
    std::fs::write(&slam, tum::to_tum(&rec.stamps_ns, &rec.slam)).unwrap();
    let (ate, n) = score(&log, &slam);
    assert_eq!(n, rec.slam.len(), "every pose pairs with its true pose");
    assert!(
        (ate - rec.slam_ate()).abs() < 1e-12,
        "{ate} vs {}",
        rec.slam_ate()
    );
    // Shifted by 5 cm: the error grows by about that.
    let shifted: Vec<Pose2> = rec
        .slam
        .iter()
        .map(|p| Pose2::new(p.x + 0.05, p.y, p.theta))
        .collect();
    let worse = dir.path().join("worse.tum");
    std::fs::write(&worse, tum::to_tum(&rec.stamps_ns, &shifted)).unwrap();
    let (worse_ate, _) = score(&log, &worse);
    assert!(worse_ate > ate + 0.03, "{worse_ate} vs {ate}");
    // The odometry path scores to the odometry's ATE.
    let odo = dir.path().join("odometry.tum");
    std::fs::write(&odo, tum::to_tum(&rec.stamps_ns, &rec.odometry)).unwrap();
    let (odo_ate, _) = score(&log, &odo);
    assert!((odo_ate - rec.odometry_ate()).abs() < 1e-12);
}

/// evo's scores (tests/py/evo_metrics.py: APE RMSE, and RPE over 1 m and 5 m) of a TUM file
/// against the true one.
fn evo(truth: &Path, estimate: &Path) -> serde_json::Value {
    let out = Command::new(common::venv("python"))
        .arg(common::repo().join("tests/py/evo_metrics.py"))
        .args([truth, estimate])
        .args(["1", "5"])
        .output()
        .unwrap();
    common::assert_ok(&out);
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn run_writes_tum_files_that_score_and_evo_read_to_the_same_ate_and_rpe() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = common::repo().join("scenarios/two_rows.toml");
    let (log, tum_dir) = (dir.path().join("run.mcap"), dir.path().join("tum"));
    let out_dir = dir.path().join("out");
    let out = common::mjslam()
        .args(["run", scenario.to_str().unwrap(), "--duration", "40"])
        .arg("--mcap")
        .arg(&log)
        .arg("--tum")
        .arg(&tum_dir)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    common::assert_ok(&out);
    for name in ["truth.tum", "odometry.tum", "slam.tum"] {
        assert!(tum_dir.join(name).is_file(), "{name}");
    }
    // What the run measured (metrics.json) is what evo measures on its TUM files.
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("metrics.json")).unwrap())
            .unwrap();
    let truth = tum_dir.join("truth.tum");
    let close = |a: &serde_json::Value, b: &serde_json::Value, what: &str| {
        let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
        assert!((a - b).abs() < 1e-6, "{what}: mjslam {a} vs evo {b}");
    };
    let slam = evo(&truth, &tum_dir.join("slam.tum"));
    assert_eq!(slam["poses"], 4001, "{slam}");
    close(&m["ate"], &slam["ape_rmse"], "SLAM ATE");
    for d in ["1", "5"] {
        let e = &slam["rpe"][format!("{d}.0")];
        assert!(e["pairs"].as_u64().unwrap() >= 2, "{e}");
        close(
            &m[format!("rpe_translation_{d}m")],
            &e["translation"],
            "RPE translation",
        );
        close(
            &m[format!("rpe_rotation_{d}m")],
            &e["rotation"],
            "RPE rotation",
        );
    }
    let odometry = evo(&truth, &tum_dir.join("odometry.tum"));
    close(&m["odometry_ate"], &odometry["ape_rmse"], "odometry ATE");
    // Odometry drifts: its RPE over 5 m is well above SLAM's.
    assert!(
        odometry["rpe"]["5.0"]["translation"].as_f64().unwrap()
            > 2.0 * slam["rpe"]["5.0"]["translation"].as_f64().unwrap(),
        "{odometry} vs {slam}"
    );
    let out = common::mjslam()
        .arg("score")
        .arg(&log)
        .arg("--trajectory")
        .arg(tum_dir.join("truth.tum"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    common::assert_ok(&out);
    // The truth against itself.
    assert!(
        stdout.contains("ATE RMSE             0.000000 m"),
        "{stdout}"
    );
    // `score` on the run's own SLAM path prints evo's RPE.
    let out = common::mjslam()
        .arg("score")
        .arg(&log)
        .arg("--trajectory")
        .arg(tum_dir.join("slam.tum"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let e = &slam["rpe"]["1.0"];
    let expected = format!(
        "RPE over 1 m       translation {:.6} m, rotation {:.6} rad over {} pairs",
        e["translation"].as_f64().unwrap(),
        e["rotation"].as_f64().unwrap(),
        e["pairs"]
    );
    assert!(stdout.contains(&expected), "{stdout}\nexpected {expected}");
    // A trajectory of another time span pairs with nothing: one clear line.
    let late = dir.path().join("late.tum");
    std::fs::write(&late, "1000.0 0 0 0 0 0 0 1\n").unwrap();
    let out = common::mjslam()
        .arg("score")
        .arg(&log)
        .arg("--trajectory")
        .arg(&late)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("late.tum") && stderr.contains("none of its 1 poses"),
        "{stderr}"
    );
}
