//! Scoring a SLAM run against the simulator's ground truth: trajectory error (ATE), map error,
//! data association, innovation statistics, and the uncertainties the lecture plots.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::geometry::{Pose2, wrap_angle};
use crate::slam::Outcome;

/// Everything a SLAM run records for scoring. Paths are sampled at every encoder reading.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SlamRecord {
    pub stamps_ns: Vec<u64>,
    pub truth: Vec<Pose2>,
    pub odometry: Vec<Pose2>,
    pub slam: Vec<Pose2>,
    /// One per scan, in order.
    pub steps: Vec<SlamStep>,
    /// NIS of every observation used in an update (2 degrees of freedom each).
    pub nis: Vec<f64>,
    /// The true identity (simulator geom name) of the observation that created each feature.
    pub feature_truth: Vec<Option<String>>,
    /// The true position of every mark a detection ever came from.
    pub true_marks: BTreeMap<String, [f64; 2]>,
    /// The map at the end: one entry per feature.
    pub final_map: Vec<MappedFeature>,
    /// The robot's final position covariance (x, y).
    pub final_pose_covariance: [[f64; 2]; 2],
    /// Observations associated with a feature created from another true mark.
    pub wrong_associations: usize,
    /// Observations associated with the feature of their own true mark.
    pub right_associations: usize,
    /// Observations dropped as ambiguous.
    pub ambiguous: usize,
}

/// One SLAM step (one scan): uncertainties before (after prediction) and after its updates.
#[derive(Debug, Clone, PartialEq)]
pub struct SlamStep {
    pub stamp_ns: u64,
    /// Robot position σ (√ of the largest eigenvalue of the x, y block), m.
    pub robot_sigma_before: f64,
    pub robot_sigma_after: f64,
    /// Every feature's position σ, indexed by feature, before (features of earlier steps only)
    /// and after this step's updates.
    pub feature_sigma_before: Vec<f64>,
    pub feature_sigma_after: Vec<f64>,
    /// What each detection of the scan became, with its true identity.
    pub outcomes: Vec<(Outcome, Option<String>)>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MappedFeature {
    pub mean: [f64; 2],
    pub covariance: [[f64; 2]; 2],
    /// The label the estimator gave it (known correspondence) or none.
    pub label: Option<String>,
    /// The true mark it was created from.
    pub truth: Option<String>,
    pub observations: u32,
}

/// Root-mean-square position error of `estimate` against `truth`, m. Both start in the same
/// frame (the SLAM map's frame is the start pose), so no alignment is applied.
pub fn ate_rmse(estimate: &[Pose2], truth: &[Pose2]) -> f64 {
    assert_eq!(
        estimate.len(),
        truth.len(),
        "paths must be sampled together"
    );
    if truth.is_empty() {
        return 0.0;
    }
    let sum: f64 = estimate
        .iter()
        .zip(truth)
        .map(|(e, t)| e.distance(t).powi(2))
        .sum();
    (sum / truth.len() as f64).sqrt()
}

impl SlamRecord {
    pub fn slam_ate(&self) -> f64 {
        ate_rmse(&self.slam, &self.truth)
    }

    pub fn odometry_ate(&self) -> f64 {
        ate_rmse(&self.odometry, &self.truth)
    }

    /// Final SLAM pose error: position (m) and heading (rad).
    pub fn final_error(&self) -> (f64, f64) {
        match (self.slam.last(), self.truth.last()) {
            (Some(e), Some(t)) => (e.distance(t), wrap_angle(e.theta - t.theta)),
            _ => (0.0, 0.0),
        }
    }

    /// How many features were created for each true mark.
    pub fn features_per_mark(&self) -> BTreeMap<String, usize> {
        let mut out = BTreeMap::new();
        for t in self.feature_truth.iter().flatten() {
            *out.entry(t.clone()).or_insert(0) += 1;
        }
        out
    }

    /// True marks mapped more than once.
    pub fn duplicates(&self) -> usize {
        self.features_per_mark()
            .values()
            .filter(|&&n| n > 1)
            .count()
    }

    /// Distance of each feature from its true mark, m.
    pub fn map_errors(&self) -> Vec<f64> {
        self.final_map
            .iter()
            .filter_map(|f| {
                let t = self.true_marks.get(f.truth.as_ref()?)?;
                Some((f.mean[0] - t[0]).hypot(f.mean[1] - t[1]))
            })
            .collect()
    }

    pub fn mean_map_error(&self) -> f64 {
        let e = self.map_errors();
        if e.is_empty() {
            0.0
        } else {
            e.iter().sum::<f64>() / e.len() as f64
        }
    }

    pub fn mean_nis(&self) -> f64 {
        if self.nis.is_empty() {
            0.0
        } else {
            self.nis.iter().sum::<f64>() / self.nis.len() as f64
        }
    }

    /// The per-step uncertainties as CSV: time, robot σ, then one column per feature (its true
    /// mark's name, or `feature_i`), empty before the feature exists.
    pub fn sigma_csv(&self) -> String {
        let mut out = String::from("t_s,robot_sigma_m");
        for (i, t) in self.feature_truth.iter().enumerate() {
            let name = self
                .final_map
                .get(i)
                .and_then(|f| f.label.clone())
                .or_else(|| t.clone())
                .unwrap_or_else(|| format!("feature_{i}"));
            let _ = write!(out, ",{name}_sigma_m");
        }
        out.push('\n');
        for s in &self.steps {
            let _ = write!(
                out,
                "{:.3},{:.6}",
                s.stamp_ns as f64 * 1e-9,
                s.robot_sigma_after
            );
            for i in 0..self.feature_truth.len() {
                match s.feature_sigma_after.get(i) {
                    Some(v) => {
                        let _ = write!(out, ",{v:.6}");
                    }
                    None => out.push(','),
                }
            }
            out.push('\n');
        }
        out
    }
}

impl std::fmt::Display for SlamRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (pos, head) = self.final_error();
        let (slam_ate, odo_ate) = (self.slam_ate(), self.odometry_ate());
        writeln!(
            f,
            "SLAM final error     {pos:.3} m, {:.2}°",
            head.to_degrees()
        )?;
        writeln!(
            f,
            "ATE RMSE             SLAM {slam_ate:.3} m, odometry {odo_ate:.3} m (ratio {:.2})",
            slam_ate / odo_ate.max(1e-12)
        )?;
        writeln!(
            f,
            "marks mapped         {} ({} true marks seen, {} mapped twice or more)",
            self.final_map.len(),
            self.true_marks.len(),
            self.duplicates()
        )?;
        writeln!(f, "mean map error       {:.3} m", self.mean_map_error())?;
        writeln!(
            f,
            "associations         {} right, {} wrong, {} ambiguous dropped",
            self.right_associations, self.wrong_associations, self.ambiguous
        )?;
        write!(
            f,
            "mean NIS             {:.2} over {} updates (2 dof: expected 2)",
            self.mean_nis(),
            self.nis.len()
        )
    }
}
