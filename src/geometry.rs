//! SE(2) geometry: poses, compounding ⊕, inversion ⊖ and angle wrapping.
//!
//! Every function that the estimator linearizes returns its value and its Jacobians together,
//! named as in the lab report (seed 001): `J1⊕` with respect to the first pose, `J2⊕` with
//! respect to the second (Smith, Self & Cheeseman, "Estimating uncertain spatial relationships
//! in robotics", 1990).

use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};

/// A planar pose: position (m) and heading (rad) of a frame in its parent frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

/// Wraps an angle to (-π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let w = a - two_pi * ((a + std::f64::consts::PI) / two_pi).floor();
    // floor puts π at -π; the interval is half-open at -π.
    if w <= -std::f64::consts::PI {
        w + two_pi
    } else {
        w
    }
}

impl Pose2 {
    pub const fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    /// Compounding `self ⊕ b`: the pose `b`, given in the frame `self`, expressed in the parent
    /// of `self`. Returns the result with `J1⊕ = ∂/∂self` and `J2⊕ = ∂/∂b`.
    pub fn compose(&self, b: &Pose2) -> (Pose2, Matrix3<f64>, Matrix3<f64>) {
        let (s, c) = self.theta.sin_cos();
        let out = Pose2 {
            x: self.x + c * b.x - s * b.y,
            y: self.y + s * b.x + c * b.y,
            theta: wrap_angle(self.theta + b.theta),
        };
        #[rustfmt::skip]
        let j1 = Matrix3::new(
            1.0, 0.0, -s * b.x - c * b.y,
            0.0, 1.0,  c * b.x - s * b.y,
            0.0, 0.0,  1.0,
        );
        #[rustfmt::skip]
        let j2 = Matrix3::new(
            c,  -s,  0.0,
            s,   c,  0.0,
            0.0, 0.0, 1.0,
        );
        (out, j1, j2)
    }

    /// `self ⊕ b` without Jacobians.
    pub fn oplus(&self, b: &Pose2) -> Pose2 {
        self.compose(b).0
    }

    /// Inversion `⊖self`: the parent frame expressed in this frame, with `J⊖ = ∂/∂self`.
    pub fn inverse(&self) -> (Pose2, Matrix3<f64>) {
        let (s, c) = self.theta.sin_cos();
        let (x, y) = (self.x, self.y);
        let out = Pose2 {
            x: -c * x - s * y,
            y: s * x - c * y,
            theta: wrap_angle(-self.theta),
        };
        #[rustfmt::skip]
        let j = Matrix3::new(
            -c,  -s,   s * x - c * y,
             s,  -c,   c * x + s * y,
             0.0, 0.0, -1.0,
        );
        (out, j)
    }

    /// A point given in this frame, expressed in the parent frame.
    pub fn transform_point(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.theta.sin_cos();
        [self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1]]
    }

    /// Euclidean distance between the positions of two poses, m.
    pub fn distance(&self, other: &Pose2) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn wrap_angle_is_half_open_at_minus_pi() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
        assert!((wrap_angle(7.0) - (7.0 - 2.0 * PI)).abs() < 1e-12);
    }

    #[test]
    fn inverse_composes_to_identity() {
        let a = Pose2::new(1.3, -0.4, 2.9);
        let (inv, _) = a.inverse();
        let id = a.oplus(&inv);
        assert!(id.x.abs() < 1e-12 && id.y.abs() < 1e-12 && id.theta.abs() < 1e-12);
    }
}
