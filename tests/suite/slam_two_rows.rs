//! The lecture's mission, closed loop on the SLAM estimate, scored against ground truth.
//!
//! Noise (scenarios/two_rows.toml): a true left wheel 0.2% larger and a track 0.5% wider than the
//! URDF, 4 mm/√m of random wheel slip, 1 cm lidar range noise and 1% dropouts. Odometry alone
//! ends 0.9–3.2% of the ~33 m driven away from the truth on seeds 1–3.

use crate::common;

use mjslam::mission::Mission;
use mjslam::msg::Outcome;
use mjslam::run::Record as SlamRecord;
use mjslam::run::{Event, NoSink, Sink};
use mjslam::scenario::Correspondence;
use statrs::distribution::{ChiSquared, ContinuousCDF};

const SEEDS: [u64; 3] = [1, 2, 3];

fn run(seed: u64, correspondence: Correspondence) -> SlamRecord {
    run_with(seed, correspondence, &mut NoSink)
}

fn run_with(seed: u64, correspondence: Correspondence, sink: &mut dyn Sink) -> SlamRecord {
    let mut s = common::scenario("two_rows.toml");
    s.scenario.seed = seed;
    s.scenario
        .slam
        .as_mut()
        .expect("two_rows has SLAM")
        .correspondence = correspondence;
    let mut m = Mission::new(s).expect("mission loads");
    let summary = m.run(sink).expect("mission runs");
    assert!(
        summary.end.route_done,
        "seed {seed}: the route must be finished"
    );
    summary.slam.expect("a SLAM record")
}

/// The steps whole, maps included, as the logs get them (the record keeps them without).
#[derive(Default)]
struct Steps(Vec<mjslam::estimate::Step>);

impl Sink for Steps {
    fn event(&mut self, event: &Event) {
        if let Event::SlamStep(s) = event {
            self.0.push((**s).clone());
        }
    }
}

#[test]
fn known_correspondence_beats_odometry_and_maps_every_mark_once() {
    for seed in SEEDS {
        let rec = run(seed, Correspondence::Known);
        let (slam, odo) = (rec.slam_ate(), rec.odometry_ate());
        assert!(
            slam <= 0.3 * odo,
            "seed {seed}: SLAM ATE {slam:.3} m vs odometry {odo:.3} m"
        );
        // Odometry really is bad enough for the comparison to mean something.
        assert!(odo > 0.2, "seed {seed}: odometry ATE only {odo:.3} m");
        let per_mark = rec.features_per_mark();
        let expected: Vec<String> = (1..=8).map(|i| format!("mark_{i}")).collect();
        assert_eq!(
            per_mark.keys().cloned().collect::<Vec<_>>(),
            expected,
            "seed {seed}: every mark mapped"
        );
        assert!(
            per_mark.values().all(|&n| n == 1),
            "seed {seed}: each exactly once: {per_mark:?}"
        );
        assert_eq!(rec.final_map().len(), 8);
        let err = rec.mean_map_error();
        // Measured 0.006–0.016 m on these seeds.
        assert!(err <= 0.03, "seed {seed}: mean mark error {err:.3} m");
    }
}

#[test]
fn loop_closure_on_mark_1_shrinks_every_uncertainty() {
    for seed in SEEDS {
        let mut steps = Steps::default();
        let rec = run_with(seed, Correspondence::Known, &mut steps);
        assert_eq!(steps.0.len(), rec.steps.len());
        let sees_mark_1 = |k: usize| {
            rec.outcomes(k).iter().any(|(o, t)| {
                matches!(o, Outcome::Updated { .. }) && t.as_deref() == Some("mark_1")
            })
        };
        // The first sighting after the longest time without one.
        let seen: Vec<usize> = (0..rec.steps.len()).filter(|&i| sees_mark_1(i)).collect();
        let (gap, k) = seen
            .windows(2)
            .map(|w| (rec.steps[w[1]].stamp_ns - rec.steps[w[0]].stamp_ns, w[1]))
            .max()
            .expect("mark_1 seen at least twice");
        assert!(
            gap > 30_000_000_000,
            "seed {seed}: mark_1 must be out of sight for a while, gap {gap} ns"
        );
        let step = &steps.0[k];
        let (before, after) = (step.metrics.robot_sigma_before, step.metrics.robot_sigma);
        assert!(
            after <= 0.5 * before,
            "seed {seed}: robot σ {before:.4} → {after:.4} m at the loop closure"
        );
        for &(uid, b) in &step.metrics.feature_sigma_before {
            let a = step
                .features
                .iter()
                .find(|f| f.uid == uid)
                .expect("no feature is dropped")
                .sigma();
            assert!(a < b, "seed {seed}: feature {uid} σ {b:.4} → {a:.4} m");
        }
        assert_eq!(
            step.metrics.feature_sigma_before.len(),
            8,
            "all marks mapped by then"
        );
    }
}

#[test]
fn unknown_correspondence_has_no_duplicates_and_no_wrong_association() {
    for seed in SEEDS {
        let rec = run(seed, Correspondence::Unknown);
        assert_eq!(
            rec.duplicates(),
            0,
            "seed {seed}: {:?}",
            rec.features_per_mark()
        );
        assert_eq!(rec.wrong_associations(), 0, "seed {seed}");
        assert_eq!(rec.final_map().len(), 8, "seed {seed}");
        assert!(rec.right_associations() > 1000, "seed {seed}");
        assert!(rec.slam_ate() <= 0.3 * rec.odometry_ate(), "seed {seed}");
    }
}

/// The 99% band of the mean of `n` NIS values of 2 dof each: their sum is χ² with 2n dof if
/// the filter is consistent.
fn nis_band(n: usize) -> (f64, f64) {
    let chi2 = ChiSquared::new(2.0 * n as f64).unwrap();
    (
        chi2.inverse_cdf(0.005) / n as f64,
        chi2.inverse_cdf(0.995) / n as f64,
    )
}

#[test]
fn innovation_statistics_are_honest() {
    for seed in SEEDS {
        let rec = run(seed, Correspondence::Known);
        let n = rec.nis().len();
        assert!(n > 1000, "seed {seed}: {n} updates");
        let (lo, hi) = nis_band(n);
        let mean = rec.mean_nis();
        assert!(
            (lo..=hi).contains(&mean),
            "seed {seed}: mean NIS {mean:.3} outside the 99% band [{lo:.3}, {hi:.3}]"
        );
        // The pose against the truth: consecutive NEES values are strongly correlated, so no
        // χ² band applies; the filter must at least not be overconfident by more than 2×
        // (measured 1.3–2.2 on these seeds, 3 expected).
        let nees = rec.nees.iter().sum::<f64>() / rec.nees.len() as f64;
        assert!(nees < 6.0, "seed {seed}: mean pose NEES {nees:.2} (3 dof)");
    }
}

/// The scans' ranges, as the simulated lidar gives them (bits: a dropout is NaN).
#[derive(Default)]
struct Scans(Vec<Vec<u64>>);

impl Sink for Scans {
    fn event(&mut self, event: &Event) {
        if let Event::Scan(s) = event {
            self.0
                .push(s.scan.ranges.iter().map(|r| r.to_bits()).collect());
        }
    }
}

/// The robot perceives with the lidar it believes it has (`[lidar.belief]`), as it believes its
/// URDF: two_rows' true lidar (1 cm of range noise) with a data sheet that says 2.5 mm makes the
/// marks' covariances too small and the mean NIS leaves its 99% χ² band upward; one that says
/// 4 cm, downward (told the truth it is inside, here and in `innovation_statistics_are_honest`).
/// The simulated lidar draws from the true figures whatever the belief (steered by the truth,
/// the same scans bit for bit), and the estimator's description states the belief.
#[test]
fn the_robot_perceives_with_the_lidar_it_believes_it_has() {
    let run = |believed: Option<f64>| {
        let mut s = common::scenario("two_rows.toml");
        s.scenario.seed = 1;
        // Steered by the truth, so that the robot drives the same path whatever it believes.
        s.scenario.control.steer_by = mjslam::scenario::PoseSource::GroundTruth;
        s.scenario.lidar.belief.range_noise_std = believed;
        let mut m = Mission::new(s).expect("mission loads");
        let told = m.description().lidar.range_noise_std;
        let mut scans = Scans::default();
        let summary = m.run(&mut scans).expect("mission runs");
        (summary.slam.expect("a SLAM record"), told, scans.0)
    };
    let (_, told, truth_scans) = run(None);
    assert_eq!(told, 0.01);
    for (believed, above) in [(0.01, None), (0.0025, Some(true)), (0.04, Some(false))] {
        let (rec, told, scans) = run(Some(believed));
        assert_eq!(told, believed);
        assert!(
            scans == truth_scans,
            "the simulated scans changed with the belief"
        );
        let n = rec.nis().len();
        assert!(n > 500, "{n} updates");
        let (lo, hi) = nis_band(n);
        let mean = rec.mean_nis();
        let band = format!("believed {believed} m: mean NIS {mean:.3}, band [{lo:.3}, {hi:.3}]");
        match above {
            None => assert!((lo..=hi).contains(&mean), "{band}"),
            Some(true) => assert!(mean > hi, "{band}"),
            Some(false) => assert!(mean < lo, "{band}"),
        }
        eprintln!(
            "believed {believed} m: mean NIS {mean:.3} over {n} updates, band [{lo:.3}, {hi:.3}]"
        );
    }
}
