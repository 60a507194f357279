//! The testbed's side of an estimator: it feeds the estimator a run's events through one
//! call ([`Harness::feed`]), scores its outputs against the truth it keeps to itself,
//! measures its step time, and keeps the run's [`Record`] (paths, steps, the observations'
//! truth) for `eval` to score.
//!
//! Every route hands it the same events in the same order: the mission makes them from the
//! simulated hardware, the replays read them from an MCAP log, a ROS 2 bag (through the
//! perception) or a dataset; so a replay with the same settings reproduces the online
//! estimate bit for bit.

use nalgebra::Vector3;

use crate::estimate::{Step, StepMetrics};
use crate::geometry::{FeatureKind, Pose2, arr3, position_block, sigma_major, wrap_angle};
use crate::msg::{Invalid, LineScan, Outcome, PointScan};
use crate::run::{Event, OdometryReading, Record, Sink};
use crate::scenario::{self, Correspondence, EstimatorSettings};
use crate::seam;
use crate::slam::Slam;
use crate::truth::{ObservationTruth, TrueMap};

use super::builtin::{self, EkfAdapter};
use super::grid::GridMapping;
use crate::grid::TrueGrid;

/// Why the testbed refused a message or the estimator failed on one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FeedError {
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
    /// Whether the run knows no truth (a bag, a dataset): the odometry stands in for it.
    truth_unknown: bool,
    /// The current scan's observations, until its [`Event::ObservationTruth`] comes.
    marks: Option<Box<PointScan>>,
    lines: Option<Box<LineScan>>,
    /// Steps and their wall time by map size / 100.
    timing: std::collections::BTreeMap<usize, (u64, f64)>,
    /// The occupancy grid the estimate implies, when the route maps one ([`Self::map_grid`]).
    grid: Option<GridMapping>,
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
            truth_unknown: false,
            marks: None,
            lines: None,
            timing: Default::default(),
            grid: None,
        }
    }

    /// Maps the run's raw scans into an occupancy grid from the estimator's poses
    /// ([`crate::grid`], `[grid]` of `s`), scored at the end against `truth`, the world's true
    /// grid (none in a run without truth); `mount` is the lidar as the robot believes it is
    /// mounted. Call it before the first reading.
    pub fn map_grid(&mut self, s: &scenario::Scenario, truth: Option<TrueGrid>, mount: Pose2) {
        let smoother = self.est.smoother();
        self.grid = Some(GridMapping::new(s, truth, mount, self.last_truth, smoother));
    }

    /// A run that knows no truth (a ROS 2 bag, a dataset): the odometry stands in for it
    /// where the harness wants one, and the record says so ([`Record::truth_known`]).
    pub fn without_truth(mut self) -> Self {
        self.truth_unknown = true;
        self.rec.truth_known = false;
        self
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
                .downcast_ref::<EkfAdapter>()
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

    /// The one way into the estimator: an event of the run, in the run's order, handed on to
    /// `sink` with what the estimator made of it. Every route feeds its events this way (the
    /// mission, the replays of an MCAP log, a ROS 2 bag and a dataset), so the same events give
    /// the same estimate bit for bit.
    ///
    /// - The truth ([`Event::Truth`], [`Event::TruePose`]) is kept for scoring, never shown to
    ///   the estimator (but to an oracle, with the next increment).
    /// - [`Event::Odometry`]: the estimator predicts with its increment (none at the first
    ///   reading), the three paths are recorded, and the sink gets the odometry and the
    ///   estimate after the prediction ([`Event::SlamPose`]).
    /// - [`Event::Imu`] and a raw [`Event::Scan`] go to the estimator and the sink.
    /// - [`Event::Marks`] and [`Event::Lines`] of the kinds the settings use are kept (with
    ///   unknown correspondence the marks' ids withheld) and handed to the sink; the others are
    ///   dropped. [`Event::ObservationTruth`], after them, is the moment the estimator observes
    ///   the scan: the sink gets it and the step ([`Event::SlamStep`]), which is returned.
    /// - A recorded estimate ([`Event::SlamPose`], [`Event::SlamStep`]) and a recorded end are
    ///   not the estimator's to see: they go nowhere. An [`Event::OdometryPose`] reaches the
    ///   estimator only as increments (`hw::odometry`): it is refused.
    ///
    /// A message outside its bounds ([`crate::msg`]'s checks) is refused, and nothing changes.
    pub fn feed(&mut self, event: Event, sink: &mut dyn Sink) -> Result<Option<Step>, FeedError> {
        match event {
            Event::Truth(t) => {
                self.last_truth = t.pose;
                sink.event(&Event::Truth(t));
            }
            Event::TruePose { stamp_ns, pose } => {
                self.last_truth = pose;
                sink.event(&Event::TruePose { stamp_ns, pose });
            }
            Event::Odometry(o) => {
                self.on_odometry(&o)?;
                if let Some(g) = &mut self.grid {
                    g.odometry(o.stamp_ns, o.pose);
                }
                sink.event(&Event::Odometry(o));
                sink.event(&Event::SlamPose {
                    stamp_ns: o.stamp_ns,
                    pose: self.pose(),
                    covariance: self.pose_covariance(),
                });
            }
            Event::Imu(reading) => {
                reading.check()?;
                self.est.imu(&reading);
                self.failed()?;
                sink.event(&Event::Imu(reading));
            }
            Event::Scan(scan) => {
                self.est.laser(&scan.scan);
                self.failed()?;
                if let Some(g) = &mut self.grid {
                    g.scan(&scan.scan);
                }
                sink.event(&Event::Scan(scan));
            }
            Event::Marks(mut marks) => {
                if self.uses(FeatureKind::Point) {
                    marks.check()?;
                    if self.cfg.correspondence == Correspondence::Unknown {
                        marks.marks.iter_mut().for_each(|m| m.id = None);
                    }
                    let event = Event::Marks(marks);
                    sink.event(&event);
                    let Event::Marks(marks) = event else {
                        unreachable!("made above")
                    };
                    self.marks = Some(marks);
                }
            }
            Event::Lines(lines) => {
                if self.uses(FeatureKind::Line) {
                    lines.check()?;
                    let event = Event::Lines(lines);
                    sink.event(&event);
                    let Event::Lines(lines) = event else {
                        unreachable!("made above")
                    };
                    self.lines = Some(lines);
                }
            }
            Event::ObservationTruth(truth) => return self.on_scan(truth, sink).map(Some),
            e @ (Event::Start(_) | Event::Walkers { .. } | Event::WheelTicks(_)) => {
                sink.event(&e);
            }
            Event::SlamPose { .. } | Event::SlamStep(_) | Event::Grid { .. } | Event::End(_) => {}
            Event::OdometryPose(_) => {
                return Err(FeedError::Estimator(
                    "an odometry pose reaches the estimator only as increments (from \
                     hw::odometry); this route fed it whole"
                        .into(),
                ));
            }
        }
        Ok(None)
    }

    /// The estimator's failure, if it has failed.
    fn failed(&self) -> Result<(), FeedError> {
        match self.est.failure() {
            Some(f) => Err(FeedError::Estimator(f)),
            None => Ok(()),
        }
    }

    /// An encoder reading: predicts with its increment (none at the first reading) and records
    /// the three paths. An increment outside its bounds ([`OdometryDelta::check`]) is refused,
    /// and nothing changes.
    fn on_odometry(&mut self, o: &OdometryReading) -> Result<(), FeedError> {
        if self.truth_unknown {
            self.last_truth = o.pose;
        }
        let truth = self.last_truth;
        if let Some(delta) = &o.delta {
            delta.check()?;
            if let Some(oracle) = self.est.oracle() {
                oracle.true_pose(truth);
            }
            self.est.odometry(delta);
            self.failed()?;
        }
        self.rec
            .push_sample(o.stamp_ns, truth, o.pose, self.est.pose());
        Ok(())
    }

    /// The scan's observations kept since the last scan, observed now: the step, scored, its
    /// truth and the step handed to `sink`.
    fn on_scan(
        &mut self,
        truth: Box<ObservationTruth>,
        sink: &mut dyn Sink,
    ) -> Result<Step, FeedError> {
        let (marks, lines) = (self.marks.take(), self.lines.take());
        let event = Event::ObservationTruth(truth);
        sink.event(&event);
        let Event::ObservationTruth(truth) = event else {
            unreachable!("made above")
        };
        let (step, started) = self.step(truth.stamp_ns, marks.as_deref(), lines.as_deref());
        self.failed()?;
        let own = self.est.grid();
        let grid = match &mut self.grid {
            Some(g) => g
                .step(step.stamp_ns, step.pose, own)
                .map_err(|e| self.grid_refused(step.stamp_ns, &e))?,
            None => None,
        };
        for (uid, index) in started {
            let t = truth.marks.get(index).cloned().flatten();
            self.rec.associations.created.entry(uid).or_insert(t);
        }
        self.rec.push_step(&step, *truth);
        let event = Event::SlamStep(Box::new(step));
        sink.event(&event);
        let Event::SlamStep(step) = event else {
            unreachable!("made above")
        };
        if let Some(grid) = grid {
            sink.event(&Event::Grid {
                stamp_ns: step.stamp_ns,
                grid: Box::new(grid),
            });
        }
        Ok(*step)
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

    /// The estimator's grid refused (its own, by [`crate::grid::OccupancyGrid::check`]).
    fn grid_refused(&self, stamp_ns: u64, e: &crate::grid::GridError) -> FeedError {
        FeedError::Estimator(format!(
            "estimator `{}`: its grid at t = {:.3} s: {e}",
            self.rec.estimator,
            stamp_ns as f64 * 1e-9
        ))
    }

    /// The run is over: the estimator's last word ([`seam::Estimator::end`]: a smoother's
    /// final trajectory), and the grid the run ends with to `sink` ([`Event::Grid`]), when it
    /// maps one (the estimator's own, or the scans mapped from its final trajectory or along
    /// the run). Every route calls it once, before [`Self::finish`].
    pub fn end(&mut self, sink: &mut dyn Sink) -> Result<(), FeedError> {
        let trajectory = self.est.end();
        self.failed()?;
        let Some(g) = &mut self.grid else {
            return Ok(());
        };
        let last_ns = g.last_ns();
        match g.end(self.est.grid(), trajectory) {
            Ok(Some((stamp_ns, grid))) => sink.event(&Event::Grid {
                stamp_ns,
                grid: Box::new(grid),
            }),
            Ok(None) => {}
            Err(e) => return Err(self.grid_refused(last_ns, &e)),
        }
        Ok(())
    }

    /// Ends the run: the record of every path, step and score.
    pub fn finish(mut self) -> Record {
        let p = self.pose_covariance();
        self.rec.final_pose_covariance = position_block(&p);
        if let Some(g) = self.grid.take() {
            g.finish(&mut self.rec);
        }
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
