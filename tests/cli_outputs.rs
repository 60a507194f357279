//! `mjslam run` on the lecture's mission writes what it promises: the figure (a PNG a decoder
//! reads back, with every series drawn) and the per-step uncertainties, in which the loop
//! closure is visible.

mod common;

use std::process::Command;

#[test]
fn run_writes_figure_and_sigma_table() {
    let out = tempfile::tempdir().expect("temp dir");
    let status = Command::new(env!("CARGO_BIN_EXE_mjslam"))
        .arg("run")
        .arg(common::repo().join("scenarios/two_rows.toml"))
        .arg("--out")
        .arg(out.path())
        .output()
        .expect("the binary runs");
    let stdout = String::from_utf8_lossy(&status.stdout);
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    for line in [
        "ATE RMSE",
        "SLAM final error",
        "marks mapped         8",
        "mean map error",
    ] {
        assert!(stdout.contains(line), "summary lacks `{line}`:\n{stdout}");
    }

    let img = image::open(out.path().join("slam.png"))
        .expect("a PNG that decodes")
        .to_rgb8();
    assert_eq!(img.dimensions(), (1000, 1000));
    // The three paths' colours are all there (true black, odometry orange, SLAM blue).
    let has = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
    assert!(has([0, 0, 0]) > 1000, "true path drawn");
    assert!(has([230, 120, 20]) > 1000, "odometry path drawn");
    assert!(has([30, 90, 220]) > 1000, "SLAM path drawn");
    assert!(has([200, 20, 60]) > 100, "estimated marks drawn");

    let csv = std::fs::read_to_string(out.path().join("sigma.csv")).expect("sigma.csv");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    assert_eq!(header[..2], ["t_s", "robot_sigma_m"]);
    assert_eq!(header.len(), 2 + 8, "one column per mark: {header:?}");
    let rows: Vec<Vec<Option<f64>>> = lines
        .map(|l| l.split(',').map(|v| v.parse().ok()).collect())
        .collect();
    assert!(rows.len() > 500, "one row per scan");
    // The loop closure: the robot's σ halves from one scan to the next at least once, after
    // it has grown to several times its value at the start.
    let robot: Vec<f64> = rows.iter().map(|r| r[1].expect("robot σ")).collect();
    let drop = robot
        .windows(2)
        .filter(|w| w[1] <= 0.5 * w[0] && w[0] > 0.02)
        .count();
    assert!(drop >= 1, "no loop closure visible in robot σ");
    // Every mark's σ column is filled from its creation on.
    for c in 2..header.len() {
        let first = rows
            .iter()
            .position(|r| r[c].is_some())
            .expect("mark created");
        assert!(rows[first..].iter().all(|r| r[c].is_some_and(|v| v > 0.0)));
    }
}
