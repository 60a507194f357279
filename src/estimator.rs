//! The estimator's side of a run: SLAM fed with messages only, through one feeding path.
//!
//! `mission` drives it online from the simulated hardware; `replay` drives it from a
//! recorded MCAP. Both hand it the same messages in the same order through [`Estimator::on_odometry`]
//! and [`Estimator::on_scan`], so a replay with the same settings reproduces the online estimate
//! bit for bit. It also keeps the run's [`Record`] (paths, steps, the observations' truth) for
//! `eval` to score.

use nalgebra::Vector3;

use crate::estimate::{Association, FeatureEstimate, Step, StepMetrics};
use crate::geometry::{FeatureKind, Pose2, arr2, arr3, position_block, sigma_major, wrap_angle};
use crate::msg::{Invalid, LineScan, OdometryDelta, Outcome, PointScan};
use crate::run::{Record, Sink};
use crate::scenario::{self, Correspondence, Gate, InitializationMode, SlamMode};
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

/// SLAM plus its record.
pub struct Estimator {
    slam: Slam,
    cfg: scenario::SlamSettings,
    rec: Record,
    last_truth: Pose2,
    /// Steps and their wall time by map size / 100.
    timing: std::collections::BTreeMap<usize, (u64, f64)>,
}

impl Estimator {
    /// SLAM (or localization on the true lines) from `start`.
    pub fn new(start: Pose2, cfg: &scenario::SlamSettings, truth: &TrueMap) -> Self {
        let slam = match cfg.mode {
            SlamMode::Slam => Slam::new(start, params(cfg)),
            SlamMode::Localization => {
                let map: Vec<MapLine> = truth
                    .lines
                    .iter()
                    .map(|l| MapLine {
                        line: nalgebra::Vector2::new(l.rho, l.phi),
                        label: Some(l.name.clone()),
                        extent: l.extent(),
                    })
                    .collect();
                Slam::localization(start, params(cfg), &map)
            }
        };
        let mut slam = slam;
        if cfg.linearization == scenario::LinearizationMode::Ideal {
            // The reference linearization: the simulator's truth (the marks by name, which
            // are the ids of known correspondence; the pose at each reading, below).
            slam.set_truth(
                start,
                truth
                    .marks
                    .iter()
                    .map(|(k, m)| (k.clone(), nalgebra::Vector2::new(m[0], m[1]))),
            );
        }
        Self {
            slam,
            cfg: cfg.clone(),
            rec: Record {
                true_map: truth.clone(),
                ..Record::default()
            },
            last_truth: start,
            timing: Default::default(),
        }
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
            &self.slam
        }
    }

    /// The current pose estimate (m, rad).
    pub fn pose(&self) -> Pose2 {
        self.slam.pose()
    }

    /// The pose's covariance (x, y, θ).
    pub fn pose_covariance(&self) -> [[f64; 3]; 3] {
        arr3(&self.slam.ekf().pose_covariance())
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
    ) -> Result<(), Invalid> {
        if let Some(delta) = delta {
            delta.check()?;
            if self.cfg.linearization == scenario::LinearizationMode::Ideal {
                self.slam.set_truth(truth, []);
            }
            self.slam.predict(delta);
        }
        self.rec
            .push_sample(stamp_ns, truth, odometry, self.slam.pose());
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
    ) -> Result<(), Invalid> {
        self.on_odometry(stamp_ns, delta, truth, odometry)?;
        sink.odometry(stamp_ns, delta, &odometry);
        sink.slam_pose(stamp_ns, &self.pose(), &self.pose_covariance());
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
    ) -> Result<Step, Invalid> {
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
        let n = self.slam.ekf().features().len();
        let started = std::time::Instant::now();
        let step = self.step(stamp_ns, marks.as_ref(), lines.as_ref());
        let t = self.timing.entry(n / 100).or_default();
        t.0 += 1;
        t.1 += started.elapsed().as_secs_f64();
        sink.slam_step(&step);
        self.rec.push_step(&step, truth);
        Ok(step)
    }

    fn step(&mut self, stamp_ns: u64, marks: Option<&PointScan>, lines: Option<&LineScan>) -> Step {
        let robot_sigma_before = self.robot_sigma();
        let feature_sigma_before = self.features().iter().map(|f| (f.uid, f.sigma())).collect();
        let mut associations = Vec::new();
        let mut observe = |kind, outcomes: Vec<Outcome>, d2: &[Option<f64>]| {
            for (index, outcome) in outcomes.into_iter().enumerate() {
                let d2 = d2.get(index).copied().flatten();
                associations.push(Association {
                    kind,
                    index,
                    outcome,
                    d2,
                });
            }
        };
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
                self.rec.nis_gates.insert(FeatureKind::Point, gate);
            }
            observe(FeatureKind::Point, o, self.slam.last_d2());
        }
        if let Some(lines) = lines {
            let o = self.slam.observe_lines(lines);
            if o.iter().any(|o| matches!(o, Outcome::Updated { .. })) {
                let gate = self.slam.params().lines.accept;
                self.rec.nis_gates.insert(FeatureKind::Line, gate);
            }
            observe(FeatureKind::Line, o, self.slam.last_d2());
        }
        self.rec.refused_for_size = self.slam.refused_for_size();
        self.rec.removed.extend(self.slam.take_removed());
        self.rec.fused.extend(self.slam.take_fused());
        let nis: Vec<f64> = associations
            .iter()
            .filter_map(|a| match a.outcome {
                Outcome::Updated { nis, .. } => Some(nis),
                _ => None,
            })
            .collect();
        let pose = self.slam.pose();
        let p = self.slam.ekf().pose_covariance();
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
        let features = self.features();
        Step {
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
        }
    }

    /// The robot's position σ (major axis), m.
    fn robot_sigma(&self) -> f64 {
        let p = self.slam.ekf().pose_covariance();
        sigma_major(&p.fixed_view::<2, 2>(0, 0).into_owned())
    }

    fn features(&self) -> Vec<FeatureEstimate> {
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

    /// Ends the run: its record.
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
        let p = arr3(&self.slam.ekf().pose_covariance());
        self.rec.final_pose_covariance = position_block(&p);
        self.rec
    }
}
