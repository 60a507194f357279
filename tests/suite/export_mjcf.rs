//! `mjslam export-mjcf`: the scenario's world with the robot in it as one standalone MJCF whose
//! lidar is a ring of MuJoCo `rangefinder` sensors. Read back by MuJoCo's own Python package
//! (PyPI `mujoco` 3.17.0, the library the simulator links): in the state of a mission under
//! way, every rangefinder reads what mjslam's lidar casts for that beam, to 1e-9 m; and the
//! file steps the same physics as the simulator.

use crate::common;

use mjslam::hw::lidar::Lidar;
use mjslam::mission::Mission;
use mjslam::msg::WheelCommand;
use mjslam::noise::rng as noise_rng;
use mjslam::sim::mjcf::{LEFT_MOTOR, RIGHT_MOTOR, beam_name};

/// The readings of the exported model's rangefinders in the state `mission.world` is in, and
/// its qpos after `steps` steps with `command` held from its initial state.
fn read_back(
    name: &str,
    mission: &Mission,
    command: WheelCommand,
    steps: usize,
) -> serde_json::Value {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join(format!("{name}.xml"));
    let out = common::mjslam()
        .arg("export-mjcf")
        .arg(&mission.scenario.path)
        .arg(&model)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "export-mjcf {name}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let state = dir.path().join("state.json");
    let json = serde_json::json!({
        "qpos": mission.world.qpos(),
        "mocap_pos": mission.world.mocap_positions(),
        "ctrl": { LEFT_MOTOR: command.left, RIGHT_MOTOR: command.right },
        "steps": steps,
    });
    std::fs::write(&state, json.to_string()).unwrap();
    common::python("mujoco_rangefinders.py", &[&model, &state])
}

/// Drives the mission's robot on a curve for `steps` physics steps (moving the walkers to
/// `walkers`, if any), then checks every rangefinder of the exported model against the scan the
/// lidar makes (noise off) there; returns the largest difference and the number of returns.
fn rangefinders_equal_the_scan(scenario: &str, walkers: &[[f64; 2]]) -> (f64, usize) {
    let s = common::scenario(scenario);
    let mut mission = Mission::new(s).unwrap();
    let command = WheelCommand {
        left: 6.0,
        right: 9.0,
    };
    mission.world.set_command(command);
    for _ in 0..1500 {
        mission.world.step();
    }
    let moving = mission.world.walkers();
    for (i, xy) in walkers.iter().enumerate() {
        mission.world.set_walker(moving[i].1, *xy);
    }
    // One more step: the walkers' geoms move in its kinematics, as in a mission.
    mission.world.step();
    assert!(
        mission.world.truth().pose.theta.abs() > 0.3,
        "the robot turned"
    );

    let mut cfg = mission.scenario.scenario.lidar.clone();
    cfg.range_noise_std = 0.0;
    cfg.range_noise_per_m = 0.0;
    cfg.dropout_probability = 0.0;
    cfg.mixed_pixels = 0.0;
    let mut lidar = Lidar::new(&cfg, noise_rng(0, mjslam::noise::Stream::Export));
    let bearings = lidar.bearings().to_vec();
    let hits = mission.world.cast_rays(&bearings, cfg.max_range);
    let scan = lidar.read(0, &hits);
    let on_walkers = hits
        .iter()
        .filter(|h| {
            h.geom
                .is_some_and(|g| mission.world.moving_geom(g).is_some())
        })
        .count();
    eprintln!(
        "{scenario}: robot at {:?}, {on_walkers} beams on walkers",
        mission.world.truth().pose
    );
    if !walkers.is_empty() {
        assert!(on_walkers >= 10, "{on_walkers} beams on the walkers");
    }

    let back = read_back(scenario, &mission, command, 0);
    assert_eq!(back["mujoco"], "3.17.0");
    let readings = back["readings"].as_object().unwrap();
    assert_eq!(readings.len(), bearings.len(), "one rangefinder per beam");
    let (mut worst, mut returns) = (0.0f64, 0);
    for (i, r) in scan.ranges.iter().enumerate() {
        let sensed = readings[&beam_name(i)].as_f64().unwrap();
        if r.is_finite() {
            worst = worst.max((sensed - r).abs());
            returns += 1;
        } else {
            // No return in the scan: no hit, or one outside the lidar's range.
            assert!(
                sensed < 0.0 || sensed < cfg.min_range || sensed > cfg.max_range,
                "{scenario}: beam {i} reads {sensed} m where the scan has no return"
            );
        }
    }
    assert!(
        worst <= 1e-9,
        "{scenario}: a rangefinder differs from the scan by {worst} m"
    );
    (worst, returns)
}

#[test]
fn the_office_s_rangefinders_read_the_scan() {
    let (worst, returns) = rangefinders_equal_the_scan("office.toml", &[]);
    assert!(returns > 300, "{returns} returns");
    eprintln!("office: {returns} returns, largest difference {worst:e} m");
}

#[test]
fn the_walkers_are_in_the_exported_model_and_seen_where_they_are() {
    // The robot ends at (-4.24, 0.67) heading 1.46 rad after the curve: both people put beside
    // it, in view.
    let (worst, returns) = rangefinders_equal_the_scan("people.toml", &[[-3.0, 1.6], [-4.6, 0.0]]);
    assert!(returns > 300, "{returns} returns");
    eprintln!("people: {returns} returns, largest difference {worst:e} m");
}

#[test]
fn the_exported_model_steps_the_simulator_s_physics() {
    let s = common::scenario("office.toml");
    let mut mission = Mission::new(s).unwrap();
    let back = read_back(
        "office",
        &mission,
        WheelCommand {
            left: 6.0,
            right: 9.0,
        },
        1000,
    );
    assert_eq!(
        back["timestep"].as_f64().unwrap(),
        mission.scenario.scenario.physics.timestep
    );
    mission.world.set_command(WheelCommand {
        left: 6.0,
        right: 9.0,
    });
    for _ in 0..1000 {
        mission.world.step();
    }
    let theirs: Vec<f64> = back["qpos_after_steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let ours = mission.world.qpos();
    assert_eq!(theirs.len(), ours.len());
    let worst = ours
        .iter()
        .zip(&theirs)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    // 2 s of driving: the robot moved ~0.75 m and turned; the same model steps to the same state.
    let start = mission.scenario.scenario.start;
    let moved = (ours[0] - start[0]).hypot(ours[1] - start[1]);
    assert!(moved > 0.3, "the robot moved {moved} m");
    eprintln!("physics: qpos differs by {worst:e} after 1000 steps");
    assert!(worst <= 1e-9, "qpos differs by {worst} after 1000 steps");
}

#[test]
fn glass_is_named_where_the_rangefinders_and_the_lidar_part() {
    let dir = tempfile::tempdir().unwrap();
    let out = common::mjslam()
        .arg("export-mjcf")
        .arg(common::repo().join("scenarios/realistic.toml"))
        .arg(dir.path().join("sub/realistic.xml"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(dir.path().join("sub/realistic.xml").exists());
    assert!(
        stderr.contains("glass") && stderr.contains("divider_north"),
        "{stderr}"
    );
}
