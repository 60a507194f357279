//! The estimator's side of a run: SLAM fed with messages only, and the record it is scored by.
//!
//! `mission` drives it online from the simulated hardware; `log::replay` drives it from a
//! recorded MCAP. Both hand it the same messages in the same order, so a replay with the same
//! settings reproduces the online estimate bit for bit.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::eval::{MappedFeature, SlamRecord, SlamStep, TrueLine};
use crate::geometry::{Pose2, wrap_angle};
use crate::msg::{LineScan, OdometryDelta, PointScan};
use crate::scenario::{self, FeatureSet, SlamMode};
use crate::slam::{FeatureKind, MapLine, Outcome, Slam, sigma_major};

/// The ground truth a run is scored against: the world's marks and lines.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TrueMap {
    /// Pole name → (x, y), m.
    pub marks: BTreeMap<String, [f64; 2]>,
    pub lines: Vec<TrueLineRecord>,
}

/// A true line as logged: its name, (ρ, φ) and the faces on it (name, end points).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrueLineRecord {
    pub name: String,
    pub rho: f64,
    pub phi: f64,
    pub faces: Vec<(String, [f64; 2], [f64; 2])>,
}

impl TrueMap {
    pub fn new(marks: BTreeMap<String, [f64; 2]>, lines: &[TrueLine]) -> Self {
        Self {
            marks,
            lines: lines
                .iter()
                .map(|l| TrueLineRecord {
                    name: l.name.clone(),
                    rho: l.rho,
                    phi: l.phi,
                    faces: l
                        .faces
                        .iter()
                        .map(|f| (f.name.clone(), f.start, f.end))
                        .collect(),
                })
                .collect(),
        }
    }

    /// The lines in the form the evaluation uses.
    pub fn true_lines(&self) -> Vec<TrueLine> {
        self.lines
            .iter()
            .map(|l| TrueLine {
                name: l.name.clone(),
                rho: l.rho,
                phi: l.phi,
                faces: l
                    .faces
                    .iter()
                    .map(|(name, start, end)| crate::sim::WallFace {
                        geom: usize::MAX,
                        name: name.clone(),
                        rho: l.rho,
                        phi: l.phi,
                        start: *start,
                        end: *end,
                        normal: [0.0, 0.0],
                    })
                    .collect(),
            })
            .collect()
    }
}

/// The true identity of every observation of one scan, in order (ground truth, logged beside
/// the observations, never shown to the estimator).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ObservationTruth {
    pub stamp_ns: u64,
    pub marks: Vec<Option<String>>,
    pub lines: Vec<Option<String>>,
}

/// One SLAM step as logged: the estimate after it, the map, and what became of each
/// observation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct StepLog {
    pub stamp_ns: u64,
    pub pose: Pose2,
    /// Row-major 3×3 (x, y, θ).
    pub pose_covariance: [[f64; 3]; 3],
    pub features: Vec<FeatureLog>,
    pub associations: Vec<AssociationLog>,
    pub metrics: StepMetrics,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct FeatureLog {
    pub uid: u64,
    /// `point` (x, y) or `line` (ρ, φ).
    pub kind: String,
    pub mean: [f64; 2],
    pub covariance: [[f64; 2]; 2],
    pub observations: u32,
    /// Seen `min_observations` times: takes part in updates.
    pub confirmed: bool,
    pub label: Option<String>,
    /// Lines: the span seen along the line.
    pub extent: Option<[f64; 2]>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct AssociationLog {
    /// `mark` or `line`.
    pub observation: String,
    /// Index of the observation in its scan's list.
    pub index: usize,
    /// `updated`, `counted` (unconfirmed feature), `new` or `dropped`.
    pub outcome: String,
    /// The feature's uid.
    pub feature: Option<u64>,
    /// D² = νᵀS⁻¹ν at association time: to the feature it went to, or to the nearest feature
    /// when it was dropped or started a new one (none: no feature to compare with). The update's
    /// own NIS, at the estimate of the moment, is in the step's metrics.
    pub d2: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct StepMetrics {
    /// SLAM position error against the truth at this step, m.
    pub position_error: f64,
    /// SLAM heading error, rad.
    pub heading_error: f64,
    /// Robot position σ (major axis), m.
    pub robot_sigma: f64,
    /// Mean NIS of this step's updates (none: null).
    pub nis: Option<f64>,
    pub map_size: usize,
}

/// SLAM plus its record.
pub struct Estimator {
    slam: Slam,
    cfg: scenario::Slam,
    rec: SlamRecord,
    last_truth: Pose2,
}

impl Estimator {
    /// SLAM (or localization on the true lines) from `start`.
    pub fn new(start: Pose2, cfg: &scenario::Slam, truth: &TrueMap) -> Self {
        let true_lines = truth.true_lines();
        let slam = match cfg.mode {
            SlamMode::Slam => Slam::new(start, cfg),
            SlamMode::Localization => {
                let map: Vec<MapLine> = true_lines
                    .iter()
                    .map(|l| MapLine {
                        line: nalgebra::Vector2::new(l.rho, l.phi),
                        label: Some(l.name.clone()),
                        extent: l.extent(),
                    })
                    .collect();
                Slam::localization(start, cfg, &map)
            }
        };
        Self {
            slam,
            cfg: cfg.clone(),
            rec: SlamRecord {
                true_marks: truth.marks.clone(),
                true_lines,
                ..SlamRecord::default()
            },
            last_truth: start,
        }
    }

    pub fn uses(&self, f: FeatureSet) -> bool {
        self.cfg.features.contains(&f)
    }

    pub fn config(&self) -> &scenario::Slam {
        &self.cfg
    }

    pub fn pose(&self) -> Pose2 {
        self.slam.pose()
    }

    pub fn predict(&mut self, delta: &OdometryDelta) {
        self.slam.predict(delta);
    }

    /// Records the paths at an encoder reading.
    pub fn sample(&mut self, stamp_ns: u64, truth: Pose2, odometry: Pose2) {
        self.rec.stamps_ns.push(stamp_ns);
        self.rec.truth.push(truth);
        self.rec.odometry.push(odometry);
        self.rec.slam.push(self.slam.pose());
        self.last_truth = truth;
    }

    /// One scan's observations: marks first, then lines.
    pub fn step(
        &mut self,
        stamp_ns: u64,
        marks: Option<&PointScan>,
        lines: Option<&LineScan>,
        truth: &ObservationTruth,
    ) -> StepLog {
        let before = sigmas(&self.slam);
        let mut outcomes = Vec::new();
        let mut assoc = Vec::new();
        if let Some(marks) = marks {
            let o = self.slam.observe_points(marks);
            let d2 = self.slam.last_d2().to_vec();
            for (k, (out, t)) in o.iter().zip(pad(&truth.marks, o.len())).enumerate() {
                score(&mut self.rec, out, &t);
                assoc.push(association("mark", k, out, d2.get(k).copied().flatten()));
                outcomes.push((*out, t));
            }
        }
        if let Some(lines) = lines {
            let o = self.slam.observe_lines(lines);
            let d2 = self.slam.last_d2().to_vec();
            for (k, (out, t)) in o.iter().zip(pad(&truth.lines, o.len())).enumerate() {
                if let Some(name) = &t {
                    *self.rec.line_sightings.entry(name.clone()).or_insert(0) += 1;
                }
                score(&mut self.rec, out, &t);
                assoc.push(association("line", k, out, d2.get(k).copied().flatten()));
                outcomes.push((*out, t));
            }
        }
        self.rec.removed.extend(self.slam.take_removed());
        self.rec.fused.extend(self.slam.take_fused());
        let after = sigmas(&self.slam);
        let nis: Vec<f64> = outcomes
            .iter()
            .filter_map(|(o, _)| match o {
                Outcome::Updated { nis, .. } => Some(*nis),
                _ => None,
            })
            .collect();
        self.rec.steps.push(SlamStep {
            stamp_ns,
            robot_sigma_before: before.0,
            robot_sigma_after: after.0,
            feature_sigma_before: before.1,
            feature_sigma_after: after.1,
            outcomes,
        });
        let pose = self.slam.pose();
        let p = self.slam.ekf().pose_covariance();
        // NEES of the pose against the truth (3 dof); none while P is still singular (the start).
        let e = nalgebra::Vector3::new(
            pose.x - self.last_truth.x,
            pose.y - self.last_truth.y,
            wrap_angle(pose.theta - self.last_truth.theta),
        );
        if let Some(inv) = p.try_inverse()
            && p.determinant() > 1e-30
        {
            self.rec.nees.push((e.transpose() * inv * e)[(0, 0)]);
        }
        StepLog {
            stamp_ns,
            pose,
            pose_covariance: [
                [p[(0, 0)], p[(0, 1)], p[(0, 2)]],
                [p[(1, 0)], p[(1, 1)], p[(1, 2)]],
                [p[(2, 0)], p[(2, 1)], p[(2, 2)]],
            ],
            features: self.features(),
            associations: assoc,
            metrics: StepMetrics {
                position_error: pose.distance(&self.last_truth),
                heading_error: wrap_angle(pose.theta - self.last_truth.theta),
                robot_sigma: after.0,
                nis: (!nis.is_empty()).then(|| nis.iter().sum::<f64>() / nis.len() as f64),
                map_size: self.slam.ekf().features().len(),
            },
        }
    }

    fn features(&self) -> Vec<FeatureLog> {
        let ekf = self.slam.ekf();
        ekf.features()
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let m = ekf.feature(i);
                let c = ekf.feature_covariance(i);
                let min = match f.kind {
                    FeatureKind::Point => self.cfg.min_observations,
                    FeatureKind::Line => self.cfg.line_min_observations,
                };
                FeatureLog {
                    uid: f.uid,
                    kind: match f.kind {
                        FeatureKind::Point => "point",
                        FeatureKind::Line => "line",
                    }
                    .into(),
                    mean: [m.x, m.y],
                    covariance: [[c[(0, 0)], c[(0, 1)]], [c[(1, 0)], c[(1, 1)]]],
                    observations: f.observations,
                    confirmed: f.observations >= min.max(1),
                    label: f.label.clone(),
                    extent: f.extent,
                }
            })
            .collect()
    }

    /// Ends the run: the final map into the record.
    pub fn finish(mut self) -> SlamRecord {
        let ekf = self.slam.ekf();
        let rec = &mut self.rec;
        rec.final_map = ekf
            .features()
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let m = ekf.feature(i);
                let c = ekf.feature_covariance(i);
                MappedFeature {
                    uid: f.uid,
                    kind: f.kind,
                    mean: [m.x, m.y],
                    extent: f.extent,
                    covariance: [[c[(0, 0)], c[(0, 1)]], [c[(1, 0)], c[(1, 1)]]],
                    label: f.label.clone(),
                    truth: match f.kind {
                        // Localization's map lines are the true lines themselves.
                        FeatureKind::Line if f.label.is_some() => f.label.clone(),
                        _ => rec.feature_truth.get(&f.uid).cloned().flatten(),
                    },
                    observations: f.observations,
                }
            })
            .collect();
        let p = ekf.pose_covariance();
        rec.final_pose_covariance = [[p[(0, 0)], p[(0, 1)]], [p[(1, 0)], p[(1, 1)]]];
        self.rec
    }
}

/// `truth` padded with unknowns to `n` entries (a log without truth still replays).
fn pad(truth: &[Option<String>], n: usize) -> Vec<Option<String>> {
    (0..n).map(|k| truth.get(k).cloned().flatten()).collect()
}

fn association(kind: &str, index: usize, o: &Outcome, d2: Option<f64>) -> AssociationLog {
    let outcome = match *o {
        Outcome::Updated { .. } => "updated",
        Outcome::Counted { .. } => "counted",
        Outcome::New { .. } => "new",
        Outcome::Ambiguous => "dropped",
    };
    AssociationLog {
        observation: kind.into(),
        index,
        outcome: outcome.into(),
        feature: o.feature(),
        d2,
    }
}

/// Robot position σ and every feature's σ (points: position; lines: ρ), by uid.
fn sigmas(slam: &Slam) -> (f64, Vec<(u64, f64)>) {
    let ekf = slam.ekf();
    let p = ekf.pose_covariance();
    let robot = sigma_major(&p.fixed_view::<2, 2>(0, 0).into_owned());
    let features = ekf
        .features()
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let c = ekf.feature_covariance(i);
            let sigma = match f.kind {
                FeatureKind::Point => sigma_major(&c),
                FeatureKind::Line => c[(0, 0)].max(0.0).sqrt(),
            };
            (f.uid, sigma)
        })
        .collect();
    (robot, features)
}

fn score(rec: &mut SlamRecord, o: &Outcome, truth: &Option<String>) {
    match *o {
        Outcome::New { feature } => {
            rec.feature_truth.insert(feature, truth.clone());
        }
        Outcome::Updated { feature, nis } => {
            rec.nis.push(nis);
            tally(rec, feature, truth);
        }
        Outcome::Counted { feature } => tally(rec, feature, truth),
        Outcome::Ambiguous => rec.ambiguous += 1,
    }
}

fn tally(rec: &mut SlamRecord, feature: u64, truth: &Option<String>) {
    // Localization's map lines carry their true name as the uid's label.
    let expected = rec.feature_truth.get(&feature).cloned().flatten();
    if expected.is_some() && expected == *truth {
        rec.right_associations += 1;
    } else if truth.is_none() || expected.is_none() {
        // Unscorable: a segment across several walls, or a feature of unknown origin.
    } else {
        rec.wrong_associations += 1;
    }
}
