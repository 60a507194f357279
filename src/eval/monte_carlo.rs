//! Monte Carlo evaluation of a scenario: N runs that differ only in their seed, each scored
//! against the truth, and the consistency of the N together (the average NEES per step and its
//! χ² band, [`super::consistency`]).
//!
//! Run `i` (from 0) uses the seed `scenario.seed + i`; every noise source draws from its own
//! stream of that seed (`noise::Stream`, `noise::rng`), so runs are independent and each is reproducible
//! alone (`mjslam run … --seed S`). Results are gathered in run order, so a report does not
//! depend on how many threads produced it.

use std::collections::BTreeMap;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::consistency::{self, average, band, fraction_inside};
use crate::geometry::FeatureKind;
use crate::run::Record;
use crate::scenario::{Expect, LoadedScenario};

mod tables;
pub use tables::*;

/// The seed of run `i` of a scenario whose seed is `base`.
pub fn seed_of(base: u64, i: usize) -> u64 {
    base.wrapping_add(i as u64)
}

/// What one run measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunMetrics {
    /// The run's seed ([`seed_of`]).
    pub seed: u64,
    /// SLAM ATE RMSE (position, no alignment), m.
    pub ate: f64,
    /// Odometry's ATE RMSE, m.
    pub odometry_ate: f64,
    /// SLAM's final position error, m.
    pub final_error: f64,
    /// Mean distance of mapped marks from their true marks, m (0 without marks).
    pub map_error: f64,
    /// SLAM RPE (see [`super::Rpe`]) over 1 m and 5 m of true path: translation RMSE (m) and
    /// rotation RMSE (rad); none when the path is too short for a pair.
    pub rpe_translation_1m: Option<f64>,
    /// SLAM RPE rotation RMSE over 1 m of true path, rad.
    pub rpe_rotation_1m: Option<f64>,
    /// SLAM RPE translation RMSE over 5 m of true path, m.
    pub rpe_translation_5m: Option<f64>,
    /// SLAM RPE rotation RMSE over 5 m of true path, rad.
    pub rpe_rotation_5m: Option<f64>,
    /// Mean |Δρ| (m) and |Δφ| (rad) of the line features from their true lines (none without
    /// line features).
    pub line_rho_error: Option<f64>,
    /// Mean |Δφ| of the line features from their true lines, rad.
    pub line_phi_error: Option<f64>,
    /// Mean NIS of the updates (2 dof).
    pub mean_nis: f64,
    /// Observations associated with the feature of their true identity.
    pub right_associations: usize,
    /// Observations associated with a feature of another identity.
    pub wrong_associations: usize,
    /// Observations dropped although their true feature was mapped and confirmed.
    pub missed: usize,
    /// New features started although their true feature was mapped.
    pub duplicates: usize,
    /// Features of the final map with no true counterpart.
    pub spurious_features: usize,
    /// Association precision and recall against the true identities (see
    /// [`super::AssociationScore`]).
    pub precision: f64,
    /// Association recall (see [`super::AssociationScore`]).
    pub recall: f64,
    /// The run's mean pose NEES (3 dof) over its steps (none without a covariance).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_nees: Option<f64>,
    /// The occupancy grid's scores against the true grid (`grid::score`; none without a true
    /// grid): F1 of the occupied cells within the tolerance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid_f1: Option<f64>,
    /// The grid's occupied precision.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid_precision: Option<f64>,
    /// The grid's recall over the seen true walls.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid_recall: Option<f64>,
    /// Mean distance from the grid's occupied cells to the nearest true obstacle, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid_mean_distance: Option<f64>,
    /// The share of the grid's free cells inside a true obstacle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid_false_free: Option<f64>,
    /// The share of the reachable free space the grid calls free.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grid_coverage: Option<f64>,
}

/// Mean, standard deviation (N − 1) and largest value of a metric over the runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Mean over the runs.
    pub mean: f64,
    /// Standard deviation over the runs (N − 1).
    pub std: f64,
    /// Largest value.
    pub max: f64,
}

impl Spread {
    fn of(v: &[f64]) -> Self {
        let n = v.len().max(1) as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        Self {
            mean,
            std: var.sqrt(),
            max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// The evaluation of one scenario over its runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioReport {
    /// The scenario's file name.
    pub scenario: String,
    /// The estimator the runs tested, when not the EKF, or the EKF flagged as an oracle
    /// ([`Partial::estimator`]).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub estimator: String,
    /// Runs evaluated.
    pub runs: usize,
    /// The 95% band of the pose ANEES over `runs` runs (3 dof).
    pub anees_band: (f64, f64),
    /// The fraction of steps whose ANEES is inside the band.
    pub anees_in_band: f64,
    /// Mean ANEES over the steps.
    pub anees_mean: f64,
    /// (time of the step in s, ANEES) at every step every run has a NEES for.
    pub anees: Vec<(f64, f64)>,
    /// Spread of each metric of [`RunMetrics`] over the runs, by name.
    pub metrics: BTreeMap<String, Spread>,
    /// Landmark ANEES at the end of the runs, by kind (`point`, `line`): the mean NEES of every
    /// confirmed, truly identified feature of every run's final map (2 dof).
    pub landmark_anees: BTreeMap<FeatureKind, ChiSquareMean>,
    /// Mean NIS of the updates of all runs, by the observation's kind (2 dof).
    pub nis: BTreeMap<FeatureKind, ChiSquareMean>,
    /// The scenario's `[expect]` limits, each with what was measured.
    pub limits: Vec<Limit>,
    /// Each run's metrics, in run order.
    pub per_run: Vec<RunMetrics>,
    /// What the plots draw beyond the above (not in report.json).
    #[serde(skip)]
    pub plot: PlotData,
}

impl ScenarioReport {
    /// The estimator's name as reports side by side show it (`ekf` for the unnamed EKF).
    pub fn estimator_name(&self) -> String {
        if self.estimator.is_empty() {
            "ekf".to_owned()
        } else {
            self.estimator.clone()
        }
    }

    /// Whether any run associated an observation (dead reckoning does not): without, there is
    /// no association score to show or compare.
    pub fn associates(&self) -> bool {
        self.per_run
            .iter()
            .any(|m| m.right_associations + m.wrong_associations > 0)
    }
}

/// The samples a report's plots draw: every run's error trace and every update's NIS.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlotData {
    /// Each run's error trace.
    pub traces: Vec<Vec<TracePoint>>,
    /// Every update's NIS, by the observation's kind.
    pub nis: BTreeMap<FeatureKind, Vec<f64>>,
}

/// One accuracy limit and its outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Limit {
    /// The key of `[expect]`, e.g. `ate_max`.
    pub name: String,
    /// The limit's value.
    pub limit: f64,
    /// What the runs measured: the worst run's value (for the ANEES limit, the share of steps
    /// inside the band).
    pub measured: f64,
    /// Whether the measurement is within the limit.
    pub passed: bool,
}

impl Limit {
    /// The limit as a sentence: `ate_max: measured 0.071 > limit 1e-6`.
    pub fn describe(&self) -> String {
        let op = match (self.name.ends_with("_min"), self.passed) {
            (true, true) => "≥",
            (true, false) => "<",
            (false, true) => "≤",
            (false, false) => ">",
        };
        format!(
            "{}: measured {} {op} limit {}",
            self.name,
            significant(self.measured),
            self.limit
        )
    }
}

/// `x` to six significant digits, trailing zeros dropped (`0.003551862…` → `0.00355186`), so
/// a measured value reads like the limit it is compared with.
fn significant(x: f64) -> String {
    if !x.is_finite() || x == 0.0 {
        return x.to_string();
    }
    let digits = (5 - x.abs().log10().floor() as i32).clamp(0, 17) as usize;
    let s = format!("{x:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Checks `expect` against the report's runs and consistency.
fn check(expect: &Expect, per_run: &[RunMetrics], anees_in_band: f64) -> Vec<Limit> {
    let worst = |f: fn(&RunMetrics) -> f64| per_run.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
    let max = |name: &str, limit: Option<f64>, measured: f64| {
        limit.map(|limit| Limit {
            name: name.to_owned(),
            limit,
            measured,
            passed: measured <= limit,
        })
    };
    // The worst run's value of a score that should be high; a run without it (no true grid)
    // counts as 0, so that a limit is never passed by a run that could not be scored.
    let least = |name: &str, limit: Option<f64>, f: fn(&RunMetrics) -> Option<f64>| {
        limit.map(|limit| {
            let measured = per_run
                .iter()
                .map(|m| f(m).unwrap_or(0.0))
                .fold(f64::INFINITY, f64::min);
            Limit {
                name: name.to_owned(),
                limit,
                measured,
                passed: measured >= limit,
            }
        })
    };
    [
        max("ate_max", expect.ate_max, worst(|m| m.ate)),
        max(
            "ate_ratio_max",
            expect.ate_ratio_max,
            worst(|m| m.ate / m.odometry_ate.max(1e-12)),
        ),
        max(
            "map_error_max",
            expect.map_error_max,
            worst(|m| m.map_error),
        ),
        max(
            "wrong_associations_max",
            expect.wrong_associations_max.map(|v| v as f64),
            worst(|m| m.wrong_associations as f64),
        ),
        expect.precision_min.map(|limit| {
            let measured = per_run
                .iter()
                .map(|m| m.precision)
                .fold(f64::INFINITY, f64::min);
            Limit {
                name: "precision_min".into(),
                limit,
                measured,
                passed: measured >= limit,
            }
        }),
        least("grid_f1_min", expect.grid_f1_min, |m| m.grid_f1),
        max(
            "grid_false_free_max",
            expect.grid_false_free_max,
            per_run
                .iter()
                .map(|m| m.grid_false_free.unwrap_or(f64::INFINITY))
                .fold(f64::NEG_INFINITY, f64::max),
        ),
        least("grid_coverage_min", expect.grid_coverage_min, |m| {
            m.grid_coverage
        }),
        expect.anees_in_band_min.map(|limit| Limit {
            name: "anees_in_band_min".into(),
            limit,
            measured: anees_in_band,
            passed: anees_in_band >= limit,
        }),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// The reports as JUnit XML: a test suite per scenario, a test case per limit (what CI services
/// render).
pub fn junit(reports: &[ScenarioReport]) -> anyhow::Result<String> {
    use quick_junit::{NonSuccessKind, Report, TestCase, TestCaseStatus, TestSuite};
    let mut report = Report::new("mjslam eval");
    for r in reports {
        let mut suite = TestSuite::new(r.scenario.as_str());
        for l in &r.limits {
            let status = if l.passed {
                TestCaseStatus::success()
            } else {
                let mut s = TestCaseStatus::non_success(NonSuccessKind::Failure);
                s.set_message(l.describe());
                s
            };
            let mut case = TestCase::new(l.name.as_str(), status);
            case.set_classname(r.scenario.as_str());
            case.set_system_out(l.describe());
            suite.add_test_case(case);
        }
        report.add_test_suite(suite);
    }
    Ok(report.to_string()?)
}

/// What is kept of one run: its metrics, its NEES per step (time in ns, NEES), the χ² samples
/// (NIS per update, landmark NEES at the end) and its error trace — all a report and its plots
/// need, so runs made apart (shards) make the same report as runs made together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// The run's index (its seed is the scenario's plus this).
    pub index: usize,
    /// What the run measured.
    pub metrics: RunMetrics,
    /// The pose NEES at every step: (time, ns; NEES, 3 dof).
    pub nees: Vec<(u64, f64)>,
    /// NIS of every update, by the observation's kind (2 dof each).
    pub nis: BTreeMap<FeatureKind, Vec<f64>>,
    /// The D² gate the updates of each gated kind had to pass ([`Record::nis_gates`]).
    #[serde(default)]
    pub nis_gates: BTreeMap<FeatureKind, f64>,
    /// NEES of each confirmed, truly identified feature of the final map, by kind (2 dof each;
    /// [`Record::landmark_nees`]).
    pub landmark_nees: BTreeMap<FeatureKind, Vec<f64>>,
    /// The pose error and its σ at every SLAM step.
    pub trace: Vec<TracePoint>,
}

/// The pose error of one SLAM step and the σ the filter claims for it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TracePoint {
    /// Time of the step, s.
    pub t: f64,
    /// Estimate − truth: x (m), y (m), θ (rad).
    pub error: [f64; 3],
    /// √ of the covariance's diagonal: σx (m), σy (m), σθ (rad).
    pub sigma: [f64; 3],
}

/// The mean of `count` χ² values with `dof` degrees of freedom each, and the two-sided 95% band
/// the mean of a consistent filter's values lies in (`[χ²(0.025, count·dof), χ²(0.975, count·dof)]
/// / count`; [`band`]). Values that had to pass a gate to be counted (the NIS of gated updates)
/// are χ² truncated at it: their `expected` mean is below `dof` and the band is
/// [`consistency::gated_band`]'s. The band treats the values as independent; values of one run
/// share its pose error, so it is a summary rather than an exact test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChiSquareMean {
    /// Degrees of freedom of each value.
    pub dof: u32,
    /// Values averaged.
    pub count: usize,
    /// Their mean.
    pub mean: f64,
    /// The D² every value was below, if any.
    #[serde(default)]
    pub gate: Option<f64>,
    /// The mean of a consistent filter's values: `dof`, or the truncated mean under `gate`.
    #[serde(default)]
    pub expected: f64,
    /// The 95% band of the mean ([`band`], or the gated band).
    pub band: (f64, f64),
    /// Whether the mean is inside the band.
    pub inside: bool,
}

impl ChiSquareMean {
    /// The mean of `values` against its band; none without values.
    pub fn of(dof: u32, values: &[f64]) -> Option<Self> {
        Self::gated(dof, values, None)
    }

    /// The mean of `values`, each of which had to be below `gate` (if any), against its band;
    /// none without values.
    pub fn gated(dof: u32, values: &[f64], gate: Option<f64>) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        let band = consistency::gated_band(dof, values.len(), gate, 0.95);
        Some(Self {
            dof,
            count: values.len(),
            mean,
            gate,
            expected: gate.map_or(f64::from(dof), |g| consistency::gated_moments(dof, g).0),
            band,
            inside: (band.0..=band.1).contains(&mean),
        })
    }
}

impl RunResult {
    /// Run `index` of a scenario whose seed is `base_seed`, from its record.
    pub fn of(index: usize, base_seed: u64, r: &Record) -> Self {
        let score = r.association_score();
        let (rpe1, rpe5) = (r.slam_rpe(1.0), r.slam_rpe(5.0));
        let line_error = r.mean_line_error();
        let kinds = [FeatureKind::Point, FeatureKind::Line];
        let by_kind = |f: &dyn Fn(FeatureKind) -> Vec<f64>| {
            kinds
                .iter()
                .map(|&k| (k, f(k)))
                .filter(|(_, v)| !v.is_empty())
                .collect::<BTreeMap<_, _>>()
        };
        Self {
            index,
            metrics: RunMetrics {
                seed: seed_of(base_seed, index),
                ate: r.slam_ate(),
                odometry_ate: r.odometry_ate(),
                final_error: r.final_error().0,
                map_error: r.mean_map_error(),
                rpe_translation_1m: rpe1.map(|e| e.translation),
                rpe_rotation_1m: rpe1.map(|e| e.rotation),
                rpe_translation_5m: rpe5.map(|e| e.translation),
                rpe_rotation_5m: rpe5.map(|e| e.rotation),
                line_rho_error: line_error.map(|e| e.0),
                line_phi_error: line_error.map(|e| e.1),
                mean_nis: r.mean_nis(),
                right_associations: score.right,
                wrong_associations: score.wrong,
                missed: score.missed,
                duplicates: score.duplicates,
                spurious_features: r.spurious_features(),
                precision: score.precision(),
                recall: score.recall(),
                mean_nees: {
                    let nees: Vec<f64> = r.steps.iter().filter_map(|s| s.metrics.nees).collect();
                    (!nees.is_empty()).then(|| nees.iter().sum::<f64>() / nees.len() as f64)
                },
                grid_f1: r.grid_scores.map(|g| g.f1),
                grid_precision: r.grid_scores.map(|g| g.precision),
                grid_recall: r.grid_scores.map(|g| g.recall),
                grid_mean_distance: r.grid_scores.map(|g| g.mean_distance),
                grid_false_free: r.grid_scores.map(|g| g.false_free),
                grid_coverage: r.grid_scores.map(|g| g.coverage),
            },
            nees: r
                .steps
                .iter()
                .filter_map(|s| Some((s.stamp_ns, s.metrics.nees?)))
                .collect(),
            nis: by_kind(&|k| r.nis_of(k)),
            nis_gates: r.nis_gates.clone(),
            landmark_nees: by_kind(&|k| r.landmark_nees(k)),
            trace: r
                .steps
                .iter()
                .map(|s| TracePoint {
                    t: s.stamp_ns as f64 * 1e-9,
                    error: s.metrics.pose_error,
                    sigma: [0, 1, 2].map(|i| s.pose_covariance[i][i].max(0.0).sqrt()),
                })
                .collect(),
        }
    }
}

/// Runs `indices` of `scenario` with `run` (a mission, in the CLI) on `jobs` threads, calling
/// `done` after each run; results in the order of `indices`.
pub fn run_many(
    scenario: &LoadedScenario,
    indices: &[usize],
    jobs: usize,
    run: impl Fn(LoadedScenario) -> anyhow::Result<Record> + Sync,
    done: impl Fn() + Sync,
) -> anyhow::Result<Vec<RunResult>> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()?;
    pool.install(|| {
        indices
            .par_iter()
            .map(|&i| {
                let mut s = scenario.clone();
                s.scenario.seed = seed_of(scenario.scenario.seed, i);
                let r = run(s).map(|rec| RunResult::of(i, scenario.scenario.seed, &rec));
                done();
                r
            })
            .collect()
    })
}

/// Runs `scenario` `runs` times (see [`run_many`]) and reports on them.
pub fn evaluate(
    scenario: &LoadedScenario,
    runs: usize,
    jobs: usize,
    run: impl Fn(LoadedScenario) -> anyhow::Result<Record> + Sync,
    done: impl Fn() + Sync,
) -> anyhow::Result<ScenarioReport> {
    let indices: Vec<usize> = (0..runs).collect();
    let results = run_many(scenario, &indices, jobs, run, done)?;
    Ok(report(
        &scenario.path.display().to_string(),
        scenario.scenario.expect.as_ref(),
        &results,
    ))
}

/// The share of a scenario's runs that shard `i` of `n` makes: the runs whose index is `i`
/// modulo `n` (from 0).
pub fn shard_indices(runs: usize, i: usize, n: usize) -> Vec<usize> {
    (0..runs).filter(|k| k % n == i).collect()
}

/// What one shard of an evaluation wrote: enough to merge the shards into the report one
/// process would have written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Partial {
    /// The scenario's file name.
    pub scenario: String,
    /// The scenario's `[expect]` limits.
    pub expect: Option<Expect>,
    /// Runs of the whole evaluation.
    pub runs: usize,
    /// `(i, n)`: shard i of n.
    pub shard: (usize, usize),
    /// The shard's runs.
    pub results: Vec<RunResult>,
    /// The estimator the runs tested, when not the EKF (`[estimator] kind`, `--estimator`), or
    /// the EKF flagged as an oracle.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub estimator: String,
}

/// How an oracle is flagged beside its name, in summaries and reports.
pub const ORACLE: &str = "an ORACLE (handed the true pose)";

/// The name the reports give the estimator of `s`: `name` (an `--estimator` spec, when an
/// evaluation compares several), else empty for the EKF (its reports stay as they were) and
/// the kind otherwise (`fastslam M=100`); an EKF of ideal linearization is flagged as an oracle.
pub fn estimator_label(s: &crate::scenario::Scenario, name: Option<&str>) -> String {
    let settings = s.estimator.clone().unwrap_or_default();
    let ekf = settings.kind == crate::scenario::EstimatorKind::Ekf;
    let base = match name {
        Some(n) => n.to_owned(),
        None if ekf => String::new(),
        None => settings.label(),
    };
    let ideal =
        s.slam.as_ref().map(|c| c.linearization) == Some(crate::scenario::Linearization::Ideal);
    match (ekf && ideal, base.is_empty()) {
        (true, true) => format!("ekf, {ORACLE}"),
        (true, false) => format!("{base}, {ORACLE}"),
        (false, _) => base,
    }
}

/// Merges shards into one report per scenario and estimator, in the order the scenarios first appear;
/// errors when a run is missing or given twice.
pub fn merge(parts: &[Partial]) -> anyhow::Result<Vec<ScenarioReport>> {
    let mut order: Vec<(&str, &str)> = Vec::new();
    for p in parts {
        let key = (p.scenario.as_str(), p.estimator.as_str());
        if !order.contains(&key) {
            order.push(key);
        }
    }
    order
        .iter()
        .map(|&(name, estimator)| {
            let mine: Vec<&Partial> = parts
                .iter()
                .filter(|p| p.scenario == name && p.estimator == estimator)
                .collect();
            let runs = mine[0].runs;
            let mut results: Vec<RunResult> = mine
                .iter()
                .flat_map(|p| p.results.iter().cloned())
                .collect();
            results.sort_by_key(|r| r.index);
            let indices: Vec<usize> = results.iter().map(|r| r.index).collect();
            if indices != (0..runs).collect::<Vec<_>>() || mine.iter().any(|p| p.runs != runs) {
                let of = if estimator.is_empty() {
                    String::new()
                } else {
                    format!(" ({estimator})")
                };
                anyhow::bail!(
                    "{name}{of}: the shards hold runs {indices:?}, expected each of 0..{runs} once"
                );
            }
            Ok(ScenarioReport {
                estimator: mine[0].estimator.clone(),
                ..report(name, mine[0].expect.as_ref(), &results)
            })
        })
        .collect()
}

/// The report of a scenario's runs (in run order).
pub fn report(scenario: &str, expect: Option<&Expect>, results: &[RunResult]) -> ScenarioReport {
    let per_run: Vec<RunMetrics> = results.iter().map(|r| r.metrics.clone()).collect();
    // NEES per step, aligned on the steps' times: those every run has.
    let per_step: Vec<BTreeMap<u64, f64>> = results
        .iter()
        .map(|r| r.nees.iter().copied().collect())
        .collect();
    let stamps: Vec<u64> = per_step.first().map_or_else(Vec::new, |first| {
        first
            .keys()
            .copied()
            .filter(|t| per_step.iter().all(|m| m.contains_key(t)))
            .collect()
    });
    let columns: Vec<Vec<f64>> = per_step
        .iter()
        .map(|m| stamps.iter().map(|t| m[t]).collect())
        .collect();
    let anees = average(&columns);
    let runs = results.len();
    let anees_band = band(3, runs.max(1), 0.95);
    let column = |f: fn(&RunMetrics) -> f64| per_run.iter().map(f).collect::<Vec<f64>>();
    let some =
        |f: fn(&RunMetrics) -> Option<f64>| per_run.iter().filter_map(f).collect::<Vec<f64>>();
    let pooled = |f: fn(&RunResult) -> &BTreeMap<FeatureKind, Vec<f64>>| {
        let mut out: BTreeMap<FeatureKind, Vec<f64>> = BTreeMap::new();
        for r in results {
            for (k, v) in f(r) {
                out.entry(*k).or_default().extend(v);
            }
        }
        out
    };
    let chi2 = |m: &BTreeMap<FeatureKind, Vec<f64>>, gates: &BTreeMap<FeatureKind, f64>| {
        m.iter()
            .filter_map(|(k, v)| Some((*k, ChiSquareMean::gated(2, v, gates.get(k).copied())?)))
            .collect::<BTreeMap<_, _>>()
    };
    let (nis, landmark_nees) = (pooled(|r| &r.nis), pooled(|r| &r.landmark_nees));
    // The runs of one scenario share their gates; a kind gated in any run is judged as gated.
    let nis_gates: BTreeMap<FeatureKind, f64> = results
        .iter()
        .flat_map(|r| r.nis_gates.iter().map(|(k, g)| (*k, *g)))
        .collect();
    let mut metrics = BTreeMap::from([
        ("ate".to_owned(), Spread::of(&column(|m| m.ate))),
        (
            "odometry_ate".to_owned(),
            Spread::of(&column(|m| m.odometry_ate)),
        ),
        (
            "final_error".to_owned(),
            Spread::of(&column(|m| m.final_error)),
        ),
        ("map_error".to_owned(), Spread::of(&column(|m| m.map_error))),
        ("mean_nis".to_owned(), Spread::of(&column(|m| m.mean_nis))),
        (
            "wrong_associations".to_owned(),
            Spread::of(&column(|m| m.wrong_associations as f64)),
        ),
        ("precision".to_owned(), Spread::of(&column(|m| m.precision))),
        ("recall".to_owned(), Spread::of(&column(|m| m.recall))),
        (
            "duplicates".to_owned(),
            Spread::of(&column(|m| m.duplicates as f64)),
        ),
        (
            "spurious_features".to_owned(),
            Spread::of(&column(|m| m.spurious_features as f64)),
        ),
    ]);
    type Optional = (&'static str, fn(&RunMetrics) -> Option<f64>);
    let optional: [Optional; 12] = [
        ("grid_f1", |m| m.grid_f1),
        ("grid_precision", |m| m.grid_precision),
        ("grid_recall", |m| m.grid_recall),
        ("grid_mean_distance", |m| m.grid_mean_distance),
        ("grid_false_free", |m| m.grid_false_free),
        ("grid_coverage", |m| m.grid_coverage),
        ("line_rho_error", |m| m.line_rho_error),
        ("line_phi_error", |m| m.line_phi_error),
        ("rpe_translation_1m", |m| m.rpe_translation_1m),
        ("rpe_rotation_1m", |m| m.rpe_rotation_1m),
        ("rpe_translation_5m", |m| m.rpe_translation_5m),
        ("rpe_rotation_5m", |m| m.rpe_rotation_5m),
    ];
    for (name, f) in optional {
        let v = some(f);
        if !v.is_empty() {
            metrics.insert(name.to_owned(), Spread::of(&v));
        }
    }
    // Precision and recall of no association at all are no score: left out (dead reckoning);
    // with no map and no update either, neither are the map's and the updates' (all zero).
    if per_run
        .iter()
        .all(|m| m.right_associations + m.wrong_associations + m.missed == 0)
    {
        metrics.remove("precision");
        metrics.remove("recall");
        if per_run.iter().all(|m| {
            m.map_error == 0.0
                && m.mean_nis == 0.0
                && m.duplicates == 0
                && m.spurious_features == 0
                && m.wrong_associations == 0
        }) {
            for name in [
                "map_error",
                "mean_nis",
                "duplicates",
                "spurious_features",
                "wrong_associations",
            ] {
                metrics.remove(name);
            }
        }
    }
    let anees_in_band = fraction_inside(&anees, anees_band);
    ScenarioReport {
        scenario: scenario.to_owned(),
        estimator: String::new(),
        runs,
        anees_band,
        anees_in_band,
        limits: expect.map_or_else(Vec::new, |e| check(e, &per_run, anees_in_band)),
        anees_mean: anees.iter().sum::<f64>() / anees.len().max(1) as f64,
        anees: stamps
            .iter()
            .zip(&anees)
            .map(|(&t, &a)| (t as f64 * 1e-9, a))
            .collect(),
        metrics,
        landmark_anees: chi2(&landmark_nees, &BTreeMap::new()),
        nis: chi2(&nis, &nis_gates),
        per_run,
        plot: PlotData {
            traces: results.iter().map(|r| r.trace.clone()).collect(),
            nis,
        },
    }
}

/// Reads the partial results of `mjslam eval --shard` runs, in order; a file that is not one
/// is an error naming it.
pub fn read_partials(paths: &[std::path::PathBuf]) -> anyhow::Result<Vec<Partial>> {
    use anyhow::Context;
    let mut parts = Vec::new();
    for p in paths {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let part: Vec<Partial> = serde_json::from_str(&text).with_context(|| {
            format!(
                "{}: not a partial result of `mjslam eval --shard`",
                p.display()
            )
        })?;
        parts.extend(part);
    }
    Ok(parts)
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_measured_value_is_shown_to_six_significant_digits() {
        assert_eq!(super::significant(0.003551862232760677), "0.00355186");
        assert_eq!(super::significant(0.7863890386689601), "0.786389");
        assert_eq!(super::significant(0.85), "0.85");
        assert_eq!(super::significant(12.0), "12");
        assert_eq!(super::significant(1234567.0), "1234567");
        assert_eq!(super::significant(0.0), "0");
    }
}
