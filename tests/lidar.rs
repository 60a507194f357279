//! The lidar against geometry: noise-free ranges equal the true distances, and no ray ever
//! reports the robot itself.

mod common;

use mjslam::geometry::Pose2;
use mjslam::hw::lidar::Lidar;
use mjslam::hw::noise_rng;
use mjslam::mission::Mission;
use mjslam::msg::WheelCommand;
use mjslam::scenario::{self, Perturbation};
use mjslam::sim::World;

/// A closed room whose inner faces are the planes x = 2.0, x = -1.5, y = 1.2, y = -1.8.
const ROOM: &str = r#"<mujoco model="room">
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <geom name="wall_east" type="box" pos="2.1 0 0.5" size="0.1 3 0.5"/>
    <geom name="wall_west" type="box" pos="-1.6 0 0.5" size="0.1 3 0.5"/>
    <geom name="wall_north" type="box" pos="0 1.3 0.5" size="3 0.1 0.5"/>
    <geom name="wall_south" type="box" pos="0 -1.9 0.5" size="3 0.1 0.5"/>
  </worldbody>
</mujoco>"#;

/// Distance from `o` along world bearing `phi` to the first of the room's walls.
fn room_distance(o: [f64; 2], phi: f64) -> f64 {
    let (s, c) = phi.sin_cos();
    let mut best = f64::INFINITY;
    for (x, dir) in [(2.0, c), (-1.5, c)] {
        let t = (x - o[0]) / dir;
        if t > 0.0 {
            best = best.min(t);
        }
    }
    for (y, dir) in [(1.2, s), (-1.8, s)] {
        let t = (y - o[1]) / dir;
        if t > 0.0 {
            best = best.min(t);
        }
    }
    best
}

#[test]
fn noise_free_ranges_match_geometry() {
    let robot = common::robot();
    let (_dir, room) = common::temp_file("room.xml", ROOM);
    let cfg = scenario::Lidar::default();
    assert_eq!((cfg.range_noise_std, cfg.dropout_probability), (0.0, 0.0));
    for start in [
        Pose2::new(0.1, -0.2, 0.7),
        Pose2::new(-1.2, 0.9, -2.6),
        Pose2::new(1.6, -1.4, 3.1),
    ] {
        let mut world = World::load(&room, &robot, &Perturbation::default(), 0.002, start).unwrap();
        world.set_command(WheelCommand::default());
        for _ in 0..250 {
            world.step();
        }
        let mut lidar = Lidar::new(&cfg, noise_rng(0, 2));
        let hits = world.cast_rays(lidar.bearings(), lidar.max_range());
        let scan = lidar.scan(world.time_ns(), &hits);
        let pose = world.truth().pose;
        let origin = pose.transform_point([robot.lidar_position[0], robot.lidar_position[1]]);
        let mut worst: f64 = 0.0;
        for (i, (range, hit)) in scan.ranges.iter().zip(&hits).enumerate() {
            let expected = room_distance(origin, pose.theta + robot.lidar_yaw + scan.angle(i));
            worst = worst.max((range - expected).abs());
            let geom = hit.geom.expect("a closed room returns every beam");
            let name = world.geom_name(geom).unwrap_or("");
            assert!(name.starts_with("wall_"), "beam {i} hit `{name}`");
        }
        assert!(worst < 1e-3, "from {start:?}: worst range error {worst} m");
    }
}

#[test]
fn no_ray_hits_the_robot_in_a_mission() {
    let mut s = common::scenario("office.toml");
    s.scenario.duration = 40.0;
    let mut mission = Mission::new(s).unwrap();
    let mut rec = common::Recorder::default();
    mission.run(&mut rec).unwrap();
    assert!(rec.hits.len() >= 390, "{} scans", rec.hits.len());
    let mut returns = 0;
    for hit in rec.hits.iter().flatten() {
        if let Some(g) = hit.geom {
            returns += 1;
            assert!(!mission.world.is_robot_geom(g), "a ray hit robot geom {g}");
            assert!(hit.distance > 0.05, "a return at {} m", hit.distance);
        }
    }
    assert!(returns > 100_000, "only {returns} returns");
}
