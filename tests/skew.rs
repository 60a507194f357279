//! A rotating lidar (`lidar.skew`): each beam is cast at its own instant over the scan period,
//! from the robot's pose at that physics step. On the office tour, whose turns reach ~1 rad/s,
//! taking such scans as instant ones breaks the line map; de-skewing them with the odometry
//! (`perception.deskew`, which also adds the odometry's error over the scan to each line's
//! covariance) gives back a map as good as the instant lidar's.

mod common;

use mjslam::mission::Mission;
use mjslam::run::{NoSink, Sink};

/// The office tour's first `secs` seconds, seed 1, with the lidar rotating or not.
fn office(secs: f64, skew: bool, deskew: bool) -> mjslam::run::Record {
    let mut s = common::scenario("office.toml");
    s.scenario.duration = secs;
    s.scenario.lidar.skew = skew;
    s.scenario.perception.deskew = deskew;
    let summary = Mission::new(s).unwrap().run(&mut NoSink).unwrap();
    summary.slam.unwrap()
}

/// Keeps the scans' timing.
#[derive(Default)]
struct Timing(Vec<(u64, f64, f64, usize)>);

impl Sink for Timing {
    fn scan(&mut self, scan: &mjslam::msg::LaserScan, _: &[mjslam::truth::BeamTruth]) {
        self.0.push((
            scan.stamp_ns,
            scan.time_increment,
            scan.scan_time,
            scan.ranges.len(),
        ));
    }
}

#[test]
fn a_rotating_lidar_spreads_its_beams_over_the_scan_period() {
    let mut s = common::scenario("office.toml");
    s.scenario.duration = 1.0;
    s.scenario.lidar.skew = true;
    let mut timing = Timing::default();
    Mission::new(s).unwrap().run(&mut timing).unwrap();
    // 10 Hz, 360 beams: a scan opens every 0.1 s and is published once its last beam is cast;
    // beam i at i · 0.1 s / 360.
    assert!(timing.0.len() >= 9, "{} scans in 1 s", timing.0.len());
    for (k, &(stamp, dt, period, n)) in timing.0.iter().enumerate() {
        assert_eq!(stamp, k as u64 * 100_000_000);
        assert!((dt - 0.1 / 360.0).abs() < 1e-15, "{dt}");
        assert!((period - 0.1).abs() < 1e-15);
        assert_eq!(n, 360);
    }
}

#[test]
fn de_skewing_with_the_odometry_gives_back_the_instant_lidars_map() {
    let secs = 200.0;
    let instant = office(secs, false, false);
    let skewed = office(secs, true, false);
    let deskewed = office(secs, true, true);
    let walls = |r: &mjslam::run::Record| r.seen_lines(1.0, 10).len();
    // Taken as instant, skewed scans give lines off their walls: spurious lines and a worse
    // trajectory.
    assert!(
        skewed.spurious_lines() >= 5,
        "skewed: {} spurious lines",
        skewed.spurious_lines()
    );
    assert!(skewed.slam_ate() > 5.0 * instant.slam_ate());
    // De-skewed: no spurious line, no wrong association, every wall the instant lidar maps,
    // and an ATE within 2× of it (both a few mm).
    assert_eq!(deskewed.spurious_lines(), 0);
    assert_eq!(deskewed.wrong_associations(), 0);
    // Every wall it sees ten times is mapped exactly once: 11 of the office's 12 (measured:
    // the instant lidar sees all 12; de-skewed, the slanted wall's far face is seen fewer than
    // ten times).
    let mapped = deskewed.features_per_truth(mjslam::geometry::FeatureKind::Line);
    let seen = deskewed.seen_lines(1.0, 10);
    assert!(
        seen.len() >= 11 && walls(&instant) == 12,
        "{} walls seen",
        seen.len()
    );
    for wall in seen {
        assert_eq!(mapped.get(&wall.name), Some(&1), "{}", wall.name);
    }
    assert!(
        deskewed.slam_ate() <= 2.0 * instant.slam_ate().max(0.002),
        "de-skewed ATE {:.4} m, instant {:.4} m",
        deskewed.slam_ate(),
        instant.slam_ate()
    );
    let (mean_line_error, _) = deskewed.mean_line_error().unwrap();
    assert!(mean_line_error < 0.01, "{mean_line_error}");
}
