//! Infinite lines in polar form (the lab, seed 001): `{p : p · (cos φ, sin φ) = ρ}` with ρ ≥ 0.
//!
//! A world line `(ρ, φ)` seen from the sensor at world pose `s = x ⊕ sensor` is the lab's
//! `get_polar_line` / `tfPolarLine`:
//!
//! ```text
//! ρ' = ρ − (s_x cos φ + s_y sin φ),   α = φ − s_θ
//! ```
//!
//! normalized to ρ' ≥ 0 by `(ρ', α) → (−ρ', α + π)` when needed; the Jacobian's ρ' row flips
//! sign with it. The inverse is `φ = α + s_θ`, `ρ = ρ' + s_x cos φ + s_y sin φ`, normalized the
//! same way. All Jacobians are with respect to the world-frame pose `x` (through J1⊕ of the
//! sensor offset) and the world-frame line, the second of the lab's two frame pitfalls.

use nalgebra::{Matrix2, Matrix2x3, Vector2};

use crate::geometry::{Pose2, normalize_line as normalize, wrap_angle};

/// The observation model: world line `l = (ρ, φ)` in the frame of the sensor at `sensor` on
/// the robot at `x`, with `Hx = ∂h/∂x` (2×3) and `Hl = ∂h/∂l` (2×2).
pub fn observe(
    x: &Pose2,
    sensor: &Pose2,
    l: &Vector2<f64>,
) -> (Vector2<f64>, Matrix2x3<f64>, Matrix2<f64>) {
    let (s, j1, _) = x.compose(sensor);
    let (rho, phi) = (l.x, l.y);
    let (sp, cp) = phi.sin_cos();
    let r = rho - (s.x * cp + s.y * sp);
    #[rustfmt::skip]
    let mut hs = Matrix2x3::new(
        -cp, -sp,  0.0,
        0.0, 0.0, -1.0,
    );
    #[rustfmt::skip]
    let mut hl = Matrix2::new(
        1.0, s.x * sp - s.y * cp,
        0.0, 1.0,
    );
    let (r, a, flipped) = normalize(r, phi - s.theta);
    if flipped {
        hs.row_mut(0).neg_mut();
        hl.row_mut(0).neg_mut();
    }
    (Vector2::new(r, a), hs * j1, hl)
}

/// The inverse model: a line `z = (ρ', α)` seen by the sensor, in the world, with
/// `Gx = ∂g/∂x` (2×3) and `Gz = ∂g/∂z` (2×2).
pub fn invert(
    x: &Pose2,
    sensor: &Pose2,
    z: &Vector2<f64>,
) -> (Vector2<f64>, Matrix2x3<f64>, Matrix2<f64>) {
    let (s, j1, _) = x.compose(sensor);
    let phi = z.y + s.theta;
    let (sp, cp) = phi.sin_cos();
    let rho = z.x + s.x * cp + s.y * sp;
    let dphi = -s.x * sp + s.y * cp; // ∂ρ/∂φ
    #[rustfmt::skip]
    let mut gs = Matrix2x3::new(
        cp,  sp,  dphi,
        0.0, 0.0, 1.0,
    );
    #[rustfmt::skip]
    let mut gz = Matrix2::new(
        1.0, dphi,
        0.0, 1.0,
    );
    let (rho, phi, flipped) = normalize(rho, phi);
    if flipped {
        gs.row_mut(0).neg_mut();
        gz.row_mut(0).neg_mut();
    }
    (Vector2::new(rho, phi), gs * j1, gz)
}

/// The innovation `z − h` of an observed line against a predicted one, with `flip = true` when
/// the two are closer as `(−ρ, α + π)` of the prediction (a line passing near the sensor, where
/// the normalization of ρ' ≥ 0 is ambiguous): the caller then negates the ρ rows of H.
pub fn innovation(z: &Vector2<f64>, h: &Vector2<f64>) -> (Vector2<f64>, bool) {
    let direct = Vector2::new(z.x - h.x, wrap_angle(z.y - h.y));
    if direct.y.abs() <= std::f64::consts::FRAC_PI_2 {
        (direct, false)
    } else {
        (
            Vector2::new(z.x + h.x, wrap_angle(z.y - h.y - std::f64::consts::PI)),
            true,
        )
    }
}
