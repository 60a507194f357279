//! The big world (scenarios/forest.toml, 1000 trunks): closed loop, unknown correspondence,
//! scored against the simulator's truth on a CI-sized part of the route (the first lane, the
//! turn and back along the second, 240 s: the trunks between the two lanes are seen from both).
//! The full mission is measured in the README of 18f6fbd ("The forest").

use crate::common;

use std::collections::BTreeMap;

use mjslam::mission::Mission;
use mjslam::run::NoSink;

const SEEDS: [u64; 3] = [1, 2, 3];

/// The first 240 s of the forest for `seed`, with or without the trunks' radius offsets in the
/// state; its record.
fn run(seed: u64, radius_offsets: bool) -> mjslam::Record {
    let mut s = common::scenario("forest.toml");
    s.scenario.seed = seed;
    s.scenario.duration = 240.0;
    if !radius_offsets {
        // The shipped scenario without them: its range floor is the 1 mm default.
        s.scenario.marks.radius_std = None;
    }
    let mut m = Mission::new(s).expect("mission loads");
    let summary = m.run(&mut NoSink).expect("mission runs");
    summary.slam.expect("a SLAM record")
}

/// The fraction of steps whose pose ANEES over the seeds lies in its 95% band (χ²₃ over
/// `SEEDS.len()` runs), and the mean ANEES.
fn anees_in_band(records: &[mjslam::Record]) -> (f64, f64) {
    use mjslam::eval::consistency::{average, band, fraction_inside};
    let runs: Vec<Vec<f64>> = records
        .iter()
        .map(|r| r.steps.iter().filter_map(|s| s.metrics.nees).collect())
        .collect();
    let anees = average(&runs);
    let mean = anees.iter().sum::<f64>() / anees.len() as f64;
    (fraction_inside(&anees, band(3, runs.len(), 0.95)), mean)
}

#[test]
fn with_the_trunks_radius_offsets_in_the_state_the_pose_stays_consistent() {
    // The trunks' radii spread over 9.5–10.5 cm about the detector's 10 cm. Measured
    // (2026-12-15, seeds 1–3, 240 s, 2400 steps): with the offsets in the state the ANEES is
    // in its band at 98.9% of the steps (mean 3.23); without (the 1 mm floor alone) at 23.4%
    // (mean 14.4): every sighting of a trunk repeats its radius error, which a white range
    // noise cannot stand for.
    let on: Vec<_> = SEEDS.iter().map(|&s| run(s, true)).collect();
    let off: Vec<_> = SEEDS.iter().map(|&s| run(s, false)).collect();
    let (frac_on, mean_on) = anees_in_band(&on);
    let (frac_off, mean_off) = anees_in_band(&off);
    eprintln!(
        "ANEES in band: with offsets {frac_on:.3} (mean {mean_on:.2}), without {frac_off:.3} (mean {mean_off:.2})"
    );
    assert!(
        frac_on >= 0.9,
        "with offsets: {frac_on} of the steps in band"
    );
    assert!(
        frac_off < 0.7,
        "the control, without: {frac_off} of the steps in band"
    );
    let ate = |r: &[mjslam::Record]| {
        r.iter()
            .map(|r| format!("{:.3}", r.slam_ate()))
            .collect::<Vec<_>>()
    };
    eprintln!("SLAM ATE, m: with {:?}, without {:?}", ate(&on), ate(&off));
}

#[test]
fn forest_maps_every_trunk_seen_five_times_once_with_no_wrong_association() {
    for seed in SEEDS {
        let rec = run(seed, true);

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
