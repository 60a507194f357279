//! Every analytic Jacobian against central finite differences, at fixtures that include θ ≈ 0,
//! θ near ±π and bearings across ±π.

use mjslam::geometry::{Pose2, wrap_angle};
use mjslam::slam::point;
use nalgebra::{DMatrix, DVector, Vector2};
use std::f64::consts::PI;

const STEP: f64 = 1e-6;

/// Central differences of `f` at `x`; `angles` marks the outputs to wrap (their differences
/// across ±π would otherwise jump by 2π).
fn numeric(
    f: &dyn Fn(&DVector<f64>) -> DVector<f64>,
    x: &DVector<f64>,
    angles: &[usize],
) -> DMatrix<f64> {
    let m = f(x).len();
    let mut j = DMatrix::zeros(m, x.len());
    for c in 0..x.len() {
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[c] += STEP;
        xm[c] -= STEP;
        let mut d = f(&xp) - f(&xm);
        for &a in angles {
            d[a] = wrap_angle(d[a]);
        }
        j.set_column(c, &(d / (2.0 * STEP)));
    }
    j
}

/// Relative agreement to 1e-6 (absolute for entries near zero).
fn assert_close(what: &str, analytic: &DMatrix<f64>, numeric: &DMatrix<f64>) {
    assert_eq!(analytic.shape(), numeric.shape(), "{what}");
    for (a, n) in analytic.iter().zip(numeric.iter()) {
        let tol = 1e-6 * n.abs().max(1.0);
        assert!(
            (a - n).abs() <= tol,
            "{what}: analytic\n{analytic}\nnumeric\n{numeric}"
        );
    }
}

fn pose(v: &DVector<f64>, at: usize) -> Pose2 {
    Pose2::new(v[at], v[at + 1], v[at + 2])
}

fn dm<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> DMatrix<f64> {
    DMatrix::from_iterator(R, C, m.iter().copied())
}

fn poses() -> Vec<Pose2> {
    vec![
        Pose2::new(0.0, 0.0, 0.0),
        Pose2::new(1.2, -0.7, 1e-9),
        Pose2::new(-3.0, 2.0, PI - 1e-7),
        Pose2::new(0.4, 5.0, -PI + 1e-7),
        Pose2::new(2.0, 1.0, 2.3),
        Pose2::new(-1.0, -4.0, -1.9),
    ]
}

#[test]
fn compounding_and_inverse() {
    for a in poses() {
        for b in poses() {
            let x = DVector::from_vec(vec![a.x, a.y, a.theta, b.x, b.y, b.theta]);
            let f = |v: &DVector<f64>| {
                let c = pose(v, 0).oplus(&pose(v, 3));
                DVector::from_vec(vec![c.x, c.y, c.theta])
            };
            let num = numeric(&f, &x, &[2]);
            let (_, j1, j2) = a.compose(&b);
            assert_close("J1⊕", &dm(&j1), &num.columns(0, 3).into_owned());
            assert_close("J2⊕", &dm(&j2), &num.columns(3, 3).into_owned());
        }
        let x = DVector::from_vec(vec![a.x, a.y, a.theta]);
        let f = |v: &DVector<f64>| {
            let (i, _) = pose(v, 0).inverse();
            DVector::from_vec(vec![i.x, i.y, i.theta])
        };
        let (_, j) = a.inverse();
        assert_close("J⊖", &dm(&j), &numeric(&f, &x, &[2]));
    }
}

fn sensors() -> Vec<Pose2> {
    vec![
        Pose2::new(0.0, 0.0, 0.0),
        Pose2::new(0.05, 0.0, 0.0),
        Pose2::new(0.1, -0.03, 0.4),
    ]
}

#[test]
fn range_bearing_observation() {
    for x in poses() {
        for s in sensors() {
            // Marks all round the robot, including straight behind (bearing ±π).
            for ang in [0.0, 0.7, PI / 2.0, PI - 1e-6, -PI + 1e-6, -2.0] {
                let d = 2.5;
                let sp = x.oplus(&s);
                let m = Vector2::new(
                    sp.x + d * (sp.theta + ang).cos(),
                    sp.y + d * (sp.theta + ang).sin(),
                );
                let v = DVector::from_vec(vec![x.x, x.y, x.theta, m.x, m.y]);
                let f = |v: &DVector<f64>| {
                    let (z, _, _) = point::observe(&pose(v, 0), &s, &Vector2::new(v[3], v[4]));
                    DVector::from_vec(vec![z.x, z.y])
                };
                let num = numeric(&f, &v, &[1]);
                let (z, hx, hm) = point::observe(&x, &s, &m);
                assert!((z.x - d).abs() < 1e-9 && wrap_angle(z.y - ang).abs() < 1e-9);
                assert_close("Hx", &dm(&hx), &num.columns(0, 3).into_owned());
                assert_close("Hm", &dm(&hm), &num.columns(3, 2).into_owned());
            }
        }
    }
}

#[test]
fn inverse_observation() {
    for x in poses() {
        for s in sensors() {
            for (r, b) in [
                (0.5, 0.0),
                (2.0, 1.2),
                (3.0, PI - 1e-6),
                (1.5, -PI + 1e-6),
                (4.0, -0.3),
            ] {
                let v = DVector::from_vec(vec![x.x, x.y, x.theta, r, b]);
                let f = |v: &DVector<f64>| {
                    let (m, _, _) = point::invert(&pose(v, 0), &s, &Vector2::new(v[3], v[4]));
                    DVector::from_vec(vec![m.x, m.y])
                };
                let num = numeric(&f, &v, &[]);
                let (m, gx, gz) = point::invert(&x, &s, &Vector2::new(r, b));
                assert_close("Gx", &dm(&gx), &num.columns(0, 3).into_owned());
                assert_close("Gz", &dm(&gz), &num.columns(3, 2).into_owned());
                // g inverts h.
                let (z, _, _) = point::observe(&x, &s, &m);
                assert!((z.x - r).abs() < 1e-9 && wrap_angle(z.y - b).abs() < 1e-9);
            }
        }
    }
}

/// World lines (ρ, φ) including φ near ±π and ρ near 0.
fn world_lines() -> Vec<(f64, f64)> {
    vec![
        (2.0, 0.3),
        (1.5, PI - 1e-6),
        (0.7, -PI + 1e-6),
        (3.0, -1.2),
        (1e-3, 2.0),
        (0.05, 1e-9),
    ]
}

#[test]
fn line_observation() {
    use mjslam::slam::line;
    let mut flips = 0;
    for x in poses() {
        for s in sensors() {
            for (rho, phi) in world_lines() {
                let l = Vector2::new(rho, phi);
                let (z, hx, hl) = line::observe(&x, &s, &l);
                // The raw ρ' decides the branch; skip the measure-zero neighbourhood of ρ' = 0
                // where the normalization jumps.
                let sp = x.oplus(&s);
                let raw = rho - (sp.x * phi.cos() + sp.y * phi.sin());
                if raw.abs() < 1e-4 {
                    continue;
                }
                flips += usize::from(raw < 0.0);
                let v = DVector::from_vec(vec![x.x, x.y, x.theta, rho, phi]);
                let f = |v: &DVector<f64>| {
                    let (z, _, _) = line::observe(&pose(v, 0), &s, &Vector2::new(v[3], v[4]));
                    DVector::from_vec(vec![z.x, z.y])
                };
                let num = numeric(&f, &v, &[1]);
                assert!(z.x >= 0.0);
                assert_close("line Hx", &dm(&hx), &num.columns(0, 3).into_owned());
                assert_close("line Hl", &dm(&hl), &num.columns(3, 2).into_owned());
            }
        }
    }
    assert!(
        flips > 5,
        "the sign-flip branch must be exercised ({flips})"
    );
}

#[test]
fn line_inverse_observation() {
    use mjslam::slam::line;
    let mut flips = 0;
    for x in poses() {
        for s in sensors() {
            for (r, a) in [
                (2.0, 0.3),
                (0.5, PI - 1e-6),
                (1.0, -PI + 1e-6),
                (1e-3, 1.0),
                (4.0, -2.5),
            ] {
                let sp = x.oplus(&s);
                let phi = a + sp.theta;
                let raw = r + sp.x * phi.cos() + sp.y * phi.sin();
                if raw.abs() < 1e-4 {
                    continue;
                }
                flips += usize::from(raw < 0.0);
                let v = DVector::from_vec(vec![x.x, x.y, x.theta, r, a]);
                let f = |v: &DVector<f64>| {
                    let (m, _, _) = line::invert(&pose(v, 0), &s, &Vector2::new(v[3], v[4]));
                    DVector::from_vec(vec![m.x, m.y])
                };
                let num = numeric(&f, &v, &[1]);
                let (l, gx, gz) = line::invert(&x, &s, &Vector2::new(r, a));
                assert!(l.x >= 0.0);
                assert_close("line Gx", &dm(&gx), &num.columns(0, 3).into_owned());
                assert_close("line Gz", &dm(&gz), &num.columns(3, 2).into_owned());
                // g inverts h (up to the equivalent sign-flipped form when ρ' is ~0).
                let (z, _, _) = line::observe(&x, &s, &l);
                assert!((z.x - r).abs() < 1e-9 && wrap_angle(z.y - a).abs() < 1e-9);
            }
        }
    }
    assert!(
        flips > 5,
        "the sign-flip branch must be exercised ({flips})"
    );
}
