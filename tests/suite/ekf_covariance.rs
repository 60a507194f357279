//! The filter's algebra: the sparse O(n) prediction and O(n²) update equal the textbook dense
//! formulas, and the covariance stays symmetric and positive semi-definite over a long random
//! sequence of predict / update / augment.

use mjslam::geometry::{Pose2, wrap_angle};
use mjslam::msg::SharedError;
use mjslam::slam::{Ekf, FeatureKind, Initialization, Innovation, NewFeature, point};
use nalgebra::{DMatrix, Matrix2, Matrix2x3, Matrix3, Vector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_cov2(rng: &mut ChaCha8Rng) -> Matrix2<f64> {
    let a = Matrix2::from_fn(|_, _| rng.random_range(-0.05..0.05));
    a * a.transpose() + Matrix2::identity() * 1e-4
}

fn random_cov3(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
    let a = Matrix3::from_fn(|_, _| rng.random_range(-0.02..0.02));
    a * a.transpose() + Matrix3::identity() * 1e-6
}

/// The pose-and-feature Jacobian as a full 2 × n row block.
fn dense_h(n: usize, j: usize, inn: &Innovation) -> DMatrix<f64> {
    let mut h = DMatrix::zeros(2, n);
    h.view_mut((0, 0), (2, 3)).copy_from(&inn.hx);
    h.view_mut((0, j), (2, 2)).copy_from(&inn.hm);
    h
}

fn innovation(ekf: &Ekf, i: usize, z: Vector2<f64>, r: Matrix2<f64>) -> Innovation {
    let (h, hx, hm) = point::observe(&ekf.pose(), &Pose2::default(), &ekf.feature(i));
    Innovation {
        nu: Vector2::new(z.x - h.x, wrap_angle(z.y - h.y)),
        hx,
        hm,
        hd: nalgebra::Vector2::zeros(),
        r,
        shared: None,
    }
}

/// Adds a mark seen at a random range and bearing with a random noise; returns the
/// augmentation's Jacobians and that noise.
fn add_random_mark(
    rng: &mut ChaCha8Rng,
    ekf: &mut Ekf,
) -> (Matrix2x3<f64>, Matrix2<f64>, Matrix2<f64>) {
    let r = random_cov2(rng);
    let z = Vector2::new(rng.random_range(0.5..4.0), rng.random_range(-3.1..3.1));
    let (m, gx, gz) = point::invert(&ekf.pose(), &Pose2::default(), &z);
    ekf.augment(
        NewFeature {
            kind: FeatureKind::Point,
            label: None,
            value: m,
            gx,
            gz,
            r,
            radius: None,
        },
        Initialization::Jacobian,
    );
    (gx, gz, r)
}

fn check_symmetric_psd(p: nalgebra::DMatrixView<f64>, step: usize) {
    let asym = (p - p.transpose()).abs().max();
    assert!(asym <= 1e-12, "step {step}: asymmetry {asym:e}");
    let min_eig = p.clone_owned().symmetric_eigen().eigenvalues.min();
    assert!(
        min_eig >= -1e-12,
        "step {step}: smallest eigenvalue {min_eig:e}"
    );
}

#[test]
fn long_random_sequence_keeps_covariance_symmetric_psd_and_equal_to_dense_formulas() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut ekf = Ekf::new(Pose2::new(0.3, -0.2, 3.1), random_cov3(&mut rng));
    let mut worst_dense_diff: f64 = 0.0;
    for step in 0..800 {
        let p_before = ekf.covariance().clone_owned();
        let n = ekf.state().len();
        match rng.random_range(0..10) {
            0..=3 => {
                let u = Pose2::new(
                    rng.random_range(-0.1..0.3),
                    rng.random_range(-0.05..0.05),
                    rng.random_range(-0.3..0.3),
                );
                let q = random_cov3(&mut rng);
                let (_, j1, j2) = ekf.pose().compose(&u);
                ekf.predict_with(&u, &q);
                // Dense: F P Fᵀ + G Q Gᵀ with F = blkdiag(J1, I), G = [J2; 0].
                let mut f = DMatrix::identity(n, n);
                f.view_mut((0, 0), (3, 3)).copy_from(&j1);
                let mut g = DMatrix::zeros(n, 3);
                g.view_mut((0, 0), (3, 3)).copy_from(&j2);
                let dense = &f * &p_before * f.transpose() + &g * q * g.transpose();
                worst_dense_diff = worst_dense_diff.max((ekf.covariance() - dense).abs().max());
            }
            4..=8 if !ekf.features().is_empty() => {
                let i = rng.random_range(0..ekf.features().len());
                let r = random_cov2(&mut rng);
                let z = Vector2::new(rng.random_range(0.5..4.0), rng.random_range(-3.1..3.1));
                let inn = innovation(&ekf, i, z, r);
                let h = dense_h(n, ekf.feature_index(i), &inn);
                if ekf.update(i, &inn).is_ok() {
                    // Dense: P − P Hᵀ (H P Hᵀ + R)⁻¹ H P.
                    let s = &h * &p_before * h.transpose() + r;
                    let k = &p_before * h.transpose() * s.try_inverse().unwrap();
                    let dense = &p_before - &k * &h * &p_before;
                    worst_dense_diff = worst_dense_diff.max((ekf.covariance() - dense).abs().max());
                }
            }
            _ => {
                let (gx, gz, r) = add_random_mark(&mut rng, &mut ekf);
                // Dense: P⁺ = Y blkdiag(P, R) Yᵀ with Y = [I 0; Gx 0… Gz].
                let mut y = DMatrix::zeros(n + 2, n + 2);
                y.view_mut((0, 0), (n, n)).fill_with_identity();
                y.view_mut((n, 0), (2, 3)).copy_from(&gx);
                y.view_mut((n, n), (2, 2)).copy_from(&gz);
                let mut big = DMatrix::zeros(n + 2, n + 2);
                big.view_mut((0, 0), (n, n)).copy_from(&p_before);
                big.view_mut((n, n), (2, 2)).copy_from(&r);
                let dense = &y * big * y.transpose();
                worst_dense_diff = worst_dense_diff.max((ekf.covariance() - dense).abs().max());
            }
        }
        check_symmetric_psd(ekf.covariance(), step);
    }
    assert!(
        ekf.features().len() > 20,
        "the map grew: {}",
        ekf.features().len()
    );
    assert!(
        worst_dense_diff < 1e-10,
        "sparse and dense formulas differ by {worst_dense_diff:e}"
    );
}

#[test]
fn large_variance_initialization_is_uncorrelated() {
    let mut ekf = Ekf::new(Pose2::default(), Matrix3::identity() * 0.01);
    let z = Vector2::new(2.0, 0.5);
    let (m, gx, gz) = point::invert(&ekf.pose(), &Pose2::default(), &z);
    let r = Matrix2::identity() * 1e-4;
    ekf.augment(
        NewFeature {
            kind: FeatureKind::Point,
            label: None,
            value: m,
            gx,
            gz,
            r,
            radius: None,
        },
        Initialization::LargeVariance(100.0),
    );
    let p = ekf.covariance();
    assert_eq!(p[(3, 3)], 100.0);
    assert_eq!(p[(4, 4)], 100.0);
    assert_eq!(p.view((0, 3), (3, 2)).abs().max(), 0.0);
}

#[test]
fn an_update_that_flips_a_lines_sign_flips_its_covariance_too() {
    use mjslam::slam::line;
    let mut ekf = Ekf::new(Pose2::new(0.5, 0.2, 0.1), Matrix3::identity() * 1e-4);
    // A line passing 2 mm from the origin, seen by the robot.
    let (z, _, _) = line::observe(&ekf.pose(), &Pose2::default(), &Vector2::new(0.002, 0.3));
    let (l, gx, gz) = line::invert(&ekf.pose(), &Pose2::default(), &z);
    let r = Matrix2::new(4e-4, 1e-5, 1e-5, 1e-4);
    ekf.augment(
        NewFeature {
            kind: FeatureKind::Line,
            label: None,
            value: l,
            gx,
            gz,
            r,
            radius: None,
        },
        Initialization::Jacobian,
    );
    let p0 = ekf.covariance().clone_owned();
    let x0 = ekf.state().clone();
    let (_, hx, hm) = line::observe(&ekf.pose(), &Pose2::default(), &ekf.feature(0));
    // An innovation that drags the line's ρ well below zero.
    let inn = Innovation {
        nu: Vector2::new(0.05, 0.0),
        hx,
        hm,
        hd: nalgebra::Vector2::zeros(),
        r,
        shared: None,
    };
    let h = dense_h(5, 3, &inn);
    let s = &h * &p0 * h.transpose() + r;
    let k = &p0 * h.transpose() * s.try_inverse().unwrap();
    let x_dense = &x0 + &k * inn.nu;
    let p_dense = &p0 - &k * &h * &p0;
    assert!(
        x_dense[3] < 0.0,
        "the test must cross ρ = 0: {}",
        x_dense[3]
    );
    ekf.update(0, &inn).expect("S invertible");
    // (ρ, φ) → (−ρ, φ + π): Jacobian T = diag(1, 1, 1, −1, 1), P → T P Tᵀ.
    let mut t = DMatrix::identity(5, 5);
    t[(3, 3)] = -1.0;
    let expected = &t * p_dense * &t;
    let diff = (ekf.covariance() - &expected).abs().max();
    assert!(diff < 1e-12, "covariance differs by {diff:e}");
    assert!(
        (ekf.state()[3] + x_dense[3]).abs() < 1e-12,
        "ρ ≥ 0 after the flip"
    );
    assert!(wrap_angle(ekf.state()[4] - x_dense[4] - std::f64::consts::PI).abs() < 1e-12);
    check_symmetric_psd(ekf.covariance(), 0);
}

/// A filter with `n` random point marks and a random covariance history.
fn random_filter(rng: &mut ChaCha8Rng, n: usize) -> Ekf {
    let mut ekf = Ekf::new(Pose2::new(0.2, 0.1, 0.3), random_cov3(rng));
    for _ in 0..n {
        add_random_mark(rng, &mut ekf);
        ekf.predict_with(&Pose2::new(0.05, 0.0, 0.02), &random_cov3(rng));
    }
    ekf
}

/// k distinct features' linearized measurements at the current estimate.
fn random_innovations(rng: &mut ChaCha8Rng, ekf: &Ekf, k: usize) -> Vec<(usize, Innovation)> {
    let n = ekf.features().len();
    let mut chosen: Vec<usize> = Vec::new();
    while chosen.len() < k {
        let i = rng.random_range(0..n);
        if !chosen.contains(&i) {
            chosen.push(i);
        }
    }
    chosen
        .into_iter()
        .map(|i| {
            let (h, ..) = point::observe(&ekf.pose(), &Pose2::default(), &ekf.feature(i));
            let z = h + Vector2::new(rng.random_range(-0.05..0.05), rng.random_range(-0.02..0.02));
            (i, innovation(ekf, i, z, random_cov2(rng)))
        })
        .collect()
}

#[test]
fn batched_update_equals_the_dense_formula_and_sequential_updates_of_fixed_jacobians() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (n, k) in [(5, 1), (20, 4), (60, 8), (200, 12)] {
        let ekf = random_filter(&mut rng, n);
        let obs = random_innovations(&mut rng, &ekf, k);
        // Dense: stacked H, S = H P Hᵀ + R, K = P Hᵀ S⁻¹.
        let dim = ekf.state().len();
        let mut h = DMatrix::zeros(2 * k, dim);
        let mut r = DMatrix::zeros(2 * k, 2 * k);
        let mut nu = nalgebra::DVector::zeros(2 * k);
        for (a, (i, inn)) in obs.iter().enumerate() {
            h.view_mut((2 * a, 0), (2, dim))
                .copy_from(&dense_h(dim, ekf.feature_index(*i), inn));
            r.view_mut((2 * a, 2 * a), (2, 2)).copy_from(&inn.r);
            nu.rows_mut(2 * a, 2).copy_from(&inn.nu);
        }
        let p = ekf.covariance().clone_owned();
        let s = &h * &p * h.transpose() + &r;
        let kg = &p * h.transpose() * s.try_inverse().unwrap();
        let p_dense = &p - &kg * &h * &p;
        let x_dense = ekf.state() + &kg * &nu;
        let mut batched = ekf.clone();
        batched.update_batch(&obs).unwrap();
        let dp = (batched.covariance() - &p_dense).abs().max();
        let mut dx = batched.state() - &x_dense;
        dx[2] = wrap_angle(dx[2]);
        assert!(
            dp < 1e-9 && dx.abs().max() < 1e-9,
            "n {n}, k {k}: |ΔP| {dp:e}, |Δx| {:e}",
            dx.abs().max()
        );
        check_symmetric_psd(batched.covariance(), n);
        // Sequential updates with the same (fixed) Jacobians and innovations corrected for the
        // earlier updates (a linear model: ν_b − H_b Δx) give the same.
        let mut seq = ekf.clone();
        for (i, inn) in &obs {
            let dxs = seq.state() - ekf.state();
            let hb = dense_h(dim, ekf.feature_index(*i), inn);
            let shift = &hb * &dxs;
            let corrected = Innovation {
                nu: inn.nu - Vector2::new(shift[0], shift[1]),
                ..*inn
            };
            seq.update(*i, &corrected).unwrap();
        }
        let dp = (batched.covariance() - seq.covariance()).abs().max();
        let mut dx = batched.state() - seq.state();
        dx[2] = wrap_angle(dx[2]);
        assert!(
            dp < 1e-9 && dx.abs().max() < 1e-9,
            "n {n}, k {k}: batched vs sequential |ΔP| {dp:e}, |Δx| {:e}",
            dx.abs().max()
        );
    }
}

#[test]
fn batched_updates_keep_the_covariance_symmetric_psd_over_a_long_sequence() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut ekf = random_filter(&mut rng, 30);
    for step in 0..300 {
        ekf.predict_with(
            &Pose2::new(rng.random_range(0.0..0.2), 0.0, rng.random_range(-0.1..0.1)),
            &random_cov3(&mut rng),
        );
        let k = rng.random_range(1..8);
        let obs = random_innovations(&mut rng, &ekf, k);
        ekf.update_batch(&obs).unwrap();
        check_symmetric_psd(ekf.covariance(), step);
        // The downdate is one product W Wᵀ whose every entry sums the same terms in the same
        // order as its mirror: P stays exactly symmetric, with no mirroring pass.
        let p = ekf.covariance();
        assert_eq!((p - p.transpose()).abs().max(), 0.0, "step {step}, k {k}");
    }
}

#[test]
fn batched_update_with_shared_noise_equals_the_dense_formula_with_the_joint_noise() {
    // A de-skewed scan's observations share the odometry's error δ(t), a random walk from the
    // reference: observation a carries g_a δ(t_a), so R's off-diagonal block (a, b) is
    // g_a Σ(min(t_a, t_b)) g_bᵀ and its diagonal block r_a + g_a Σ(t_a) g_aᵀ.
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    for (n, k) in [(10, 3), (40, 6)] {
        let ekf = random_filter(&mut rng, n);
        let mut obs = random_innovations(&mut rng, &ekf, k);
        let mut sigma = Matrix3::zeros();
        let mut shared = Vec::new();
        for (a, (_, inn)) in obs.iter_mut().enumerate() {
            sigma += random_cov3(&mut rng) * 0.01;
            let g = Matrix2x3::from_fn(|_, _| rng.random_range(-1.0..1.0));
            inn.r += g * sigma * g.transpose();
            let e = SharedError {
                after_ns: 10_000_000 * (a as u64 + 1),
                g: [0, 1].map(|r| [0, 1, 2].map(|c| g[(r, c)])),
                sigma: [0, 1, 2].map(|r| [0, 1, 2].map(|c| sigma[(r, c)])),
            };
            inn.shared = Some(e);
            shared.push((g, sigma));
        }
        let dim = ekf.state().len();
        let mut h = DMatrix::zeros(2 * k, dim);
        let mut r = DMatrix::zeros(2 * k, 2 * k);
        let mut nu = nalgebra::DVector::zeros(2 * k);
        for (a, (i, inn)) in obs.iter().enumerate() {
            h.view_mut((2 * a, 0), (2, dim))
                .copy_from(&dense_h(dim, ekf.feature_index(*i), inn));
            nu.rows_mut(2 * a, 2).copy_from(&inn.nu);
            for b in 0..k {
                let block = if a == b {
                    inn.r
                } else {
                    // Σ of the earlier of the two (observations in time order here).
                    let earlier = shared[a.min(b)].1;
                    shared[a].0 * earlier * shared[b].0.transpose()
                };
                r.view_mut((2 * a, 2 * b), (2, 2)).copy_from(&block);
            }
        }
        let p = ekf.covariance().clone_owned();
        let s = &h * &p * h.transpose() + &r;
        let kg = &p * h.transpose() * s.try_inverse().unwrap();
        let p_dense = &p - &kg * &h * &p;
        let x_dense = ekf.state() + &kg * &nu;
        let mut batched = ekf.clone();
        batched.update_batch(&obs).unwrap();
        let dp = (batched.covariance() - &p_dense).abs().max();
        let mut dx = batched.state() - &x_dense;
        dx[2] = wrap_angle(dx[2]);
        assert!(
            dp < 1e-10 && dx.abs().max() < 1e-10,
            "n {n}, k {k}: covariance differs by {dp:e}, state by {:e}",
            dx.abs().max()
        );
        // Without the cross terms the update differs: the shared noise matters.
        let mut independent = ekf.clone();
        let plain: Vec<_> = obs
            .iter()
            .map(|(i, inn)| {
                (
                    *i,
                    Innovation {
                        shared: None,
                        ..*inn
                    },
                )
            })
            .collect();
        independent.update_batch(&plain).unwrap();
        let apart = (independent.covariance() - &p_dense).abs().max();
        assert!(apart > 1e3 * dp.max(1e-15), "n {n}, k {k}: {apart:e}");
        check_symmetric_psd(batched.covariance(), 0);
    }
}
