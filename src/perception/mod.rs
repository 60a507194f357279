//! Perception: what a robot's software makes of a laser scan. Both extractors work in the
//! sensor frame, on the scan alone ([`crate::msg::LaserScan`]), and give observations with
//! covariances ([`crate::msg::LineObs`], [`crate::msg::PointObs`]).

pub mod front;
pub mod lines;
pub mod marks;

use nalgebra::Vector2;

use crate::msg::LaserScan;

/// A rotating lidar's scan moved into the lidar's frame at one instant, `reference_ns`: beam
/// `i`, measured at `scan.beam_time_ns(i)` from the robot pose `pose_at(that time)`, becomes
///
/// ```text
/// q = (x_ref ⊕ s)⁻¹ ⊕ (xᵢ ⊕ s) ⊕ (rᵢ cos aᵢ, rᵢ sin aᵢ),   r'ᵢ = ‖q‖,   a'ᵢ = atan2(q_y, q_x)
/// ```
///
/// with `s` the lidar's mount on the robot and `x_ref = pose_at(reference_ns)`; `pose_at` is
/// the odometry (between encoder readings interpolated), so what de-skewing leaves is the
/// odometry's error over one scan period. Lost and empty beams keep their range at their
/// bearing. The result is an instant scan at `reference_ns` with its own bearing per beam
/// ([`LaserScan::angles`]); an instant scan is returned as it is.
pub fn deskew(
    scan: &LaserScan,
    pose_at: impl Fn(u64) -> crate::geometry::Pose2,
    reference_ns: u64,
    sensor: &crate::geometry::Pose2,
) -> LaserScan {
    if scan.time_increment == 0.0 {
        return scan.clone();
    }
    let to_reference = pose_at(reference_ns).oplus(sensor).inverse().0;
    let mut ranges = Vec::with_capacity(scan.ranges.len());
    let mut angles = Vec::with_capacity(scan.ranges.len());
    for (i, &r) in scan.ranges.iter().enumerate() {
        let a = scan.angle(i);
        if !(r.is_finite() && r > 0.0) {
            ranges.push(r);
            angles.push(a);
            continue;
        }
        let beam = pose_at(scan.beam_time_ns(i)).oplus(sensor);
        let q = to_reference.transform_point(beam.transform_point([r * a.cos(), r * a.sin()]));
        ranges.push(q[0].hypot(q[1]));
        angles.push(q[1].atan2(q[0]));
    }
    LaserScan {
        stamp_ns: reference_ns,
        ranges,
        time_increment: 0.0,
        angles: Some(angles),
        ..scan.clone()
    }
}

/// What de-skewing with the odometry adds to an observation's covariance: the odometry's error
/// over the time from the observation's beams to the reference instant, `relative` (x, y, θ in
/// the robot frame, m and rad), moves the observation rigidly. In the lidar frame (mount
/// `sensor`) that motion is δ = (δx, δy, δθ) = Ad(sensor⁻¹) (x, y, θ), and to first order
///
/// ```text
/// line (ρ, α):       δρ = δx cos α + δy sin α,           δα = δθ
/// mark (r, b):       δr = δx cos b + δy sin b,           δb = (−δx sin b + δy cos b) / r + δθ
/// ```
///
/// so the observation's covariance grows by `J Ad Σ Adᵀ Jᵀ` with `J` those rows.
pub fn deskew_covariance(
    kind: crate::geometry::FeatureKind,
    obs: [f64; 2],
    relative: &[[f64; 3]; 3],
    sensor: &crate::geometry::Pose2,
) -> [[f64; 2]; 2] {
    use nalgebra::{Matrix2x3, Matrix3};
    let g = deskew_jacobian(kind, obs, sensor);
    let g = Matrix2x3::from_fn(|r, k| g[r][k]);
    let sigma = Matrix3::from_fn(|r, k| relative[r][k]);
    let m = g * sigma * g.transpose();
    [[m[(0, 0)], m[(0, 1)]], [m[(1, 0)], m[(1, 1)]]]
}

/// `J Ad`: how an error of the odometry (x, y, θ in the robot frame) moves an observation of
/// `kind` (`[a, b]`: ρ, α or range, bearing) seen by a lidar at `sensor` (row-major 2×3; the
/// sign is the same for every observation, so products of two of them are right).
pub fn deskew_jacobian(
    kind: crate::geometry::FeatureKind,
    [a, b]: [f64; 2],
    sensor: &crate::geometry::Pose2,
) -> [[f64; 3]; 2] {
    use nalgebra::{Matrix2x3, Matrix3};
    let (s, c) = sensor.theta.sin_cos();
    // Ad(sensor⁻¹): a robot-frame perturbation as the lidar sees it.
    let ad = Matrix3::new(
        c,
        s,
        -sensor.y * c + sensor.x * s, //
        -s,
        c,
        sensor.y * s + sensor.x * c, //
        0.0,
        0.0,
        1.0,
    );
    let j = match kind {
        crate::geometry::FeatureKind::Line => {
            let (sa, ca) = b.sin_cos();
            Matrix2x3::new(ca, sa, 0.0, 0.0, 0.0, 1.0)
        }
        crate::geometry::FeatureKind::Point => {
            let (sb, cb) = b.sin_cos();
            Matrix2x3::new(cb, sb, 0.0, -sb / a, cb / a, 1.0)
        }
    };
    let m = j * ad;
    [0, 1].map(|r| [0, 1, 2].map(|k| m[(r, k)]))
}

/// What a scan de-skewed to `reference_ns` (from `raw`, as measured) adds to each observation's
/// covariance: the odometry's error from its beams' mean time to the reference
/// ([`covariance_between`] of the odometry's `increments`, through [`deskew_covariance`]).
pub struct DeskewError<'a> {
    pub raw: &'a LaserScan,
    pub reference_ns: u64,
    pub increments: &'a [(u64, u64, [[f64; 3]; 3])],
    pub sensor: crate::geometry::Pose2,
}

impl DeskewError<'_> {
    /// A mark's observation made of `beams`: the error added to its covariance
    /// ([`Self::add_to`]) and the part it shares with the scan's others ([`Self::shared`]).
    pub fn mark(&self, obs: &mut crate::msg::PointObs, beams: &[usize]) {
        let (kind, o) = (
            crate::geometry::FeatureKind::Point,
            [obs.range, obs.bearing],
        );
        self.add_to(&mut obs.covariance, kind, o, beams);
        obs.shared = Some(self.shared(kind, o, beams));
    }

    /// [`Self::mark`] for a line's observation.
    pub fn line(&self, obs: &mut crate::msg::LineObs, beams: &[usize]) {
        let (kind, o) = (crate::geometry::FeatureKind::Line, [obs.rho, obs.alpha]);
        self.add_to(&mut obs.covariance, kind, o, beams);
        obs.shared = Some(self.shared(kind, o, beams));
    }

    /// The part of the error of an observation of `kind` (`obs`), made of `beams`, that it
    /// shares with the scan's other observations ([`crate::msg::SharedError`]).
    pub fn shared(
        &self,
        kind: crate::geometry::FeatureKind,
        obs: [f64; 2],
        beams: &[usize],
    ) -> crate::msg::SharedError {
        let mean = self.mean_time(beams);
        let (from, to) = (mean.min(self.reference_ns), mean.max(self.reference_ns));
        crate::msg::SharedError {
            after_ns: to - from,
            g: deskew_jacobian(kind, obs, &self.sensor),
            sigma: covariance_between(self.increments, from, to),
        }
    }

    /// The mean time of `beams`, ns.
    fn mean_time(&self, beams: &[usize]) -> u64 {
        let mean = beams
            .iter()
            .map(|&i| self.raw.beam_time_ns(i) as f64)
            .sum::<f64>()
            / beams.len().max(1) as f64;
        mean as u64
    }

    /// Adds it to `covariance`, an observation of `kind` (`obs`: ρ, α or range, bearing) made
    /// of `beams`.
    pub fn add_to(
        &self,
        covariance: &mut [[f64; 2]; 2],
        kind: crate::geometry::FeatureKind,
        obs: [f64; 2],
        beams: &[usize],
    ) {
        let mean = self.mean_time(beams);
        let (from, to) = (mean.min(self.reference_ns), mean.max(self.reference_ns));
        let relative = covariance_between(self.increments, from, to);
        let e = deskew_covariance(kind, obs, &relative, &self.sensor);
        for (row, e_row) in covariance.iter_mut().zip(e) {
            for (v, e) in row.iter_mut().zip(e_row) {
                *v += e;
            }
        }
    }
}

/// The odometry's covariance over `(from_ns, to_ns]` from its increments `(start, end,
/// covariance)`: their covariances summed, the ones that straddle either end in proportion
/// (their frames' rotation over a scan period is neglected).
pub fn covariance_between(
    increments: &[(u64, u64, [[f64; 3]; 3])],
    from_ns: u64,
    to_ns: u64,
) -> [[f64; 3]; 3] {
    let mut sum = [[0.0; 3]; 3];
    for &(start, end, c) in increments {
        if end <= from_ns || start >= to_ns || end <= start {
            continue;
        }
        let inside = (end.min(to_ns) - start.max(from_ns)) as f64 / (end - start) as f64;
        for (row, c_row) in sum.iter_mut().zip(c) {
            for (v, c) in row.iter_mut().zip(c_row) {
                *v += inside * c;
            }
        }
    }
    sum
}

/// The pose at `t_ns` from poses `(stamp, pose)` in stamp order: interpolated between the two
/// around it (the nearest end outside them).
pub fn pose_at(poses: &[(u64, crate::geometry::Pose2)], t_ns: u64) -> crate::geometry::Pose2 {
    use crate::geometry::{Pose2, wrap_angle};
    let after = poses.partition_point(|&(t, _)| t < t_ns);
    match (after.checked_sub(1).map(|i| poses[i]), poses.get(after)) {
        (Some((t0, a)), Some(&(t1, b))) if t1 > t0 => {
            let f = (t_ns - t0) as f64 / (t1 - t0) as f64;
            Pose2::new(
                a.x + f * (b.x - a.x),
                a.y + f * (b.y - a.y),
                a.theta + f * wrap_angle(b.theta - a.theta),
            )
        }
        (_, Some(&(_, b))) => b,
        (Some((_, a)), None) => a,
        (None, None) => Pose2::default(),
    }
}

/// Beam `i`'s return as a point in the sensor frame, m.
pub fn point(scan: &LaserScan, i: usize) -> Vector2<f64> {
    let (s, c) = scan.angle(i).sin_cos();
    Vector2::new(scan.ranges[i] * c, scan.ranges[i] * s)
}

/// The scan's returns cut into runs, as beam indices in beam order: two returns are in one run
/// when they are neighbours (or one lost beam apart: a single dropout does not split a run) and
/// at most `max_gap` metres apart. On a full-circle scan the last run continues into the first.
pub fn clusters(scan: &LaserScan, max_gap: f64) -> Vec<Vec<usize>> {
    let n = scan.ranges.len();
    let joins = |a: usize, b: usize| {
        let step = (b + n - a) % n;
        (1..=2).contains(&step) && (point(scan, a) - point(scan, b)).norm() <= max_gap
    };
    let mut runs: Vec<Vec<usize>> = Vec::new();
    for i in (0..n).filter(|&i| scan.ranges[i].is_finite() && scan.ranges[i] > 0.0) {
        match runs.last_mut() {
            Some(r) if joins(*r.last().expect("runs are never empty"), i) => r.push(i),
            _ => runs.push(vec![i]),
        }
    }
    let full = (scan.angle_increment * n as f64 - std::f64::consts::TAU).abs() < 1e-9;
    if full && runs.len() > 1 {
        let last = *runs[runs.len() - 1].last().expect("runs are never empty");
        if joins(last, runs[0][0]) {
            let mut tail = runs.pop().expect("more than one run");
            tail.append(&mut runs[0]);
            runs[0] = tail;
        }
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose2;

    /// Where a beam from the lidar at `lidar` (world frame) along bearing `a` meets the wall
    /// x = 3: its range.
    fn range_to_wall(lidar: &Pose2, a: f64) -> f64 {
        let th = lidar.theta + a;
        (3.0 - lidar.x) / th.cos()
    }

    #[test]
    fn deskew_covariance_is_the_spread_of_observations_moved_by_sampled_odometry_errors() {
        use crate::geometry::{FeatureKind, wrap_angle};
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        // A lidar 0.1 m ahead, turned 0.2 rad; the odometry's error over the interval has
        // σ 4 mm, 2 mm and 6 mrad. Seen from the perturbed pose, a wall (ρ 2, α 0.7) and a mark
        // (r 3, b −0.4): their sample covariance over 200 000 draws against the formula.
        let sensor = Pose2::new(0.1, 0.0, 0.2);
        let sd = [0.004, 0.002, 0.006];
        let relative =
            [0, 1, 2].map(|r| [0, 1, 2].map(|k| if r == k { sd[r] * sd[r] } else { 0.0 }));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let normal = Normal::new(0.0, 1.0).unwrap();
        let n = 200_000;
        let (wall, mark): ([f64; 2], [f64; 2]) = ([2.0, 0.7], [3.0, -0.4]);
        let (mut lines, mut marks) = (Vec::new(), Vec::new());
        for _ in 0..n {
            let e: [f64; 3] = std::array::from_fn(|i| sd[i] * normal.sample(&mut rng));
            // The robot truly moved by e more than the odometry says: the lidar is at
            // sensor⁻¹ ⊕ e ⊕ sensor relative to where de-skewing put it.
            let moved = sensor
                .inverse()
                .0
                .oplus(&Pose2::new(e[0], e[1], e[2]))
                .oplus(&sensor);
            let inv = moved.inverse().0;
            let (r, a) = inv.line_to_parent(wall[0], wall[1]);
            lines.push([r - wall[0], wrap_angle(a - wall[1])]);
            let p = inv.transform_point([mark[0] * mark[1].cos(), mark[0] * mark[1].sin()]);
            marks.push([
                p[0].hypot(p[1]) - mark[0],
                wrap_angle(p[1].atan2(p[0]) - mark[1]),
            ]);
        }
        for (kind, obs, samples) in [
            (FeatureKind::Line, wall, lines),
            (FeatureKind::Point, mark, marks),
        ] {
            let c = deskew_covariance(kind, obs, &relative, &sensor);
            for i in 0..2 {
                for j in 0..2 {
                    let m: f64 = samples.iter().map(|s| s[i] * s[j]).sum::<f64>() / n as f64;
                    let scale = (c[i][i] * c[j][j]).sqrt();
                    assert!(
                        (m - c[i][j]).abs() < 0.02 * scale,
                        "{kind:?} [{i}][{j}]: sampled {m:e}, formula {:e}",
                        c[i][j]
                    );
                }
            }
        }
    }

    #[test]
    fn the_error_two_deskewed_observations_share_is_their_sampled_cross_covariance() {
        use crate::geometry::{FeatureKind, wrap_angle};
        use crate::msg::SharedError;
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        // The odometry's error from the reference is a random walk: δ(t₁) = e₁ at a wall's
        // beams, δ(t₂) = e₁ ⊕ e₂ at a mark's, later; e₁, e₂ independent (σ 3 mm, 2 mm, 5 mrad
        // and 2 mm, 3 mm, 4 mrad). The two observations' errors over 200 000 draws: their
        // sample cross-covariance against g₁ Σ(t₁) g₂ᵀ.
        let sensor = Pose2::new(0.1, 0.0, 0.2);
        let (sd1, sd2) = ([0.003, 0.002, 0.005], [0.002, 0.003, 0.004]);
        let diag =
            |d: [f64; 3]| [0, 1, 2].map(|r| [0, 1, 2].map(|k| if r == k { d[r] } else { 0.0 }));
        let sigma1 = diag(sd1.map(|v| v * v));
        let sigma2 = diag([0, 1, 2].map(|i| sd1[i] * sd1[i] + sd2[i] * sd2[i]));
        let (wall, mark): ([f64; 2], [f64; 2]) = ([2.0, 0.7], [3.0, -0.4]);
        let seen_after = |e: Pose2| {
            let moved = sensor.inverse().0.oplus(&e).oplus(&sensor);
            moved.inverse().0
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let normal = Normal::new(0.0, 1.0).unwrap();
        let n = 200_000;
        let mut pairs = Vec::with_capacity(n);
        for _ in 0..n {
            let e1: [f64; 3] = std::array::from_fn(|i| sd1[i] * normal.sample(&mut rng));
            let e2: [f64; 3] = std::array::from_fn(|i| sd2[i] * normal.sample(&mut rng));
            let d1 = Pose2::new(e1[0], e1[1], e1[2]);
            let d2 = d1.oplus(&Pose2::new(e2[0], e2[1], e2[2]));
            let (r, a) = seen_after(d1).line_to_parent(wall[0], wall[1]);
            let p =
                seen_after(d2).transform_point([mark[0] * mark[1].cos(), mark[0] * mark[1].sin()]);
            pairs.push((
                [r - wall[0], wrap_angle(a - wall[1])],
                [
                    p[0].hypot(p[1]) - mark[0],
                    wrap_angle(p[1].atan2(p[0]) - mark[1]),
                ],
            ));
        }
        let first = SharedError {
            after_ns: 20_000_000,
            g: deskew_jacobian(FeatureKind::Line, wall, &sensor),
            sigma: sigma1,
        };
        let second = SharedError {
            after_ns: 70_000_000,
            g: deskew_jacobian(FeatureKind::Point, mark, &sensor),
            sigma: sigma2,
        };
        let c = first.cross(&second);
        let t = second.cross(&first);
        for i in 0..2 {
            for j in 0..2 {
                assert!(
                    (c[i][j] - t[j][i]).abs() <= 1e-12 * c[i][j].abs(),
                    "cross(b, a) = cross(a, b)ᵀ"
                );
            }
        }
        let own = |e: &SharedError| {
            let kind = if e.after_ns == first.after_ns {
                FeatureKind::Line
            } else {
                FeatureKind::Point
            };
            let obs = if kind == FeatureKind::Line {
                wall
            } else {
                mark
            };
            deskew_covariance(kind, obs, &e.sigma, &sensor)
        };
        let (c1, c2) = (own(&first), own(&second));
        for i in 0..2 {
            for j in 0..2 {
                let m: f64 = pairs.iter().map(|(a, b)| a[i] * b[j]).sum::<f64>() / n as f64;
                let scale = (c1[i][i] * c2[j][j]).sqrt();
                assert!(
                    (m - c[i][j]).abs() < 0.02 * scale,
                    "[{i}][{j}]: sampled {m:e}, formula {:e}",
                    c[i][j]
                );
            }
        }
    }

    #[test]
    fn deskew_turns_a_scan_taken_while_turning_and_driving_into_the_instant_one() {
        // The robot turns at 1 rad/s and drives at 0.5 m/s along y (facing +x at the
        // reference), a lidar 0.1 m ahead of the axle; 90 beams over ±0.6 rad, 10 Hz, so the
        // first beam is 0.1 s older than the last: 0.1 rad and 5 cm of motion in one scan.
        let n = 90;
        let (w, v, period) = (1.0, 0.5, 0.1);
        let sensor = Pose2::new(0.1, 0.0, 0.0);
        let dt = period / n as f64;
        let reference_ns = (((n - 1) as f64) * dt * 1e9).round() as u64;
        let pose_at = |t_ns: u64| {
            let t = t_ns as f64 * 1e-9 - reference_ns as f64 * 1e-9;
            Pose2::new(0.0, v * t, w * t)
        };
        let inc = 1.2 / (n - 1) as f64;
        let mut scan = LaserScan::instant(
            0,
            -0.6,
            inc,
            0.05,
            8.0,
            (0..n)
                .map(|i| {
                    let t_ns = ((i as f64 * dt) * 1e9).round() as u64;
                    range_to_wall(&pose_at(t_ns).oplus(&sensor), -0.6 + i as f64 * inc)
                })
                .collect(),
        );
        scan.time_increment = dt;
        let skewed_error = |s: &LaserScan| {
            // Every return on the wall x = 3 as seen from the reference pose's lidar.
            let lidar = pose_at(reference_ns).oplus(&sensor);
            (0..n)
                .map(|i| {
                    let p = lidar.transform_point([
                        s.ranges[i] * s.angle(i).cos(),
                        s.ranges[i] * s.angle(i).sin(),
                    ]);
                    (p[0] - 3.0).abs()
                })
                .fold(0.0, f64::max)
        };
        // Taken as an instant scan, the returns miss the wall by up to ~30 cm.
        assert!(skewed_error(&scan) > 0.1, "{}", skewed_error(&scan));
        let fixed = deskew(&scan, pose_at, reference_ns, &sensor);
        assert!(skewed_error(&fixed) < 1e-9, "{}", skewed_error(&fixed));
        assert_eq!(fixed.time_increment, 0.0);
        assert_eq!(fixed.stamp_ns, reference_ns);
        // An instant scan is left as it is.
        let instant = LaserScan::instant(0, -0.6, inc, 0.05, 8.0, vec![1.0; n]);
        assert_eq!(deskew(&instant, pose_at, reference_ns, &sensor), instant);
    }
}
