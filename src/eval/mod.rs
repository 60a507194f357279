//! Scoring a run against the simulator's ground truth: trajectory error (ATE), map error,
//! data association against the true identities, innovation statistics, and the uncertainties
//! the lecture plots. Everything here reads a [`Record`] (a mission's or a replay's); nothing
//! needs the simulator.

pub mod consistency;
pub mod maps;
pub mod monte_carlo;
pub mod paired;
pub mod sweep;
pub mod tum;

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

use crate::estimate::FeatureEstimate;
use crate::geometry::{FeatureKind, Pose2, wrap_angle};
use crate::msg::Outcome;
use crate::run::tally::{PathErrors, RelativeErrors};
use crate::run::{Record, Summary};
use crate::truth::TrueLine;
use serde::{Deserialize, Serialize};

pub use crate::run::tally::AssociationScore;

/// Root-mean-square position error of `estimate` against `truth`, m. Both start in the same
/// frame (the SLAM map's frame is the start pose), so no alignment is applied.
pub fn ate_rmse(estimate: &[Pose2], truth: &[Pose2]) -> f64 {
    assert_eq!(
        estimate.len(),
        truth.len(),
        "paths must be sampled together"
    );
    let mut errors = PathErrors::default();
    for (e, t) in estimate.iter().zip(truth) {
        errors.push(e, t);
    }
    errors.rmse()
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
    /// Pose pairs Δ apart along the true path that the errors are over.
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
    let mut errors = RelativeErrors::new(delta);
    for (e, t) in estimate.iter().zip(truth) {
        errors.push(e, t);
    }
    Rpe::of(&errors)
}

impl Rpe {
    /// The RPE a running tally has reached; none before its first pair.
    pub fn of(errors: &RelativeErrors) -> Option<Rpe> {
        errors.result().map(|(pairs, translation, rotation)| Rpe {
            delta: errors.delta(),
            pairs,
            translation,
            rotation,
        })
    }
}

impl Record {
    /// History: every observation of step `k` with what became of it and its true identity.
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
    pub fn feature_truth(&self) -> &BTreeMap<u64, Option<String>> {
        &self.associations.created
    }

    /// The true mark or line a feature stands for: the truth of the observation that created
    /// it, or, for localization's map lines, their own (true) label.
    fn truth_of(&self, f: &FeatureEstimate) -> Option<String> {
        self.associations.truth_of(f.uid, f.label.as_ref(), f.kind)
    }

    /// Right, wrong and dropped associations, scored step by step against the truth (see
    /// [`crate::run::tally::AssociationTally::step`]).
    pub fn association_score(&self) -> AssociationScore {
        self.associations.score
    }

    /// Features of the final map that stand for no true mark or line.
    pub fn spurious_features(&self) -> usize {
        self.final_map()
            .iter()
            .filter(|f| self.truth_of(f).is_none())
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

    /// History: NIS of every observation used in an update (2 degrees of freedom each), in
    /// order.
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

    /// History: NIS of every update with an observation of `kind` (2 degrees of freedom each),
    /// in order.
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
        self.final_map()
            .iter()
            .filter(|f| f.kind == kind && f.confirmed)
            .filter_map(|f| {
                let name = self.truth_of(f)?;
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

    /// The SLAM path's RPE over `delta` m (see [`rpe`]): 1 and 5 m are tallied as the run
    /// goes; other lengths need the history (none without it).
    pub fn slam_rpe(&self, delta: f64) -> Option<Rpe> {
        match self.rpe.iter().find(|r| r.delta() == delta) {
            Some(r) => Rpe::of(r),
            None => rpe(&self.slam, &self.truth, delta),
        }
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
    pub fn line_sightings(&self) -> &BTreeMap<String, usize> {
        &self.associations.line_sightings
    }

    /// The SLAM path's ATE over every encoder reading (see [`ate_rmse`]).
    pub fn slam_ate(&self) -> f64 {
        self.slam_errors.rmse()
    }

    /// ATE RMSE of dead reckoning (the odometry alone), m.
    pub fn odometry_ate(&self) -> f64 {
        self.odometry_errors.rmse()
    }

    /// Final SLAM pose error: position (m) and heading (rad).
    pub fn final_error(&self) -> (f64, f64) {
        match self.last {
            Some([t, _, e]) => (e.distance(&t), wrap_angle(e.theta - t.theta)),
            None => (0.0, 0.0),
        }
    }

    /// How many point features of the final map stand for each true mark.
    pub fn features_per_mark(&self) -> BTreeMap<String, usize> {
        self.features_per_truth(FeatureKind::Point)
    }

    /// How many features of `kind` in the final map stand for each true mark or line.
    pub fn features_per_truth(&self, kind: FeatureKind) -> BTreeMap<String, usize> {
        let mut out = BTreeMap::new();
        for f in self.final_map().iter().filter(|f| f.kind == kind) {
            if let Some(t) = self.truth_of(f) {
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
        self.final_map()
            .iter()
            .filter(|f| f.kind == FeatureKind::Point)
            .filter_map(|f| {
                let t = self.true_map.marks.get(&self.truth_of(f)?)?;
                Some((f.mean[0] - t[0]).hypot(f.mean[1] - t[1]))
            })
            .collect()
    }

    /// Each line feature with a true line: (true line, |Δρ| m, |Δφ| rad).
    pub fn line_errors(&self) -> Vec<(String, f64, f64)> {
        self.final_map()
            .iter()
            .filter(|f| f.kind == FeatureKind::Line)
            .filter_map(|f| {
                let name = self.truth_of(f)?;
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

    /// Mean distance of the mapped point features from their true marks, m ([`Self::map_errors`]; 0 without any).
    pub fn mean_map_error(&self) -> f64 {
        let e = self.map_errors();
        if e.is_empty() {
            0.0
        } else {
            e.iter().sum::<f64>() / e.len() as f64
        }
    }

    /// Mean NIS of the updates (2 dof each).
    pub fn mean_nis(&self) -> f64 {
        let (sum, n) = self
            .nis_tally
            .values()
            .fold((0.0, 0), |(s, n), m| (s + m.sum, n + m.count));
        if n == 0 { 0.0 } else { sum / n as f64 }
    }

    /// How many updates there were.
    pub fn updates(&self) -> u64 {
        self.nis_tally.values().map(|m| m.count).sum()
    }

    /// The mean NIS a consistent filter gives over this run's updates when some kind's updates
    /// were gated ([`Record::nis_gates`]; the gated kinds' truncated χ² means weighted by their
    /// update counts); none when no update was gated.
    pub fn expected_nis(&self) -> Option<f64> {
        if self.nis_gates.is_empty() {
            return None;
        }
        let (mut sum, mut n) = (0.0, 0u64);
        for kind in [FeatureKind::Point, FeatureKind::Line] {
            let count = self.nis_tally.get(&kind).map_or(0, |m| m.count);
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
        self.nees_tally.mean()
    }

    /// The per-step uncertainties as CSV: time, robot σ, then one column per feature of the
    /// final map in order of creation (its label, true name, or `feature_<uid>`; points: position
    /// σ, lines: ρ σ), empty before the feature exists. Every step of a run of up to
    /// [`crate::run::SIGMA_ROWS`] steps (and [`crate::run::SIGMA_ENTRIES`] values); of a longer
    /// one, every second, fourth… step, evenly.
    pub fn sigma_csv(&self) -> String {
        let map = self.final_map();
        let mut out = String::from("t_s,robot_sigma_m");
        for f in map {
            let name = f
                .label
                .clone()
                .or_else(|| self.truth_of(f))
                .unwrap_or_else(|| format!("feature_{}", f.uid));
            let _ = write!(out, ",{name}_sigma_m");
        }
        out.push('\n');
        for (stamp_ns, robot_sigma, sigmas) in self.sigma_sample.items() {
            let _ = write!(out, "{:.3},{robot_sigma:.6}", *stamp_ns as f64 * 1e-9);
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
    /// The run's scores; a score with no samples says so instead of printing a number.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (slam_ate, odo_ate) = (self.slam_ate(), self.odometry_ate());
        if !self.estimator.is_empty() || self.oracle {
            // The EKF's summaries stay as they were; another estimator is named (its rows are
            // still labelled SLAM: the estimate under test), and an oracle is flagged.
            let name = if self.estimator.is_empty() {
                "ekf"
            } else {
                &self.estimator
            };
            if self.oracle {
                writeln!(
                    f,
                    "estimator            {name}, {}: a reference, not a robot's filter",
                    monte_carlo::ORACLE
                )?;
            } else {
                writeln!(f, "estimator            {name}")?;
            }
        }
        if self.last.is_some() {
            let (pos, head) = self.final_error();
            writeln!(
                f,
                "SLAM final error     {pos:.3} m, {:.2}°",
                head.to_degrees()
            )?;
        } else {
            writeln!(
                f,
                "SLAM final error     none: no encoder reading reached the estimator"
            )?;
        }
        if self.slam_errors.samples() > 0 {
            writeln!(
                f,
                "ATE RMSE             SLAM {slam_ate:.3} m, odometry {odo_ate:.3} m (ratio {:.2})",
                slam_ate / odo_ate.max(1e-12)
            )?;
        } else {
            writeln!(f, "ATE RMSE             none: no poses to compare")?;
        }
        let count = |kind| self.final_map().iter().filter(|f| f.kind == kind).count();
        let (points, lines) = (count(FeatureKind::Point), count(FeatureKind::Line));
        if points > 0 {
            writeln!(
                f,
                "marks mapped         {points} ({} true marks, {} mapped twice or more)",
                self.true_map.marks.len(),
                self.duplicates()
            )?;
            if self.map_errors().is_empty() {
                writeln!(
                    f,
                    "mean map error       none: no mapped mark has a true mark"
                )?;
            } else {
                writeln!(f, "mean map error       {:.3} m", self.mean_map_error())?;
            }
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
        if self.refused_for_size > 0 {
            writeln!(
                f,
                "map full             {} observations not mapped: the state holds at most {} \
                 numbers",
                self.refused_for_size,
                crate::msg::limits::MAX_STATE,
            )?;
        }
        self.fmt_grid(f)?;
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
        if self.updates() > 0 {
            writeln!(
                f,
                "mean NIS             {:.2} over {} updates (2 dof: expected {})",
                self.mean_nis(),
                self.updates(),
                self.expected_nis()
                    .map_or("2".to_owned(), |e| format!("{e:.2} under the gates")),
            )?;
        } else {
            writeln!(f, "mean NIS             none: no update")?;
        }
        if self.nees_tally.count > 0 {
            write!(
                f,
                "mean pose NEES       {:.2} over {} steps (3 dof: expected 3)",
                self.mean_nees(),
                self.nees_tally.count
            )
        } else {
            write!(
                f,
                "mean pose NEES       none: no step with an invertible pose covariance"
            )
        }
    }
}

impl Record {
    /// The summary's lines on the occupancy grid: its scores against the true grid, or its size
    /// alone without one.
    fn fmt_grid(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let Some(g) = &self.grid else {
            return Ok(());
        };
        let size = format!("{} x {} cells of {} m", g.width, g.height, g.resolution);
        match &self.grid_scores {
            Some(s) => {
                writeln!(
                    f,
                    "occupancy grid       F1 {:.3} (precision {:.3}, recall {:.3} within {} m), \
                     mean distance {:.3} m",
                    s.f1, s.precision, s.recall, s.tolerance, s.mean_distance
                )?;
                writeln!(
                    f,
                    "                     false free {:.2}%, coverage {:.1}% of the reachable \
                     free space ({size})",
                    100.0 * s.false_free,
                    100.0 * s.coverage
                )?;
            }
            None => {
                let [occupied, free, _] = g.counts();
                writeln!(
                    f,
                    "occupancy grid       {size}, {occupied} occupied, {free} free: no true grid \
                     to score it against"
                )?;
            }
        }
        if let Some(t) = self.true_grid.as_ref().filter(|t| !t.left_out.is_empty()) {
            writeln!(
                f,
                "true grid            leaves out {} geoms it cannot cut exactly: {}",
                t.left_out.len(),
                crate::scenario::clip(&t.left_out.join(", "))
            )?;
        }
        Ok(())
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
