//! Point marks seen by range and bearing (the lecture, seed 000).
//!
//! The sensor sits at `sensor` in the robot frame, so the sensor's world pose is `x ⊕ sensor`.
//! All Jacobians are with respect to the world-frame state: the robot pose `x = (x, y, θ)` and the
//! mark `m = (mx, my)`.

use nalgebra::{Matrix2, Matrix2x3, Vector2};

use crate::geometry::{Pose2, wrap_angle};

/// The observation model `z = h(x, m) = (range, bearing)` of a world point `m` seen from the
/// robot at `x`, with `Hx = ∂h/∂x` (2×3) and `Hm = ∂h/∂m` (2×2). The lecture's (seed 000,
/// "observation model") range and bearing, from the sensor's world pose `s = x ⊕ sensor`:
///
/// ```text
/// h(x, m) = ( √((mx − sx)² + (my − sy)²),  atan2(my − sy, mx − sx) − sθ )
/// ```
pub fn observe(
    x: &Pose2,
    sensor: &Pose2,
    m: &Vector2<f64>,
) -> (Vector2<f64>, Matrix2x3<f64>, Matrix2<f64>) {
    // Sensor pose in the world and its Jacobian with respect to x (J1⊕).
    let (s, j1, _) = x.compose(sensor);
    let (dx, dy) = (m.x - s.x, m.y - s.y);
    let q = dx * dx + dy * dy;
    let r = q.sqrt();
    let z = Vector2::new(r, wrap_angle(dy.atan2(dx) - s.theta));
    // ∂(r, β)/∂(sx, sy, sθ) and ∂(r, β)/∂m.
    #[rustfmt::skip]
    let hs = Matrix2x3::new(
        -dx / r, -dy / r,  0.0,
         dy / q, -dx / q, -1.0,
    );
    #[rustfmt::skip]
    let hm = Matrix2::new(
         dx / r, dy / r,
        -dy / q, dx / q,
    );
    (z, hs * j1, hm)
}

/// The inverse model `m = g(x, z)` that puts a new mark into the map, with `Gx = ∂g/∂x` (2×3)
/// and `Gz = ∂g/∂z` (2×2): the lab's augmentation Jacobians.
pub fn invert(
    x: &Pose2,
    sensor: &Pose2,
    z: &Vector2<f64>,
) -> (Vector2<f64>, Matrix2x3<f64>, Matrix2<f64>) {
    let (s, j1, _) = x.compose(sensor);
    let (r, b) = (z.x, z.y);
    let a = s.theta + b;
    let (sa, ca) = a.sin_cos();
    let m = Vector2::new(s.x + r * ca, s.y + r * sa);
    #[rustfmt::skip]
    let gs = Matrix2x3::new(
        1.0, 0.0, -r * sa,
        0.0, 1.0,  r * ca,
    );
    #[rustfmt::skip]
    let gz = Matrix2::new(
        ca, -r * sa,
        sa,  r * ca,
    );
    (m, gs * j1, gz)
}
