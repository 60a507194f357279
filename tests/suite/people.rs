//! `scenarios/people.toml`: two people walk through the office (mocap bodies moved along the
//! scenario's `[[walkers]]` routes). The lidar sees them, where they are at each scan; the truth
//! labels what they return as dynamic; the map keeps the walls only.

use crate::common;

use mjslam::geometry::FeatureKind;
use mjslam::mission::Mission;

#[test]
fn walkers_are_seen_moving_and_the_map_keeps_only_the_walls() {
    let s = common::scenario("people.toml");
    let walkers = s.scenario.walkers.clone();
    assert_eq!(walkers.len(), 2);
    let mut mission = Mission::new(s).unwrap();
    let mut rec = common::Recorder::default();
    let summary = mission.run(&mut rec).unwrap();
    assert!(summary.end.route_done);
    // Returns off each person, and where: each within 0.25 m (its radius 0.2, plus noise) of
    // where its route puts it at that scan.
    let mut seen = [0usize; 2];
    for ((scan, hits), truth) in rec
        .scans
        .iter()
        .zip(&rec.hits)
        .zip(rec.truth.iter().step_by(10))
    {
        assert_eq!(truth.stamp_ns, scan.stamp_ns);
        let lidar = truth.pose.oplus(&mjslam::geometry::Pose2::new(
            mission.robot.lidar_position[0],
            mission.robot.lidar_position[1],
            mission.robot.lidar_yaw,
        ));
        for (i, hit) in hits.iter().enumerate() {
            let Some(g) = hit.geom else { continue };
            if mission.world.moving_geom(g).is_none() {
                continue;
            }
            let name = mission.world.geom_name(g).unwrap();
            let k = usize::from(name == "person_2");
            let a = scan.angle(i);
            let p = lidar.transform_point([hit.distance * a.cos(), hit.distance * a.sin()]);
            let at = walkers[k].position(scan.stamp_ns as f64 * 1e-9);
            let d = (p[0] - at[0]).hypot(p[1] - at[1]);
            assert!(d < 0.25, "{name} returned {d:.3} m from where it walks");
            seen[k] += 1;
        }
    }
    assert!(
        seen[0] > 500 && seen[1] > 100,
        "returns off the people: {seen:?}"
    );
    let rec = summary.slam.unwrap();
    // No feature of a person: the people's returns never make a line (too short and curved),
    // and a line would be labelled dynamic.
    let mapped = rec.features_per_truth(FeatureKind::Line);
    assert!(
        mapped
            .keys()
            .all(|k| !k.starts_with(mjslam::sim::label::DYNAMIC)),
        "{mapped:?}"
    );
    assert_eq!(rec.spurious_lines(), 0);
    assert_eq!(rec.wrong_associations(), 0);
    assert!(rec.slam_ate() < 0.01, "ATE {:.4} m", rec.slam_ate());
}

#[test]
fn ten_seeds_among_walkers_map_no_person_and_associate_nothing_wrongly() {
    // walker_2's last leg crosses the robot's path in the south room (y = −2.5 at x = 2.5).
    for seed in 1..=10 {
        let mut s = common::scenario("people.toml");
        s.scenario.seed = seed;
        let summary = Mission::new(s)
            .unwrap()
            .run(&mut mjslam::run::NoSink)
            .unwrap();
        let rec = summary.slam.unwrap();
        let confirmed_people = rec
            .final_map()
            .iter()
            .filter(|f| f.confirmed)
            .filter(|f| {
                rec.feature_truth()
                    .get(&f.uid)
                    .cloned()
                    .flatten()
                    .is_some_and(|t| t.starts_with(mjslam::sim::label::DYNAMIC))
            })
            .count();
        assert_eq!(confirmed_people, 0, "seed {seed}: a person in the map");
        assert_eq!(rec.wrong_associations(), 0, "seed {seed}");
        assert_eq!(rec.spurious_lines(), 0, "seed {seed}");
    }
}

#[test]
fn the_logs_draw_the_walkers_where_they_walk() {
    // 20 s of the people scenario with both logs, and a replay of its MCAP with both logs:
    // every /truth/walkers message (10 Hz) puts each person where its route says at that time,
    // /scene/walkers draws them as cylinders of the world's person geoms (0.2 m radius, 1.7 m
    // tall: models/worlds/office_people.xml), and the .rrd has a disc per person at the same
    // places (f32).
    let dir = tempfile::tempdir().unwrap();
    let scenario = common::repo().join("scenarios/people.toml");
    let walkers = common::scenario("people.toml").scenario.walkers.clone();
    let run = |args: &[&std::ffi::OsStr]| {
        let out = common::mjslam().args(args).output().unwrap();
        common::assert_ok(&out);
    };
    let (mcap, rrd) = (dir.path().join("run.mcap"), dir.path().join("run.rrd"));
    let (mcap2, rrd2) = (
        dir.path().join("replay.mcap"),
        dir.path().join("replay.rrd"),
    );
    run(&[
        "run".as_ref(),
        scenario.as_os_str(),
        "--duration".as_ref(),
        "20".as_ref(),
        "--mcap".as_ref(),
        mcap.as_os_str(),
        "--rrd".as_ref(),
        rrd.as_os_str(),
    ]);
    run(&[
        "replay".as_ref(),
        mcap.as_os_str(),
        "--mcap".as_ref(),
        mcap2.as_os_str(),
        "--rrd".as_ref(),
        rrd2.as_os_str(),
    ]);
    for (mcap, rrd) in [(&mcap, &rrd), (&mcap2, &rrd2)] {
        let logs = common::python("read_walkers.py", &[mcap, rrd]);
        let truth = logs["truth"].as_array().unwrap();
        let scene = logs["scene"].as_array().unwrap();
        assert_eq!(truth.len(), 201, "{}", mcap.display());
        assert_eq!(scene.len(), truth.len());
        for (t, s) in truth.iter().zip(scene) {
            let t_ns = t["t_ns"].as_u64().unwrap();
            assert_eq!(s["t_ns"].as_u64(), Some(t_ns));
            for (k, w) in walkers.iter().enumerate() {
                let expected = w.position(t_ns as f64 * 1e-9);
                let logged = &t["walkers"][k];
                assert_eq!(logged["name"], w.body.as_str());
                for i in 0..2 {
                    let v = logged["position"][i].as_f64().unwrap();
                    assert!((v - expected[i]).abs() < 1e-12, "{v} vs {expected:?}");
                }
                assert!((logged["radius"].as_f64().unwrap() - 0.2).abs() < 1e-12);
                assert!((logged["height"].as_f64().unwrap() - 1.7).abs() < 1e-12);
                let c = &s["cylinders"][k];
                assert!((c["x"].as_f64().unwrap() - expected[0]).abs() < 1e-12);
                assert!((c["y"].as_f64().unwrap() - expected[1]).abs() < 1e-12);
                assert!(
                    (c["z"].as_f64().unwrap() - 0.85).abs() < 1e-12,
                    "standing on the floor"
                );
                assert!((c["diameter"].as_f64().unwrap() - 0.4).abs() < 1e-12);
            }
        }
        for w in &walkers {
            let rows = logs["rrd"][w.body.as_str()].as_array().unwrap();
            assert_eq!(rows.len(), 201, "{}: {}", rrd.display(), w.body);
            for r in rows {
                let expected = w.position(r["t_s"].as_f64().unwrap());
                let (x, y) = (r["x"].as_f64().unwrap(), r["y"].as_f64().unwrap());
                assert!(
                    (x - expected[0]).abs() < 1e-5 && (y - expected[1]).abs() < 1e-5,
                    "({x}, {y}) vs {expected:?}"
                );
            }
        }
    }
}
