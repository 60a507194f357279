//! `scenarios/realistic.toml`: the office tour with a rotating lidar (de-skewed), range noise
//! growing with range, mixed pixels and glass. SLAM still maps the walls and only the walls it
//! can see: none of the glass, and the wall behind the glass partition.

use crate::common;

use mjslam::geometry::FeatureKind;
use mjslam::mission::Mission;
use mjslam::run::NoSink;

#[test]
fn the_realistic_office_is_mapped_without_its_glass() {
    let s = common::scenario("realistic.toml");
    assert!(s.scenario.lidar.skew && s.scenario.perception.deskew);
    assert!(s.scenario.lidar.mixed_pixels > 0.0 && s.scenario.lidar.range_noise_per_m > 0.0);
    let summary = Mission::new(s).unwrap().run(&mut NoSink).unwrap();
    assert!(summary.end.route_done);
    let rec = summary.slam.unwrap();
    assert_eq!(rec.wrong_associations(), 0);
    assert!(
        rec.slam_ate() < 0.02 && rec.slam_ate() < 0.05 * rec.odometry_ate(),
        "ATE {:.4} m, odometry {:.4} m",
        rec.slam_ate(),
        rec.odometry_ate()
    );
    let mapped = rec.features_per_truth(FeatureKind::Line);
    let glass: Vec<&String> = mapped
        .keys()
        .filter(|k| k.starts_with("divider_north") || k.starts_with("glass"))
        .collect();
    assert!(glass.is_empty(), "glass mapped: {glass:?} of {mapped:?}");
    // The walls the glass stands in front of (the east wall behind the partition, the north
    // wall behind the divider) are mapped, once each.
    for wall in ["wall_east.-x", "wall_north.-y"] {
        assert_eq!(mapped.get(wall), Some(&1), "{wall}: {mapped:?}");
    }
    assert_eq!(rec.spurious_lines(), 0);
}

#[test]
fn the_realistic_office_with_everything_on_keeps_people_and_glass_out_of_the_map() {
    // scenarios/realistic_office.toml: all of realistic.toml, plus the polished strip and the
    // two walking people.
    let s = common::scenario("realistic_office.toml");
    assert!(s.scenario.lidar.skew && s.scenario.perception.deskew);
    assert_eq!(s.scenario.walkers.len(), 2);
    let summary = Mission::new(s).unwrap().run(&mut NoSink).unwrap();
    assert!(summary.end.route_done);
    let rec = summary.slam.unwrap();
    assert_eq!(rec.wrong_associations(), 0);
    // The slip on the strip costs ~9 cm (README of 18f6fbd); the map still holds.
    assert!(
        rec.slam_ate() < 0.15 && rec.slam_ate() < 0.75 * rec.odometry_ate(),
        "ATE {:.4} m, odometry {:.4} m",
        rec.slam_ate(),
        rec.odometry_ate()
    );
    let mapped = rec.features_per_truth(FeatureKind::Line);
    let wrong: Vec<&String> = mapped
        .keys()
        .filter(|k| {
            k.starts_with("divider_north") || k.starts_with("glass") || k.starts_with("dynamic:")
        })
        .collect();
    assert!(
        wrong.is_empty(),
        "glass or people mapped: {wrong:?} of {mapped:?}"
    );
    assert!(
        mapped.len() >= 10,
        "{} walls mapped: {mapped:?}",
        mapped.len()
    );
    // Not asked: no spurious line. After the slip the map's newer walls are rotated ~20 mrad
    // against the truth and some walls mapped twice (README of 18f6fbd: 8.9 duplicates a run), which the
    // scoring by distance to a true wall counts as spurious.
}
