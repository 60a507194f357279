//! The testbed's side of an estimator: it feeds the estimator the messages, through one
//! feeding path, scores its outputs against the truth it keeps to itself, measures its step
//! time, and keeps the run's record.
//!
//! `mission` drives it online from the simulated hardware; `replay` drives it from a
//! recorded MCAP. Both hand it the same messages in the same order through
//! [`Harness::odometry`] and [`Harness::on_scan`], so a replay with the same settings
//! reproduces the online estimate bit for bit. It also keeps the run's [`Record`] (paths,
//! steps, the observations' truth) for `eval` to score.

use nalgebra::Vector3;

use crate::estimate::{Step, StepMetrics};
use crate::geometry::{FeatureKind, Pose2, arr3, position_block, sigma_major, wrap_angle};
use crate::msg::{Invalid, LaserScan, LineScan, OdometryDelta, Outcome, PointScan};
use crate::run::{Record, Sink};
use crate::scenario::{self, Correspondence, EstimatorSettings};
use crate::seam;
use crate::slam::Slam;
use crate::truth::{ObservationTruth, TrueMap};

use super::builtin::{self, Ekf};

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
pub struct Harness {
    est: Box<dyn seam::Estimator>,
    cfg: scenario::SlamSettings,
    rec: Record,
    last_truth: Pose2,
    /// Steps and their wall time by map size / 100.
    timing: std::collections::BTreeMap<usize, (u64, f64)>,
}

impl Harness {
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
        let (est, name) = builtin::build(settings, seed, start, cfg, truth, description)?;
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
    // What the robot's software believes of its lidar, not the true noise.
    let lidar = s.lidar.believed();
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
            rate: lidar.rate,
            beams: lidar.beams,
            fov: lidar.fov_deg.to_radians(),
            range: [lidar.min_range, lidar.max_range],
            range_noise_std: lidar.range_noise_std,
            range_noise_per_m: lidar.range_noise_per_m,
            rotating: lidar.skew,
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
