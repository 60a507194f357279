//! The association policy on synthetic scans.

use super::*;
use crate::msg::{LineObs, LineScan, Outcome, PointObs, PointScan};

/// χ²₂ quantiles: the lab's gates as the scenarios use them (0.99 and 0.9999).
const ACCEPT: f64 = 9.210_340_371_976_182;
const NEW: f64 = 18.420_680_743_952_367;
/// Range and bearing noise of the synthetic marks, m and rad.
const SR: f64 = 0.01;
const SB: f64 = 0.001;

fn params(min_observations: u32) -> Params {
    let gates = Gates {
        accept: ACCEPT,
        new: NEW,
        min_observations,
    };
    Params {
        points: gates,
        lines: gates,
        initialization: Initialization::Jacobian,
        unconfirmed_timeout_ns: 1_000_000_000,
        linearization: Linearization::Standard,
        association: AssociationMethod::NearestNeighbour,
        update: Update::Batch,
        iterations: 1,
        identified_gate: None,
        duplicate_gate: None,
    }
}

fn mark(range: f64, bearing: f64) -> PointObs {
    PointObs {
        range,
        bearing,
        covariance: [[SR * SR, 0.0], [0.0, SB * SB]],
        id: None,
        shared: None,
        radius_gain: None,
    }
}

fn scan(stamp_ns: u64, marks: Vec<PointObs>) -> PointScan {
    PointScan {
        stamp_ns,
        sensor: Pose2::default(),
        marks,
    }
}

/// A filter at the origin (known exactly) that has mapped one mark 2 m ahead.
fn one_mark(min_observations: u32) -> Slam {
    let mut slam = Slam::new(Pose2::default(), params(min_observations));
    let out = slam.observe_points(&scan(0, vec![mark(2.0, 0.0)]));
    assert_eq!(out, vec![Outcome::New { feature: 0 }]);
    slam
}

#[test]
fn the_closer_of_two_observations_of_one_mark_wins_the_contest() {
    // Both inside the gate: Δr = 3 cm gives D² = 0.03² / (2 · 0.01²) = 4.5 < 9.21.
    for order in [[2.03, 2.0], [2.0, 2.03]] {
        let mut slam = one_mark(1);
        let out = slam.observe_points(&scan(1, order.iter().map(|&r| mark(r, 0.0)).collect()));
        let closer = order.iter().position(|&r| r == 2.0).unwrap();
        assert!(
            matches!(out[closer], Outcome::Updated { feature: 0, .. }),
            "{order:?}: {out:?}"
        );
        assert_eq!(out[1 - closer], Outcome::Dropped, "{order:?}: {out:?}");
        let d2 = slam.last_d2();
        assert!(
            d2[1 - closer].unwrap() > 4.0 && d2[closer].unwrap() < 1e-9,
            "{d2:?}"
        );
    }
}

#[test]
fn the_two_gates_split_update_drop_and_new() {
    // D² = Δr² / (2 σr²): 2 cm → 2 (update), 5 cm → 12.5 (between the gates: dropped),
    // 20 cm → 200 (a new mark).
    for (dr, expected) in [(0.02, "updated"), (0.05, "dropped"), (0.2, "new")] {
        let mut slam = one_mark(1);
        let out = slam.observe_points(&scan(1, vec![mark(2.0 + dr, 0.0)]));
        let got = match out[0] {
            Outcome::Updated { feature: 0, .. } => "updated",
            Outcome::Dropped => "dropped",
            Outcome::New { feature: 1 } => "new",
            other => panic!("Δr {dr}: {other:?}"),
        };
        let d2 = slam.last_d2()[0].unwrap();
        assert_eq!(got, expected, "Δr {dr} m, D² {d2:.2}");
        assert!(
            (d2 - dr * dr / (2.0 * SR * SR)).abs() < 1e-6 * d2.max(1.0),
            "D² {d2}"
        );
    }
}

/// Identified marks are updated whatever their D²; with `identified_gate` one beyond it is
/// dropped as an outlier (D² = Δr² / (2 σr²): 5 cm → 12.5, 20 cm → 200; the gate 18.4 is
/// χ²₂ at 0.9999).
#[test]
fn the_identified_gate_drops_outliers_of_known_marks() {
    let id = |r: f64| PointObs {
        id: Some("m".to_owned()),
        ..mark(r, 0.0)
    };
    for (gate, dr, expected) in [
        (None, 0.2, "updated"),
        (Some(18.42), 0.05, "updated"),
        (Some(18.42), 0.2, "dropped"),
    ] {
        let mut slam = Slam::new(
            Pose2::default(),
            Params {
                identified_gate: gate,
                ..params(1)
            },
        );
        assert_eq!(
            slam.observe_points(&scan(0, vec![id(2.0)])),
            vec![Outcome::New { feature: 0 }]
        );
        let out = slam.observe_points(&scan(1, vec![id(2.0 + dr)]));
        let got = match out[0] {
            Outcome::Updated { feature: 0, .. } => "updated",
            Outcome::Dropped => "dropped",
            other => panic!("{other:?}"),
        };
        assert_eq!(got, expected, "gate {gate:?}, Δr {dr}");
    }
}

#[test]
fn unconfirmed_features_are_dropped_after_the_timeout_and_confirmed_ones_kept() {
    // Seen once, needing three sightings: gone once unseen for more than a second.
    let mut slam = one_mark(3);
    slam.observe_points(&scan(500_000_000, vec![]));
    assert_eq!(slam.ekf().features().len(), 1, "kept within the timeout");
    slam.observe_points(&scan(1_500_000_000, vec![]));
    assert!(slam.ekf().features().is_empty());
    assert_eq!(slam.take_removed(), vec![0]);
    // Seen three times (confirmed): kept however long it goes unseen.
    let mut slam = one_mark(3);
    for t in 1..=2 {
        let out = slam.observe_points(&scan(t, vec![mark(2.0, 0.0)]));
        assert_eq!(out, vec![Outcome::Counted { feature: 0 }]);
    }
    assert!(slam.confirmed(0));
    slam.observe_points(&scan(10_000_000_000, vec![]));
    assert_eq!(slam.ekf().features().len(), 1);
    assert!(slam.take_removed().is_empty());
}

fn line_obs(rho: f64, alpha: f64) -> LineObs {
    LineObs {
        rho,
        alpha,
        covariance: [[1e-4, 0.0], [0.0, 1e-4]],
        start: [rho, -1.0],
        end: [rho, 1.0],
        shared: None,
    }
}

#[test]
fn duplicate_lines_are_fused_into_the_older_and_distinct_ones_kept() {
    let mut slam = Slam::new(Pose2::default(), params(1));
    let new = |slam: &mut Slam, rho: f64, stamp_ns: u64| {
        let obs = Obs {
            kind: FeatureKind::Line,
            stamp_ns,
            sensor: &Pose2::default(),
            z: Vector2::new(rho, 0.0),
            r: Matrix2::identity() * 1e-4,
            ends: Some([[rho, -1.0], [rho, 1.0]]),
            shared: None,
            gain: None,
        };
        slam.add(None, &obs)
    };
    new(&mut slam, 2.0, 0); // uid 0
    new(&mut slam, 4.0, 0); // uid 1: another wall, 2 m further
    new(&mut slam, 2.01, 5); // uid 2: the first wall again, 1 cm off (D² = 0.5)
    slam.fuse_duplicates(FeatureKind::Line, 5);
    let uids: Vec<u64> = slam.ekf().features().iter().map(|f| f.uid).collect();
    assert_eq!(uids, vec![0, 1]);
    assert_eq!(slam.take_fused(), vec![(2, 0)]);
    // The fused line lies between its two estimates, with a smaller variance than either.
    let (m, c) = (slam.ekf().feature(0), slam.ekf().feature_covariance(0));
    assert!((m.x - 2.005).abs() < 1e-9, "ρ = {}", m.x);
    assert!(c[(0, 0)] < 0.6e-4, "σρ² = {}", c[(0, 0)]);
    assert_eq!(slam.ekf().features()[0].observations, 2);
    // A line observed against the map: the nearest (fused) feature takes it.
    let out = slam.observe_lines(&LineScan {
        stamp_ns: 6,
        sensor: Pose2::default(),
        lines: vec![line_obs(2.004, 0.0)],
    });
    assert!(
        matches!(out[0], Outcome::Updated { feature: 0, .. }),
        "{out:?}"
    );
}
