//! Scoring a SLAM run against the simulator's ground truth: trajectory error (ATE), map error,
//! data association, innovation statistics, and the uncertainties the lecture plots.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::geometry::{Pose2, wrap_angle};
use crate::sim::WallFace;
use crate::slam::{FeatureKind, Outcome};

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
    /// NEES of the pose against the truth after every SLAM step (3 degrees of freedom).
    pub nees: Vec<f64>,
    /// The true identity (simulator geom name for marks, true line name for lines) of the
    /// observation that created each feature, by feature uid.
    pub feature_truth: BTreeMap<u64, Option<String>>,
    /// Uids of unconfirmed features the estimator dropped.
    pub removed: Vec<u64>,
    /// `(fused, into)` uids of duplicate features the estimator fused.
    pub fused: Vec<(u64, u64)>,
    /// The true position of every mark (pole) of the world.
    pub true_marks: BTreeMap<String, [f64; 2]>,
    /// Every true line of the world.
    pub true_lines: Vec<TrueLine>,
    /// How many line observations came from each true line.
    pub line_sightings: BTreeMap<String, usize>,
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
    /// Every feature's σ (`(uid, σ)`; for points the position's, for lines the ρ's), before
    /// (features of earlier steps only) and after this step's updates.
    pub feature_sigma_before: Vec<(u64, f64)>,
    pub feature_sigma_after: Vec<(u64, f64)>,
    /// What each detection of the scan became, with its true identity.
    pub outcomes: Vec<(Outcome, Option<String>)>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MappedFeature {
    pub uid: u64,
    pub kind: FeatureKind,
    /// Point `(x, y)` or line `(ρ, φ)`.
    pub mean: [f64; 2],
    /// Lines: the span seen along the line (coordinates along `(−sin φ, cos φ)`).
    pub extent: Option<[f64; 2]>,
    pub covariance: [[f64; 2]; 2],
    /// The label the estimator gave it (known correspondence) or none.
    pub label: Option<String>,
    /// The true mark it was created from.
    pub truth: Option<String>,
    pub observations: u32,
}

/// A line of the true map: collinear box faces with the same outward normal, grouped (one
/// infinite line, as the estimator sees it).
#[derive(Debug, Clone, PartialEq)]
pub struct TrueLine {
    /// The first face's name, e.g. `wall_north.-y`.
    pub name: String,
    pub rho: f64,
    pub phi: f64,
    /// The faces on it.
    pub faces: Vec<WallFace>,
}

impl TrueLine {
    /// Length of the longest face on the line, m.
    pub fn longest_face(&self) -> f64 {
        self.faces.iter().map(WallFace::length).fold(0.0, f64::max)
    }

    /// The span of its faces along the line.
    pub fn extent(&self) -> [f64; 2] {
        let dir = [-self.phi.sin(), self.phi.cos()];
        let along = |p: [f64; 2]| p[0] * dir[0] + p[1] * dir[1];
        let ts: Vec<f64> = self
            .faces
            .iter()
            .flat_map(|f| [along(f.start), along(f.end)])
            .collect();
        [
            ts.iter().copied().fold(f64::INFINITY, f64::min),
            ts.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        ]
    }
}

/// Groups faces into true lines: same ρ within 5 mm and φ within 0.1°.
pub fn group_faces(faces: &[WallFace]) -> Vec<TrueLine> {
    let mut out: Vec<TrueLine> = Vec::new();
    for f in faces {
        match out.iter_mut().find(|l| {
            (l.rho - f.rho).abs() < 0.005 && wrap_angle(l.phi - f.phi).abs() < 0.1f64.to_radians()
        }) {
            Some(l) => l.faces.push(f.clone()),
            None => out.push(TrueLine {
                name: f.name.clone(),
                rho: f.rho,
                phi: f.phi,
                faces: vec![f.clone()],
            }),
        }
    }
    out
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

    /// How many point features of the final map stand for each true mark.
    pub fn features_per_mark(&self) -> BTreeMap<String, usize> {
        self.features_per_truth(FeatureKind::Point)
    }

    /// How many features of `kind` in the final map stand for each true mark or line.
    pub fn features_per_truth(&self, kind: FeatureKind) -> BTreeMap<String, usize> {
        let mut out = BTreeMap::new();
        for f in self.final_map.iter().filter(|f| f.kind == kind) {
            if let Some(t) = &f.truth {
                *out.entry(t.clone()).or_insert(0) += 1;
            }
        }
        out
    }

    /// True marks and lines mapped more than once.
    pub fn duplicates(&self) -> usize {
        let p = self.features_per_truth(FeatureKind::Point);
        let l = self.features_per_truth(FeatureKind::Line);
        p.values().chain(l.values()).filter(|&&n| n > 1).count()
    }

    /// Distance of each point feature from its true mark, m.
    pub fn map_errors(&self) -> Vec<f64> {
        self.final_map
            .iter()
            .filter(|f| f.kind == FeatureKind::Point)
            .filter_map(|f| {
                let t = self.true_marks.get(f.truth.as_ref()?)?;
                Some((f.mean[0] - t[0]).hypot(f.mean[1] - t[1]))
            })
            .collect()
    }

    /// Each line feature with a true line: (true line, |Δρ| m, |Δφ| rad).
    pub fn line_errors(&self) -> Vec<(String, f64, f64)> {
        self.final_map
            .iter()
            .filter(|f| f.kind == FeatureKind::Line)
            .filter_map(|f| {
                let name = f.truth.as_ref()?;
                let t = self.true_lines.iter().find(|l| &l.name == name)?;
                Some((
                    name.clone(),
                    (f.mean[0] - t.rho).abs(),
                    wrap_angle(f.mean[1] - t.phi).abs(),
                ))
            })
            .collect()
    }

    /// The true line each line feature is nearest to within 10 cm and 3°, if any.
    pub fn nearest_true_lines(&self) -> Vec<(u64, Option<String>)> {
        self.final_map
            .iter()
            .filter(|f| f.kind == FeatureKind::Line)
            .map(|f| {
                let best = self
                    .true_lines
                    .iter()
                    .map(|t| {
                        let dr = (f.mean[0] - t.rho).abs();
                        let dp = wrap_angle(f.mean[1] - t.phi).abs();
                        (t, dr, dp)
                    })
                    .filter(|&(_, dr, dp)| dr < 0.10 && dp < 3f64.to_radians())
                    .min_by(|a, b| (a.1 + a.2).total_cmp(&(b.1 + b.2)));
                (f.uid, best.map(|(t, ..)| t.name.clone()))
            })
            .collect()
    }

    /// The lab's "bad lines": line features that stand for no true line (none within 10 cm
    /// and 3°), plus every feature beyond the first that stands for the same true line.
    pub fn spurious_lines(&self) -> usize {
        let mut seen = std::collections::BTreeSet::new();
        self.nearest_true_lines()
            .into_iter()
            .filter(|(_, t)| match t {
                Some(name) => !seen.insert(name.clone()),
                None => true,
            })
            .count()
    }

    /// True lines with a face longer than `min_length` seen at least `min_sightings` times.
    pub fn seen_lines(&self, min_length: f64, min_sightings: usize) -> Vec<&TrueLine> {
        self.true_lines
            .iter()
            .filter(|l| l.longest_face() > min_length)
            .filter(|l| self.line_sightings.get(&l.name).copied().unwrap_or(0) >= min_sightings)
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

    /// The per-step uncertainties as CSV: time, robot σ, then one column per feature of the
    /// final map in order of creation (its label, true name, or `feature_<uid>`; points: position
    /// σ, lines: ρ σ), empty before the feature exists.
    pub fn sigma_csv(&self) -> String {
        let mut out = String::from("t_s,robot_sigma_m");
        for f in &self.final_map {
            let name = f
                .label
                .clone()
                .or_else(|| f.truth.clone())
                .unwrap_or_else(|| format!("feature_{}", f.uid));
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
            for f in &self.final_map {
                match s.feature_sigma_after.iter().find(|(u, _)| *u == f.uid) {
                    Some((_, v)) => {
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
        let points = self
            .final_map
            .iter()
            .filter(|f| f.kind == FeatureKind::Point)
            .count();
        let lines = self
            .final_map
            .iter()
            .filter(|f| f.kind == FeatureKind::Line)
            .count();
        if points > 0 {
            writeln!(
                f,
                "marks mapped         {points} ({} true marks, {} mapped twice or more)",
                self.true_marks.len(),
                self.duplicates()
            )?;
            writeln!(f, "mean map error       {:.3} m", self.mean_map_error())?;
        }
        if lines > 0 {
            let errs = self.line_errors();
            let n = errs.len().max(1) as f64;
            writeln!(
                f,
                "lines mapped         {lines} ({} spurious, {} true lines over 1 m seen)",
                self.spurious_lines(),
                self.seen_lines(1.0, 10).len()
            )?;
            writeln!(
                f,
                "mean line error      ρ {:.3} m, φ {:.2}°",
                errs.iter().map(|e| e.1).sum::<f64>() / n,
                (errs.iter().map(|e| e.2).sum::<f64>() / n).to_degrees()
            )?;
        }
        writeln!(
            f,
            "associations         {} right, {} wrong, {} ambiguous dropped",
            self.right_associations, self.wrong_associations, self.ambiguous
        )?;
        writeln!(
            f,
            "mean NIS             {:.2} over {} updates (2 dof: expected 2)",
            self.mean_nis(),
            self.nis.len()
        )?;
        let nees = if self.nees.is_empty() {
            0.0
        } else {
            self.nees.iter().sum::<f64>() / self.nees.len() as f64
        };
        write!(
            f,
            "mean pose NEES       {nees:.2} over {} steps (3 dof: expected 3)",
            self.nees.len()
        )
    }
}
