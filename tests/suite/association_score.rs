//! Data-association scoring against the true identities: a forced wrong association counts as
//! a false positive, a second feature for a mapped mark as a duplicate, a feature of nothing as
//! spurious.

use std::collections::BTreeMap;

use mjslam::geometry::Pose2;
use mjslam::harness::Harness;
use mjslam::msg::{PointObs, PointScan};
use mjslam::run::{Event, NoSink};
use mjslam::scenario::SlamSettings;
use mjslam::truth::{ObservationTruth, TrueMap};

/// A mark seen from the origin, with the id the detector read.
fn mark(range: f64, bearing: f64, id: &str) -> PointObs {
    PointObs {
        range,
        bearing,
        covariance: [[1e-4, 0.0], [0.0, 1e-6]],
        id: Some(id.to_owned()),
        shared: None,
        radius_gain: None,
    }
}

#[test]
fn swapped_ids_are_false_positives_and_a_second_feature_a_duplicate() {
    let truth = TrueMap {
        marks: BTreeMap::from([("A".into(), [2.0, 0.0]), ("B".into(), [0.0, 2.0])]),
        lines: Vec::new(),
    };
    let mut est = Harness::new(Pose2::default(), &SlamSettings::default(), &truth);
    let a = (2.0, 0.0);
    let b = (2.0, std::f64::consts::FRAC_PI_2);
    let mut step = |k: u64, ids: [(&str, (f64, f64), Option<&str>); 2]| {
        let stamp_ns = k * 100_000_000;
        reading(&mut est, stamp_ns);
        let scan = PointScan {
            stamp_ns,
            sensor: Pose2::default(),
            marks: ids.iter().map(|(id, (r, t), _)| mark(*r, *t, id)).collect(),
        };
        let obs_truth = ObservationTruth {
            stamp_ns,
            marks: ids.iter().map(|(.., t)| t.map(str::to_owned)).collect(),
            lines: Vec::new(),
        };
        observe(&mut est, scan, obs_truth);
    };
    step(0, [("A", a, Some("A")), ("B", b, Some("B"))]); // two new marks
    step(1, [("B", a, Some("A")), ("A", b, Some("B"))]); // ids swapped: both wrong
    step(2, [("A", a, Some("A")), ("B", b, Some("B"))]); // both right
    step(3, [("C", a, Some("A")), ("D", (3.0, 0.5), None)]); // a copy of A, and a ghost
    let rec = est.finish();
    let s = rec.association_score();
    assert_eq!((s.right, s.wrong), (2, 2), "{s:?}");
    assert_eq!(s.duplicates, 1, "{s:?}");
    assert!((s.precision() - 0.5).abs() < 1e-12, "{}", s.precision());
    assert_eq!(rec.spurious_features(), 1);
    assert_eq!(rec.final_map().len(), 4);
}

#[test]
fn a_dropped_observation_of_a_mapped_mark_is_missed() {
    let truth = TrueMap {
        marks: BTreeMap::from([("A".into(), [2.0, 0.0])]),
        lines: Vec::new(),
    };
    let cfg = SlamSettings {
        correspondence: mjslam::scenario::Correspondence::Unknown,
        ..SlamSettings::default()
    };
    let mut est = Harness::new(Pose2::default(), &cfg, &truth);
    // Seen at 2 m, then at 2.05 m: D² = 0.05² / (2 · 0.01²) = 12.5, between the gates
    // (9.21 and 18.4): dropped, although A is mapped and confirmed.
    for (k, range) in [(0u64, 2.0), (1, 2.0), (2, 2.05)] {
        let stamp_ns = k * 100_000_000;
        reading(&mut est, stamp_ns);
        let scan = PointScan {
            stamp_ns,
            sensor: Pose2::default(),
            marks: vec![mark(range, 0.0, "A")],
        };
        let t = ObservationTruth {
            stamp_ns,
            marks: vec![Some("A".into())],
            lines: Vec::new(),
        };
        observe(&mut est, scan, t);
    }
    let s = est.finish().association_score();
    assert_eq!((s.right, s.missed, s.dropped), (1, 1, 1), "{s:?}");
    assert!((s.recall() - 0.5).abs() < 1e-12, "{}", s.recall());
}

/// Landmark ANEES at the end of `runs` runs: a robot standing at the origin sees three marks ten
/// times, with range and bearing noise drawn from σ = (1 cm, 2 mrad) while the observations
/// report `reported` times that covariance. Returns every final mark's NEES (2 dof each).
fn landmark_nees(runs: u64, reported: f64) -> Vec<f64> {
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let marks = [("A", 2.0, 0.3), ("B", 3.0, -0.8), ("C", 1.5, 2.0)];
    let truth = TrueMap {
        marks: marks
            .iter()
            .map(|&(id, r, b): &(&str, f64, f64)| (id.to_owned(), [r * b.cos(), r * b.sin()]))
            .collect(),
        lines: Vec::new(),
    };
    let (sr, sb) = (0.01, 0.002);
    let mut all = Vec::new();
    for run in 0..runs {
        // One independent stream per run, seeded by the run's index.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(run);
        let (nr, nb) = (Normal::new(0.0, sr).unwrap(), Normal::new(0.0, sb).unwrap());
        let mut est = Harness::new(Pose2::default(), &SlamSettings::default(), &truth);
        for k in 0..10u64 {
            let stamp_ns = k * 100_000_000;
            reading(&mut est, stamp_ns);
            let scan = PointScan {
                stamp_ns,
                sensor: Pose2::default(),
                marks: marks
                    .iter()
                    .map(|&(id, r, b)| PointObs {
                        range: r + nr.sample(&mut rng),
                        bearing: b + nb.sample(&mut rng),
                        covariance: [[reported * sr * sr, 0.0], [0.0, reported * sb * sb]],
                        id: Some(id.to_owned()),
                        shared: None,
                        radius_gain: None,
                    })
                    .collect(),
            };
            let t = ObservationTruth {
                stamp_ns,
                marks: marks.iter().map(|m| Some(m.0.to_owned())).collect(),
                lines: Vec::new(),
            };
            observe(&mut est, scan, t);
        }
        let nees = est
            .finish()
            .landmark_nees(mjslam::geometry::FeatureKind::Point);
        assert_eq!(nees.len(), 3, "every mark is mapped and scored");
        all.extend(nees);
    }
    all
}

#[test]
fn landmark_anees_is_in_its_band_for_honest_noise_and_above_it_for_overconfident_noise() {
    use mjslam::eval::monte_carlo::ChiSquareMean;
    let honest = ChiSquareMean::of(2, &landmark_nees(50, 1.0)).unwrap();
    assert_eq!(honest.count, 150);
    assert!(honest.inside, "{honest:?}");
    // Observations claiming a quarter of their true covariance: the NEES is about four times 2.
    let overconfident = ChiSquareMean::of(2, &landmark_nees(50, 0.25)).unwrap();
    eprintln!("honest {honest:?}\noverconfident {overconfident:?}");
    assert!(
        !overconfident.inside && overconfident.mean > overconfident.band.1 * 2.0,
        "{overconfident:?}"
    );
}

#[test]
fn a_new_id_seen_twice_in_one_scan_makes_one_feature_that_later_scans_update() {
    let truth = TrueMap {
        marks: BTreeMap::from([("A".into(), [2.0, 0.0])]),
        lines: Vec::new(),
    };
    let mut est = Harness::new(Pose2::default(), &SlamSettings::default(), &truth);
    for k in 0..3u64 {
        let stamp_ns = k * 100_000_000;
        reading(&mut est, stamp_ns);
        // Two detections carry the id A (a mark read twice); both are of mark A.
        let scan = PointScan {
            stamp_ns,
            sensor: Pose2::default(),
            marks: vec![mark(2.0, 0.0, "A"), mark(2.01, 0.001, "A")],
        };
        let t = ObservationTruth {
            stamp_ns,
            marks: vec![Some("A".into()); 2],
            lines: Vec::new(),
        };
        observe(&mut est, scan, t);
    }
    let rec = est.finish();
    assert_eq!(rec.final_map().len(), 1, "{:?}", rec.final_map());
    let f = &rec.final_map()[0];
    assert_eq!(f.label.as_deref(), Some("A"));
    // Created at the first scan, then updated once per later scan.
    assert_eq!(f.observations, 3, "{f:?}");
    let updates = rec
        .steps
        .iter()
        .flat_map(|s| &s.associations)
        .filter(|a| matches!(a.outcome, mjslam::msg::Outcome::Updated { .. }))
        .count();
    assert_eq!(updates, 2);
}

/// An encoder reading at `stamp_ns` with no increment, standing at the origin.
fn reading(est: &mut Harness, stamp_ns: u64) {
    let o = mjslam::run::OdometryReading {
        stamp_ns,
        delta: None,
        pose: Pose2::default(),
    };
    est.feed(Event::Odometry(o), &mut NoSink).unwrap();
}

/// A scan's marks and their truth, observed.
fn observe(est: &mut Harness, scan: PointScan, truth: ObservationTruth) {
    est.feed(Event::Marks(Box::new(scan)), &mut NoSink).unwrap();
    est.feed(Event::ObservationTruth(Box::new(truth)), &mut NoSink)
        .unwrap();
}
