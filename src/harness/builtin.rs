//! The built-in estimators behind the seam: the EKF SLAM (points and lines, with the gyro's
//! fusion when `[slam] motion = "encoders+gyro"`), FastSLAM 2.0 and dead reckoning; and what
//! builds the one a scenario names, a process estimator included.

use nalgebra::Matrix3;

use crate::estimate::{Association, FeatureEstimate};
use crate::geometry::{FeatureKind, Pose2, arr2, arr3};
use crate::msg::{LineScan, OdometryDelta, Outcome, PointScan};
use crate::scenario::{self, EstimatorKind, EstimatorSettings, Gate, InitializationMode, SlamMode};
use crate::seam;
use crate::slam::fastslam::{self, FastSlam};
use crate::slam::{Gates, Initialization, MapLine, Params, Slam};
use crate::truth::TrueMap;

use super::gyro::GyroFusion;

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
        linearization: cfg.linearization,
        association: cfg.association,
        update: cfg.update,
        identified_gate: cfg.identified_gate.map(|g| g.d2()),
        duplicate_gate: cfg.duplicate_confidence.map(|c| Gate::Probability(c).d2()),
        iterations: cfg.iterations,
    }
}
}

/// The EKF SLAM behind the seam.
pub(super) struct EkfAdapter {
    pub(super) slam: Slam,
    /// The "ideal" linearization: the filter is handed the true pose (an oracle).
    ideal: bool,
    /// `[slam] motion = "encoders+gyro"`: the gyro's heading fused into each prediction.
    gyro: Option<GyroFusion>,
}

/// The estimator `settings` name (`[estimator] kind`) behind the seam, and the name the
/// reports give it (empty for the EKF); see [`super::Harness::of_kind`].
pub(super) fn build(
    settings: &EstimatorSettings,
    seed: u64,
    start: Pose2,
    cfg: &scenario::SlamSettings,
    truth: &TrueMap,
    description: Option<&seam::Description>,
) -> Result<(Box<dyn seam::Estimator>, String), String> {
    let est: Box<dyn seam::Estimator> = match settings.kind {
        EstimatorKind::Ekf => Box::new(EkfAdapter::new(start, cfg, truth, description)?),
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
        EstimatorKind::Graph => {
            let description = description.ok_or(
                "the graph SLAM needs the lidar's mount and noise (a description of the robot), \
                 and none was given",
            )?;
            let mut settings = settings.graph();
            settings.matcher.sigma = description.lidar.range_noise_std.max(1e-4);
            // The local map is made of single scans: its points are as noisy as the returns.
            settings.matcher.map_sigma = settings.matcher.sigma;
            Box::new(GraphAdapter(crate::graph::slam::GraphSlam::new(
                start,
                description.lidar.mount,
                settings,
            )))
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
            return Ok((Box::new(p), name));
        }
    };
    let name = match settings.kind {
        EstimatorKind::Ekf => String::new(),
        _ => settings.label(),
    };
    Ok((est, name))
}

impl EkfAdapter {
    /// SLAM (or localization on the true lines: the map it is given) from `start`; with
    /// `[slam] motion = "encoders+gyro"`, the gyro of `description`'s IMU fused.
    fn new(
        start: Pose2,
        cfg: &scenario::SlamSettings,
        truth: &TrueMap,
        description: Option<&seam::Description>,
    ) -> Result<Self, String> {
        let mut slam = Slam::new(start, params(cfg));
        let ideal = cfg.linearization == scenario::Linearization::Ideal;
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
        Ok(EkfAdapter { slam, ideal, gyro })
    }
}

impl seam::Oracle for EkfAdapter {
    fn true_pose(&mut self, pose: Pose2) {
        self.slam.set_truth(pose, []);
    }
}

impl seam::Estimator for EkfAdapter {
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
                    crate::slam::AssociationMethod::Jcbb => params.points.new,
                    crate::slam::AssociationMethod::NearestNeighbour => params.points.accept,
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

/// The graph SLAM behind the seam: raw scans in, its pose and covariance out, no features; a
/// smoother (its keyframes' final poses at the end).
struct GraphAdapter(crate::graph::slam::GraphSlam);

impl seam::Estimator for GraphAdapter {
    fn odometry(&mut self, delta: &OdometryDelta) {
        self.0.odometry(delta);
    }

    fn laser(&mut self, scan: &crate::msg::LaserScan) {
        self.0.laser(scan);
    }

    fn scan(
        &mut self,
        stamp_ns: u64,
        _: Option<&PointScan>,
        _: Option<&LineScan>,
    ) -> seam::ScanReport {
        self.0.step(stamp_ns);
        seam::ScanReport::default()
    }

    fn pose(&self) -> Pose2 {
        self.0.pose()
    }

    fn pose_covariance(&self) -> Option<[[f64; 3]; 3]> {
        Some(arr3(&self.0.covariance()))
    }

    fn map(&self) -> Vec<FeatureEstimate> {
        Vec::new()
    }

    fn smoother(&self) -> bool {
        true
    }

    fn end(&mut self) -> Option<Vec<(u64, Pose2)>> {
        Some(self.0.trajectory())
    }

    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}
