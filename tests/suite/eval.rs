//! `mjslam eval`: Monte Carlo runs whose report does not depend on the thread count, and whose
//! run i is the scenario run with seed + i.

use crate::common;

use std::process::Command;

use mjslam::mission::Mission;
use mjslam::run::NoSink;

/// two_rows in `dir` with absolute model paths, its `[expect]` limits replaced by `expect`.
fn two_rows(dir: &std::path::Path, expect: &str) -> std::path::PathBuf {
    let repo = common::repo();
    let text = std::fs::read_to_string(repo.join("scenarios/two_rows.toml"))
        .unwrap()
        .replace("../models/", &format!("{}/models/", repo.display()));
    let text = format!("{}{expect}", text.split("[expect]").next().unwrap());
    let path = dir.join("two_rows.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// `mjslam eval SCENARIO --runs RUNS --duration DURATION`, for the caller to add to.
fn eval_command(scenario: &std::path::Path, runs: usize, duration: u32) -> Command {
    let mut c = common::mjslam();
    c.arg("eval").arg(scenario).args([
        "--runs",
        &runs.to_string(),
        "--duration",
        &duration.to_string(),
    ]);
    c
}

fn eval(scenario: &std::path::Path, out: &std::path::Path, jobs: &str) -> serde_json::Value {
    let o = eval_command(scenario, 4, 15)
        .args(["--jobs", jobs, "--out"])
        .arg(out)
        .output()
        .unwrap();
    common::assert_ok(&o);
    for f in [
        "report.json",
        "report.md",
        "two_rows_anees.png",
        "two_rows_errors.png",
        "two_rows_nis.png",
        "two_rows_ate.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap()
}

#[test]
fn the_report_is_the_same_on_one_thread_or_two_and_run_i_is_seed_plus_i() {
    let dir = tempfile::tempdir().unwrap();
    // Short runs: the shipped limits are for the full mission, so none here.
    let scenario = two_rows(dir.path(), "");
    let (a, b) = (dir.path().join("j1"), dir.path().join("j2"));
    let one = eval(&scenario, &a, "1");
    eval(&scenario, &b, "2");
    let read = |d: &std::path::Path| std::fs::read_to_string(d.join("report.json")).unwrap();
    assert!(read(&a) == read(&b), "--jobs 1 and --jobs 2 differ");
    // Three shards, merged, give the same report too.
    let parts = dir.path().join("parts");
    for i in 0..3 {
        let o = eval_command(&scenario, 4, 15)
            .args(["--shard", &format!("{i}/3"), "--out"])
            .arg(&parts)
            .output()
            .unwrap();
        common::assert_ok(&o);
    }
    let merged = dir.path().join("merged");
    let o = common::mjslam()
        .args(["eval", "merge"])
        .args((0..3).map(|i| parts.join(format!("partial-{i}-of-3.json"))))
        .arg("--out")
        .arg(&merged)
        .output()
        .unwrap();
    common::assert_ok(&o);
    assert!(
        read(&a) == read(&merged),
        "3 shards merged differ from one process"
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
    // The χ² summaries: every mark update's NIS, pooled over the 4 runs, with its 2-dof band.
    let nis = &r["nis"]["point"];
    let updates: u64 = (0..4u64)
        .map(|i| {
            let mut s = common::scenario("two_rows.toml");
            s.scenario.duration = 15.0;
            s.scenario.seed += i;
            let rec = Mission::new(s)
                .unwrap()
                .run(&mut NoSink)
                .unwrap()
                .slam
                .unwrap();
            rec.nis_of(mjslam::geometry::FeatureKind::Point).len() as u64
        })
        .sum();
    assert_eq!(nis["count"].as_u64(), Some(updates), "{nis}");
    let (lo, hi) = mjslam::eval::consistency::band(2, updates as usize, 0.95);
    assert_eq!(nis["band"][0].as_f64(), Some(lo));
    assert_eq!(nis["band"][1].as_f64(), Some(hi));
    assert!(r["landmark_anees"]["point"]["count"].as_u64().unwrap() > 0);
    assert!(r["metrics"]["rpe_translation_1m"]["mean"].as_f64().unwrap() > 0.0);
}

#[test]
fn eval_refuses_what_it_cannot_evaluate() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = common::repo().join("scenarios/two_rows.toml");
    let o = common::mjslam()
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

#[test]
fn an_impossible_limit_fails_the_evaluation_and_its_junit_testcase() {
    let dir = tempfile::tempdir().unwrap();
    let repo = common::repo();
    let scenario = two_rows(
        dir.path(),
        "[expect]\nate_max = 1e-6\nwrong_associations_max = 0\ngrid_f1_min = 0.999999\n\
         grid_false_free_max = 0.01\n",
    );
    let junit = dir.path().join("junit.xml");
    let o = common::mjslam()
        .args([
            "eval",
            scenario.to_str().unwrap(),
            "--runs",
            "3",
            "--duration",
            "10",
            "--out",
        ])
        .arg(dir.path().join("out"))
        .arg("--junit")
        .arg(&junit)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("2 limit(s) not met")
            && stderr.contains("ate_max: measured 0.0")
            && stderr.contains("grid_f1_min: measured 0.8"),
        "{stderr}"
    );
    // A real JUnit reader sees the failing case with its measured value, and the passing one.
    let out = Command::new(repo.join(".venv/bin/python"))
        .arg(repo.join("tests/py/read_junit.py"))
        .arg(&junit)
        .output()
        .unwrap();
    common::assert_ok(&out);
    let cases: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let cases = cases.as_array().unwrap();
    assert_eq!(cases.len(), 4, "{cases:?}");
    let ate = cases.iter().find(|c| c["name"] == "ate_max").unwrap();
    assert_eq!(ate["passed"], false);
    let msg = ate["messages"][0].as_str().unwrap();
    assert!(
        msg.contains("measured 0.") && msg.contains("limit 0.000001"),
        "{msg}"
    );
    let wrong = cases
        .iter()
        .find(|c| c["name"] == "wrong_associations_max")
        .unwrap();
    assert_eq!(wrong["passed"], true);
    // The grid's limits: its F1 short of 0.999999 on a 10 s run (the walls half seen), its
    // false free under 1%.
    let passed = |name: &str| cases.iter().find(|c| c["name"] == name).unwrap()["passed"].clone();
    assert_eq!(passed("grid_f1_min"), false);
    assert_eq!(passed("grid_false_free_max"), true);
}
