//! `mjslam run` on the lecture's mission writes what it promises: the figure (a PNG a decoder
//! reads back, with every series drawn) and the per-step uncertainties, in which the loop
//! closure is visible.

use crate::common;

#[test]
fn run_writes_figure_and_sigma_table() {
    let out = tempfile::tempdir().expect("temp dir");
    let status = common::mjslam()
        .arg("run")
        .arg(common::repo().join("scenarios/two_rows.toml"))
        .arg("--out")
        .arg(out.path())
        .output()
        .expect("the binary runs");
    let stdout = String::from_utf8_lossy(&status.stdout);
    common::assert_ok(&status);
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

#[test]
fn sweep_prints_the_table_and_writes_a_map_per_cell() {
    let out = tempfile::tempdir().expect("temp dir");
    let run = common::mjslam()
        .arg("sweep")
        .arg(common::repo().join("scenarios/office.toml"))
        .args([
            "--chi2",
            "0.7,5.99",
            "--min-obs",
            "0,5",
            "--duration",
            "30",
            "--out",
        ])
        .arg(out.path())
        .output()
        .expect("the binary runs");
    let stdout = String::from_utf8_lossy(&run.stdout);
    common::assert_ok(&run);
    let rows: Vec<&str> = stdout.lines().filter(|l| l.starts_with("D² <")).collect();
    assert_eq!(rows.len(), 4, "one row per cell:\n{stdout}");
    for name in ["d2_0.7_min0", "d2_0.7_min5", "d2_5.99_min0", "d2_5.99_min5"] {
        let img = image::open(out.path().join(format!("{name}.png"))).expect("a PNG per cell");
        assert_eq!(image::GenericImageView::dimensions(&img), (1000, 1000));
    }
    let csv = std::fs::read_to_string(out.path().join("sweep.csv")).expect("sweep.csv");
    let bad: Vec<usize> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(4).unwrap().parse().unwrap())
        .collect();
    // The lab's observation: the poor threshold makes more bad lines than the good one.
    assert!(
        bad[0] > bad[2] && bad[1] > bad[3],
        "bad lines per cell: {bad:?}"
    );
}

#[test]
fn sweep_without_lines_is_refused() {
    let run = common::mjslam()
        .arg("sweep")
        .arg(common::repo().join("scenarios/two_rows.toml"))
        .args(["--chi2", "0.7"])
        .output()
        .expect("the binary runs");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1));
    assert!(
        stderr.contains("two_rows.toml") && stderr.contains("\"lines\""),
        "{stderr}"
    );
}

#[test]
fn replay_prints_the_runs_summary_from_its_log() {
    let dir = tempfile::tempdir().expect("temp dir");
    let mcap = dir.path().join("run.mcap");
    let run = common::mjslam()
        .arg("run")
        .arg(common::repo().join("scenarios/two_rows.toml"))
        .args(["--duration", "40", "--mcap"])
        .arg(&mcap)
        .output()
        .expect("the binary runs");
    common::assert_ok(&run);
    let replay = common::mjslam()
        .arg("replay")
        .arg(&mcap)
        .output()
        .expect("the binary runs");
    common::assert_ok(&replay);
    let (online, offline) = (
        String::from_utf8_lossy(&run.stdout).into_owned(),
        String::from_utf8_lossy(&replay.stdout).into_owned(),
    );
    assert!(
        offline.contains("the estimate is the recorded one, bit for bit"),
        "{offline}"
    );
    // With other settings (FEJ) the comparison, made step by step as the log is read, tells.
    let text = std::fs::read_to_string(common::repo().join("scenarios/two_rows.toml"))
        .unwrap()
        .replace(
            "../models/",
            &format!("{}/models/", common::repo().display()),
        )
        .replace(
            "correspondence = \"known\"",
            "correspondence = \"known\"\nlinearization = \"fej\"",
        );
    let fej = dir.path().join("fej.toml");
    std::fs::write(&fej, text).unwrap();
    let other = common::mjslam()
        .arg("replay")
        .arg(&mcap)
        .arg("--scenario")
        .arg(&fej)
        .output()
        .expect("the binary runs");
    let other = String::from_utf8_lossy(&other.stdout).into_owned();
    assert!(
        other.contains("the estimate differs from the recorded one"),
        "{other}"
    );
    // Every line of the summary but the wall clock's (wall time, real-time factor, step time)
    // and the process's memory is the same.
    let keep = |s: &str| -> Vec<String> {
        s.lines()
            .filter(|l| !l.starts_with("wall time") && !l.starts_with("real-time factor"))
            .filter(|l| !l.starts_with("SLAM step time") && !l.starts_with("peak memory"))
            .filter(|l| !l.starts_with("replayed") && !l.starts_with("wrote"))
            .map(str::to_owned)
            .collect()
    };
    assert_eq!(keep(&online), keep(&offline));
}
