//! A run's memory stays flat once its map is complete: `mjslam run` of the office laps for 40
//! simulated minutes peaks within 10% of the same run for 20 (the process's own peak RSS, which
//! the summary reports from /proc). With the history kept (`--tum` keeps every sample of the
//! paths) the same measure grows, so it can see growth.

mod common;

use std::process::Command;

/// Peak RSS (MB) of `mjslam run office_long --duration <secs>`, as its summary reports it.
fn peak_mb(secs: u32, extra: &[&str]) -> f64 {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mjslam"))
        .arg("run")
        .arg(common::repo().join("scenarios/office_long.toml"))
        .args(["--duration", &secs.to_string()])
        .args(extra)
        .arg(dir.path())
        .output()
        .expect("the binary runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("peak memory (RSS)"))
        .unwrap_or_else(|| panic!("no peak memory in the summary:\n{stdout}"));
    line.trim()
        .trim_end_matches("MB")
        .trim()
        .parse()
        .unwrap_or_else(|e| panic!("`{line}`: {e}"))
}

#[test]
fn forty_simulated_minutes_peak_within_ten_percent_of_twenty() {
    let (short, long) = (peak_mb(1200, &["--out"]), peak_mb(2400, &["--out"]));
    assert!(
        long <= 1.10 * short,
        "40 min: {long:.1} MB against {short:.1} MB at 20 min ({:.2}×)",
        long / short
    );
    // The control: keeping the history, 20 minutes against 10 grow by far more than that.
    let (short, long) = (peak_mb(600, &["--tum"]), peak_mb(1200, &["--tum"]));
    assert!(
        long > 1.25 * short,
        "with the history: 20 min {long:.1} MB, 10 min {short:.1} MB"
    );
}
