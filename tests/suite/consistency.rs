//! The linearization variants (standard, FEJ, OC): the unobservable directions stay
//! unobservable (`H N = 0`, `Φ N_k = N_{k+1}`) for FEJ and OC and not for the standard EKF; FEJ's
//! Jacobians are the models' at the first estimates (against finite differences); and the
//! literature's circle experiment (Huang et al.; rpng/ocekf-slam) as a Monte Carlo positive
//! control: the standard EKF's pose ANEES leaves its χ² band, FEJ's and OC's stay inside; the
//! same in closed loop in MuJoCo (scenarios/circle_long.toml, cut to 20 minutes).

use crate::common;

use mjslam::eval::consistency::{average, band, fraction_inside};
use mjslam::geometry::{Pose2, wrap_angle};
use mjslam::msg::{LineObs, LineScan, OdometryDelta, PointObs, PointScan};
use mjslam::slam::{Gates, Linearization, Params, Slam, line, point};
use nalgebra::{DMatrix, DVector, Matrix3, Vector2, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

fn params(linearization: Linearization) -> Params {
    let gates = Gates {
        accept: 9.21,
        new: 9.21,
        min_observations: 1,
    };
    // The defaults (Jacobian initialization, 1 s timeout, nearest neighbour, batched update)
    // with these gates.
    Params {
        points: gates,
        lines: gates,
        linearization,
        ..mjslam::harness::params(&Default::default())
    }
}

fn odometry(k: u64, u: &Pose2, q: &Matrix3<f64>) -> OdometryDelta {
    OdometryDelta {
        start_ns: k * 1_000_000_000,
        stamp_ns: (k + 1) * 1_000_000_000,
        dx: u.x,
        dy: u.y,
        dtheta: u.theta,
        covariance: [
            [q[(0, 0)], q[(0, 1)], q[(0, 2)]],
            [q[(1, 0)], q[(1, 1)], q[(1, 2)]],
            [q[(2, 0)], q[(2, 1)], q[(2, 2)]],
        ],
    }
}

/// A filter after a few steps with two marks and two walls, the sensor off the robot's centre.
fn exercised(linearization: Linearization) -> (Slam, Pose2) {
    let sensor = Pose2::new(0.1, 0.02, 0.05);
    let mut slam = Slam::new(Pose2::new(0.3, -0.2, 0.4), params(linearization));
    let q = Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-5, 1e-4));
    let marks = [Vector2::new(3.0, 1.0), Vector2::new(1.0, 4.0)];
    let walls = [Vector2::new(5.0, 0.1), Vector2::new(3.0, 1.7)];
    let mut truth = Pose2::new(0.3, -0.2, 0.4);
    for k in 0..6u64 {
        let u = Pose2::new(0.2, 0.01, 0.08);
        truth = truth.oplus(&u);
        // A biased increment so the estimate moves at every update.
        slam.predict(&odometry(k, &Pose2::new(0.21, 0.0, 0.09), &q));
        let s = truth.oplus(&sensor);
        let obs = marks
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let (z, ..) = point::observe(&truth, &sensor, m);
                PointObs {
                    range: z.x + 0.01 * (k as f64 - 2.5),
                    bearing: z.y - 0.003 * (i as f64 + 1.0),
                    covariance: [[1e-3, 0.0], [0.0, 1e-4]],
                    id: Some(format!("m{i}")),
                    shared: None,
                    radius_gain: None,
                }
            })
            .collect();
        slam.observe_points(&PointScan {
            stamp_ns: k,
            sensor,
            marks: obs,
        });
        let lines = walls
            .iter()
            .map(|l| {
                let (z, ..) = line::observe(&truth, &sensor, l);
                LineObs {
                    rho: z.x + 0.005,
                    alpha: z.y - 0.002,
                    covariance: [[1e-3, 0.0], [0.0, 1e-4]],
                    start: [s.x, s.y],
                    end: [s.x + 1.0, s.y],
                    shared: None,
                }
            })
            .collect();
        slam.observe_lines(&LineScan {
            stamp_ns: k,
            sensor,
            lines,
        });
    }
    (slam, sensor)
}

/// `|[Hx Hm] [N_R; N_m]|` for every feature of the filter, largest.
fn worst_h_n(slam: &Slam, sensor: &Pose2) -> f64 {
    let ekf = slam.ekf();
    let mut worst: f64 = 0.0;
    for i in 0..ekf.features().len() {
        let f = ekf.feature(i);
        // Any measurement near the prediction: the Jacobians do not depend on z.
        let z = match ekf.features()[i].kind {
            mjslam::geometry::FeatureKind::Point => point::observe(&ekf.pose(), sensor, &f).0,
            mjslam::geometry::FeatureKind::Line => line::observe(&ekf.pose(), sensor, &f).0,
        };
        let inn = slam.linearize(i, sensor, &z, &nalgebra::Matrix2::identity());
        let (nr, nm) = ekf.null_space(i);
        let hn = inn.hx * nr + inn.hm * nm;
        worst = worst.max(hn.abs().max());
    }
    worst
}

#[test]
fn fej_and_oc_keep_the_unobservable_directions_and_the_standard_ekf_does_not() {
    for lin in [Linearization::Fej, Linearization::Oc] {
        let (slam, sensor) = exercised(lin);
        assert_eq!(slam.ekf().features().len(), 4);
        let hn = worst_h_n(&slam, &sensor);
        assert!(hn < 1e-9, "{lin:?}: |H N| = {hn:e}");
    }
    let (slam, sensor) = exercised(Linearization::Standard);
    let hn = worst_h_n(&slam, &sensor);
    assert!(
        hn > 1e-4,
        "standard: |H N| = {hn:e} (expected to break the null space)"
    );
}

#[test]
fn fej_motion_jacobian_maps_the_null_space_along_the_propagated_path() {
    // Φ_k N_R(p̂_{k|k−1}) = N_R(p̂_{k+1|k}) for FEJ and OC (Φ from the propagated positions).
    let nr = |p: &Pose2| Matrix3::new(1.0, 0.0, -p.y, 0.0, 1.0, p.x, 0.0, 0.0, 1.0);
    for (lin, holds) in [
        (Linearization::Standard, false),
        (Linearization::Fej, true),
        (Linearization::Oc, true),
    ] {
        let (slam, _) = exercised(lin);
        let before = slam.ekf().propagated_pose();
        let moved = slam.pose();
        assert!(before.distance(&moved) > 1e-4, "the update moved the pose");
        let u = Pose2::new(0.3, 0.05, 0.2);
        let (after, phi, _) = slam.ekf().motion_jacobians(&u);
        let mapped = phi * nr(&before);
        let err = (mapped - nr(&after)).abs().max();
        if holds {
            assert!(err < 1e-12, "{lin:?}: |Φ N_k − N_k+1| = {err:e}");
        } else {
            assert!(err > 1e-4, "{lin:?}: |Φ N_k − N_k+1| = {err:e}");
        }
    }
}

#[test]
fn fej_jacobians_are_the_models_at_the_first_estimates() {
    let (slam, sensor) = exercised(Linearization::Fej);
    let ekf = slam.ekf();
    let x = ekf.propagated_pose();
    for i in 0..ekf.features().len() {
        let f = &ekf.features()[i];
        let now = ekf.feature(i);
        assert!(
            (now - f.first).norm() > 1e-5,
            "the feature moved since its first estimate"
        );
        let kind = f.kind;
        let h = |v: &DVector<f64>| -> DVector<f64> {
            let (p, m) = (Pose2::new(v[0], v[1], v[2]), Vector2::new(v[3], v[4]));
            let z = match kind {
                mjslam::geometry::FeatureKind::Point => point::observe(&p, &sensor, &m).0,
                mjslam::geometry::FeatureKind::Line => line::observe(&p, &sensor, &m).0,
            };
            DVector::from_vec(vec![z.x, z.y])
        };
        let at = DVector::from_vec(vec![x.x, x.y, x.theta, f.first.x, f.first.y]);
        let step = 1e-6;
        let mut numeric = DMatrix::zeros(2, 5);
        for c in 0..5 {
            let (mut a, mut b) = (at.clone(), at.clone());
            a[c] += step;
            b[c] -= step;
            let mut d = h(&a) - h(&b);
            d[1] = wrap_angle(d[1]);
            numeric.set_column(c, &(d / (2.0 * step)));
        }
        let z = h(&DVector::from_vec(vec![
            ekf.pose().x,
            ekf.pose().y,
            ekf.pose().theta,
            now.x,
            now.y,
        ]));
        let inn = slam.linearize(
            i,
            &sensor,
            &Vector2::new(z[0], z[1]),
            &nalgebra::Matrix2::identity(),
        );
        for r in 0..2 {
            for c in 0..5 {
                let a = if c < 3 {
                    inn.hx[(r, c)]
                } else {
                    inn.hm[(r, c - 3)]
                };
                let n = numeric[(r, c)];
                assert!(
                    (a - n).abs() <= 1e-6 * n.abs().max(1.0),
                    "feature {i} ({kind:?}) H[{r},{c}]: FEJ {a} vs finite differences {n}"
                );
            }
        }
    }
}

/// One run of the circle experiment of rpng/ocekf-slam (Huang et al.): 20 marks on two rings
/// about a circle of radius 10 m that the robot drives for `steps` steps of 1 s (v = 0.25 m/s,
/// ω = 0.025 rad/s: a lap in 251 s), with odometry noise σ_v = 0.0088 m/s and σ_ω = 0.035 rad/s
/// (rpng's: 5% of v, and 2√2 times that for ω), marks seen within 5 m by range and bearing
/// (σ 0.1 m, 2°) with known ids. Returns the pose NEES per step. Run `seed` draws the motion
/// and the measurement noise from two streams of its own (`2 seed + 1`, `2 seed + 2`).
fn circle_run(linearization: Linearization, seed: u64, steps: u64) -> Vec<f64> {
    let (v, w) = (0.25, 0.025);
    let sigma = 0.05 * v;
    let (sv, sw) = (sigma / 2f64.sqrt(), 2.0 * 2f64.sqrt() * sigma);
    let (sr, sb) = (0.1, 2f64.to_radians());
    let marks: Vec<Vector2<f64>> = (0..20)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 20.0;
            let r = if i % 2 == 0 { 8.0 } else { 12.0 };
            Vector2::new(r * a.cos(), r * a.sin())
        })
        .collect();
    let start = Pose2::new(10.0, 0.0, std::f64::consts::FRAC_PI_2);
    let mut rng_motion = rand_chacha::ChaCha8Rng::seed_from_u64(seed.wrapping_mul(2) + 1);
    let mut rng_sense = rand_chacha::ChaCha8Rng::seed_from_u64(seed.wrapping_mul(2) + 2);
    let n = Normal::new(0.0, 1.0).unwrap();
    let mut slam = Slam::new(start, params(linearization));
    if linearization == Linearization::Ideal {
        slam.set_truth(
            start,
            marks.iter().enumerate().map(|(i, m)| (format!("m{i}"), *m)),
        );
    }
    let q = Matrix3::from_diagonal(&Vector3::new(sv * sv, 1e-8, sw * sw));
    let mut truth = start;
    let mut nees = Vec::new();
    for k in 0..steps {
        let u_true = Pose2::new(v, 0.0, w);
        truth = truth.oplus(&u_true);
        let u = Pose2::new(
            v + sv * n.sample(&mut rng_motion),
            1e-4 * n.sample(&mut rng_motion),
            w + sw * n.sample(&mut rng_motion),
        );
        if linearization == Linearization::Ideal {
            slam.set_truth(truth, []);
        }
        slam.predict(&odometry(k, &u, &q));
        let obs: Vec<PointObs> = marks
            .iter()
            .enumerate()
            .filter(|(_, m)| (m.x - truth.x).hypot(m.y - truth.y) < 5.0)
            .map(|(i, m)| {
                let (z, ..) = point::observe(&truth, &Pose2::default(), m);
                PointObs {
                    range: z.x + sr * n.sample(&mut rng_sense),
                    bearing: wrap_angle(z.y + sb * n.sample(&mut rng_sense)),
                    covariance: [[sr * sr, 0.0], [0.0, sb * sb]],
                    id: Some(format!("m{i}")),
                    shared: None,
                    radius_gain: None,
                }
            })
            .collect();
        slam.observe_points(&PointScan {
            stamp_ns: k,
            sensor: Pose2::default(),
            marks: obs,
        });
        let p = slam.ekf().pose_covariance();
        let e = Vector3::new(
            slam.pose().x - truth.x,
            slam.pose().y - truth.y,
            wrap_angle(slam.pose().theta - truth.theta),
        );
        nees.push((e.transpose() * p.try_inverse().unwrap() * e)[(0, 0)]);
    }
    nees
}

#[test]
fn circle_monte_carlo_standard_leaves_the_band_fej_oc_and_ideal_stay_inside() {
    let (runs, steps) = (50, 1000);
    let band50 = band(3, runs, 0.95);
    let mut inside = Vec::new();
    for lin in [
        Linearization::Standard,
        Linearization::Fej,
        Linearization::Oc,
        Linearization::Ideal,
    ] {
        let nees: Vec<Vec<f64>> = (0..runs as u64)
            .map(|s| circle_run(lin, s, steps))
            .collect();
        let anees = average(&nees);
        let frac = fraction_inside(&anees, band50);
        let late = anees[anees.len() - 100..].iter().sum::<f64>() / 100.0;
        eprintln!(
            "{lin:?}: ANEES in band {band50:.2?} at {:.0}% of steps, mean of the last 100 steps {late:.2}",
            100.0 * frac
        );
        inside.push((lin, frac, late));
    }
    let (_, std_frac, std_late) = inside[0];
    assert!(
        std_frac < 0.5 && std_late > band50.1,
        "the standard EKF should turn overconfident: {inside:?}"
    );
    // Measured (50 runs, 1000 steps, batched updates): standard 34% of steps in the band, its
    // ANEES 6.1 over the last 100 steps; FEJ and OC 89%, 2.8; the ideal EKF (Jacobians at the
    // true state) 89%, 2.7. The steps outside come in blocks (the 50-run mean
    // is correlated in time), mildly on both sides; with 100 runs FEJ and OC are at 85%.
    for &(lin, frac, late) in &inside[1..] {
        assert!(
            frac >= 0.85,
            "{lin:?}: in band at only {:.0}% of steps",
            100.0 * frac
        );
        assert!(
            (band50.0..=band50.1).contains(&late),
            "{lin:?}: late ANEES {late}"
        );
    }
}

/// Pose ANEES report of `runs` runs of circle_long.toml, cut to `duration`, with `lin`.
fn circle_long(
    lin: mjslam::scenario::Linearization,
    runs: usize,
    duration: f64,
) -> mjslam::eval::monte_carlo::ScenarioReport {
    let mut s = common::scenario("circle_long.toml");
    s.scenario.duration = duration;
    s.scenario.slam.as_mut().expect("[slam]").linearization = lin;
    evaluate(s, runs)
}

/// `runs` runs of `s` (seeds from its own, its `[expect]` dropped), two at a time.
fn evaluate(
    mut s: mjslam::scenario::LoadedScenario,
    runs: usize,
) -> mjslam::eval::monte_carlo::ScenarioReport {
    s.scenario.expect = None;
    mjslam::eval::monte_carlo::evaluate(
        &s,
        runs,
        2,
        |s| {
            Ok(mjslam::Mission::new(s)?
                .run(&mut mjslam::NoSink)?
                .slam
                .expect("SLAM"))
        },
        || {},
    )
    .unwrap()
}

/// Mean ANEES of the steps at or after `from` s.
fn late_mean(report: &mjslam::eval::monte_carlo::ScenarioReport, from: f64) -> f64 {
    let late: Vec<f64> = report
        .anees
        .iter()
        .filter(|(t, _)| *t >= from)
        .map(|(_, a)| *a)
        .collect();
    late.iter().sum::<f64>() / late.len() as f64
}

#[test]
fn circle_long_in_mujoco_the_standard_ekf_turns_overconfident_and_fej_does_not() {
    // The positive control in closed loop (scenarios/circle_long.toml: noisy encoders, lidar at
    // 2 Hz), cut to RUNS runs of DURATION s, seeds 1..=RUNS (run i: the scenario's seed + i).
    // Measured over 20 runs of the full 2 h (README of 18f6fbd "The positive control"): standard 6% of
    // steps in band (mean 7.33), FEJ 91% (2.66), OC 93% (2.97). Here (8 runs of 20 min, band
    // [1.55, 4.92]): standard 37% (mean 5.22; 6.22 after 800 s, still climbing), FEJ 95% (2.57;
    // 2.55 after 800 s).
    use mjslam::scenario::Linearization;
    const RUNS: usize = 8;
    const DURATION: f64 = 1200.0;
    let standard = circle_long(Linearization::Standard, RUNS, DURATION);
    let fej = circle_long(Linearization::Fej, RUNS, DURATION);
    let (std_late, fej_late) = (late_mean(&standard, 800.0), late_mean(&fej, 800.0));
    eprintln!(
        "{RUNS} runs of {DURATION} s, band {:.2?}: standard {:.0}% in band (mean {:.2}, after 800 s {std_late:.2}); FEJ {:.0}% ({:.2}, {fej_late:.2})",
        standard.anees_band,
        100.0 * standard.anees_in_band,
        standard.anees_mean,
        100.0 * fej.anees_in_band,
        fej.anees_mean
    );
    let top = standard.anees_band.1;
    assert!(
        std_late > top && standard.anees_in_band < 0.5,
        "the standard EKF should be overconfident after 800 s: ANEES {std_late} against the band's top {top}, {:.0}% of steps in band",
        100.0 * standard.anees_in_band
    );
    assert!(
        fej.anees_in_band >= 0.85,
        "FEJ in band at only {:.0}% of steps",
        100.0 * fej.anees_in_band
    );
    assert!(
        (fej.anees_band.0..=top).contains(&fej_late),
        "FEJ's ANEES after 800 s {fej_late} outside {:?}",
        fej.anees_band
    );
}

/// Four marks 0.6 m apart at 2 m and one near mark at 0.7 m, seen without noise from `from`
/// (the sensor at the centre; σ 1 cm in range, 3 mrad in bearing), identified as `m0`… with
/// `ids`.
fn five_marks(from: &Pose2, ids: bool) -> PointScan {
    let marks = [
        Vector2::new(2.0, -0.9),
        Vector2::new(2.0, -0.3),
        Vector2::new(2.0, 0.3),
        Vector2::new(2.0, 0.9),
        Vector2::new(0.7, 0.0),
    ];
    PointScan {
        stamp_ns: 0,
        sensor: Pose2::default(),
        marks: marks
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let (z, ..) = point::observe(from, &Pose2::default(), m);
                PointObs {
                    range: z.x,
                    bearing: z.y,
                    covariance: [[1e-4, 0.0], [0.0, 1e-5]],
                    id: ids.then(|| format!("m{i}")),
                    shared: None,
                    radius_gain: None,
                }
            })
            .collect(),
    }
}

/// A scan whose marks, seen with an unmodelled heading error, sit next to their neighbours'
/// predictions: four marks 0.6 m apart at 2 m and one near mark at 0.7 m. Returns, per
/// observation, the uid of the feature it was used for (None: not used), with `association`.
fn heading_error_scan(association: mjslam::slam::AssociationMethod) -> Vec<Option<u64>> {
    let mut p = params(Linearization::Standard);
    p.association = association;
    let mut slam = Slam::new(Pose2::default(), p);
    let obs = five_marks;
    // Mapped from the start (known ids), then the heading becomes uncertain (σ 0.2 rad) and is
    // in truth off by 0.25 rad.
    slam.observe_points(&obs(&Pose2::default(), true));
    let q = Matrix3::from_diagonal(&Vector3::new(1e-6, 1e-6, 0.04));
    slam.predict(&odometry(0, &Pose2::default(), &q));
    slam.observe_points(&obs(&Pose2::new(0.0, 0.0, 0.25), false))
        .into_iter()
        .map(|o| match o {
            mjslam::msg::Outcome::Updated { feature, .. } => Some(feature),
            _ => None,
        })
        .collect()
}

#[test]
fn jcbb_pairs_a_rotated_scan_correctly_where_nearest_neighbour_pairs_it_off_by_one() {
    use mjslam::slam::AssociationMethod;
    let nn = heading_error_scan(AssociationMethod::NearestNeighbour);
    let wrong = nn
        .iter()
        .enumerate()
        .filter(|(i, f)| f.is_some_and(|f| f != *i as u64))
        .count();
    assert!(wrong >= 1, "nearest neighbour: {nn:?}");
    let jcbb = heading_error_scan(AssociationMethod::Jcbb);
    assert_eq!(jcbb, (0..5).map(Some).collect::<Vec<_>>(), "JCBB");
}

#[test]
fn after_a_long_stretch_out_of_sight_the_iterated_update_keeps_the_filter_honest() {
    // scenarios/orchard.toml with the poles' ids given (so that only the update, not the
    // association, is tested), cut to 170 s, 8 runs (seeds 1-8), the EKF against 5 iterations.
    // After the loop out of sight and the lidar's outage, the first scan (150 s) sees a dozen
    // poles with the pose uncertain by ±1.0 m along the rows. Measured over 20 runs (README of 18f6fbd
    // "Iterated EKF"): from 150 s to 170 s the EKF's ANEES is 740 (no step in band), the
    // iterated EKF's 3.06 (98% of steps); before the outage both 3.15.
    use mjslam::scenario::Correspondence;
    let report = |iterations: u32| {
        let mut s = common::scenario("orchard.toml");
        s.scenario.duration = 170.0;
        let slam = s.scenario.slam.as_mut().expect("[slam]");
        slam.correspondence = Correspondence::Known;
        slam.iterations = iterations;
        evaluate(s, 8)
    };
    let (ekf, iekf) = (report(1), report(5));
    let after = |r: &mjslam::eval::monte_carlo::ScenarioReport| late_mean(r, 150.0);
    let top = ekf.anees_band.1;
    eprintln!(
        "8 runs, band {:.2?}: after the outage EKF {:.2}, IEKF {:.2}",
        ekf.anees_band,
        after(&ekf),
        after(&iekf)
    );
    assert!(
        after(&ekf) > 10.0 * top,
        "the EKF should be overconfident after the return: {} against {top}",
        after(&ekf)
    );
    assert!(
        after(&iekf) < top,
        "the iterated EKF should stay in its band: {} against {top}",
        after(&iekf)
    );
}

#[test]
fn in_the_orchard_nearest_neighbour_pairs_poles_wrong_after_the_outage_and_jcbb_does_not() {
    // The check: scenarios/orchard.toml, 20 seeds (1-20), unknown correspondence, the
    // associations scored against the simulator's ids; cut to 170 s (the outage ends at 150 s).
    // Measured over the whole mission (README of 18f6fbd "JCBB"): nearest neighbour wrong on seeds 2, 8,
    // 18 and 20 (3, 3, 235, 1), JCBB on none (and on none of seeds 21-60); here the same.
    use mjslam::scenario::AssociationMethod;
    let report = |association: AssociationMethod| {
        let mut s = common::scenario("orchard.toml");
        s.scenario.duration = 170.0;
        s.scenario.slam.as_mut().expect("[slam]").association = association;
        evaluate(s, 20)
    };
    let wrong = |r: &mjslam::eval::monte_carlo::ScenarioReport| -> Vec<(u64, usize)> {
        r.per_run
            .iter()
            .filter(|m| m.wrong_associations > 0)
            .map(|m| (m.seed, m.wrong_associations))
            .collect()
    };
    let (nn, jcbb) = (
        report(AssociationMethod::NearestNeighbour),
        report(AssociationMethod::Jcbb),
    );
    eprintln!(
        "wrong associations (seed, count): NN {:?}, JCBB {:?}; ANEES NN {:.1}, JCBB {:.2}",
        wrong(&nn),
        wrong(&jcbb),
        nn.anees_mean,
        jcbb.anees_mean
    );
    assert!(
        wrong(&nn).len() >= 2,
        "nearest neighbour was expected to pair poles wrong: {:?}",
        wrong(&nn)
    );
    assert!(wrong(&jcbb).is_empty(), "JCBB: {:?}", wrong(&jcbb));
    let right: usize = jcbb.per_run.iter().map(|m| m.right_associations).sum();
    assert!(right > 20 * 3000, "JCBB paired only {right} right");
}

#[test]
fn the_long_and_cluttered_scenarios_load_and_run() {
    // Each for 20 s of its hours: the scenario files are valid and the missions start as meant.
    for (name, marks) in [
        ("circle.toml", true),
        ("circle_long.toml", true),
        ("orchard_return.toml", true),
        ("office_long.toml", false),
        ("orchard.toml", true),
        ("orchard_uncalibrated.toml", true),
    ] {
        let mut s = common::scenario(name);
        s.scenario.duration = 20.0;
        let summary = mjslam::Mission::new(s)
            .unwrap()
            .run(&mut mjslam::NoSink)
            .unwrap();
        let rec = summary.slam.unwrap();
        assert!(!rec.final_map().is_empty(), "{name}: nothing mapped");
        assert!(rec.slam_ate() < 0.1, "{name}: ATE {}", rec.slam_ate());
        assert_eq!(
            rec.final_map()
                .iter()
                .all(|f| f.kind == mjslam::geometry::FeatureKind::Point),
            marks,
            "{name}"
        );
    }
}

/// The scan of [`five_marks`], mapped from the start, seen again after the
/// pose became uncertain (σ 0.2 m and 0.2 rad) and is in truth (0.25 m, −0.2 m, 0.25 rad) off,
/// with `iterations`; returns the state after the second scan, the state and covariance before
/// it, and the scan.
fn large_correction(iterations: u32) -> (DVector<f64>, DVector<f64>, DMatrix<f64>, PointScan) {
    let mut p = params(Linearization::Standard);
    p.iterations = iterations;
    let mut slam = Slam::new(Pose2::default(), p);
    let scan = |from: &Pose2| five_marks(from, true);
    slam.observe_points(&scan(&Pose2::default()));
    let q = Matrix3::from_diagonal(&Vector3::new(0.04, 0.04, 0.04));
    slam.predict(&odometry(0, &Pose2::default(), &q));
    let (x0, p0) = (
        slam.ekf().state().clone(),
        slam.ekf().covariance().into_owned(),
    );
    let second = scan(&Pose2::new(0.25, -0.2, 0.25));
    slam.observe_points(&second);
    (slam.ekf().state().clone(), x0, p0, second)
}

/// The scan's MAP cost ‖x − x₀‖²_P₀ + Σ ‖z − h(x)‖²_R over pose and marks, with h written
/// out here (range and bearing from the pose to each mark, the sensor at the centre).
fn map_cost(x: &DVector<f64>, x0: &DVector<f64>, p0_inv: &DMatrix<f64>, scan: &PointScan) -> f64 {
    let mut d = x - x0;
    d[2] = wrap_angle(d[2]);
    let mut cost = (d.transpose() * p0_inv * &d)[(0, 0)];
    for (i, m) in scan.marks.iter().enumerate() {
        let (mx, my) = (x[3 + 2 * i], x[4 + 2 * i]);
        let range = (mx - x[0]).hypot(my - x[1]);
        let bearing = (my - x[1]).atan2(mx - x[0]) - x[2];
        let e = Vector2::new(m.range - range, wrap_angle(m.bearing - bearing));
        cost += e.x * e.x / m.covariance[0][0] + e.y * e.y / m.covariance[1][1];
    }
    cost
}

/// The MAP of [`map_cost`] by Newton's method on the cost itself (central-difference gradient
/// and Hessian), started from the prediction `x0`.
fn newton_map(x0: &DVector<f64>, p0: &DMatrix<f64>, scan: &PointScan) -> DVector<f64> {
    let p0_inv = p0.clone().try_inverse().expect("P₀ invertible");
    let cost = |x: &DVector<f64>| map_cost(x, x0, &p0_inv, scan);
    let n = x0.len();
    let mut x = x0.clone();
    for _ in 0..50 {
        let h = 1e-5;
        let e = |i: usize| DVector::from_fn(n, |k, _| if k == i { h } else { 0.0 });
        let g = DVector::from_fn(n, |i, _| {
            (cost(&(&x + e(i))) - cost(&(&x - e(i)))) / (2.0 * h)
        });
        let hess = DMatrix::from_fn(n, n, |i, j| {
            (cost(&(&x + e(i) + e(j))) - cost(&(&x + e(i) - e(j))) - cost(&(&x - e(i) + e(j)))
                + cost(&(&x - e(i) - e(j))))
                / (4.0 * h * h)
        });
        let step = hess.lu().solve(&g).expect("Hessian invertible");
        x -= &step;
        if step.amax() < 1e-12 {
            break;
        }
    }
    x
}

/// The right pairing of every mark of `scan` with the feature of its index, linearized at the
/// filter's prediction, as JCBB's candidates.
fn right_pairing(slam: &Slam, scan: &PointScan) -> Vec<mjslam::slam::jcbb::Candidate> {
    scan.marks
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let z = Vector2::new(m.range, m.bearing);
            let c = m.covariance;
            let r = nalgebra::Matrix2::new(c[0][0], c[0][1], c[1][0], c[1][1]);
            mjslam::slam::jcbb::Candidate {
                obs: k,
                feature: k,
                inn: slam.linearize(k, &scan.sensor, &z, &r),
                z,
            }
        })
        .collect()
}

#[test]
fn the_relinearized_joint_test_is_the_sets_map_cost_and_the_linearized_one_is_not() {
    // The five marks mapped, then seen from a pose uncertain by σ 0.2 m / 0.2 rad and in truth
    // (0.25 m, −0.2 m, 0.25 rad) off: the joint D² of the right pairing of all five, linearized
    // at the prediction (Neira & Tardós) and at the set's own Gauss–Newton estimate, against
    // the MAP cost of the same set found here by Newton's method (every feature is in the set,
    // so the set's marginal is the whole state). χ²(10) at 99% is 23.2. Measured: MAP cost
    // 4.1215, relinearized the same to 1e-6, linearized 31.7 (the right set fails the test).
    use mjslam::slam::jcbb;
    let mut slam = Slam::new(Pose2::default(), params(Linearization::Standard));
    slam.observe_points(&five_marks(&Pose2::default(), true));
    let q = Matrix3::from_diagonal(&Vector3::new(0.04, 0.04, 0.04));
    slam.predict(&odometry(0, &Pose2::default(), &q));
    let scan = five_marks(&Pose2::new(0.25, -0.2, 0.25), false);
    let set = right_pairing(&slam, &scan);
    let (x0, p0) = (
        slam.ekf().state().clone(),
        slam.ekf().covariance().into_owned(),
    );
    let map = newton_map(&x0, &p0, &scan);
    let p0_inv = p0.clone().try_inverse().expect("P₀ invertible");
    let map_d2 = map_cost(&map, &x0, &p0_inv, &scan);
    let linear = jcbb::joint_d2(slam.ekf(), &set).expect("S positive definite");
    let iterated =
        jcbb::joint_d2_iterated(slam.ekf(), &set, &scan.sensor, 20).expect("positive definite");
    eprintln!("joint D²: MAP {map_d2:.6}, relinearized {iterated:.6}, linearized {linear:.1}");
    assert!(
        (iterated - map_d2).abs() < 1e-6 * map_d2.max(1.0),
        "relinearized {iterated} against the MAP cost {map_d2}"
    );
    let gate = 23.21;
    assert!(
        map_d2 < gate,
        "the right set's MAP cost {map_d2} beyond χ²(10)"
    );
    assert!(
        linear > gate,
        "the linearized test was expected to reject the right set here: {linear}"
    );
    // Near the prediction (the same scan seen 2 cm and 10 mrad off) the two agree on the scale
    // of the test's quantiles (measured: 0.0225 and 0.0241).
    let mut slam = Slam::new(Pose2::default(), params(Linearization::Standard));
    slam.observe_points(&five_marks(&Pose2::default(), true));
    slam.predict(&odometry(0, &Pose2::default(), &q));
    let near = five_marks(&Pose2::new(0.02, -0.02, 0.01), false);
    let set = right_pairing(&slam, &near);
    let linear = jcbb::joint_d2(slam.ekf(), &set).expect("S positive definite");
    let iterated =
        jcbb::joint_d2_iterated(slam.ekf(), &set, &near.sensor, 20).expect("positive definite");
    eprintln!("near: relinearized {iterated:.6}, linearized {linear:.6}");
    assert!(
        (iterated - linear).abs() < 0.005,
        "near the prediction: relinearized {iterated}, linearized {linear}"
    );
}

#[test]
fn the_iterated_update_reaches_the_scans_map_estimate_and_the_ekf_does_not() {
    // Measured: the EKF's one step ends 0.12 from the MAP (cost 1944 against the MAP's 4.12, its
    // heading 0.293 rad for the MAP's 0.250); 20 iterations end within 1e-9 of it.
    let (ekf, x0, p0, scan) = large_correction(1);
    let (iekf, ..) = large_correction(20);
    let p0_inv = p0.clone().try_inverse().expect("P₀ invertible");
    let cost = |x: &DVector<f64>| map_cost(x, &x0, &p0_inv, &scan);
    let x = newton_map(&x0, &p0, &scan);
    let off = |a: &DVector<f64>| {
        let mut d = a - &x;
        d[2] = wrap_angle(d[2]);
        d.amax()
    };
    eprintln!(
        "from the MAP: EKF {:.2e}, IEKF {:.2e}; cost: MAP {:.4}, EKF {:.4}, IEKF {:.4}; heading EKF {:.4}, IEKF {:.4}, MAP {:.4}",
        off(&ekf),
        off(&iekf),
        cost(&x),
        cost(&ekf),
        cost(&iekf),
        ekf[2],
        iekf[2],
        x[2]
    );
    assert!(off(&iekf) < 1e-6, "IEKF {} from the MAP", off(&iekf));
    assert!(
        off(&ekf) > 1e-3,
        "the EKF's single step should miss the MAP: {}",
        off(&ekf)
    );
    assert!(cost(&iekf) < cost(&ekf));
}
