//! The estimator's side of a run: SLAM fed with messages only, through one feeding path.
//!
//! `mission` drives it online from the simulated hardware; `replay` drives it from a
//! recorded MCAP. Both hand it the same messages in the same order through [`Estimator::on_odometry`]
//! and [`Estimator::on_scan`], so a replay with the same settings reproduces the online estimate
//! bit for bit. It also keeps the run's [`Record`] (paths, steps, the observations' truth) for
//! `eval` to score.

use nalgebra::{Matrix3, Vector3};

use crate::estimate::{Association, FeatureEstimate, Step, StepMetrics};
use crate::geometry::{FeatureKind, Pose2, arr2, arr3, position_block, sigma_major, wrap_angle};
use crate::msg::{Invalid, LaserScan, LineScan, OdometryDelta, Outcome, PointScan};
use crate::run::{Record, Sink};
use crate::scenario::{
    self, Correspondence, EstimatorKind, EstimatorSettings, Gate, InitializationMode, SlamMode,
};
use crate::seam;
use crate::slam::fastslam::{self, FastSlam};
use crate::slam::{Gates, Initialization, Linearization, MapLine, Params, Slam};
use crate::truth::{ObservationTruth, TrueMap};

internal! {
/// The filter's parameters from a scenario's `[slam]` table: the gates' probabilities turned
/// into D² thresholds (χ²₂ quantiles).
pub fn params(cfg: &scenario::SlamSettings) -> Params {
    Params {
        points: Gates {
            accept: Gate::Probability(cfg.association_confidence).d2(),
            new: Gate::Probability(cfg.new_feature_confidence).d2(),
            min_observations: cfg.min_observations,
        },
        lines: Gates {
            accept: cfg.line_gate.d2(),
            new: cfg.line_new_gate.unwrap_or(cfg.line_gate).d2(),
            min_observations: cfg.line_min_observations,
        },
        initialization: match cfg.initialization {
            InitializationMode::Jacobian => Initialization::Jacobian,
            InitializationMode::LargeVariance => Initialization::LargeVariance(cfg.large_variance),
        },
        unconfirmed_timeout_ns: (cfg.unconfirmed_timeout * 1e9) as u64,
        linearization: match cfg.linearization {
            scenario::LinearizationMode::Standard => Linearization::Standard,
            scenario::LinearizationMode::Fej => Linearization::Fej,
            scenario::LinearizationMode::Oc => Linearization::Oc,
            scenario::LinearizationMode::Ideal => Linearization::Ideal,
        },
        association: match cfg.association {
            scenario::AssociationMode::Nn => crate::slam::Association::NearestNeighbour,
            scenario::AssociationMode::Jcbb => crate::slam::Association::Jcbb,
        },
        update: match cfg.update {
            scenario::UpdateMode::Batch => crate::slam::Update::Batch,
            scenario::UpdateMode::Sequential => crate::slam::Update::Sequential,
        },
        identified_gate: cfg.identified_gate.map(|g| g.d2()),
        duplicate_gate: cfg.duplicate_confidence.map(|c| Gate::Probability(c).d2()),
        iterations: cfg.iterations,
    }
}
}

/// Why the testbed refused a message or the estimator failed on one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    /// A message outside its bounds: refused before it reached the estimator.
    #[error(transparent)]
    Invalid(#[from] Invalid),
    /// The estimator failed ([`seam::Estimator::failure`]): the run cannot go on.
    #[error("{0}")]
    Estimator(String),
}

/// The testbed's side of an estimator: it feeds the estimator ([`crate::seam::Estimator`],
/// here the EKF SLAM) the messages, scores its outputs against the truth it keeps to itself,
/// measures its step time, and keeps the run's record.
pub struct Estimator {
    est: Box<dyn seam::Estimator>,
    cfg: scenario::SlamSettings,
    rec: Record,
    last_truth: Pose2,
    /// Steps and their wall time by map size / 100.
    timing: std::collections::BTreeMap<usize, (u64, f64)>,
}

/// The EKF SLAM behind the seam.
struct Ekf {
    slam: Slam,
    /// The "ideal" linearization: the filter is handed the true pose (an oracle).
    ideal: bool,
    /// `[slam] motion = "encoders+gyro"`: the gyro's heading fused into each prediction.
    gyro: Option<GyroFusion>,
}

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
struct GyroFusion {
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
type FusedIncrement = (Pose2, Matrix3<f64>, nalgebra::DMatrix<f64>, [f64; 2]);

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
    fn new(imu: &seam::ImuBelief, track: f64) -> (Self, [f64; 2]) {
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
    fn reading(&mut self, r: &crate::msg::Imu) {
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
    fn increment(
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

impl Ekf {
    /// SLAM (or localization on the true lines: the map it is given) from `start`; with
    /// `[slam] motion = "encoders+gyro"`, the gyro of `description`'s IMU fused.
    fn new(
        start: Pose2,
        cfg: &scenario::SlamSettings,
        truth: &TrueMap,
        description: Option<&seam::Description>,
    ) -> Result<Self, String> {
        let mut slam = Slam::new(start, params(cfg));
        let ideal = cfg.linearization == scenario::LinearizationMode::Ideal;
        if ideal {
            // The reference linearization: the simulator's truth (the marks by name, which
            // are the ids of known correspondence; the pose at each reading, as an oracle).
            slam.set_truth(
                start,
                truth
                    .marks
                    .iter()
                    .map(|(k, m)| (k.clone(), nalgebra::Vector2::new(m[0], m[1]))),
            );
        }
        let gyro = match cfg.motion {
            scenario::MotionMode::Encoders => None,
            scenario::MotionMode::EncodersGyro => {
                let d = description.ok_or(
                    "slam.motion = \"encoders+gyro\" needs the robot's IMU described (a run or a \
                     replay of an mjslam log); here there is none",
                )?;
                let imu = d.imu.as_ref().ok_or(
                    "slam.motion = \"encoders+gyro\": the robot has no IMU (an [imu] table)",
                )?;
                let (fusion, prior) = GyroFusion::new(imu, d.robot.track);
                slam.add_motion_states(&prior);
                Some(fusion)
            }
        };
        if cfg.mode == SlamMode::Localization {
            // The map it is given, the true lines, after the motion states (which go in
            // before any feature).
            let map: Vec<MapLine> = truth
                .lines
                .iter()
                .map(|l| MapLine {
                    line: nalgebra::Vector2::new(l.rho, l.phi),
                    label: Some(l.name.clone()),
                    extent: l.extent(),
                })
                .collect();
            slam.localize_on(&map);
        }
        Ok(Ekf { slam, ideal, gyro })
    }
}

impl seam::Oracle for Ekf {
    fn true_pose(&mut self, pose: Pose2) {
        self.slam.set_truth(pose, []);
    }
}

impl seam::Estimator for Ekf {
    fn odometry(&mut self, delta: &OdometryDelta) {
        let Some(gyro) = &mut self.gyro else {
            self.slam.predict(delta);
            return;
        };
        let states = self.slam.ekf().motion_states();
        let c = [states[0].0, states[1].0];
        let p = self.slam.ekf().covariance();
        let p_c = nalgebra::Matrix2::new(p[(3, 3)], p[(3, 4)], p[(4, 3)], p[(4, 4)]);
        match gyro.increment(delta, c, &p_c) {
            Some((u, q, du_dc, q_c)) => self.slam.predict_with_states(&u, &q, &du_dc, &q_c),
            // Before the gyro's first reading: the wheels alone.
            None => self.slam.predict_with_states(
                &Pose2::new(delta.dx, delta.dy, delta.dtheta),
                &crate::geometry::mat3(&delta.covariance),
                &nalgebra::DMatrix::zeros(3, 2),
                &[0.0, 0.0],
            ),
        }
    }

    fn imu(&mut self, reading: &crate::msg::Imu) {
        if let Some(g) = &mut self.gyro {
            g.reading(reading);
        }
    }

    fn scan(
        &mut self,
        _stamp_ns: u64,
        marks: Option<&PointScan>,
        lines: Option<&LineScan>,
    ) -> seam::ScanReport {
        let mut report = seam::ScanReport::default();
        let mut observe = |kind, outcomes: Vec<Outcome>, d2: &[Option<f64>]| {
            for (index, outcome) in outcomes.into_iter().enumerate() {
                let d2 = d2.get(index).copied().flatten();
                report.decisions.push(Association {
                    kind,
                    index,
                    outcome,
                    d2,
                });
            }
        };
        let mut gates = Vec::new();
        if let Some(marks) = marks {
            let o = self.slam.observe_points(marks);
            // An unidentified mark is updated only under the association gate, an identified one
            // under `identified_gate` if set (else whatever its D²): the NIS of gated updates is
            // χ² truncated at the gate (eval::consistency::gated_moments).
            let updated = |with_id: bool| {
                o.iter()
                    .zip(&marks.marks)
                    .any(|(o, m)| matches!(o, Outcome::Updated { .. }) && m.id.is_some() == with_id)
            };
            let params = self.slam.params();
            let gate = if updated(false) {
                // JCBB takes candidates up to the new-feature gate and lets the joint test
                // decide: its NIS is at most truncated there (approximately: the joint test also
                // shapes it).
                Some(match params.association {
                    crate::slam::Association::Jcbb => params.points.new,
                    crate::slam::Association::NearestNeighbour => params.points.accept,
                })
            } else {
                params.identified_gate.filter(|_| updated(true))
            };
            if let Some(gate) = gate {
                gates.push((FeatureKind::Point, gate));
            }
            observe(FeatureKind::Point, o, self.slam.last_d2());
        }
        if let Some(lines) = lines {
            let o = self.slam.observe_lines(lines);
            if o.iter().any(|o| matches!(o, Outcome::Updated { .. })) {
                gates.push((FeatureKind::Line, self.slam.params().lines.accept));
            }
            observe(FeatureKind::Line, o, self.slam.last_d2());
        }
        report.gates = gates;
        report.refused_for_size = self.slam.refused_for_size();
        report.removed = self.slam.take_removed();
        report.fused = self.slam.take_fused();
        report
    }

    fn pose(&self) -> Pose2 {
        self.slam.pose()
    }

    fn pose_covariance(&self) -> Option<[[f64; 3]; 3]> {
        Some(arr3(&self.slam.ekf().pose_covariance()))
    }

    fn map(&self) -> Vec<FeatureEstimate> {
        let ekf = self.slam.ekf();
        ekf.features()
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let m = ekf.feature(i);
                FeatureEstimate {
                    uid: f.uid,
                    kind: f.kind,
                    mean: [m.x, m.y],
                    covariance: arr2(&ekf.feature_covariance(i)),
                    observations: f.observations,
                    confirmed: self.slam.confirmed(i),
                    label: f.label.clone(),
                    extent: f.extent,
                    radius_offset: ekf
                        .radius_offset(i)
                        .map(|(d, var)| [d, var.max(0.0).sqrt()]),
                }
            })
            .collect()
    }

    fn oracle(&mut self) -> Option<&mut dyn seam::Oracle> {
        if self.ideal { Some(self) } else { None }
    }

    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

/// FastSLAM 2.0 behind the seam ([`crate::slam::fastslam`]): marks only.
impl seam::Estimator for FastSlam {
    fn odometry(&mut self, delta: &OdometryDelta) {
        self.predict(delta);
    }

    fn scan(
        &mut self,
        _stamp_ns: u64,
        marks: Option<&PointScan>,
        _lines: Option<&LineScan>,
    ) -> seam::ScanReport {
        let mut report = seam::ScanReport::default();
        if let Some(marks) = marks {
            let decisions = self.observe_points(marks);
            report.started = self.started().to_vec();
            for (index, (outcome, d2)) in decisions.into_iter().enumerate() {
                report.decisions.push(Association {
                    kind: FeatureKind::Point,
                    index,
                    outcome,
                    d2,
                });
            }
        }
        report
    }

    fn pose(&self) -> Pose2 {
        FastSlam::pose(self)
    }

    fn pose_covariance(&self) -> Option<[[f64; 3]; 3]> {
        Some(arr3(&FastSlam::pose_covariance(self)))
    }

    fn map(&self) -> Vec<FeatureEstimate> {
        FastSlam::map(self)
            .into_iter()
            .map(|m| FeatureEstimate {
                uid: m.uid,
                kind: FeatureKind::Point,
                mean: [m.mean.x, m.mean.y],
                covariance: arr2(&m.covariance),
                observations: m.observations,
                confirmed: true,
                label: m.label,
                extent: None,
                radius_offset: None,
            })
            .collect()
    }

    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

/// Dead reckoning behind the seam: each increment compounded onto the pose, `x⁺ = x ⊕ u`, and
/// its covariance propagated, `P⁺ = J1 P J1ᵀ + J2 Q J2ᵀ` (the EKF's prediction without a map).
/// Its path is the odometry's own, bit for bit, when the odometry hands one increment per
/// reading.
struct DeadReckoning {
    pose: Pose2,
    p: Matrix3<f64>,
}

impl seam::Estimator for DeadReckoning {
    fn odometry(&mut self, delta: &OdometryDelta) {
        (self.pose, self.p) = delta.compound(&self.pose, &self.p);
    }

    fn scan(&mut self, _: u64, _: Option<&PointScan>, _: Option<&LineScan>) -> seam::ScanReport {
        seam::ScanReport::default()
    }

    fn pose(&self) -> Pose2 {
        self.pose
    }

    fn pose_covariance(&self) -> Option<[[f64; 3]; 3]> {
        Some(arr3(&self.p))
    }

    fn map(&self) -> Vec<FeatureEstimate> {
        Vec::new()
    }

    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

impl Estimator {
    /// The EKF SLAM (or localization on the true lines) from `start`, with the `[slam]`
    /// settings; `truth` is the world's true map, for scoring (and the map a localization is
    /// given, and an "ideal" linearization's marks). Not for `motion = "encoders+gyro"`,
    /// which needs the IMU described ([`Self::of_kind`]): that panics here.
    pub fn new(start: Pose2, cfg: &scenario::SlamSettings, truth: &TrueMap) -> Self {
        Self::of_kind(&EstimatorSettings::default(), 0, start, cfg, truth, None)
            .expect("the EKF always starts")
    }

    /// [`Self::new`] with the estimator of `settings` (`[estimator]`), fed what the `[slam]`
    /// settings say it observes; `seed` is the scenario's (FastSLAM's draws, unless its
    /// settings give their own). A process estimator is started with `description` (what it
    /// is told at the start; without one it cannot be started); the error is its failure's.
    pub fn of_kind(
        settings: &EstimatorSettings,
        seed: u64,
        start: Pose2,
        cfg: &scenario::SlamSettings,
        truth: &TrueMap,
        description: Option<&seam::Description>,
    ) -> Result<Self, String> {
        let est: Box<dyn seam::Estimator> = match settings.kind {
            EstimatorKind::Ekf => Box::new(Ekf::new(start, cfg, truth, description)?),
            EstimatorKind::Odometry => Box::new(DeadReckoning {
                pose: start,
                p: Matrix3::zeros(),
            }),
            EstimatorKind::Fastslam => {
                let p = params(cfg);
                let fast = fastslam::Params {
                    particles: settings.particles(),
                    resample_below: settings.resample_below(),
                    accept: p.points.accept,
                    new: p.points.new,
                };
                Box::new(FastSlam::new(start, fast, settings.seed.unwrap_or(seed)))
            }
            EstimatorKind::Process => {
                let description = description.ok_or(
                    "a process estimator is started with what the robot's software is told (a \
                     description of the robot), and none was given",
                )?;
                let argv = settings.command.clone().unwrap_or_default();
                let p = crate::process::Process::spawn(
                    &argv,
                    &settings.label(),
                    description,
                    settings.timeout(),
                )?;
                let name = p.name().to_owned();
                return Ok(Self::custom(Box::new(p), &name, cfg, start, truth));
            }
        };
        let name = match settings.kind {
            EstimatorKind::Ekf => String::new(),
            _ => settings.label(),
        };
        Ok(Self::custom(est, &name, cfg, start, truth))
    }

    /// A user's estimator behind the seam, named `name` in summaries and reports, fed what
    /// the `[slam]` settings say it observes; `truth` is the world's true map, for scoring
    /// only (it never reaches `est`).
    pub fn custom(
        mut est: Box<dyn seam::Estimator>,
        name: &str,
        cfg: &scenario::SlamSettings,
        start: Pose2,
        truth: &TrueMap,
    ) -> Self {
        let oracle = est.oracle().is_some();
        Self {
            est,
            cfg: cfg.clone(),
            rec: Record {
                estimator: name.to_owned(),
                oracle,
                true_map: truth.clone(),
                ..Record::default()
            },
            last_truth: start,
            timing: Default::default(),
        }
    }

    /// A raw laser scan, handed to the estimator before the scan's observations.
    pub fn on_laser(&mut self, scan: &LaserScan) {
        self.est.laser(scan);
    }

    /// Whether the record keeps the run's history besides its tallies ([`Record::history`]; on
    /// by default). Set it before the first reading.
    pub fn keep_history(&mut self, keep: bool) {
        self.rec.history = keep;
    }

    /// Whether the settings use features of `kind` (`[slam] features`).
    pub fn uses(&self, kind: FeatureKind) -> bool {
        self.cfg.features.contains(&kind)
    }

    /// The `[slam]` settings the estimator was built with.
    pub fn settings(&self) -> &scenario::SlamSettings {
        &self.cfg
    }

    internal! {
        /// The filter itself (for checks of its covariance).
        pub fn slam(&self) -> &Slam {
            &self
                .est
                .as_any()
                .downcast_ref::<Ekf>()
                .expect("the EKF")
                .slam
        }
    }

    /// The current pose estimate (m, rad).
    pub fn pose(&self) -> Pose2 {
        self.est.pose()
    }

    /// The pose's covariance (x, y, θ); zero where the estimator has none.
    pub fn pose_covariance(&self) -> [[f64; 3]; 3] {
        self.est.pose_covariance().unwrap_or_default()
    }

    /// An encoder reading: predicts with its increment (none at the first reading) and records
    /// the three paths. An increment outside its bounds ([`OdometryDelta::check`]) is refused,
    /// and nothing changes.
    pub fn on_odometry(
        &mut self,
        stamp_ns: u64,
        delta: Option<&OdometryDelta>,
        truth: Pose2,
        odometry: Pose2,
    ) -> Result<(), StepError> {
        if let Some(delta) = delta {
            delta.check()?;
            if let Some(oracle) = self.est.oracle() {
                oracle.true_pose(truth);
            }
            self.est.odometry(delta);
            if let Some(f) = self.est.failure() {
                return Err(StepError::Estimator(f));
            }
        }
        self.rec
            .push_sample(stamp_ns, truth, odometry, self.est.pose());
        self.last_truth = truth;
        Ok(())
    }

    /// [`Self::on_odometry`] and what a run's sink records of it: the odometry (its increment
    /// and pose) and the estimate after the prediction. Every route feeds odometry this way
    /// (the mission, the replays of an MCAP log, a ROS 2 bag and a dataset).
    pub fn odometry(
        &mut self,
        stamp_ns: u64,
        delta: Option<&OdometryDelta>,
        truth: Pose2,
        odometry: Pose2,
        sink: &mut dyn Sink,
    ) -> Result<(), StepError> {
        self.on_odometry(stamp_ns, delta, truth, odometry)?;
        sink.odometry(stamp_ns, delta, &odometry);
        sink.slam_pose(stamp_ns, &self.pose(), &self.pose_covariance());
        Ok(())
    }

    /// An IMU reading: checked ([`crate::msg::Imu::check`]; refused, nothing changes),
    /// handed to the estimator and to `sink`.
    pub fn imu(&mut self, reading: &crate::msg::Imu, sink: &mut dyn Sink) -> Result<(), StepError> {
        reading.check()?;
        self.est.imu(reading);
        if let Some(f) = self.est.failure() {
            return Err(StepError::Estimator(f));
        }
        sink.imu(reading);
        Ok(())
    }

    /// One scan's observations, marks first, then lines: those of kinds the settings do not use
    /// are ignored, and with unknown correspondence the marks' ids are withheld. Hands the
    /// observations as used, their truth and the resulting step to `sink`, and returns the step.
    /// Observations outside their bounds ([`PointScan::check`], [`LineScan::check`]) are
    /// refused, and nothing changes.
    pub fn on_scan(
        &mut self,
        stamp_ns: u64,
        marks: Option<PointScan>,
        lines: Option<LineScan>,
        truth: ObservationTruth,
        sink: &mut dyn Sink,
    ) -> Result<Step, StepError> {
        let mut marks = marks.filter(|_| self.uses(FeatureKind::Point));
        let lines = lines.filter(|_| self.uses(FeatureKind::Line));
        if let Some(m) = &marks {
            m.check()?;
        }
        if let Some(l) = &lines {
            l.check()?;
        }
        if self.cfg.correspondence == Correspondence::Unknown {
            for m in marks.iter_mut().flat_map(|m| &mut m.marks) {
                m.id = None;
            }
        }
        if let Some(m) = &marks {
            sink.marks(m);
        }
        if let Some(l) = &lines {
            sink.lines(l);
        }
        sink.observation_truth(&truth);
        let (step, started) = self.step(stamp_ns, marks.as_ref(), lines.as_ref());
        if let Some(f) = self.est.failure() {
            return Err(StepError::Estimator(f));
        }
        for (uid, index) in started {
            let t = truth.marks.get(index).cloned().flatten();
            self.rec.associations.created.entry(uid).or_insert(t);
        }
        sink.slam_step(&step);
        self.rec.push_step(&step, truth);
        Ok(step)
    }

    /// The estimator's step on one scan, scored: its decisions, pose and map, with the errors
    /// against the truth; and the features its report says were started out of sight of its
    /// decisions ([`seam::ScanReport::started`]).
    fn step(
        &mut self,
        stamp_ns: u64,
        marks: Option<&PointScan>,
        lines: Option<&LineScan>,
    ) -> (Step, Vec<(u64, usize)>) {
        let started = std::time::Instant::now();
        let before = self.est.map();
        let robot_sigma_before = self.robot_sigma();
        let feature_sigma_before = before.iter().map(|f| (f.uid, f.sigma())).collect();
        let report = self.est.scan(stamp_ns, marks, lines);
        for (kind, gate) in report.gates {
            self.rec.nis_gates.insert(kind, gate);
        }
        self.rec.refused_for_size = report.refused_for_size;
        self.rec.removed.extend(report.removed);
        self.rec.fused.extend(report.fused);
        let associations = report.decisions;
        let nis: Vec<f64> = associations
            .iter()
            .filter_map(|a| match a.outcome {
                Outcome::Updated { nis, .. } => Some(nis),
                _ => None,
            })
            .collect();
        let pose = self.est.pose();
        let p = crate::geometry::mat3(&self.pose_covariance());
        // NEES of the pose against the truth (3 dof); none while P is still singular (the start).
        let e = Vector3::new(
            pose.x - self.last_truth.x,
            pose.y - self.last_truth.y,
            wrap_angle(pose.theta - self.last_truth.theta),
        );
        let nees = p
            .try_inverse()
            .filter(|_| p.determinant() > 1e-30)
            .map(|inv| (e.transpose() * inv * e)[(0, 0)]);
        let features = self.est.map();
        let t = self.timing.entry(before.len() / 100).or_default();
        t.0 += 1;
        t.1 += started.elapsed().as_secs_f64();
        let step = Step {
            stamp_ns,
            pose,
            pose_covariance: arr3(&p),
            associations,
            metrics: StepMetrics {
                position_error: pose.distance(&self.last_truth),
                heading_error: wrap_angle(pose.theta - self.last_truth.theta),
                pose_error: [e[0], e[1], e[2]],
                robot_sigma: self.robot_sigma(),
                robot_sigma_before,
                feature_sigma_before,
                nis: (!nis.is_empty()).then(|| nis.iter().sum::<f64>() / nis.len() as f64),
                map_size: features.len(),
                nees,
            },
            features,
        };
        (step, report.started)
    }

    /// The robot's position σ (major axis), m.
    fn robot_sigma(&self) -> f64 {
        let p = self.pose_covariance();
        sigma_major(&nalgebra::Matrix2::new(p[0][0], p[0][1], p[1][0], p[1][1]))
    }

    /// The steps' wall time so far by map size.
    pub fn step_time(&self) -> Vec<crate::run::StepTime> {
        self.timing
            .iter()
            .map(|(&k, &(steps, seconds))| crate::run::StepTime {
                from: 100 * k,
                steps,
                seconds,
            })
            .collect()
    }

    /// Ends the run: the record of every path, step and score.
    pub fn finish(mut self) -> Record {
        let p = self.pose_covariance();
        self.rec.final_pose_covariance = position_block(&p);
        self.rec
    }
}

/// What an estimator is told at the start of a run of `s` ([`seam::Description`]): the robot as
/// its URDF describes it (`robot`), the lidar at `mount`, the sensors' stated figures and what
/// the scenario grants.
pub fn describe(
    s: &scenario::Scenario,
    robot: seam::RobotBelief,
    mount: Pose2,
) -> seam::Description {
    let slam = s.slam.clone().unwrap_or_default();
    let marks = slam.features.contains(&FeatureKind::Point);
    seam::Description {
        start: Pose2::new(s.start[0], s.start[1], s.start[2]),
        robot,
        encoders: seam::EncoderBelief {
            rate: s.encoders.rate,
            slip_std: s.encoders.slip_std,
            lateral_slip_std: s.encoders.lateral_slip_std,
            tick_noise_std: s.encoders.tick_noise_std,
        },
        lidar: seam::LidarBelief {
            mount,
            rate: s.lidar.rate,
            beams: s.lidar.beams,
            fov: s.lidar.fov_deg.to_radians(),
            range: [s.lidar.min_range, s.lidar.max_range],
            range_noise_std: s.lidar.range_noise_std,
            range_noise_per_m: s.lidar.range_noise_per_m,
            rotating: s.lidar.skew,
        },
        features: slam.features.clone(),
        known_correspondence: slam.correspondence == Correspondence::Known,
        mark_radius: marks.then_some(s.marks.radius),
        imu: s.imu.as_ref().map(|i| {
            let belief = |m: crate::inertial::Model| seam::InertialBelief {
                noise_density: m.noise_density,
                bias_instability: m.bias_instability,
                bias_correlation_time: m.bias_correlation_time,
                random_walk: m.random_walk,
                turn_on_bias: m.turn_on_bias,
                scale_factor: m.scale_factor,
                misalignment: m.misalignment,
            };
            seam::ImuBelief {
                rate: i.rate,
                position: i.position,
                gyro: belief(i.gyro.model()),
                accel: belief(i.accel.model()),
            }
        }),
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
