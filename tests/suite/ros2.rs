//! `run --mcap-profile ros2` writes a ROS 2 bag that the ROS 2 tools read: the PyPI `rosbags`
//! (pinned in the test venv) deserializes every message of every topic with its ROS 2 Humble
//! type store, with as many messages per topic as the foxglove-profile log of the same run holds
//! of the same data; evo's bag reader scores `/slam/pose` against `/ground_truth/pose` with the
//! run's own ATE; and the TF tree `map → odom → base_link` is the SLAM pose.

use crate::common;

use std::path::Path;

use serde_json::Value;

/// `mjslam run two_rows` with `args`; its metrics.json.
fn run(dir: &Path, args: &[&str]) -> Value {
    let out = common::mjslam()
        .arg("run")
        .arg(common::repo().join("scenarios/two_rows.toml"))
        .args(["--duration", "30", "--out"])
        .arg(dir)
        .args(args)
        .output()
        .expect("the binary runs");
    common::assert_ok(&out);
    serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap()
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

    let r = common::python("read_ros2.py", &[&bag]);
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
    let f = common::python("read_mcap.py", &[&fox]);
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
    // The occupancy grids as nav_msgs/msg/OccupancyGrid, decoded by rosbags: the same cells as
    // the foxglove profile's foxglove.Grid of the same run.
    assert_eq!((n("/map"), n("/truth/map")), (m("/map"), 1));
    assert!(
        n("/map") >= 6,
        "30 s of grids every 5 s and at the end: {}",
        n("/map")
    );
    let fox_grids = common::python("read_grids.py", &[&fox]);
    for topic in ["/map", "/truth/map"] {
        let (g, h) = (&r["grids"][topic], &fox_grids[topic]);
        assert_eq!(g["frame_id"], "map", "{topic}");
        assert_eq!(g["out_of_range"], 0, "{topic}");
        assert!(
            (g["resolution"].as_f64().unwrap() - 0.05).abs() < 1e-7,
            "{topic}"
        );
        for key in ["cells", "occupied", "free", "unknown"] {
            assert_eq!(g[key], h[key], "{topic} {key}");
        }
        assert_eq!(g["times"], h["times"], "{topic}");
    }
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
    let e = common::python(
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

/// The office's true walls, from the world file through the simulator's labeller.
fn office_walls() -> Vec<mjslam::truth::TrueLine> {
    let s = common::scenario("office.toml");
    let st = s.scenario.start;
    let world = mjslam::sim::World::load(
        &s.world_path,
        &common::robot(),
        &s.scenario.perturbation,
        s.scenario.physics.timestep,
        mjslam::geometry::Pose2::new(st[0], st[1], st[2]),
    )
    .expect("the office loads");
    mjslam::sim::label::Labeller::new(&world)
        .true_map()
        .lines
        .clone()
}

#[test]
fn replaying_a_ros2_bag_maps_the_office_walls_from_scan_and_odom_alone() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("office.mcap");
    let office = common::repo().join("scenarios/office.toml");
    let status = common::mjslam()
        .arg("run")
        .arg(&office)
        .args(["--mcap-profile", "ros2", "--mcap"])
        .arg(&bag)
        .output()
        .unwrap();
    assert!(status.status.success());
    let out = dir.path().join("replayed");
    let replay = common::mjslam()
        .arg("replay")
        .arg(&bag)
        .args([
            "--scan-topic",
            "/scan",
            "--odom-topic",
            "/odom",
            "--scenario",
        ])
        .arg(&office)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&replay.stdout);
    common::assert_ok(&replay);
    assert!(stdout.contains("laser mount from /tf_static"), "{stdout}");
    // The bag's odometry carries its covariance: the model is not needed.
    assert!(stdout.contains("(0 without a covariance"), "{stdout}");
    let matched = walls_matched(&out.join("map.csv")).expect("every line a wall, once");
    assert!(matched >= 10, "{matched} of the office's walls mapped");
    assert!(out.join("slam.png").exists() && out.join("slam.tum").exists());
}

/// How many of the office's walls the lines of a replay's map.csv stand for, each within the
/// office test's tolerances (3 cm, 1°) of its wall; an error naming the first line that is no
/// wall or a wall's second line.
fn walls_matched(map_csv: &Path) -> Result<usize, String> {
    let csv = std::fs::read_to_string(map_csv).unwrap();
    let mut rows = csv.lines();
    let header: Vec<&str> = rows.next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (rho, phi) = (column("x_or_rho"), column("y_or_phi"));
    let lines: Vec<(f64, f64)> = rows
        .filter(|l| l.starts_with("line,"))
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[rho].parse().unwrap(), f[phi].parse().unwrap())
        })
        .collect();
    let walls = office_walls();
    let mut matched = std::collections::BTreeSet::new();
    for (rho, phi) in &lines {
        let near: Vec<&mjslam::truth::TrueLine> = walls
            .iter()
            .filter(|w| {
                (rho - w.rho).abs() < 0.03
                    && mjslam::geometry::wrap_angle(phi - w.phi).abs().to_degrees() < 1.0
            })
            .collect();
        let Some(wall) = near.first() else {
            return Err(format!(
                "line ρ {rho:.3} m, φ {:.2}° is no wall of the office",
                phi.to_degrees()
            ));
        };
        if !matched.insert(wall.name.clone()) {
            return Err(format!("{} mapped twice", wall.name));
        }
    }
    Ok(matched.len())
}

#[test]
fn a_rotating_lidars_bag_is_de_skewed_on_replay_with_the_bags_odometry() {
    // The office with a rotating lidar (`lidar.skew`), recorded as a ROS 2 bag, replayed from
    // /scan and /odom with and without `[perception] deskew`.
    let dir = tempfile::tempdir().unwrap();
    let office = std::fs::read_to_string(common::repo().join("scenarios/office.toml")).unwrap();
    let models = common::repo().join("models");
    let skewed = office
        .replace("\"../models", &format!("\"{}", models.display()))
        .replace("[lidar]\n", "[lidar]\nskew = true\n");
    assert!(skewed.contains("skew = true"));
    let (plain, deskew) = (dir.path().join("skew.toml"), dir.path().join("deskew.toml"));
    std::fs::write(&plain, &skewed).unwrap();
    std::fs::write(&deskew, format!("{skewed}\n[perception]\ndeskew = true\n")).unwrap();
    let bag = dir.path().join("skew.mcap");
    let status = common::mjslam()
        .arg("run")
        .arg(&plain)
        .args(["--mcap-profile", "ros2", "--mcap"])
        .arg(&bag)
        .output()
        .unwrap();
    common::assert_ok(&status);
    let replay = |scenario: &Path, out: &Path| {
        let r = common::mjslam()
            .arg("replay")
            .arg(&bag)
            .arg("--scenario")
            .arg(scenario)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap();
        common::assert_ok(&r);
        String::from_utf8_lossy(&r.stdout).into_owned()
    };
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let stdout = replay(&plain, &a);
    assert!(stdout.contains("(0 de-skewed"), "{stdout}");
    assert!(
        walls_matched(&a.join("map.csv")).is_err(),
        "skewed scans map only walls?"
    );
    let stdout = replay(&deskew, &b);
    // Every scan of the bag de-skewed: "N scans on /scan (N de-skewed".
    let scans = stdout
        .split(" scans on ")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|n| n.parse::<usize>().ok())
        .unwrap_or_else(|| panic!("no scan count in {stdout}"));
    assert!(scans > 1000, "{stdout}");
    assert!(stdout.contains(&format!("({scans} de-skewed")), "{stdout}");
    let matched = walls_matched(&b.join("map.csv")).unwrap();
    assert!(matched >= 10, "{matched} walls");
}

#[test]
fn a_bag_without_the_topics_or_with_other_types_on_them_is_a_one_line_error() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("b.mcap");
    run(
        &dir.path().join("run"),
        &["--mcap", bag.to_str().unwrap(), "--mcap-profile", "ros2"],
    );
    let office = common::repo().join("scenarios/office.toml");
    let replay = |args: &[&str]| {
        let out = common::mjslam()
            .arg("replay")
            .arg(&bag)
            .args(args)
            .arg("--out")
            .arg(dir.path().join("r"))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let e = String::from_utf8_lossy(&out.stderr).trim().to_owned();
        assert_eq!(e.lines().count(), 1, "{e}");
        e
    };
    let with = |scan: &str, odom: &str| {
        replay(&[
            "--scan-topic",
            scan,
            "--odom-topic",
            odom,
            "--scenario",
            office.to_str().unwrap(),
        ])
    };
    let e = with("/laser", "/odom");
    assert!(
        e.contains("b.mcap")
            && e.contains("no messages on /laser")
            && e.contains("/scan (sensor_msgs/msg/LaserScan)"),
        "{e}"
    );
    let e = with("/scan", "/ground_truth/pose");
    assert!(
        e.contains("/ground_truth/pose is of type `geometry_msgs/msg/PoseWithCovarianceStamped`, expected `nav_msgs/msg/Odometry`"),
        "{e}"
    );
    let e = with("/odom", "/odom");
    assert!(
        e.contains(
            "/odom is of type `nav_msgs/msg/Odometry`, expected `sensor_msgs/msg/LaserScan`"
        ),
        "{e}"
    );
    let e = replay(&[]);
    assert!(e.contains("b.mcap") && e.contains("--scenario"), "{e}");
    // Only the EKF replays a bag: another estimator is refused, by name.
    for (flag, spec, name) in [
        ("--estimator", "odometry", "odometry"),
        (
            "--estimator-cmd",
            "python3 examples/estimators/odometry.py",
            "odometry.py",
        ),
    ] {
        let e = replay(&[flag, spec, "--scenario", office.to_str().unwrap()]);
        assert!(
            e.contains(name) && e.contains("a ROS 2 bag is replayed by the EKF only"),
            "{e}"
        );
    }
    // From the library, the same errors are typed: the file, the place, the problem.
    let e = mjslam::source::ros2::read(&bag, "/scan", "/ground_truth/pose").unwrap_err();
    assert!(
        e.file == bag
            && e.place == mjslam::source::Place::File
            && matches!(&*e.problem, mjslam::source::Problem::Format(s) if s.starts_with("/ground_truth/pose is of type")),
        "{e:?}"
    );
}

#[test]
fn odometry_stamped_back_in_time_is_a_one_line_error() {
    use mjslam::geometry::Pose2;
    use mjslam::run::{Event, Sink};
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("back.mcap");
    let mut sink = mjslam::log::ros2::Ros2Sink::create(&bag).unwrap();
    sink.event(&Event::Start(Box::new(mjslam::run::RunStart {
        scenario_toml: String::new(),
        scenario_path: String::new(),
        start: Pose2::default(),
        sensor: Pose2::default(),
        truth: Default::default(),
        encoders: Vec::new(),
        description: None,
        true_grid: None,
    })));
    for ns in [0, 20_000_000, 10_000_000] {
        sink.event(&Event::Odometry(mjslam::run::OdometryReading {
            stamp_ns: ns,
            delta: None,
            pose: Pose2::default(),
        }));
    }
    sink.event(&Event::Scan(Box::new(mjslam::run::Scan {
        scan: mjslam::msg::LaserScan {
            stamp_ns: 30_000_000,
            angle_min: 0.0,
            angle_increment: 0.1,
            range_min: 0.05,
            range_max: 8.0,
            ranges: vec![1.0; 10],
            time_increment: 0.0,
            scan_time: 0.1,
            angles: None,
        },
        truth: Vec::new(),
    })));
    sink.finish(None).unwrap();
    let out = common::mjslam()
        .arg("replay")
        .arg(&bag)
        .arg("--scenario")
        .arg(common::repo().join("scenarios/office.toml"))
        .arg("--out")
        .arg(dir.path().join("r"))
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr).trim().to_owned();
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(
        e.contains("back.mcap: /odom: message 2 is stamped 0.010000000 s, before the one before it (0.020000000 s)"),
        "{e}"
    );
}
