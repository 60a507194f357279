//! Line-feature EKF SLAM in the office, closed loop on its estimate, against ground truth; the
//! lab's comparison with EKF localization on the true map; and the lab's optional part
//! (min_observations against a poor χ² threshold).

use crate::common;

use mjslam::mission::Mission;
use mjslam::run::NoSink;
use mjslam::run::Record as SlamRecord;
use mjslam::scenario::{Gate, SlamMode};

fn run(seed: u64, edit: impl FnOnce(&mut mjslam::scenario::Scenario)) -> SlamRecord {
    let mut s = common::scenario("office.toml");
    s.scenario.seed = seed;
    edit(&mut s.scenario);
    let whole = s.scenario.duration >= 300.0;
    let mut m = Mission::new(s).expect("mission loads");
    let summary = m.run(&mut NoSink).expect("mission runs");
    assert!(
        !whole || summary.end.route_done,
        "seed {seed}: the route must be finished"
    );
    summary.slam.expect("a SLAM record")
}

#[test]
fn office_line_slam_maps_every_seen_wall_once_and_beats_odometry() {
    for seed in [1, 2, 3] {
        let rec = run(seed, |_| {});
        let (slam, odo) = (rec.slam_ate(), rec.odometry_ate());
        assert!(
            slam <= 0.3 * odo,
            "seed {seed}: SLAM ATE {slam:.3} m, odometry {odo:.3} m"
        );
        assert!(odo > 0.1, "seed {seed}: odometry ATE only {odo:.3} m");
        let nearest = rec.nearest_true_lines();
        // Walls longer than 1 m seen in at least 2 s of scans.
        let seen = rec.seen_lines(1.0, 20);
        assert!(
            seen.len() >= 10,
            "seed {seed}: only {} walls seen",
            seen.len()
        );
        for wall in seen {
            let mapped: Vec<_> = rec
                .final_map()
                .iter()
                .zip(&nearest)
                .filter(|(_, (_, n))| n.as_deref() == Some(wall.name.as_str()))
                .map(|(f, _)| f)
                .collect();
            assert_eq!(
                mapped.len(),
                1,
                "seed {seed}: wall {} mapped {} times",
                wall.name,
                mapped.len()
            );
            let f = mapped[0];
            let dr = (f.mean[0] - wall.rho).abs();
            let dp = mjslam::geometry::wrap_angle(f.mean[1] - wall.phi)
                .abs()
                .to_degrees();
            assert!(
                dr < 0.03 && dp < 1.0,
                "seed {seed}: {} off by {dr:.3} m, {dp:.2}°",
                wall.name
            );
        }
        assert_eq!(rec.spurious_lines(), 0, "seed {seed}: {nearest:?}");
        // Scored against the simulator's true faces: every association went to its own wall.
        assert_eq!(rec.wrong_associations(), 0, "seed {seed}");
    }
}

#[test]
fn localization_on_the_true_map_is_at_least_as_good_as_slam() {
    for seed in [1, 2] {
        let slam = run(seed, |_| {});
        let loc = run(seed, |s| {
            s.slam.as_mut().unwrap().mode = SlamMode::Localization
        });
        let (a_slam, a_loc, a_odo) = (slam.slam_ate(), loc.slam_ate(), loc.odometry_ate());
        assert!(
            a_loc <= a_slam,
            "seed {seed}: localization {a_loc:.4} m vs SLAM {a_slam:.4} m"
        );
        assert!(
            a_loc < 0.3 * a_odo && a_slam < 0.3 * slam.odometry_ate(),
            "seed {seed}"
        );
        // The map stays what it was given.
        assert_eq!(loc.final_map().len(), loc.true_map.lines.len());
    }
}

#[test]
fn min_observations_cuts_bad_lines_under_a_poor_threshold() {
    let bad = |min_obs: u32| {
        // The first minute (the corridor and the north-east room): enough to see the effect.
        run(1, |s| {
            s.duration = 60.0;
            let slam = s.slam.as_mut().unwrap();
            slam.line_gate = Gate::D2(0.3);
            slam.line_new_gate = None;
            slam.line_min_observations = min_obs;
        })
        .spurious_lines()
    };
    let (without, with) = (bad(0), bad(5));
    eprintln!("D² < 0.3: {without} bad lines with min_observations 0, {with} with 5");
    assert!(
        with < without,
        "min_observations=5: {with} bad lines, 0: {without}"
    );
    assert!(
        without > 5,
        "the poor threshold should make bad lines: {without}"
    );
}

#[test]
fn mixed_map_holds_poles_and_walls_in_one_state() {
    for seed in [1, 2] {
        let mut s = common::scenario("mixed.toml");
        s.scenario.seed = seed;
        let mut m = Mission::new(s).expect("mission loads");
        let summary = m.run(&mut NoSink).expect("mission runs");
        assert!(summary.end.route_done, "seed {seed}");
        let rec = summary.slam.expect("a SLAM record");
        let per_pole = rec.features_per_mark();
        assert_eq!(
            per_pole.get("pole_1"),
            Some(&1),
            "seed {seed}: {per_pole:?}"
        );
        assert_eq!(
            per_pole.get("pole_2"),
            Some(&1),
            "seed {seed}: {per_pole:?}"
        );
        let points = rec
            .final_map()
            .iter()
            .filter(|f| f.kind == mjslam::slam::FeatureKind::Point);
        assert_eq!(points.count(), 2, "seed {seed}: only the poles are marks");
        assert!(
            rec.mean_map_error() < 0.03,
            "seed {seed}: {:.3} m",
            rec.mean_map_error()
        );
        assert_eq!(rec.spurious_lines(), 0, "seed {seed}");
        assert_eq!(
            rec.wrong_associations(),
            0,
            "seed {seed}: poles and walls kept apart"
        );
        assert!(rec.seen_lines(1.0, 20).len() >= 8, "seed {seed}");
        assert!(rec.slam_ate() <= 0.3 * rec.odometry_ate(), "seed {seed}");
    }
}
