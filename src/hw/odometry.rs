//! Differential-drive odometry: tick increments → [`OdometryDelta`] with covariance.

use nalgebra::{Matrix2, Matrix2x3, Matrix3};

use crate::geometry::Pose2;
use crate::msg::{OdometryDelta, OdometryPose, WheelTicks};
use crate::robot::RobotDescription;
use crate::scenario;

pub struct Odometry {
    /// Wheel travel per tick, m (nominal radius from the URDF).
    metres_per_tick: [f64; 2],
    track: f64,
    slip_var_per_metre: f64,
    tick_noise_var: f64,
    lateral_slip_var: f64,
    /// Readings between two of the estimator's updates ([`Self::with_readings_per_update`]).
    readings_per_update: f64,
    last: Option<WheelTicks>,
    pose: Pose2,
}

impl Odometry {
    /// Odometry from the nominal robot (URDF wheel radii and track) and the encoders' noise
    /// specification, starting at `start`.
    pub fn new(robot: &RobotDescription, cfg: &scenario::Encoders, start: Pose2) -> Self {
        let per_tick = |w: &crate::robot::Wheel| {
            std::f64::consts::TAU * w.radius / w.ticks_per_revolution as f64
        };
        Self {
            metres_per_tick: [per_tick(&robot.left_wheel), per_tick(&robot.right_wheel)],
            track: robot.track(),
            slip_var_per_metre: cfg.slip_std * cfg.slip_std,
            tick_noise_var: cfg.tick_noise_std * cfg.tick_noise_std,
            lateral_slip_var: cfg.lateral_slip_std * cfg.lateral_slip_std,
            readings_per_update: 1.0,
            last: None,
            pose: start,
        }
    }

    /// The estimator updates every `n` readings (the encoder rate over the lidar's): the
    /// read-out part of each increment's covariance is spread over them.
    ///
    /// A wheel's travel over an increment is the difference of two readings, each off by its
    /// quantization (uniform over a tick) and read-out noise: the increments' read-out errors
    /// are not independent but telescope, so the travel over `n` increments is off by the
    /// difference of two readings only, with the variance of one increment, not `n` times it.
    /// An EKF can only take white increments; this gives each `1/n` of that variance, so the
    /// motion between two updates, what the filter's innovations see, has its true read-out
    /// error (over longer spans the error stays bounded while the model's grows, an
    /// overstatement `n` times smaller than taking each increment's as its own). Measured on
    /// the shipped scenarios (20 runs, `n` = 10): the mean NIS went from below its 95% band to
    /// inside it (office 1.84 → 1.92, two_rows 1.97 → 2.01).
    pub fn with_readings_per_update(mut self, n: u32) -> Self {
        self.readings_per_update = f64::from(n.max(1));
        self
    }

    /// The odometry-only pose: every delta so far compounded onto the start.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// Takes a new encoder reading; returns the motion since the previous one (none for the
    /// first reading).
    pub fn update(&mut self, ticks: &WheelTicks) -> Option<OdometryDelta> {
        let last = self.last.replace(*ticks)?;
        // The counts are a counter's: the difference is taken modulo 2⁶⁴, as a driver reads a
        // counter that wrapped (and no count can overflow the subtraction).
        let d_left = ticks.left.wrapping_sub(last.left) as f64 * self.metres_per_tick[0];
        let d_right = ticks.right.wrapping_sub(last.right) as f64 * self.metres_per_tick[1];
        let delta = self.delta(d_left, d_right, last.stamp_ns, ticks.stamp_ns);
        self.pose = self
            .pose
            .oplus(&Pose2::new(delta.dx, delta.dy, delta.dtheta));
        Some(delta)
    }

    /// Motion and covariance for wheel travels `d_l`, `d_r` (m).
    ///
    /// Δs = (d_r + d_l)/2, Δθ = (d_r − d_l)/b, and the chord of the arc in the start frame:
    /// Δx = Δs cos(Δθ/2), Δy = Δs sin(Δθ/2). The covariance is the standard differential-drive
    /// error propagation Σ_Δ = F Σ_lr Fᵀ with F = ∂(Δx, Δy, Δθ)/∂(d_l, d_r) and
    /// Σ_lr = diag(k|d_l| + q_l², k|d_r| + q_r²) — R. Siegwart, I. Nourbakhsh, D. Scaramuzza,
    /// "Introduction to Autonomous Mobile Robots", 2nd ed., §5.2.4, eqs. (5.7)–(5.9), written in
    /// the start frame (θ = 0). k is the slip variance per metre; q² is the read-out variance of
    /// one increment: quantization, (tick)²/6 as the difference of two readings each uniform over
    /// a tick, plus twice the tick read-out noise.
    ///
    ///
    /// Lateral skid: the contacts creep under the force that turns the robot, so a robot that
    /// turns while it drives slides sideways, out of the turn, by about k·a per second at
    /// centripetal acceleration a = v·ω, which the encoders cannot see and the two-wheel model
    /// above leaves out (measured in MuJoCo for the diffbot on the office floor: k ≈ 6 mm/s per
    /// m/s², so ~2 mm over one corner of the office route). It is modelled as a random walk of
    /// the lateral position with variance q²·a²·Δt per increment (q = `lateral_slip_std`), added
    /// to Σ_Δ's Δy term; with a = Δs·Δθ/Δt², q²·a²·Δt = q²·(Δs·Δθ)²/Δt³. A corner of duration T
    /// then gets σ = q·a·√T beside the skid's k·a·T. The same creep along the path when the
    /// robot speeds up or brakes (the same k: ~2 mm short over the start from rest) is not
    /// modelled: an acceleration estimated from the ticks (0.15 mm each) is too noisy, and the
    /// term it gave made every run pessimistic (two_rows: 51% of steps in band instead of 97%).
    pub fn delta(&self, d_l: f64, d_r: f64, start_ns: u64, stamp_ns: u64) -> OdometryDelta {
        let b = self.track;
        let ds = 0.5 * (d_r + d_l);
        let dth = (d_r - d_l) / b;
        let (s, c) = (0.5 * dth).sin_cos();
        #[rustfmt::skip]
        let f = Matrix2x3::new(
            0.5 * c + ds * s / (2.0 * b), 0.5 * s - ds * c / (2.0 * b), -1.0 / b,
            0.5 * c - ds * s / (2.0 * b), 0.5 * s + ds * c / (2.0 * b),  1.0 / b,
        )
        .transpose();
        // Read-out: quantization, (tick)²/6, and twice the tick noise, spread over the readings
        // between two updates (`with_readings_per_update`).
        let read_var =
            |m: f64| m * m * (1.0 / 6.0 + 2.0 * self.tick_noise_var) / self.readings_per_update;
        let sigma_lr = Matrix2::new(
            self.slip_var_per_metre * d_l.abs() + read_var(self.metres_per_tick[0]),
            0.0,
            0.0,
            self.slip_var_per_metre * d_r.abs() + read_var(self.metres_per_tick[1]),
        );
        let mut cov: Matrix3<f64> = f * sigma_lr * f.transpose();
        let dt = stamp_ns.saturating_sub(start_ns) as f64 * 1e-9;
        if self.lateral_slip_var > 0.0 && dt > 0.0 {
            cov[(1, 1)] += self.lateral_slip_var * (ds * dth).powi(2) / dt.powi(3);
        }
        OdometryDelta {
            start_ns,
            stamp_ns,
            dx: ds * c,
            dy: ds * s,
            dtheta: dth,
            covariance: [0, 1, 2].map(|i| [0, 1, 2].map(|j| cov[(i, j)])),
        }
    }

    /// Every odometry pose after the first as the increment from the one before (a robot's
    /// driver that publishes poses, as a ROS 2 bag's `/odom`), with its covariance from the
    /// pose's twist covariance over its interval or, where that is missing or implausible (not
    /// positive and below 1e5 on its diagonal), from this model as if the wheels had made the
    /// motion. Also returns how many increments took the model's covariance.
    pub fn increments_from_poses(&self, poses: &[OdometryPose]) -> (Vec<OdometryDelta>, usize) {
        let mut modelled = 0usize;
        let deltas = poses
            .windows(2)
            .map(|w| {
                let (prev, o) = (w[0], w[1]);
                let d = prev.pose.inverse().0.oplus(&o.pose);
                let dt = o.stamp_ns.saturating_sub(prev.stamp_ns) as f64 * 1e-9;
                let c = o.twist_covariance;
                let given = (0..3).all(|i| c[i][i].is_finite() && c[i][i] > 0.0 && c[i][i] < 1e5);
                let covariance = if given && dt > 0.0 {
                    c.map(|row| row.map(|v| v * dt * dt))
                } else {
                    modelled += 1;
                    let ds = d.x.hypot(d.y).copysign(d.x);
                    let half = 0.5 * self.track * d.theta;
                    self.delta(ds - half, ds + half, prev.stamp_ns, o.stamp_ns)
                        .covariance
                };
                OdometryDelta {
                    start_ns: prev.stamp_ns,
                    stamp_ns: o.stamp_ns,
                    dx: d.x,
                    dy: d.y,
                    dtheta: d.theta,
                    covariance,
                }
            })
            .collect();
        (deltas, modelled)
    }
}
