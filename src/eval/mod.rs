//! Scoring a run against the simulator's ground truth: trajectory error (ATE), map error,
//! data association against the true identities, innovation statistics, and the uncertainties
//! the lecture plots. Everything here reads a [`Record`] (a mission's or a replay's); nothing
//! needs the simulator.

pub mod consistency;
pub mod maps;
pub mod monte_carlo;
pub mod sweep;
pub mod tum;

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use crate::estimate::FeatureEstimate;
use crate::geometry::{FeatureKind, Pose2, wrap_angle};
use crate::msg::Outcome;
use crate::run::{Record, Summary};
use crate::truth::TrueLine;
use serde::{Deserialize, Serialize};

/// How a run's observations were associated, scored against their true identities.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AssociationScore {
    /// Observations associated with the feature of their own true mark or line.
    pub right: usize,
    /// Observations associated with a feature created from another true mark or line.
    pub wrong: usize,
    /// Observations dropped (ambiguous, or an update refused).
    pub dropped: usize,
    /// Dropped observations whose true mark or line had a confirmed feature at the time.
    pub missed: usize,
    /// Observations that started a new feature although their true mark or line had one.
    pub duplicates: usize,
}

impl AssociationScore {
    /// Of the observations associated with a feature, the fraction associated with their own
    /// (1 when none were): `right / (right + wrong)`.
    pub fn precision(&self) -> f64 {
        let n = self.right + self.wrong;
        if n == 0 {
            1.0
        } else {
            self.right as f64 / n as f64
        }
    }

    /// Of the observations whose true mark or line had a confirmed feature, the fraction
    /// associated with it (1 when none had): `right / (right + wrong + missed)`.
    pub fn recall(&self) -> f64 {
        let n = self.right + self.wrong + self.missed;
        if n == 0 {
            1.0
        } else {
            self.right as f64 / n as f64
        }
    }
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

/// The relative pose error over a travelled distance, as `evo_rpe` computes it (evo 1.38.1,
/// `evo_rpe tum truth.tum est.tum --delta Δ --delta_unit m --pairs_from_reference`, consecutive
/// pairs).
///
/// Pairs: the first pose's index is kept; walking the true path from there, the distance
/// travelled is summed pose to pose, and each time it reaches `Δ` the pose's index is kept and
/// the sum restarts. Consecutive kept indices `(i, j)` make the pairs. For each pair, with `Q`
/// the true and `P` the estimated poses,
///
/// ```text
/// Eᵢ = (Qᵢ⁻¹ Qⱼ)⁻¹ (Pᵢ⁻¹ Pⱼ),   tᵢ = ‖trans(Eᵢ)‖,   rᵢ = |angle(Eᵢ)|
/// ```
///
/// and the RPE is the RMSE of `tᵢ` (m) and of `rᵢ` (rad) over the pairs. None when the path is
/// shorter than `Δ` (no pair).
///
/// ```
/// use mjslam::{eval::rpe, geometry::Pose2};
/// // 3 m straight ahead in 0.5 m steps; the estimate stretches every step by 10%.
/// let truth: Vec<Pose2> = (0..7).map(|i| Pose2::new(0.5 * i as f64, 0.0, 0.0)).collect();
/// let est: Vec<Pose2> = truth.iter().map(|p| Pose2::new(1.1 * p.x, 0.0, 0.0)).collect();
/// let e = rpe(&est, &truth, 1.0).unwrap();
/// assert_eq!(e.pairs, 3); // (0, 2), (2, 4), (4, 6)
/// assert!((e.translation - 0.1).abs() < 1e-12 && e.rotation == 0.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rpe {
    /// Δ, m.
    pub delta: f64,
    pub pairs: usize,
    /// RMSE of the relative translation error, m.
    pub translation: f64,
    /// RMSE of the relative rotation error, rad.
    pub rotation: f64,
}

/// The RPE of `estimate` against `truth` (sampled together) over `delta` m of true path; see
/// [`Rpe`].
pub fn rpe(estimate: &[Pose2], truth: &[Pose2], delta: f64) -> Option<Rpe> {
    assert_eq!(
        estimate.len(),
        truth.len(),
        "paths must be sampled together"
    );
    let mut ids = vec![0];
    let mut path = 0.0;
    let mut previous = truth.first()?;
    for (i, q) in truth.iter().enumerate().skip(1) {
        path += q.distance(previous);
        previous = q;
        if path >= delta {
            ids.push(i);
            path = 0.0;
        }
    }
    let relative = |a: &Pose2, b: &Pose2| a.inverse().0.oplus(b);
    let (mut t2, mut r2) = (0.0, 0.0);
    for w in ids.windows(2) {
        let (i, j) = (w[0], w[1]);
        let e = relative(
            &relative(&truth[i], &truth[j]),
            &relative(&estimate[i], &estimate[j]),
        );
        t2 += e.x * e.x + e.y * e.y;
        r2 += e.theta * e.theta;
    }
    let pairs = ids.len().checked_sub(1).filter(|&n| n > 0)?;
    Some(Rpe {
        delta,
        pairs,
        translation: (t2 / pairs as f64).sqrt(),
        rotation: (r2 / pairs as f64).sqrt(),
    })
}

impl Record {
    /// Every observation of step `k` with what became of it and its true identity.
    pub fn outcomes(&self, k: usize) -> Vec<(Outcome, Option<String>)> {
        let truth = self.observation_truth.get(k);
        self.steps[k]
            .associations
            .iter()
            .map(|a| {
                let t = truth.and_then(|t| match a.kind {
                    FeatureKind::Point => t.marks.get(a.index),
                    FeatureKind::Line => t.lines.get(a.index),
                });
                (a.outcome, t.cloned().flatten())
            })
            .collect()
    }

    /// The true identity of the observation that created each feature, by feature uid.
    pub fn feature_truth(&self) -> BTreeMap<u64, Option<String>> {
        let mut out = BTreeMap::new();
        for k in 0..self.steps.len() {
            for (o, t) in self.outcomes(k) {
                if let Outcome::New { feature } = o {
                    out.insert(feature, t);
                }
            }
        }
        out
    }

    /// The true mark or line a feature stands for: the truth of the observation that created
    /// it, or, for localization's map lines, their own (true) label.
    fn truth_of(
        &self,
        f: &FeatureEstimate,
        created: &BTreeMap<u64, Option<String>>,
    ) -> Option<String> {
        self.truth_of_uid(f.uid, created)
    }

    /// [`Self::truth_of`] by uid (the feature's kind and label from the record).
    fn truth_of_uid(&self, uid: u64, created: &BTreeMap<u64, Option<String>>) -> Option<String> {
        match self.feature_kinds.get(&uid) {
            Some((FeatureKind::Line, Some(label))) => Some(label.clone()),
            _ => created.get(&uid).cloned().flatten(),
        }
    }

    /// Right, wrong and dropped associations: an observation used (or counted) for a feature
    /// is right when the feature was created from an observation of the same true mark or
    /// line, wrong when from another; unscorable when either truth is unknown (a segment
    /// across several walls, a feature of unknown origin).
    pub fn association_score(&self) -> AssociationScore {
        let created = self.feature_truth();
        let mut score = AssociationScore::default();
        let mut membership = 0usize;
        for k in 0..self.steps.len() {
            // The map before this step's observations (after step k − 1), by true identity:
            // confirmed or not.
            while membership + 1 < self.memberships.len() && self.memberships[membership + 1].0 < k
            {
                membership += 1;
            }
            let members: &[(u64, bool)] = match self.memberships.get(membership) {
                Some((j, m)) if *j < k => m,
                _ => &[],
            };
            let before: BTreeMap<String, bool> = members
                .iter()
                .filter_map(|&(uid, c)| Some((self.truth_of_uid(uid, &created)?, c)))
                .fold(BTreeMap::new(), |mut m, (t, c)| {
                    *m.entry(t).or_insert(false) |= c;
                    m
                });
            for (o, t) in self.outcomes(k) {
                let had = t.as_ref().and_then(|t| before.get(t).copied());
                match o {
                    Outcome::Dropped | Outcome::Rejected { .. } if had == Some(true) => {
                        score.missed += 1;
                    }
                    Outcome::New { .. } if had.is_some() => score.duplicates += 1,
                    _ => {}
                }
                match o {
                    Outcome::Updated { feature, .. } | Outcome::Counted { feature } => {
                        let expected = created.get(&feature).cloned().flatten();
                        match (expected, t) {
                            (Some(e), Some(t)) if e == t => score.right += 1,
                            (Some(_), Some(_)) => score.wrong += 1,
                            _ => {}
                        }
                    }
                    Outcome::Dropped | Outcome::Rejected { .. } => score.dropped += 1,
                    Outcome::New { .. } => {}
                }
            }
        }
        score
    }

    /// Features of the final map that stand for no true mark or line.
    pub fn spurious_features(&self) -> usize {
        let created = self.feature_truth();
        self.final_map()
            .iter()
            .filter(|f| self.truth_of(f, &created).is_none())
            .count()
    }

    /// Observations associated with the feature of their own true mark or line.
    pub fn right_associations(&self) -> usize {
        self.association_score().right
    }

    /// Observations associated with a feature created from another true mark or line.
    pub fn wrong_associations(&self) -> usize {
        self.association_score().wrong
    }

    /// NIS of every observation used in an update (2 degrees of freedom each), in order.
    pub fn nis(&self) -> Vec<f64> {
        self.steps
            .iter()
            .flat_map(|s| &s.associations)
            .filter_map(|a| match a.outcome {
                Outcome::Updated { nis, .. } => Some(nis),
                _ => None,
            })
            .collect()
    }

    /// NIS of every update with an observation of `kind` (2 degrees of freedom each), in order.
    pub fn nis_of(&self, kind: FeatureKind) -> Vec<f64> {
        self.steps
            .iter()
            .flat_map(|s| &s.associations)
            .filter(|a| a.kind == kind)
            .filter_map(|a| match a.outcome {
                Outcome::Updated { nis, .. } => Some(nis),
                _ => None,
            })
            .collect()
    }

    /// NEES of every confirmed feature of `kind` of the final map that has a true counterpart,
    /// against it (2 degrees of freedom each): `eᵀ Σ⁻¹ e` with `e` the estimate minus the truth
    /// (points: x, y; lines: ρ, φ wrapped) and `Σ` the feature's marginal covariance. Features
    /// whose covariance is not positive definite are left out.
    pub fn landmark_nees(&self, kind: FeatureKind) -> Vec<f64> {
        let created = self.feature_truth();
        self.final_map()
            .iter()
            .filter(|f| f.kind == kind && f.confirmed)
            .filter_map(|f| {
                let name = self.truth_of(f, &created)?;
                let e = match kind {
                    FeatureKind::Point => {
                        let t = self.true_map.marks.get(&name)?;
                        nalgebra::Vector2::new(f.mean[0] - t[0], f.mean[1] - t[1])
                    }
                    FeatureKind::Line => {
                        let t = self.true_map.lines.iter().find(|l| l.name == name)?;
                        nalgebra::Vector2::new(f.mean[0] - t.rho, wrap_angle(f.mean[1] - t.phi))
                    }
                };
                let inv = crate::geometry::mat2(&f.covariance).cholesky()?.inverse();
                Some((e.transpose() * inv * e)[(0, 0)])
            })
            .collect()
    }

    /// The SLAM path's RPE over `delta` m (see [`rpe`]).
    pub fn slam_rpe(&self, delta: f64) -> Option<Rpe> {
        rpe(&self.slam, &self.truth, delta)
    }

    /// Mean line error of the final map's line features with a true line: (|Δρ| m, |Δφ| rad);
    /// none without such features.
    pub fn mean_line_error(&self) -> Option<(f64, f64)> {
        let errs = self.line_errors();
        let n = errs.len() as f64;
        (!errs.is_empty()).then(|| {
            (
                errs.iter().map(|e| e.1).sum::<f64>() / n,
                errs.iter().map(|e| e.2).sum::<f64>() / n,
            )
        })
    }

    /// How many line observations came from each true line.
    pub fn line_sightings(&self) -> BTreeMap<String, usize> {
        let mut out = BTreeMap::new();
        for t in self
            .observation_truth
            .iter()
            .flat_map(|t| t.lines.iter().flatten())
        {
            *out.entry(t.clone()).or_insert(0) += 1;
        }
        out
    }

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
        let created = self.feature_truth();
        let mut out = BTreeMap::new();
        for f in self.final_map().iter().filter(|f| f.kind == kind) {
            if let Some(t) = self.truth_of(f, &created) {
                *out.entry(t).or_insert(0) += 1;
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
        let created = self.feature_truth();
        self.final_map()
            .iter()
            .filter(|f| f.kind == FeatureKind::Point)
            .filter_map(|f| {
                let t = self.true_map.marks.get(&self.truth_of(f, &created)?)?;
                Some((f.mean[0] - t[0]).hypot(f.mean[1] - t[1]))
            })
            .collect()
    }

    /// Each line feature with a true line: (true line, |Δρ| m, |Δφ| rad).
    pub fn line_errors(&self) -> Vec<(String, f64, f64)> {
        let created = self.feature_truth();
        self.final_map()
            .iter()
            .filter(|f| f.kind == FeatureKind::Line)
            .filter_map(|f| {
                let name = self.truth_of(f, &created)?;
                let t = self.true_map.lines.iter().find(|l| l.name == name)?;
                Some((
                    name,
                    (f.mean[0] - t.rho).abs(),
                    wrap_angle(f.mean[1] - t.phi).abs(),
                ))
            })
            .collect()
    }

    /// The true line each line feature is nearest to within 10 cm and 3°, if any.
    pub fn nearest_true_lines(&self) -> Vec<(u64, Option<String>)> {
        self.final_map()
            .iter()
            .filter(|f| f.kind == FeatureKind::Line)
            .map(|f| {
                let best = self
                    .true_map
                    .lines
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
        let mut seen = BTreeSet::new();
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
        let sightings = self.line_sightings();
        self.true_map
            .lines
            .iter()
            .filter(|l| l.longest_face() > min_length)
            .filter(|l| sightings.get(&l.name).copied().unwrap_or(0) >= min_sightings)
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
        mean(&self.nis())
    }

    /// The mean NIS a consistent filter gives over this run's updates when some kind's updates
    /// were gated ([`Record::nis_gates`]; the gated kinds' truncated χ² means weighted by their
    /// update counts); none when no update was gated.
    pub fn expected_nis(&self) -> Option<f64> {
        if self.nis_gates.is_empty() {
            return None;
        }
        let (mut sum, mut n) = (0.0, 0usize);
        for kind in [FeatureKind::Point, FeatureKind::Line] {
            let count = self.nis_of(kind).len();
            let expected = self
                .nis_gates
                .get(&kind)
                .map_or(2.0, |&g| consistency::gated_moments(2, g).0);
            sum += expected * count as f64;
            n += count;
        }
        (n > 0).then(|| sum / n as f64)
    }

    /// Mean pose NEES over the steps (3 dof: 3 expected of a consistent filter).
    pub fn mean_nees(&self) -> f64 {
        mean(&self.nees)
    }

    /// The per-step uncertainties as CSV: time, robot σ, then one column per feature of the
    /// final map in order of creation (its label, true name, or `feature_<uid>`; points: position
    /// σ, lines: ρ σ), empty before the feature exists.
    pub fn sigma_csv(&self) -> String {
        let created = self.feature_truth();
        let map = self.final_map();
        let mut out = String::from("t_s,robot_sigma_m");
        for f in map {
            let name = f
                .label
                .clone()
                .or_else(|| self.truth_of(f, &created))
                .unwrap_or_else(|| format!("feature_{}", f.uid));
            let _ = write!(out, ",{name}_sigma_m");
        }
        out.push('\n');
        for (s, sigmas) in self.steps.iter().zip(&self.sigmas) {
            let _ = write!(
                out,
                "{:.3},{:.6}",
                s.stamp_ns as f64 * 1e-9,
                s.metrics.robot_sigma
            );
            for f in map {
                match sigmas.iter().find(|g| g.0 == f.uid) {
                    Some(g) => {
                        let _ = write!(out, ",{:.6}", g.1);
                    }
                    None => out.push(','),
                }
            }
            out.push('\n');
        }
        out
    }
}

impl std::fmt::Display for Record {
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
        let count = |kind| self.final_map().iter().filter(|f| f.kind == kind).count();
        let (points, lines) = (count(FeatureKind::Point), count(FeatureKind::Line));
        if points > 0 {
            writeln!(
                f,
                "marks mapped         {points} ({} true marks, {} mapped twice or more)",
                self.true_map.marks.len(),
                self.duplicates()
            )?;
            writeln!(f, "mean map error       {:.3} m", self.mean_map_error())?;
        }
        if lines > 0 {
            writeln!(
                f,
                "lines mapped         {lines} ({} spurious, {} true lines over 1 m seen)",
                self.spurious_lines(),
                self.seen_lines(1.0, 10).len()
            )?;
            match self.mean_line_error() {
                Some((rho, phi)) => writeln!(
                    f,
                    "mean line error      ρ {rho:.3} m, φ {:.2}°",
                    phi.to_degrees()
                )?,
                None => writeln!(f, "mean line error      none of the lines has a true line")?,
            }
        }
        for delta in [1.0, 5.0] {
            if let Some(e) = self.slam_rpe(delta) {
                writeln!(
                    f,
                    "RPE over {delta} m       {:.4} m, {:.3}° ({} pairs)",
                    e.translation,
                    e.rotation.to_degrees(),
                    e.pairs
                )?;
            }
        }
        let score = self.association_score();
        writeln!(
            f,
            "associations         {} right, {} wrong, {} dropped",
            score.right, score.wrong, score.dropped
        )?;
        writeln!(
            f,
            "mean NIS             {:.2} over {} updates (2 dof: expected {})",
            self.mean_nis(),
            self.nis().len(),
            self.expected_nis()
                .map_or("2".to_owned(), |e| format!("{e:.2} under the gates")),
        )?;
        write!(
            f,
            "mean pose NEES       {:.2} over {} steps (3 dof: expected 3)",
            self.mean_nees(),
            self.nees.len()
        )
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "distance driven      {:.2} m", self.end.distance)?;
        writeln!(
            f,
            "sim time             {:.1} s ({} steps)",
            self.end.sim_time, self.end.steps
        )?;
        writeln!(f, "wall time            {:.2} s", self.wall_time)?;
        writeln!(f, "real-time factor     {:.1}x", self.real_time_factor())?;
        writeln!(
            f,
            "waypoints reached    {}{}",
            self.end.waypoints_reached,
            if self.end.route_done {
                " (route done)"
            } else {
                " (route not finished)"
            }
        )?;
        writeln!(
            f,
            "odometry final error {:.3} m, {:.2}°",
            self.odometry_position_error(),
            self.odometry_heading_error().to_degrees()
        )?;
        writeln!(
            f,
            "max chassis tilt     {:.2}°",
            self.end.max_tilt.to_degrees()
        )?;
        if self.end.warnings.is_empty() {
            write!(f, "MuJoCo warnings      none")?;
        } else {
            let w: Vec<String> = self
                .end
                .warnings
                .iter()
                .map(|(k, n)| format!("{k} ×{n}"))
                .collect();
            write!(f, "MuJoCo warnings      {}", w.join(", "))?;
        }
        if let Some(slam) = &self.slam {
            write!(f, "\n{slam}")?;
            if !self.step_time.is_empty() {
                let per: Vec<String> = self
                    .step_time
                    .iter()
                    .map(|t| {
                        format!(
                            "{}–{}: {:.3} ms",
                            t.from,
                            t.from + 99,
                            1e3 * t.seconds / t.steps.max(1) as f64
                        )
                    })
                    .collect();
                write!(f, "\nSLAM step time       by map size: {}", per.join(", "))?;
            }
        }
        Ok(())
    }
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}
