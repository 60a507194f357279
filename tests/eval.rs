//! `mjslam eval`: Monte Carlo runs whose report does not depend on the thread count, and whose
//! run i is the scenario run with seed + i.

mod common;

use std::process::Command;

use mjslam::mission::Mission;
use mjslam::run::NoSink;

fn eval(out: &std::path::Path, jobs: &str) -> serde_json::Value {
    let scenario = common::repo().join("scenarios/two_rows.toml");
    let o = Command::new(env!("CARGO_BIN_EXE_mjslam"))
        .args([
            "eval",
            scenario.to_str().unwrap(),
            "--runs",
            "4",
            "--duration",
            "15",
        ])
        .args(["--jobs", jobs, "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["report.json", "report.md", "two_rows_anees.png"] {
        assert!(out.join(f).is_file(), "{f}");
    }
    serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap()
}

#[test]
fn the_report_is_the_same_on_one_thread_or_two_and_run_i_is_seed_plus_i() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("j1"), dir.path().join("j2"));
    let one = eval(&a, "1");
    eval(&b, "2");
    assert_eq!(
        std::fs::read(a.join("report.json")).unwrap(),
        std::fs::read(b.join("report.json")).unwrap(),
        "--jobs 1 and --jobs 2 differ"
    );
    let r = &one[0];
    // The band is the χ² one for 4 runs of 3 dof: [χ²(0.025, 12), χ²(0.975, 12)] / 4.
    let band = r["anees_band"].as_array().unwrap();
    assert!(
        (band[0].as_f64().unwrap() - 4.4038 / 4.0).abs() < 1e-3,
        "{band:?}"
    );
    assert!(
        (band[1].as_f64().unwrap() - 23.3367 / 4.0).abs() < 1e-3,
        "{band:?}"
    );
    // Run 2 is the scenario with seed + 2, run on its own.
    let mut s = common::scenario("two_rows.toml");
    s.scenario.duration = 15.0;
    s.scenario.seed += 2;
    let rec = Mission::new(s)
        .unwrap()
        .run(&mut NoSink)
        .unwrap()
        .slam
        .unwrap();
    let run2 = &r["per_run"][2];
    assert_eq!(run2["ate"].as_f64().unwrap(), rec.slam_ate());
    assert!(!r["anees"].as_array().unwrap().is_empty());
}

#[test]
fn eval_refuses_what_it_cannot_evaluate() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = common::repo().join("scenarios/two_rows.toml");
    let o = Command::new(env!("CARGO_BIN_EXE_mjslam"))
        .args(["eval", scenario.to_str().unwrap(), "--runs", "1", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("--runs") && stderr.lines().count() == 1,
        "{stderr}"
    );
}
