//! `run --mcap-profile ros2` writes a ROS 2 bag that the ROS 2 tools read: the PyPI `rosbags`
//! (pinned in the test venv) deserializes every message of every topic with its ROS 2 Humble
//! type store, with as many messages per topic as the foxglove-profile log of the same run holds
//! of the same data; evo's bag reader scores `/slam/pose` against `/ground_truth/pose` with the
//! run's own ATE; and the TF tree `map → odom → base_link` is the SLAM pose.

mod common;

use std::path::Path;
use std::process::Command;

use serde_json::Value;

/// `mjslam run two_rows` with `args`; its metrics.json.
fn run(dir: &Path, args: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_mjslam"))
        .arg("run")
        .arg(common::repo().join("scenarios/two_rows.toml"))
        .args(["--duration", "30", "--out"])
        .arg(dir)
        .args(args)
        .output()
        .expect("the binary runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap()
}

fn python(script: &str, args: &[&Path]) -> Value {
    let out = Command::new(common::venv("python"))
        .arg(common::repo().join("tests/py").join(script))
        .args(args)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "{script} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the script prints JSON")
}

#[test]
fn a_ros2_profile_run_is_read_by_rosbags_and_scored_by_evo() {
    let dir = tempfile::tempdir().unwrap();
    let (fox_dir, ros_dir) = (dir.path().join("fox"), dir.path().join("ros"));
    let (fox, bag) = (
        dir.path().join("run.mcap"),
        dir.path().join("run_ros2.mcap"),
    );
    run(&fox_dir, &["--mcap", fox.to_str().unwrap()]);
    let metrics = run(
        &ros_dir,
        &["--mcap", bag.to_str().unwrap(), "--mcap-profile", "ros2"],
    );

    let r = python("read_ros2.py", &[&bag]);
    assert_eq!(r["profile"], "ros2");
    assert_eq!(r["schema_encodings"], serde_json::json!(["ros2msg"]));
    assert_eq!(r["message_encodings"], serde_json::json!(["cdr"]));
    assert_eq!(
        r["custom_types"],
        serde_json::json!(["mjslam_msgs/msg/Record"])
    );
    let n = |topic: &str| r["counts"][topic].as_u64().unwrap_or(0);
    let total: u64 = r["counts"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(r["statistics_messages"].as_u64(), Some(total));

    // The same run's foxglove-profile log, read by the PyPI mcap reader.
    let f = python("read_mcap.py", &[&fox]);
    let m = |topic: &str| f["counts"][topic].as_u64().unwrap_or(0);
    let readings = m("/odometry");
    assert!(readings > 2000, "{readings} encoder readings in 30 s");
    for (ros, foxglove) in [
        ("/scan", "/lidar/scan"),
        ("/odom", "/odometry"),
        ("/ground_truth/pose", "/truth/pose"),
        ("/slam/pose", "/odometry"),
        ("/joint_states", "/wheel_ticks"),
        ("/mjslam/slam_step", "/slam/step"),
        ("/mjslam/marks", "/perception/marks"),
        ("/mjslam/observation_truth", "/truth/observations"),
        ("/mjslam/run_start", "/run/start"),
        ("/mjslam/run_end", "/run/end"),
    ] {
        assert_eq!(n(ros), m(foxglove), "{ros} against {foxglove}");
    }
    // /tf: odom → base_link at every reading, map → odom at every SLAM step.
    assert_eq!(n("/tf"), m("/odometry") + m("/slam/step"));
    assert_eq!((n("/tf_static"), n("/ground_truth/map")), (1, 1));
    assert!(
        n("/slam/map") >= 60,
        "the map every 0.5 s: {}",
        n("/slam/map")
    );

    // A scan as the lidar made it: 360 beams, the poles in front of the start seen.
    let scan = r["first_scan"].as_array().unwrap();
    assert_eq!(scan.len(), 360);
    assert!(scan.iter().filter(|v| v.as_f64().is_some()).count() > 10);

    // map → odom → base_link is the SLAM step's pose at every step.
    assert_eq!(r["tf_checked"].as_u64(), Some(m("/slam/step")));
    assert!(
        r["tf_gap_xy"].as_f64().unwrap() < 1e-9,
        "{}",
        r["tf_gap_xy"]
    );
    assert!(r["tf_gap_theta"].as_f64().unwrap() < 1e-9);

    // evo's APE between the two pose topics, from the bag, is the run's ATE.
    let e = python(
        "evo_bag_ape.py",
        &[
            &bag,
            Path::new("/ground_truth/pose"),
            Path::new("/slam/pose"),
        ],
    );
    let (evo, ours) = (
        e["ape_rmse"].as_f64().unwrap(),
        metrics["ate"].as_f64().unwrap(),
    );
    assert_eq!(e["poses"].as_u64(), Some(readings));
    assert!(
        (evo - ours).abs() < 1e-6,
        "evo {evo} against the run's ATE {ours}"
    );
}
