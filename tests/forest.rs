//! The big world (scenarios/forest.toml, 1000 trunks): closed loop, unknown correspondence,
//! scored against the simulator's truth on a CI-sized part of the route (the first lane, the
//! turn and back along the second, 240 s: the trunks between the two lanes are seen from both).
//! The full mission is measured in the README ("The forest").

mod common;

use std::collections::BTreeMap;

use mjslam::mission::Mission;
use mjslam::run::NoSink;

const SEEDS: [u64; 3] = [1, 2, 3];

#[test]
fn forest_maps_every_trunk_seen_five_times_once_with_no_wrong_association() {
    for seed in SEEDS {
        let mut s = common::scenario("forest.toml");
        s.scenario.seed = seed;
        s.scenario.duration = 240.0;
        let mut m = Mission::new(s).expect("mission loads");
        let summary = m.run(&mut NoSink).expect("mission runs");
        let rec = summary.slam.expect("a SLAM record");

        let score = rec.association_score();
        assert_eq!(score.wrong, 0, "seed {seed}: wrong associations");

        // Sightings per true trunk, from the simulator's labels of every detection.
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        for t in &rec.observation_truth {
            for name in t.marks.iter().flatten() {
                *seen.entry(name.clone()).or_default() += 1;
            }
        }
        let per_mark = rec.features_per_mark();
        let often: Vec<&String> = seen.iter().filter(|(_, n)| **n >= 5).map(|e| e.0).collect();
        // The part of the route does see a good part of the forest.
        assert!(
            often.len() >= 100,
            "seed {seed}: only {} trunks seen 5 times",
            often.len()
        );
        for name in &often {
            assert_eq!(
                per_mark.get(*name).copied().unwrap_or(0),
                1,
                "seed {seed}: {name} (seen {} times) must be mapped exactly once",
                seen[*name]
            );
        }
        assert_eq!(
            rec.spurious_features(),
            0,
            "seed {seed}: features of no trunk"
        );

        let (slam, odo) = (rec.slam_ate(), rec.odometry_ate());
        assert!(
            slam <= 0.3 * odo,
            "seed {seed}: SLAM ATE {slam:.3} m vs odometry {odo:.3} m"
        );
        assert!(odo > 0.5, "seed {seed}: odometry ATE only {odo:.3} m");
    }
}
