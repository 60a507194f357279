//! The gyro's fusion into the EKF's prediction (`[slam] motion = "encoders+gyro"`): the
//! wheels for distance, the gyro for heading, its bias and scale factor in the state.

use nalgebra::Matrix3;

use crate::geometry::Pose2;
use crate::msg::OdometryDelta;
use crate::seam;

/// The prediction of `[slam] motion = "encoders+gyro"` (what robot_localization users
/// configure: the wheels for distance, the gyro for heading), with the gyro's bias `b` and
/// scale factor error `s` in the EKF's state (indices 3 and 4, `slam::Ekf::add_motion_states`).
///
/// Between two encoder readings (`t_a`, `t_b`, T = t_b − t_a) the gyro's z readings are
/// summed, each over the interval it is the mean of (`inertial::Integrator`): `φ_g = ∫ω_m dt`. The gyro reads
/// `ω_m = (1 + s) ω + b + w`, so the heading change is `φ = (φ_g − b T)(1 − s)` to first
/// order, and the increment is the wheels' distance along it:
///
/// ```text
/// d = ±|(Δx, Δy)|   (the wheels' chord, signed by Δx)
/// u = (d cos(φ/2), d sin(φ/2), φ)
/// ∂u/∂b = ∂u/∂φ · (−T (1 − s))      ∂u/∂s = ∂u/∂φ · (−(φ_g − b T))
/// ∂u/∂φ = (−(d/2) sin(φ/2), (d/2) cos(φ/2), 1)
/// ```
///
/// with the covariance, given b and s, `Q = J diag(σ_d², σ_φ²) Jᵀ + σ_⊥² n nᵀ`: `J = ∂u/∂(d, φ)`,
/// σ_d² and σ_⊥² the wheel increment's covariance along and across its chord (`n` the across
/// direction), σ_φ² = N²T (the gyro's white noise N over T). The bias moves as a random walk,
/// `q_b = (K² + 2σ_GM²/T_c)·T`: the bias random walk K plus the Gauss–Markov bias
/// instability's diffusion (σ_GM its stationary σ, T_c its correlation time), which
/// over-bounds that bounded process at long times; its prior is `turn_on_bias² + σ_GM²`. The
/// scale factor is constant, its prior `scale_factor²`.
///
/// **Slip.** The wheels' heading change θ_w and the gyro's φ disagree by `r = θ_w − φ`, of
/// variance `σ_r² = Q_w[θθ] + σ_φ² + gᵀ P_c g` (g = ∂φ/∂(b, s)) when neither slips. When
/// `r²/σ_r²` exceeds χ²₁'s 99.9% quantile (10.83) the wheels are slipping: a wheel that slips by
/// δ turns the wheels' heading by δ/track and their distance by δ/2, so the distance's variance
/// gets `(r · track / 2)²` more, and so does the sideways one (a robot whose wheels slip on a
/// polished floor slides as well; the gyro's heading is used either way).
///
/// **Bumps.** Both wheels slipping alike leave the heading alone: climbing the polished
/// strip's 1 mm edge, the robot slows from 0.30 to 0.28 m/s for ~0.4 s while the wheels keep
/// turning, and they report ~10 mm more than it travelled. The accelerometer's z shows the
/// climb as shocks of 2.8–7.5 m/s² (the casters', then the wheels'), against a white noise of
/// ~0.016 m/s² per reading. A reading more than [`BUMP_SIGMAS`] of that noise off the slow mean
/// of z (gravity as the accelerometer reads it; the detector armed once [`BUMP_ARMED`] readings
/// in a row were near it: a simulated robot starts with a drop onto the floor) is a bump: the
/// next increment's distance variance gets `(BUMP_SLIP · v · BUMP_WINDOW)²` once — the wheels'
/// over-report over the next half second taken as one error of 10% of the distance, not a sum
/// of independent ones. These constants are fitted to the strip's edge (the slip measured
/// there), not read from a data sheet.
#[derive(Debug, Clone)]
pub(super) struct GyroFusion {
    /// The gyro's white noise density N, rad/s/√Hz.
    noise_density: f64,
    /// The bias's random-walk diffusion, (rad/s)² per s.
    bias_diffusion: f64,
    /// The distance between the wheels, m.
    track: f64,
    /// The gyro's z readings, integrated.
    integrator: crate::inertial::Integrator,
    /// The accelerometer's z: its slow mean (gravity as it reads it), the white noise's σ per
    /// reading, and whether a vertical shock came since the last increment (a bump).
    vertical: (Option<f64>, f64, bool),
    /// Readings in a row near gravity so far: the bump detector arms after [`BUMP_ARMED`]
    /// (the robot standing on its wheels; a simulated one starts with a drop onto the floor).
    steady: u32,
}

/// An inertial sensor's figures as the seam states them, as the error model's.
fn inertial_model(b: &seam::InertialBelief) -> crate::inertial::Model {
    crate::inertial::Model {
        noise_density: b.noise_density,
        bias_instability: b.bias_instability,
        bias_correlation_time: b.bias_correlation_time,
        random_walk: b.random_walk,
        turn_on_bias: b.turn_on_bias,
        scale_factor: b.scale_factor,
        misalignment: b.misalignment,
    }
}

/// A fused increment: `u`, its covariance given the motion states, `∂u/∂(b, s)` (3 × 2) and
/// the states' random walks over it.
pub(super) type FusedIncrement = (Pose2, Matrix3<f64>, nalgebra::DMatrix<f64>, [f64; 2]);

/// A vertical shock: the accelerometer's z this many of its white noise's σ off its mean
/// (1.6 m/s² with the ADIS16470's figures; the strip's edge gives 2.8–7.5 m/s², a sharp turn
/// up to ~3).
const BUMP_SIGMAS: f64 = 100.0;
/// What a bump costs the wheels' distance: this fraction of what they travel over
/// [`BUMP_WINDOW`] s, as one variance added at the shock (the error is one, not a sum of
/// independent ones).
const BUMP_SLIP: f64 = 0.1;
/// The window after a bump over which the wheels may over-report, s.
const BUMP_WINDOW: f64 = 0.5;
/// Readings in a row near gravity before bumps count.
const BUMP_ARMED: u32 = 50;

/// χ²₁'s 99.9% quantile: the slip test's gate.
const SLIP_GATE: f64 = 10.827566170662733;

impl GyroFusion {
    /// The fusion for `imu`'s gyro on a robot of track `track`, and the priors' variances of
    /// the bias and the scale factor.
    pub(super) fn new(imu: &seam::ImuBelief, track: f64) -> (Self, [f64; 2]) {
        let g = &imu.gyro;
        let gm = inertial_model(g).stationary_sigma();
        let diffusion = g.random_walk * g.random_walk
            + if g.bias_correlation_time > 0.0 {
                2.0 * gm * gm / g.bias_correlation_time
            } else {
                0.0
            };
        (
            Self {
                noise_density: g.noise_density,
                bias_diffusion: diffusion,
                track,
                integrator: Default::default(),
                vertical: (None, imu.accel.noise_density * imu.rate.sqrt(), false),
                steady: 0,
            },
            [
                g.turn_on_bias * g.turn_on_bias + gm * gm,
                g.scale_factor * g.scale_factor,
            ],
        )
    }

    /// A reading.
    pub(super) fn reading(&mut self, r: &crate::msg::Imu) {
        self.integrator.reading(r.stamp_ns, r.angular_velocity[2]);
        let az = r.linear_acceleration[2];
        let (mean, sigma, bump) = &mut self.vertical;
        // Gravity as the accelerometer reads it (its bias and scale in it), from the nominal
        // value on (the first readings may be of the drop onto the floor).
        let m = mean.get_or_insert(9.80665);
        if (az - *m).abs() > BUMP_SIGMAS * *sigma {
            if self.steady >= BUMP_ARMED {
                *bump = true;
            } else {
                self.steady = 0;
            }
        } else {
            self.steady = self.steady.saturating_add(1);
        }
        *m += (az - *m).clamp(-1.0, 1.0) / 1000.0;
    }

    /// The increment of `delta`'s interval with the motion states `c` = (b, s) and their
    /// covariance `p_c` (2 × 2): `u`, its covariance given them, `∂u/∂c` and their random
    /// walks over the interval; `None` before the gyro's first reading.
    pub(super) fn increment(
        &mut self,
        delta: &OdometryDelta,
        c: [f64; 2],
        p_c: &nalgebra::Matrix2<f64>,
    ) -> Option<FusedIncrement> {
        let phi_g = self.integrator.take(delta.stamp_ns)?;
        let t = delta.stamp_ns.saturating_sub(delta.start_ns) as f64 * 1e-9;
        let chord = delta.dx.hypot(delta.dy);
        let d = if delta.dx < 0.0 { -chord } else { chord };
        let [b, scale] = c;
        let phi = (phi_g - b * t) * (1.0 - scale);
        let (s, co) = (0.5 * phi).sin_cos();
        // The wheels' covariance along and across their chord.
        let (sw, cw) = (0.5 * delta.dtheta).sin_cos();
        let q = &delta.covariance;
        let quad = |v: [f64; 2]| {
            v[0] * v[0] * q[0][0] + 2.0 * v[0] * v[1] * q[0][1] + v[1] * v[1] * q[1][1]
        };
        let mut var_d = quad([cw, sw]);
        let mut var_across = quad([-sw, cw]);
        if std::mem::take(&mut self.vertical.2) && t > 0.0 {
            var_d += (BUMP_SLIP * d.abs() / t * BUMP_WINDOW).powi(2);
        }
        let var_phi = self.noise_density * self.noise_density * t;
        // ∂φ/∂(b, s).
        let g = nalgebra::Vector2::new(-t * (1.0 - scale), -(phi_g - b * t));
        // The slip test: the wheels' heading change against the gyro's.
        let r = delta.dtheta - phi;
        let var_r = q[2][2] + var_phi + (g.transpose() * p_c * g)[(0, 0)];
        if var_r > 0.0 && r * r / var_r > SLIP_GATE {
            let slid = (r * self.track / 2.0).powi(2);
            var_d += slid;
            var_across += slid;
        }
        let j = nalgebra::Matrix3x2::new(co, -0.5 * d * s, s, 0.5 * d * co, 0.0, 1.0);
        let n = nalgebra::Vector3::new(-s, co, 0.0);
        let cov = j * nalgebra::Matrix2::new(var_d, 0.0, 0.0, var_phi) * j.transpose()
            + var_across * n * n.transpose();
        let du_dphi = nalgebra::Vector3::new(-0.5 * d * s, 0.5 * d * co, 1.0);
        let du_dc = nalgebra::DMatrix::from_fn(3, 2, |i, k| du_dphi[i] * g[k]);
        Some((
            Pose2::new(d * co, d * s, phi),
            cov,
            du_dc,
            [self.bias_diffusion * t, 0.0],
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fused increment's Jacobian with respect to the motion states, `∂u/∂(b, s)`, against
    /// central finite differences of the increment itself, on straight, turning and reversing
    /// increments.
    #[test]
    fn the_gyro_fusions_jacobian_matches_finite_differences() {
        let imu = seam::ImuBelief {
            rate: 250.0,
            position: [0.0; 3],
            gyro: seam::InertialBelief {
                noise_density: 1.4e-4,
                bias_instability: 3.9e-5,
                bias_correlation_time: 30.0,
                random_walk: 3e-6,
                turn_on_bias: 1.7e-3,
                scale_factor: 1e-3,
                misalignment: 1e-3,
            },
            accel: seam::InertialBelief {
                noise_density: 1e-3,
                bias_instability: 1.3e-4,
                bias_correlation_time: 100.0,
                random_walk: 1e-5,
                turn_on_bias: 2e-2,
                scale_factor: 1e-3,
                misalignment: 1e-3,
            },
        };
        let p_c = nalgebra::Matrix2::new(1e-6, 0.0, 0.0, 1e-6);
        for (dx, dy, dtheta, rate) in [
            (0.003, 1e-6, 0.0005, 0.05),
            (0.002, 0.0004, 0.02, 2.0),
            (-0.003, -2e-5, -0.004, -0.4),
        ] {
            let delta = OdometryDelta {
                start_ns: 10_000_000,
                stamp_ns: 20_000_000,
                dx,
                dy,
                dtheta,
                covariance: [[1e-9, 0.0, 0.0], [0.0, 1e-10, 0.0], [0.0, 0.0, 1e-6]],
            };
            let at = |c: [f64; 2]| {
                let (mut g, _) = GyroFusion::new(&imu, 0.3);
                for (k, t) in [6_000_000u64, 10_000_000, 14_000_000, 18_000_000, 22_000_000]
                    .iter()
                    .enumerate()
                {
                    let reading = crate::msg::Imu {
                        stamp_ns: *t,
                        angular_velocity: [0.0, 0.0, rate * (1.0 + 0.1 * k as f64)],
                        linear_acceleration: [0.0, 0.0, 9.81],
                        angular_velocity_variance: 0.0,
                        linear_acceleration_variance: 0.0,
                    };
                    g.reading(&reading);
                    if *t == 10_000_000 {
                        g.increment(
                            &OdometryDelta {
                                start_ns: 0,
                                stamp_ns: 10_000_000,
                                ..delta
                            },
                            c,
                            &p_c,
                        );
                    }
                }
                g.increment(&delta, c, &p_c).unwrap()
            };
            let c = [2e-3, 5e-3];
            let (_, _, du_dc, _) = at(c);
            for k in 0..2 {
                let h = 1e-6;
                let (mut up, mut down) = (c, c);
                up[k] += h;
                down[k] -= h;
                let (a, b) = (at(up).0, at(down).0);
                let numeric = [
                    (a.x - b.x) / (2.0 * h),
                    (a.y - b.y) / (2.0 * h),
                    (a.theta - b.theta) / (2.0 * h),
                ];
                for i in 0..3 {
                    assert!(
                        (numeric[i] - du_dc[(i, k)]).abs() < 1e-7 * (1.0 + numeric[i].abs()),
                        "∂u{i}/∂c{k}: {} analytic, {} numeric ({dx}, {dtheta})",
                        du_dc[(i, k)],
                        numeric[i]
                    );
                }
            }
        }
    }
}
