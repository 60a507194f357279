//! The lidar against geometry: noise-free ranges equal the true distances, and no ray ever
//! reports the robot itself.

use crate::common;

use mjslam::geometry::Pose2;
use mjslam::hw::lidar::Lidar;
use mjslam::mission::Mission;
use mjslam::msg::WheelCommand;
use mjslam::noise::rng as noise_rng;
use mjslam::scenario::{self, Perturbation};
use mjslam::sim::World;

/// A closed room whose inner faces are the planes x = 2.0, x = -1.5, y = 1.2, y = -1.8.
const ROOM: &str = include_str!("../worlds/room_lidar.xml");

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
        let mut lidar = Lidar::new(&cfg, noise_rng(0, mjslam::noise::Stream::Lidar));
        let hits = world.cast_rays(lidar.bearings(), lidar.max_range());
        let scan = lidar.read(world.time_ns(), &hits);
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

#[test]
fn an_outage_stops_the_scans_and_only_for_its_time() {
    // two_rows for 6 s at 10 Hz with the lidar out from 2 s to 3.5 s and from 5 s on: scans at
    // 0, 0.1, … 1.9 and 3.5 … 4.9 s (35), none inside; the odometry runs on throughout.
    let mut s = common::scenario("two_rows.toml");
    s.scenario.duration = 6.0;
    s.scenario.lidar.outages = vec![[2.0, 3.5], [5.0, 100.0]];
    let mut rec = common::Recorder::default();
    let summary = Mission::new(s).unwrap().run(&mut rec).unwrap();
    let stamps: Vec<f64> = rec.scans.iter().map(|s| s.stamp_ns as f64 * 1e-9).collect();
    assert!(
        stamps
            .iter()
            .all(|&t| !((2.0..3.5).contains(&t) || t >= 5.0)),
        "scans inside an outage: {stamps:?}"
    );
    assert_eq!(stamps.len(), 35, "{stamps:?}");
    assert!(
        rec.deltas.last().unwrap().stamp_ns as f64 * 1e-9 > 5.9,
        "the odometry stopped"
    );
    let slam = summary.slam.expect("[slam]");
    assert!(slam.steps.iter().all(|st| st.stamp_ns < 5_000_000_000));
}

/// The room with a glass pane (geom group 4) standing 1 m in front of its east wall.
const GLASS_ROOM: &str = include_str!("../worlds/glass_room.xml");

#[test]
fn the_lidar_sees_through_glass_to_the_wall_behind() {
    let robot = common::robot();
    let (_dir, room) = common::temp_file("glass.xml", GLASS_ROOM);
    let start = Pose2::new(0.0, 0.0, 0.0);
    let mut world = World::load(&room, &robot, &Perturbation::default(), 0.002, start).unwrap();
    let lidar = Lidar::new(
        &scenario::Lidar::default(),
        noise_rng(0, mjslam::noise::Stream::Lidar),
    );
    let hits = world.cast_rays(lidar.bearings(), lidar.max_range());
    // Beam 180 points ahead (+x): through the pane at x = 1 to the east wall's face at x = 2.
    let i = lidar
        .bearings()
        .iter()
        .position(|b| b.abs() < 1e-9)
        .unwrap();
    let ahead = &hits[i];
    let name = world.geom_name(ahead.geom.unwrap()).unwrap();
    assert_eq!(name, "wall_east");
    let lidar_x = robot.lidar_position[0];
    assert!(
        (ahead.distance - (2.0 - lidar_x)).abs() < 1e-3,
        "{}",
        ahead.distance
    );
}

#[test]
fn range_noise_grows_with_range_and_mixed_pixels_fall_between_the_surfaces() {
    use mjslam::truth::BeamTruth;
    let hit = |d: f64| BeamTruth {
        distance: d,
        geom: Some(0),
    };
    // Noise only: half the beams at 1 m, half at 6 m; σ = 1 cm + 0.5% of the range.
    let cfg = scenario::Lidar {
        beams: 200,
        range_noise_std: 0.01,
        range_noise_per_m: 0.005,
        ..scenario::Lidar::default()
    };
    let mut lidar = Lidar::new(&cfg, noise_rng(3, mjslam::noise::Stream::Lidar));
    let hits: Vec<BeamTruth> = (0..200)
        .map(|i| hit(if i < 100 { 1.0 } else { 6.0 }))
        .collect();
    let (mut near, mut far) = (Vec::new(), Vec::new());
    for _ in 0..200 {
        let scan = lidar.read(0, &hits);
        for (i, r) in scan
            .ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_finite())
        {
            if i < 100 {
                near.push(r - 1.0);
            } else {
                far.push(r - 6.0);
            }
        }
    }
    let sd = |e: &[f64]| (e.iter().map(|e| e * e).sum::<f64>() / e.len() as f64).sqrt();
    // 20 000 samples each: σ within 2% (the sampling error of σ is about 0.5%).
    assert!((sd(&near) / 0.015 - 1.0).abs() < 0.02, "{}", sd(&near));
    assert!((sd(&far) / 0.040 - 1.0).abs() < 0.02, "{}", sd(&far));

    // Mixed pixels, noise off: a pole at 2 m in front of a wall at 5 m, beams 40–59 on the
    // pole. The pole's edge beams (40, 59) and the wall's next to it (39, 60) return between
    // the two surfaces with probability 0.3; no other beam is touched.
    let cfg = scenario::Lidar {
        beams: 100,
        mixed_pixels: 0.3,
        ..scenario::Lidar::default()
    };
    let mut lidar = Lidar::new(&cfg, noise_rng(4, mjslam::noise::Stream::Lidar));
    let hits: Vec<BeamTruth> = (0..100)
        .map(|i| hit(if (40..60).contains(&i) { 2.0 } else { 5.0 }))
        .collect();
    let scans = 2000;
    let mut mixed = [0usize; 100];
    for _ in 0..scans {
        let scan = lidar.read(0, &hits);
        for (i, r) in scan.ranges.iter().enumerate() {
            let d = hits[i].distance;
            if r.is_finite() && (r - d).abs() > 1e-12 {
                assert!(
                    (2.0..=5.0).contains(r),
                    "beam {i}: {r} outside the two surfaces"
                );
                mixed[i] += 1;
            }
        }
    }
    for (i, &n) in mixed.iter().enumerate() {
        let at_edge = [39, 40, 59, 60].contains(&i);
        if at_edge {
            // Binomial(2000, 0.3): mean 600, σ 20.5.
            assert!(
                (n as f64 - 600.0).abs() < 5.0 * 20.5,
                "beam {i}: {n} mixed of {scans}"
            );
        } else {
            assert_eq!(n, 0, "beam {i} is at no discontinuity");
        }
    }
}

#[test]
fn in_a_mission_mixed_pixels_appear_only_at_depth_discontinuities() {
    // The realistic office's lidar on 30 s of its tour, its range noise off so that a return is
    // mixed exactly when it differs from the simulator's distance. Every mixed return has a
    // neighbouring beam more than 0.1 m nearer or farther (the simulator's per-beam truth), and
    // of the returns there a third (`mixed_pixels` 0.33) are mixed.
    let mut s = common::scenario("realistic.toml");
    s.scenario.duration = 30.0;
    s.scenario.lidar.range_noise_std = 0.0;
    s.scenario.lidar.range_noise_per_m = 0.0;
    let p = s.scenario.lidar.mixed_pixels;
    let mut mission = Mission::new(s).unwrap();
    let mut rec = common::Recorder::default();
    mission.run(&mut rec).unwrap();
    let (mut mixed, mut at_edges, mut across_geoms) = (0usize, 0usize, 0usize);
    for (scan, hits) in rec.scans.iter().zip(&rec.hits) {
        let n = hits.len();
        for i in 0..n {
            let (r, hit) = (scan.ranges[i], &hits[i]);
            if !(r.is_finite() && hit.distance.is_finite()) {
                continue;
            }
            let across: Vec<usize> = [(i + n - 1) % n, (i + 1) % n]
                .into_iter()
                .filter(|&j| {
                    hits[j].distance.is_finite() && (hits[j].distance - hit.distance).abs() > 0.1
                })
                .collect();
            let edge = !across.is_empty();
            at_edges += usize::from(edge);
            if (r - hit.distance).abs() > 1e-9 {
                mixed += 1;
                assert!(
                    edge,
                    "beam {i} at {:.3} s is mixed at no edge",
                    scan.stamp_ns as f64 * 1e-9
                );
                across_geoms += usize::from(across.iter().any(|&j| hits[j].geom != hit.geom));
            }
        }
    }
    let rate = mixed as f64 / at_edges as f64;
    let sd = (p * (1.0 - p) / at_edges as f64).sqrt();
    eprintln!(
        "{mixed} mixed returns of {at_edges} at depth discontinuities ({rate:.3}); \
         {across_geoms} of them next to another geom"
    );
    assert!(at_edges > 1000, "{at_edges} returns at edges");
    assert!(
        (rate - p).abs() < 5.0 * sd,
        "{rate} mixed, {p} asked (σ {sd})"
    );
}

/// Every primitive a lidar ray can meet, turned about all three axes (a ramp the scan meets
/// from 1 m on, at the side of a plane it can see, and a wall), with the geoms
/// `mj_multiRay` leaves out: glass (group 4), a transparent geom and one of a transparent
/// material.
const SHAPES: &str = include_str!("../worlds/shapes.xml");

/// The lidar's own cull (`World::cast_rays`) answers what MuJoCo's `mj_multiRay` answers, bit
/// for bit: in every shipped world, from each of its route's waypoints, with the robot driven
/// about by random wheel commands (so it rolls, pitches and meets the walls), the walkers
/// moved, 40 casts a place; and in a world of every primitive (tilted planes, turned boxes,
/// cylinders, a capsule, a sphere, an ellipsoid, a free body, and the geoms both leave out),
/// with a range of 8 m and of 2.5 m (which cuts the ramp off).
#[test]
fn the_lidars_cull_answers_what_mj_multiray_answers() {
    use rand::{Rng, SeedableRng};
    let robot = common::robot();
    let lidar = Lidar::new(
        &scenario::Lidar::default(),
        noise_rng(0, mjslam::noise::Stream::Lidar),
    );
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
    let (_dir, shapes) = common::temp_file("shapes.xml", SHAPES);
    let at = vec![[0.0, 0.0], [1.0, -1.0], [-2.0, 0.5]];
    let mut places: Vec<(std::path::PathBuf, Perturbation, f64, Vec<[f64; 2]>)> = vec![
        (shapes.clone(), Perturbation::default(), 8.0, at.clone()),
        (shapes, Perturbation::default(), 2.5, at),
    ];
    for entry in std::fs::read_dir(common::repo().join("scenarios")).unwrap() {
        let s = scenario::LoadedScenario::load(&entry.unwrap().path()).unwrap();
        let mut at = vec![[s.scenario.start[0], s.scenario.start[1]]];
        at.extend(s.scenario.route.waypoints.iter().step_by(3));
        places.push((
            s.world_path,
            s.scenario.perturbation,
            s.scenario.lidar.max_range,
            at,
        ));
    }
    let (mut casts, mut returns) = (0, 0);
    for (path, perturbation, max_range, at) in &places {
        for p in at {
            let start = Pose2::new(p[0], p[1], rng.random_range(-3.1..3.1));
            let mut world = World::load(path, &robot, perturbation, 0.002, start).unwrap();
            let walkers = world.walkers();
            for _ in 0..40 {
                let turn = rng.random_range(-8.0..8.0);
                world.set_command(WheelCommand {
                    left: 6.0 - turn,
                    right: 6.0 + turn,
                });
                for (_, m) in &walkers {
                    let q = world.mocap_positions()[*m];
                    let step = [rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3)];
                    world.set_walker(*m, [q[0] + step[0], q[1] + step[1]]);
                }
                for _ in 0..rng.random_range(1..60) {
                    world.step();
                }
                let ours = world.cast_rays(lidar.bearings(), *max_range);
                let mujoco = world.cast_rays_by_mujoco(lidar.bearings(), *max_range);
                for (i, (a, b)) in ours.iter().zip(&mujoco).enumerate() {
                    assert!(
                        a.geom == b.geom && a.distance.to_bits() == b.distance.to_bits(),
                        "{}: beam {i} at t = {} ns: {a:?} against mj_multiRay's {b:?}",
                        path.display(),
                        world.time_ns()
                    );
                }
                casts += 1;
                returns += ours.iter().filter(|h| h.geom.is_some()).count();
            }
        }
    }
    assert!(casts >= 1500, "{casts} casts");
    assert!(returns >= casts * 100, "{returns} returns in {casts} casts");
}
