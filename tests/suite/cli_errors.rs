//! Every bad input to `mjslam run` ends in a one-line error that names the file, the place and
//! what was expected, with a non-zero exit and no panic.

use crate::common;

use std::path::Path;

/// A scenario whose model paths are absolute, so it can live in a temporary folder.
fn scenario_text(world: &Path, robot: &Path) -> String {
    format!(
        "world = \"{}\"\nrobot = \"{}\"\nduration = 1.0\nseed = 1\nstart = [0.0, 0.0, 0.0]\n\n\
         [route]\nwaypoints = [[1.0, 0.0]]\n\n[lidar]\nrate = 10.0\nbeams = 90\n",
        world.display(),
        robot.display()
    )
}

fn shipped() -> (std::path::PathBuf, std::path::PathBuf) {
    let repo = common::repo();
    (
        repo.join("models/worlds/two_rows.xml"),
        repo.join("models/diffbot.urdf"),
    )
}

/// Runs `mjslam run <scenario>`; returns stderr after checking the exit and the one-line shape.
fn run_fails(scenario: &Path) -> String {
    let out_dir = tempfile::tempdir().expect("temp dir");
    let out = common::mjslam()
        .arg("run")
        .arg(scenario)
        .arg("--out")
        .arg(out_dir.path())
        .output()
        .expect("the binary runs");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(
        !out.status.success(),
        "bad input must fail; stderr: {stderr}"
    );
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "a panic: {stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line expected, got: {stderr}");
    assert!(lines[0].starts_with("error: "), "got: {stderr}");
    stderr
}

fn assert_has(stderr: &str, parts: &[&str]) {
    for p in parts {
        assert!(stderr.contains(p), "expected `{p}` in: {stderr}");
    }
}

#[test]
fn malformed_toml_names_file_and_line() {
    let (world, robot) = shipped();
    let text = scenario_text(&world, &robot).replace("duration = 1.0", "duration = = 1.0");
    let (_d, path) = common::temp_file("bad.toml", &text);
    let err = run_fails(&path);
    assert_has(&err, &[&format!("{}:3:", path.display()), "duration"]);
}

#[test]
fn unknown_key_is_rejected_with_its_name() {
    let (world, robot) = shipped();
    let text = scenario_text(&world, &robot).replace("beams = 90", "beems = 90");
    let (_d, path) = common::temp_file("bad.toml", &text);
    let err = run_fails(&path);
    assert_has(
        &err,
        &[
            &path.display().to_string(),
            "lidar.beems",
            "unknown field",
            "beams",
        ],
    );
}

#[test]
fn wrong_type_names_key_and_expected_type() {
    let (world, robot) = shipped();
    let text = scenario_text(&world, &robot).replace("rate = 10.0", "rate = \"fast\"");
    let (_d, path) = common::temp_file("bad.toml", &text);
    let err = run_fails(&path);
    assert_has(&err, &[":11:8:", "lidar.rate", "invalid type", "f64"]);
}

#[test]
fn missing_field_names_it() {
    let (world, robot) = shipped();
    let text = scenario_text(&world, &robot).replace("duration = 1.0\n", "");
    let (_d, path) = common::temp_file("bad.toml", &text);
    let err = run_fails(&path);
    assert_has(
        &err,
        &[&path.display().to_string(), "missing field `duration`"],
    );
}

#[test]
fn out_of_range_value_names_key_and_bound() {
    let (world, robot) = shipped();
    let text = scenario_text(&world, &robot).replace("beams = 90", "beams = 0");
    let (_d, path) = common::temp_file("bad.toml", &text);
    let err = run_fails(&path);
    assert_has(&err, &["lidar.beams", "expected", "found 0"]);

    let text = scenario_text(&world, &robot).replace("duration = 1.0", "duration = -5.0");
    let (_d, path) = common::temp_file("bad.toml", &text);
    let err = run_fails(&path);
    assert_has(&err, &["duration", "expected", "-5"]);
}

#[test]
fn radius_offsets_refuse_what_does_not_model_them() {
    let (world, robot) = shipped();
    let base = scenario_text(&world, &robot);
    for (extra, parts) in [
        (
            "\n[marks]\nradius_std = 0.003\nradius_max = 0.1\n",
            &["marks.radius_std", "radius_max", "found 0.003"][..],
        ),
        (
            "\n[marks]\nradius_std = 0.003\n\n[slam]\ncorrespondence = \"unknown\"\nassociation = \"jcbb\"\n",
            &["marks.radius_std", "jcbb", "found 0.003"][..],
        ),
        (
            "\n[marks]\nradius_std = 0.5\n",
            &["marks.radius_std", "at most marks.radius", "found 0.5"][..],
        ),
        (
            "\n[slam]\nduplicate_confidence = 0.99999\n",
            &[
                "slam.duplicate_confidence",
                "at most slam.new_feature_confidence",
                "found 0.99999",
            ][..],
        ),
    ] {
        let (_d, path) = common::temp_file("bad.toml", &format!("{base}{extra}"));
        let err = run_fails(&path);
        assert_has(&err, parts);
    }
}

#[test]
fn missing_model_file_is_named() {
    let (_, robot) = shipped();
    let world = Path::new("/nonexistent/world.xml");
    let (_d, path) = common::temp_file("bad.toml", &scenario_text(world, &robot));
    let err = run_fails(&path);
    assert_has(
        &err,
        &[
            "world",
            "/nonexistent/world.xml",
            "expected an existing file",
        ],
    );
}

#[test]
fn missing_scenario_file_is_named() {
    let err = run_fails(Path::new("/nonexistent/scenario.toml"));
    assert_has(
        &err,
        &["/nonexistent/scenario.toml", "cannot read the scenario"],
    );
}

#[test]
fn mjcf_that_mujoco_refuses_names_file_and_line() {
    let (_, robot) = shipped();
    let dir = tempfile::tempdir().expect("temp dir");
    let world = dir.path().join("world.xml");
    std::fs::write(
        &world,
        "<mujoco>\n  <worldbody>\n    <geom type=\"box\" size=\"1 1\" bogus=\"2\"/>\n  </worldbody>\n</mujoco>\n",
    )
    .unwrap();
    let scenario = dir.path().join("s.toml");
    std::fs::write(&scenario, scenario_text(&world, &robot)).unwrap();
    let err = run_fails(&scenario);
    assert_has(
        &err,
        &[
            &world.display().to_string(),
            "MuJoCo refused the world",
            "line 3",
        ],
    );
}

#[test]
fn bad_urdf_is_named() {
    let (world, _) = shipped();
    let dir = tempfile::tempdir().expect("temp dir");
    let robot = dir.path().join("robot.urdf");
    std::fs::write(&robot, "<notarobot/>\n").unwrap();
    let scenario = dir.path().join("s.toml");
    std::fs::write(&scenario, scenario_text(&world, &robot)).unwrap();
    let err = run_fails(&scenario);
    assert_has(&err, &[&robot.display().to_string(), "<robot>"]);

    // A real URDF that lacks the parts a differential drive needs.
    std::fs::write(
        &robot,
        "<robot name=\"r\"><link name=\"base_link\"/></robot>\n",
    )
    .unwrap();
    let err = run_fails(&scenario);
    assert_has(
        &err,
        &[&robot.display().to_string(), "base_link", "expected"],
    );
}

#[test]
fn slam_settings_are_checked() {
    let (world, robot) = shipped();
    let base = scenario_text(&world, &robot);
    let text = format!("{base}\n[control]\nsteer_by = \"slam\"\n");
    let (_d, path) = common::temp_file("bad.toml", &text);
    let err = run_fails(&path);
    assert_has(&err, &["control.steer_by", "no [slam] table"]);

    let text = format!("{base}\n[slam]\nassociation_confidence = 1.5\n");
    let (_d, path) = common::temp_file("bad.toml", &text);
    let err = run_fails(&path);
    assert_has(
        &err,
        &[
            "slam.association_confidence",
            "a probability in (0, 1)",
            "1.5",
        ],
    );

    let text = format!("{base}\n[slam]\ncorrespondence = \"guess\"\n");
    let (_d, path) = common::temp_file("bad.toml", &text);
    let err = run_fails(&path);
    assert_has(
        &err,
        &["slam.correspondence", "unknown variant `guess`", "known"],
    );
}

#[test]
fn unwritable_log_and_unreadable_replay_are_named() {
    let scenario = common::repo().join("scenarios/two_rows.toml");
    let out = common::mjslam()
        .arg("run")
        .arg(&scenario)
        .args(["--mcap", "/nonexistent/dir/run.mcap"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_has(&err, &["creating /nonexistent/dir/run.mcap"]);

    let (_d, garbage) = common::temp_file("garbage.mcap", "not an mcap file\n");
    let out = common::mjslam()
        .arg("replay")
        .arg(&garbage)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_has(&err, &[&garbage.display().to_string(), "not"]);
    assert_eq!(err.lines().count(), 1, "{err}");
}

#[test]
fn dataset_options_are_checked() {
    let vp = common::repo().join("data/victoria_park.txt");
    let dir = tempfile::tempdir().unwrap();
    for (args, expected) in [
        (
            &["--outlier-gate", "1.5"][..],
            &["--outlier-gate 1.5", "probability strictly between 0 and 1"][..],
        ),
        (&["--iterations", "0"], &["--iterations 0", "[1, 50]"]),
        (
            &["--iterations", "3", "--linearization", "fej"],
            &[
                "--iterations 3",
                "expected 1 with a linearization other than standard",
            ],
        ),
        (
            &["--estimator-cmd", "python3 examples/estimators/odometry.py"],
            &["a dataset is replayed by the EKF only"],
        ),
    ] {
        let out = common::mjslam()
            .args(["replay", "--dataset"])
            .arg(&vp)
            .arg("--out")
            .arg(dir.path())
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert_has(&err, expected);
        assert_eq!(err.lines().count(), 1, "{err}");
    }
}

/// The IMU's table is checked like every other: a rate whose period is not whole physics
/// steps, a figure out of its range, a bias instability below what the white noise and the
/// random walk alone give, and the gyro's fusion without an IMU, each one line naming the key.
#[test]
fn imu_settings_are_checked_naming_the_key() {
    let (world, robot) = shipped();
    let base = scenario_text(&world, &robot);
    for (extra, parts) in [
        (
            "\n[imu]\nrate = 200.0\n",
            &["imu.rate", "whole number of physics steps", "found 200.0"][..],
        ),
        (
            "\n[imu.gyro]\nnoise_density = -1.0\n",
            &["imu.gyro.noise_density", "[0, 10]", "found -1.0"][..],
        ),
        (
            "\n[imu.accel]\nbias_instability = 1e-6\n",
            &[
                "imu.accel.bias_instability",
                "the least Allan deviation",
                "1e-6",
            ][..],
        ),
        (
            "\n[slam]\nmotion = \"encoders+gyro\"\n",
            &["slam.motion", "without an [imu] table", "encoders+gyro"][..],
        ),
    ] {
        let text = if extra.starts_with("\n[imu.") {
            format!("{base}\n[imu]{extra}")
        } else {
            format!("{base}{extra}")
        };
        let (_d, path) = common::temp_file("bad.toml", &text);
        let err = run_fails(&path);
        assert_has(&err, parts);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
}
