//! SE(2) geometry: poses, compounding ⊕, inversion ⊖ and angle wrapping; polar lines; the
//! Gaussian helpers every stage shares (95% ellipse, σ of the major axis, covariance
//! array ↔ matrix).
//!
//! Every function that the estimator linearizes returns its value and its Jacobians together,
//! named as in the lab report (seed 001): `J1⊕` with respect to the first pose, `J2⊕` with
//! respect to the second (Smith, Self & Cheeseman, "Estimating uncertain spatial relationships
//! in robotics", 1990).

use nalgebra::{Matrix2, Matrix3, SymmetricEigen, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// The kinds of feature a map holds, each two numbers in the world frame. Scenario files may
/// write them in the plural (`features = ["points", "lines"]`).
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum FeatureKind {
    /// A point mark (a pole) `(x, y)`, m, seen by range and bearing.
    #[serde(alias = "points")]
    Point,
    /// An infinite line `(ρ, φ)`: distance from the origin (m, ≥ 0) and normal direction (rad).
    #[serde(alias = "lines")]
    Line,
}

impl FeatureKind {
    /// The kind's name as the files spell it: `point` or `line`.
    pub fn name(self) -> &'static str {
        match self {
            FeatureKind::Point => "point",
            FeatureKind::Line => "line",
        }
    }
}

/// A planar pose: position (m) and heading (rad) of a frame in its parent frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Pose2 {
    /// m.
    pub x: f64,
    /// m.
    pub y: f64,
    /// Heading, rad.
    pub theta: f64,
}

/// Wraps an angle to (-π, π].
///
/// ```
/// use mjslam::geometry::wrap_angle;
/// use std::f64::consts::PI;
/// assert_eq!(wrap_angle(-PI), PI);
/// assert!((wrap_angle(1.5 * PI) + 0.5 * PI).abs() < 1e-12);
/// assert!((wrap_angle(7.0) - (7.0 - 2.0 * PI)).abs() < 1e-12);
/// ```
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
    /// A pose (x, y in m, θ in rad, kept as given).
    pub const fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    /// Compounding `self ⊕ b`: the pose `b`, given in the frame `self`, expressed in the parent
    /// of `self`. Returns the result with `J1⊕ = ∂/∂self` and `J2⊕ = ∂/∂b`.
    ///
    /// ```
    /// use mjslam::geometry::Pose2;
    /// use std::f64::consts::FRAC_PI_2;
    /// // A robot at (1, 0) facing +y; a point 2 m ahead of it is at (1, 2) in the world.
    /// let (p, j1, _) = Pose2::new(1.0, 0.0, FRAC_PI_2).compose(&Pose2::new(2.0, 0.0, 0.0));
    /// assert!((p.x - 1.0).abs() < 1e-12 && (p.y - 2.0).abs() < 1e-12);
    /// assert!((p.theta - FRAC_PI_2).abs() < 1e-12);
    /// // Turning the first pose swings the result sideways: ∂x/∂θ = −2.
    /// assert!((j1[(0, 2)] + 2.0).abs() < 1e-12);
    /// ```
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

    /// A line `(ρ, α)` given in this frame, expressed in the parent frame, in canonical form
    /// (the lab's inverse line transform: `φ = α + θ`, `ρ = ρ' + x cos φ + y sin φ`).
    pub fn line_to_parent(&self, rho: f64, alpha: f64) -> (f64, f64) {
        let phi = alpha + self.theta;
        let (rho, phi, _) = normalize_line(rho + self.x * phi.cos() + self.y * phi.sin(), phi);
        (rho, phi)
    }

    /// Euclidean distance between the positions of two poses, m.
    pub fn distance(&self, other: &Pose2) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// The relative pose ⊖a ⊕ b and its Jacobians with respect to a and b.
pub fn between(a: &Pose2, b: &Pose2) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let (s, c) = a.theta.sin_cos();
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let v = Vector3::new(
        c * dx + s * dy,
        -s * dx + c * dy,
        wrap_angle(b.theta - a.theta),
    );
    #[rustfmt::skip]
    let ja = Matrix3::new(
        -c, -s, -s * dx + c * dy,
         s, -c, -c * dx - s * dy,
        0.0, 0.0, -1.0,
    );
    #[rustfmt::skip]
    let jb = Matrix3::new(
         c,   s, 0.0,
        -s,   c, 0.0,
        0.0, 0.0, 1.0,
    );
    (v, ja, jb)
}

/// SE(2)'s logarithm of the pose (t, θ) (θ in (−π, π]) as GTSAM's `Pose2::Logmap` computes
/// it, (V(θ)⁻¹ t, θ), and its Jacobian with respect to (t, θ). V(θ)⁻¹ = [[γ, θ/2], [−θ/2, γ]]
/// with γ = (θ/2)·cot(θ/2).
pub fn log_se2(t: Vector2<f64>, theta: f64) -> (Vector3<f64>, Matrix3<f64>) {
    let (gamma, dgamma) = if theta.abs() < 1e-4 {
        let t2 = theta * theta;
        (
            1.0 - t2 / 12.0 - t2 * t2 / 720.0,
            -theta / 6.0 - t2 * theta / 180.0,
        )
    } else {
        let h = 0.5 * theta;
        let (s, c) = h.sin_cos();
        (h * c / s, 0.5 * c / s - 0.5 * h / (s * s))
    };
    let h = 0.5 * theta;
    let r = Vector3::new(gamma * t.x + h * t.y, -h * t.x + gamma * t.y, theta);
    #[rustfmt::skip]
    let j = Matrix3::new(
        gamma, h, dgamma * t.x + 0.5 * t.y,
        -h, gamma, -0.5 * t.x + dgamma * t.y,
        0.0, 0.0, 1.0,
    );
    (r, j)
}

/// Adds a world-frame increment to a pose (the iterations' parameterization).
pub fn retract(p: &Pose2, d: &Vector3<f64>) -> Pose2 {
    Pose2::new(p.x + d.x, p.y + d.y, wrap_angle(p.theta + d.z))
}

/// The between-factor residual `Log(u⁻¹ ⊕ (a⁻¹ ⊕ b))` of poses a and b against a measured
/// relative pose u (GTSAM's `BetweenFactor<Pose2>`), and its Jacobians with respect to a and b
/// (world-frame increments, [`retract`]).
pub fn between_residual(
    a: &Pose2,
    b: &Pose2,
    u: &Pose2,
) -> (Vector3<f64>, Matrix3<f64>, Matrix3<f64>) {
    let (v, ja, jb) = between(a, b);
    // e = u⁻¹ ⊕ v: t_e = R(u_θ)ᵀ (v_t − u_t), θ_e = v_θ − u_θ.
    let (s, c) = u.theta.sin_cos();
    let (dx, dy) = (v.x - u.x, v.y - u.y);
    let te = Vector2::new(c * dx + s * dy, -s * dx + c * dy);
    let (r, jlog) = log_se2(te, wrap_angle(v.z - u.theta));
    #[rustfmt::skip]
    let de = Matrix3::new(
         c,   s, 0.0,
        -s,   c, 0.0,
        0.0, 0.0, 1.0,
    );
    let j = jlog * de;
    (r, j * ja, j * jb)
}

/// A polar line `(ρ, α)` in canonical form: ρ ≥ 0 and α wrapped, with `true` when the sign had
/// to flip (`(ρ, α) → (−ρ, α + π)`, the same line; a Jacobian's ρ row flips sign with it).
///
/// ```
/// use mjslam::geometry::normalize_line;
/// use std::f64::consts::PI;
/// let (rho, alpha, flipped) = normalize_line(-2.0, 0.25 * PI);
/// assert!(flipped && rho == 2.0 && (alpha + 0.75 * PI).abs() < 1e-12);
/// assert_eq!(normalize_line(1.0, 3.0 * PI), (1.0, PI, false));
/// ```
pub fn normalize_line(rho: f64, alpha: f64) -> (f64, f64, bool) {
    if rho < 0.0 {
        (-rho, wrap_angle(alpha + std::f64::consts::PI), true)
    } else {
        (rho, wrap_angle(alpha), false)
    }
}

/// The direction along the line of normal direction `phi`: `(−sin φ, cos φ)`. Coordinates along
/// a line (its extent) are measured in this direction from the foot of the normal.
pub fn line_direction(phi: f64) -> [f64; 2] {
    [-phi.sin(), phi.cos()]
}

/// Where the point `p` falls along the line of normal direction `phi` (see [`line_direction`]).
pub fn line_coordinate(phi: f64, p: [f64; 2]) -> f64 {
    let d = line_direction(phi);
    p[0] * d[0] + p[1] * d[1]
}

/// The segment of the line `(ρ, φ)` between the coordinates `extent` along it.
///
/// ```
/// use mjslam::geometry::line_segment;
/// // The line x = 2 (normal along +x), from y = −1 to y = 3.
/// let [a, b] = line_segment(2.0, 0.0, [-1.0, 3.0]);
/// assert!((a[0] - 2.0).abs() < 1e-12 && (a[1] + 1.0).abs() < 1e-12);
/// assert!((b[0] - 2.0).abs() < 1e-12 && (b[1] - 3.0).abs() < 1e-12);
/// ```
pub fn line_segment(rho: f64, phi: f64, extent: [f64; 2]) -> [[f64; 2]; 2] {
    let (s, c) = phi.sin_cos();
    extent.map(|t| [rho * c - t * s, rho * s + t * c])
}

/// A row-major 2×2 array as a matrix.
pub fn mat2(a: &[[f64; 2]; 2]) -> Matrix2<f64> {
    Matrix2::from_fn(|r, c| a[r][c])
}

/// A 2×2 matrix as a row-major array.
pub fn arr2(m: &Matrix2<f64>) -> [[f64; 2]; 2] {
    [[m[(0, 0)], m[(0, 1)]], [m[(1, 0)], m[(1, 1)]]]
}

/// A row-major 3×3 array as a matrix.
pub fn mat3(a: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| a[r][c])
}

/// A 3×3 matrix as a row-major array.
pub fn arr3(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

/// The upper-left (x, y) block of a row-major 3×3 pose covariance.
pub fn position_block(p: &[[f64; 3]; 3]) -> [[f64; 2]; 2] {
    [[p[0][0], p[0][1]], [p[1][0], p[1][1]]]
}

/// The 1-σ semi-major axis of a 2×2 covariance: √ of its largest eigenvalue.
///
/// ```
/// use mjslam::geometry::sigma_major;
/// use nalgebra::Matrix2;
/// assert!((sigma_major(&Matrix2::new(4.0, 0.0, 0.0, 1.0)) - 2.0).abs() < 1e-12);
/// ```
pub fn sigma_major(c: &Matrix2<f64>) -> f64 {
    let (a, b, d) = (c[(0, 0)], 0.5 * (c[(0, 1)] + c[(1, 0)]), c[(1, 1)]);
    let mid = 0.5 * (a + d);
    let rad = (0.25 * (a - d).powi(2) + b * b).sqrt();
    (mid + rad).max(0.0).sqrt()
}

/// The 95% ellipse of a 2×2 covariance around `centre`, as a closed polyline of 49 points.
pub fn ellipse95(centre: [f64; 2], c: [[f64; 2]; 2]) -> Vec<(f64, f64)> {
    ellipse95_with(centre, c, 48)
}

/// [`ellipse95`] as a closed polyline of `segments` segments.
pub fn ellipse95_with(centre: [f64; 2], c: [[f64; 2]; 2], segments: usize) -> Vec<(f64, f64)> {
    // χ²₂ quantile at 0.95.
    let k = 5.991_464_547_107_979_f64.sqrt();
    let m = mat2(&c);
    let eig = SymmetricEigen::new(0.5 * (m + m.transpose()));
    unit_circle(segments)
        .iter()
        .map(|&(cos, sin)| {
            let u = nalgebra::Vector2::new(
                k * eig.eigenvalues[0].max(0.0).sqrt() * cos,
                k * eig.eigenvalues[1].max(0.0).sqrt() * sin,
            );
            let p = eig.eigenvectors * u;
            (centre[0] + p.x, centre[1] + p.y)
        })
        .collect()
}

/// `(cos a, sin a)` at `a = i · 2π / segments`, `i = 0..=segments`; kept once for the segment
/// counts the figure and the logs draw with (48, 24): the logs draw an ellipse or more a step,
/// and computing the sines and cosines each time cost a two_rows run with both logs 17 M
/// instructions.
fn unit_circle(segments: usize) -> std::borrow::Cow<'static, [(f64, f64)]> {
    use std::sync::OnceLock;
    fn points(segments: usize) -> Vec<(f64, f64)> {
        (0..=segments)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / segments as f64;
                (a.cos(), a.sin())
            })
            .collect()
    }
    static C24: OnceLock<Vec<(f64, f64)>> = OnceLock::new();
    static C48: OnceLock<Vec<(f64, f64)>> = OnceLock::new();
    match segments {
        24 => C24.get_or_init(|| points(24)).as_slice().into(),
        48 => C48.get_or_init(|| points(48)).as_slice().into(),
        n => points(n).into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn the_95_ellipse_lies_on_its_chi2_contour_and_closes() {
        // Every vertex x satisfies (x − c)ᵀ Σ⁻¹ (x − c) = χ²₂(0.95) = 5.991, for the segment
        // counts kept once (24, 48) and one computed per call (7); the first vertex is the last.
        let (centre, c) = ([1.5, -2.0], [[0.04, 0.015], [0.015, 0.01]]);
        let inv = mat2(&c).try_inverse().unwrap();
        for n in [24, 48, 7] {
            let pts = ellipse95_with(centre, c, n);
            assert_eq!(pts.len(), n + 1);
            assert_eq!(pts[0], pts[n]);
            for &(x, y) in &pts {
                let d = nalgebra::Vector2::new(x - centre[0], y - centre[1]);
                let d2 = (d.transpose() * inv * d)[0];
                assert!(
                    (d2 - 5.991_464_547_107_979).abs() < 1e-9,
                    "n = {n}: d² = {d2}"
                );
            }
            // The vertices go round once, evenly in the ellipse's own angle: the polygon's
            // area (shoelace) is a regular n-gon's mapped onto the ellipse,
            // n/2 · sin(2π/n) · χ² · √det Σ.
            let area: f64 = pts
                .windows(2)
                .map(|w| w[0].0 * w[1].1 - w[1].0 * w[0].1)
                .sum::<f64>()
                / 2.0;
            let det = c[0][0] * c[1][1] - c[0][1] * c[1][0];
            let polygon = 0.5
                * n as f64
                * (std::f64::consts::TAU / n as f64).sin()
                * 5.991_464_547_107_979
                * det.sqrt();
            assert!(
                (area.abs() - polygon).abs() < 1e-9 * polygon.max(1.0),
                "n = {n}: {area} vs {polygon}"
            );
        }
    }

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
