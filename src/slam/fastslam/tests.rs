//! FastSLAM with one particle and no resampling on a linear-Gaussian toy is a Kalman filter:
//! its proposal is the pose's marginal of the joint Kalman update of pose and observed marks,
//! its weight's factor the joint update's marginal likelihood, and its marks the joint
//! posterior conditioned on the sampled pose (the Rao-Blackwellization). The known answers
//! come from a plain Kalman filter over the stacked state (pose and marks in one vector, one
//! covariance), not from the particle's factored form.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector, Matrix2, Matrix2x3, Matrix3, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::{FastSlam, Model, Obs, Params};
use crate::geometry::Pose2;
use crate::msg::OdometryDelta;

/// `z = m − p`: the mark's offset from the robot's position in the world frame.
struct Offset;

impl Model for Offset {
    fn observe(&self, x: &Pose2, m: &Vector2<f64>) -> (Vector2<f64>, Matrix2x3<f64>, Matrix2<f64>) {
        let hx = Matrix2x3::new(-1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
        (Vector2::new(m.x - x.x, m.y - x.y), hx, Matrix2::identity())
    }

    fn invert(&self, x: &Pose2, z: &Vector2<f64>) -> (Vector2<f64>, Matrix2x3<f64>, Matrix2<f64>) {
        let gx = Matrix2x3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
        (Vector2::new(x.x + z.x, x.y + z.y), gx, Matrix2::identity())
    }

    fn residual(&self, z: &Vector2<f64>, zhat: &Vector2<f64>) -> Vector2<f64> {
        z - zhat
    }
}

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
        "{what}: FastSLAM {a:e}, Kalman filter {b:e}"
    );
}

#[test]
fn one_particle_on_a_linear_gaussian_toy_is_a_kalman_filter() {
    let marks = [
        ("a", Vector2::new(2.0, 1.0)),
        ("b", Vector2::new(4.0, -1.5)),
        ("c", Vector2::new(6.0, 2.0)),
        ("d", Vector2::new(9.0, 0.5)),
    ];
    // Odometry: a step east and a little north, heading fixed (its variance 0: the toy stays
    // linear), x and y errors correlated.
    let q = Matrix3::new(1e-4, 3e-5, 0.0, 3e-5, 2e-4, 0.0, 0.0, 0.0, 0.0);
    let delta = OdometryDelta {
        start_ns: 0,
        stamp_ns: 0,
        dx: 0.1,
        dy: 0.02,
        dtheta: 0.0,
        covariance: crate::geometry::arr3(&q),
    };
    let r = Matrix2::new(4e-4, 1e-4, 1e-4, 9e-4);
    let params = Params {
        particles: 1,
        resample_below: 0.0,
        accept: 9.21,
        new: 13.8,
    };
    let mut filter = FastSlam::new(Pose2::default(), params, 3);
    let mut noise = ChaCha8Rng::seed_from_u64(11);
    let mut truth = Vector2::zeros();
    // The Kalman filter's marks given the particle's path so far.
    let mut kf: BTreeMap<&str, (Vector2<f64>, Matrix2<f64>)> = BTreeMap::new();
    let mut checked = (0, 0);
    // The last sampled pose, and the increments since (a scan that sees nothing samples none).
    let mut anchor = Vector2::zeros();
    let mut since = 0.0;
    for scan in 0..40 {
        for _ in 0..3 {
            filter.predict(&delta);
            truth += Vector2::new(0.1, 0.02);
            since += 1.0;
        }
        let predicted = anchor + since * Vector2::new(0.1, 0.02);
        let sigma_p = (q * since).fixed_view::<2, 2>(0, 0).into_owned();
        // What the robot sees this scan: the marks within 3 m (the first scans see none of them).
        let seen: Vec<(&str, Vector2<f64>)> = marks
            .iter()
            .filter(|(_, m)| (m - truth).norm() < 3.0 && scan % 4 != 1)
            .map(|&(id, m)| {
                let e = r.cholesky().unwrap().l()
                    * Vector2::new(StandardNormal.sample(&mut noise), StandardNormal.sample(&mut noise));
                (id, m - truth + e)
            })
            .collect();
        let obs: Vec<Obs> = seen
            .iter()
            .map(|(id, z)| Obs {
                z: *z,
                r,
                id: Some(id),
            })
            .collect();
        filter.observe_with(&Offset, &obs);
        if seen.is_empty() {
            continue;
        }
        let p = &filter.particles[0];

        // The joint Kalman update: state (position, every mark seen before that is seen now).
        let old: Vec<(&str, Vector2<f64>)> =
            seen.iter().filter(|(id, _)| kf.contains_key(id)).copied().collect();
        let n = 2 + 2 * old.len();
        let mut mean = DVector::zeros(n);
        let mut cov = DMatrix::zeros(n, n);
        mean.fixed_rows_mut::<2>(0).copy_from(&predicted);
        cov.fixed_view_mut::<2, 2>(0, 0).copy_from(&sigma_p);
        let mut h = DMatrix::zeros(2 * old.len(), n);
        let mut z = DVector::zeros(2 * old.len());
        let mut rr = DMatrix::zeros(2 * old.len(), 2 * old.len());
        for (k, (id, zk)) in old.iter().enumerate() {
            let (m, c) = kf[id];
            mean.fixed_rows_mut::<2>(2 + 2 * k).copy_from(&m);
            cov.fixed_view_mut::<2, 2>(2 + 2 * k, 2 + 2 * k).copy_from(&c);
            h.fixed_view_mut::<2, 2>(2 * k, 0).copy_from(&(-Matrix2::identity()));
            h.fixed_view_mut::<2, 2>(2 * k, 2 + 2 * k).copy_from(&Matrix2::identity());
            z.fixed_rows_mut::<2>(2 * k).copy_from(zk);
            rr.fixed_view_mut::<2, 2>(2 * k, 2 * k).copy_from(&r);
        }
        let (post_mean, post_cov) = if old.is_empty() {
            close(p.log_likelihood, 0.0, "log likelihood with no mark seen before");
            (mean, cov)
        } else {
            let s = &h * &cov * h.transpose() + &rr;
            let s_inv = s.clone().try_inverse().unwrap();
            let nu = &z - &h * &mean;
            let k = &cov * h.transpose() * &s_inv;
            let ll = -0.5 * (nu.transpose() * &s_inv * &nu)[(0, 0)]
                - 0.5 * s.determinant().ln()
                - (old.len() as f64) * (2.0 * std::f64::consts::PI).ln();
            close(p.log_likelihood, ll, "log likelihood");
            let post = &cov - &k * &h * &cov;
            (&mean + &k * nu, post)
        };
        // The proposal is the position's marginal (the heading stays 0 with no uncertainty).
        close(p.proposal.0.x, post_mean[0], "proposal x");
        close(p.proposal.0.y, post_mean[1], "proposal y");
        for (a, b) in [(0, 0), (0, 1), (1, 1)] {
            close(p.proposal.1[(a, b)], post_cov[(a, b)], "proposal covariance");
        }
        // The marks given the sampled position: the joint posterior conditioned on it.
        let x = Vector2::new(p.pose.x, p.pose.y);
        (anchor, since) = (x, 0.0);
        let pp_inv = post_cov.fixed_view::<2, 2>(0, 0).into_owned().try_inverse().unwrap();
        for (k, (id, _)) in old.iter().enumerate() {
            let i = 2 + 2 * k;
            let mp = post_cov.fixed_view::<2, 2>(i, 0).into_owned();
            let m = post_mean.fixed_rows::<2>(i).into_owned() + mp * pp_inv * (x - post_mean.fixed_rows::<2>(0));
            let c = post_cov.fixed_view::<2, 2>(i, i).into_owned() - mp * pp_inv * mp.transpose();
            // Given the pose the marks are independent: the conditional's cross blocks vanish.
            for (l, _) in old.iter().enumerate().filter(|&(l, _)| l != k) {
                let cross = post_cov.fixed_view::<2, 2>(i, 2 + 2 * l).into_owned()
                    - mp * pp_inv * post_cov.fixed_view::<2, 2>(0, 2 + 2 * l);
                assert!(cross.norm() < 1e-12, "marks {id} and {} correlated given the pose", old[l].0);
            }
            kf.insert(id, (m, c));
            checked.0 += 1;
        }
        for (id, zk) in &seen {
            kf.entry(id).or_insert((x + zk, r));
        }
        for (id, (m, c)) in &kf {
            let uid = filter.uids[*id];
            let mark = p.marks[p.find(uid).unwrap()];
            for a in 0..2 {
                close(mark.mean[a], m[a], &format!("mark {id} mean"));
                for b in 0..2 {
                    close(mark.cov[(a, b)], c[(a, b)], &format!("mark {id} covariance"));
                }
            }
            checked.1 += 1;
        }
    }
    // The toy must have exercised the updates: marks re-observed, several at once.
    assert!(checked.0 > 40 && checked.1 > 60, "too few checks: {checked:?}");
}
