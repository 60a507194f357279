//! `mjslam replay --dataset FILE`: the estimator on a recorded dataset (`source::dataset`),
//! and, with `--batch`, the batch least-squares optimum of the same recording as its reference
//! (`slam::batch`, started from the filter's estimate and from dead reckoning).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;

use crate::estimate::FeatureEstimate;
use crate::geometry::{FeatureKind, Pose2};
use crate::run::Event;
use crate::run::NoSink;
use crate::scenario::{Gate, Linearization, SlamSettings};
use crate::slam::batch::{self, Problem, Start, Stop};
use crate::source::dataset::Dataset;

/// The estimator's settings for a dataset: `scenario`'s `[slam]` table when given, else the
/// defaults with the observability-constrained linearization, the one measured closest to
/// consistent on Victoria Park (docs/src/results/victoria-park.md); points only either way.
pub fn settings(scenario: Option<crate::scenario::SlamSettings>) -> crate::scenario::SlamSettings {
    let given = scenario.is_some();
    let mut cfg = scenario.unwrap_or_default();
    if !given {
        cfg.linearization = crate::scenario::Linearization::Oc;
    }
    cfg.features = vec![crate::geometry::FeatureKind::Point];
    cfg
}

/// A dataset filtered: the estimator after its last message, and what it was fed.
pub struct Filtered {
    /// The estimator after the last message.
    pub estimator: crate::harness::Harness,
    /// Odometry increments predicted with.
    pub predictions: usize,
    /// Sightings observed.
    pub sightings: usize,
    /// Wall time of the filter, s.
    pub seconds: f64,
}

/// Feeds a dataset's messages, in order, to an estimator started at the origin with `cfg`
/// (the path every dataset replay takes, `mjslam replay --dataset` and the tests alike). A
/// dataset has no truth: the odometry stands in where the estimator wants one. An invalid
/// message is an error naming `path` and its time.
pub fn filter(
    data: &Dataset,
    cfg: &crate::scenario::SlamSettings,
    path: &Path,
) -> Result<Filtered> {
    use crate::truth::TrueMap;
    if cfg.motion == crate::scenario::MotionMode::EncodersGyro {
        anyhow::bail!(
            "{}: a dataset has no IMU readings: slam.motion = \"encoders+gyro\" cannot be \
             replayed on it (set motion = \"encoders\")",
            path.display()
        );
    }
    let mut est =
        crate::harness::Harness::new(Pose2::default(), cfg, &TrueMap::default()).without_truth();
    let started = std::time::Instant::now();
    let (mut predictions, mut sightings) = (0usize, 0usize);
    for e in &data.events {
        match e {
            Event::Odometry(o) if o.delta.is_some() => predictions += 1,
            Event::Marks(scan) => sightings += scan.marks.len(),
            _ => {}
        }
        let stamp_ns = e.stamp_ns().unwrap_or(0);
        est.feed(e.clone(), &mut NoSink).map_err(|e| {
            anyhow::anyhow!("{}: t = {} s: {e}", path.display(), stamp_ns as f64 * 1e-9)
        })?;
    }
    Ok(Filtered {
        estimator: est,
        predictions,
        sightings,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// What `replay --dataset` may change of the settings, and whether to solve the batch.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// The linearization (default: the scenario's, else [`settings`]'s OC).
    pub linearization: Option<Linearization>,
    /// Iterations of the update (> 1: the iterated EKF, standard linearization only).
    pub iterations: Option<u32>,
    /// A χ² gate of this probability on identified sightings (outlier rejection).
    pub outlier_gate: Option<f64>,
    /// Solve the batch least-squares problem as the reference.
    pub batch: bool,
    /// The batch's Huber threshold, standard deviations.
    pub huber: Option<f64>,
}

/// A dataset replayed: the summary's lines, warnings, and the files written.
pub struct DatasetRun {
    /// The summary, a line each.
    pub lines: Vec<String>,
    /// What the user should know (e.g. the batch did not converge).
    pub warnings: Vec<String>,
    /// The files written into the output folder.
    pub wrote: Vec<&'static str>,
}

impl Options {
    /// The estimator's settings: [`settings`] of the scenario's `slam`, with these options;
    /// an option out of its range is a one-line error naming it.
    pub fn settings(&self, slam: Option<SlamSettings>) -> Result<SlamSettings> {
        if let Some(k) = self.huber
            && !(k.is_finite() && k > 0.0)
        {
            anyhow::bail!("--huber {k}: expected a positive number of standard deviations");
        }
        // Without a scenario's [slam] table, a dataset is filtered with the observability-
        // constrained linearization; an iterated update asks for the standard one.
        let iterated = self.iterations.is_some_and(|n| n > 1);
        let from_scenario = slam.is_some();
        let mut cfg = settings(slam);
        if iterated && !from_scenario {
            cfg.linearization = Linearization::Standard;
        }
        if let Some(p) = self.outlier_gate {
            if !(p > 0.0 && p < 1.0) {
                anyhow::bail!(
                    "--outlier-gate {p}: expected a probability strictly between 0 and 1"
                );
            }
            cfg.identified_gate = Some(Gate::Probability(p));
        }
        if let Some(l) = self.linearization {
            cfg.linearization = l;
        }
        if let Some(n) = self.iterations {
            if !(1..=50).contains(&n) {
                anyhow::bail!("--iterations {n}: expected a whole number in [1, 50]");
            }
            if n > 1 && cfg.linearization != Linearization::Standard {
                anyhow::bail!(
                    "--iterations {n}: expected 1 with a linearization other than standard (FEJ and OC fix the Jacobians the iterations would move)"
                );
            }
            cfg.iterations = n;
        }
        Ok(cfg)
    }
}

/// Filters the dataset at `path` with `cfg` and writes the run's files into `out`
/// (`outputs::write`, with the figure titled `title`); with `options.batch` also solves the
/// batch from the filter's estimate and from dead reckoning, writes the better solution
/// (`batch_map.csv`, `batch.tum`) and compares the filter's map with it.
pub fn replay(
    path: &Path,
    cfg: &SlamSettings,
    options: &Options,
    out: &Path,
    title: &str,
) -> Result<DatasetRun> {
    let data = crate::source::dataset::read(path)?;
    let Filtered {
        estimator: est,
        predictions,
        sightings,
        seconds: filter_time,
    } = filter(&data, cfg, path)?;
    let p = est.slam().ekf().covariance().clone_owned();
    let asymmetry = (&p - p.transpose()).abs().max();
    let least_eigenvalue = p.clone().symmetric_eigenvalues().min();
    let mut rec = est.finish();
    let map = rec.final_map().to_vec();
    let mut labels: BTreeMap<&str, usize> = Default::default();
    for f in &map {
        *labels.entry(f.label.as_deref().unwrap_or("")).or_default() += 1;
    }
    // Each pose after the update of the sightings taken there, where there are any (a
    // dataset's sightings come at the pose an increment reached): the step's estimate, not the
    // prediction before it.
    let updated: BTreeMap<u64, Pose2> = rec.steps.iter().map(|s| (s.stamp_ns, s.pose)).collect();
    let slam_path: Vec<Pose2> = rec
        .stamps_ns
        .iter()
        .zip(&rec.slam)
        .map(|(t, p)| *updated.get(t).unwrap_or(p))
        .collect();
    rec.truth_known = false;
    rec.truth.clear();
    rec.nees.clear();
    let mut wrote = crate::outputs::write(
        out,
        &rec,
        &crate::outputs::Outputs {
            figure: Some(format!("{title}: EKF SLAM ({} landmarks)", map.len())),
            slam: Some(slam_path.clone()),
            ..Default::default()
        },
    )?;
    let mut lines = vec![
        format!(
            "dataset {}: {} odometry increments, {predictions} predictions, {sightings} sightings of {} landmarks",
            path.display(),
            data.events
                .iter()
                .filter(|e| matches!(e, Event::Odometry(o) if o.delta.is_some()))
                .count(),
            data.landmarks.len()
        ),
        format!(
            "map                  {} features ({} landmarks mapped more than once)",
            map.len(),
            labels.values().filter(|&&n| n > 1).count()
        ),
        format!("filter time          {filter_time:.3} s"),
        format!(
            "covariance           {n}×{n}, asymmetry {asymmetry:.1e}, least eigenvalue {least_eigenvalue:.2e}",
            n = p.nrows()
        ),
    ];
    let mut warnings = Vec::new();
    if options.batch {
        let solutions = solve_batch(&data, path, options.huber, &map, &slam_path)?;
        let best = batch_verdicts(&solutions, options.huber.is_some(), &mut lines);
        let (_, sol, _) = &solutions[best];
        if sol.stop != Stop::Converged {
            warnings.push(format!(
                "{}: the batch's best solution is {}; the comparison below is with it",
                path.display(),
                sol.stop
            ));
        }
        lines.push(write_batch(out, &data, &rec.stamps_ns, sol, &map)?);
        wrote.extend(["batch_map.csv", "batch.tum"]);
    }
    Ok(DatasetRun {
        lines,
        warnings,
        wrote,
    })
}

/// The batch least squares of `data` solved from two starts: the filter's estimate (each pose
/// after its update, `slam_path`, and its final `map`) and dead reckoning; each solution with
/// its wall time, s.
fn solve_batch(
    data: &crate::source::dataset::Dataset,
    path: &Path,
    huber: Option<f64>,
    map: &[FeatureEstimate],
    slam_path: &[Pose2],
) -> Result<Vec<(&'static str, batch::Solution, f64)>> {
    let batch_error =
        |e: batch::BatchError| anyhow::anyhow!("{}: batch least squares: {e}", path.display());
    let problem =
        Problem::new(Pose2::default(), &batch_inputs(&data.events)).map_err(batch_error)?;
    let filter_map: BTreeMap<String, nalgebra::Vector2<f64>> = map
        .iter()
        .filter_map(|f| {
            let id = f.label.clone()?;
            Some((id, nalgebra::Vector2::new(f.mean[0], f.mean[1])))
        })
        .collect();
    let mut solutions = Vec::new();
    for (name, start) in [
        (
            "from the filter's estimate",
            Start::Given {
                poses: slam_path,
                landmarks: &filter_map,
            },
        ),
        ("from dead reckoning", Start::DeadReckoning),
    ] {
        let started = std::time::Instant::now();
        let sol = problem.solve(start, huber).map_err(batch_error)?;
        solutions.push((name, sol, started.elapsed().as_secs_f64()));
    }
    Ok(solutions)
}

/// A summary line per solution (converged, or stopped short of the lowest cost and why);
/// returns the index of the lowest cost's, the reference.
fn batch_verdicts(
    solutions: &[(&'static str, batch::Solution, f64)],
    huber: bool,
    lines: &mut Vec<String>,
) -> usize {
    let best = solutions
        .iter()
        .map(|s| s.1.cost)
        .min_by(f64::total_cmp)
        .expect("two solutions");
    let kind = if huber {
        "batch (Huber)      "
    } else {
        "batch least squares"
    };
    for (name, sol, time) in solutions {
        // A start whose iterations converged to a cost above another's stopped in a
        // local minimum: it did not converge to the optimum.
        let verdict = if sol.cost > best * (1.0 + 1e-6) {
            let times = sol.cost / best;
            match sol.stop {
                Stop::MaxIterations => {
                    format!("not converged (iteration limit; {times:.1}× the lowest cost)")
                }
                _ => format!(
                    "not converged to the optimum ({}, in a local minimum {times:.1}× the lowest cost)",
                    sol.stop
                ),
            }
        } else {
            sol.stop.to_string()
        };
        lines.push(format!(
            "{kind}  {name}: {verdict} after {} iterations in {time:.2} s; cost {:.1} over {} dof (mean {:.3})",
            sol.iterations,
            sol.cost,
            sol.dof,
            sol.cost / sol.dof.max(1) as f64
        ));
    }
    solutions
        .iter()
        .position(|s| s.1.cost == best)
        .expect("the best")
}

/// Writes the batch's solution (`batch_map.csv` in map.csv's layout, `batch.tum` at the
/// readings' `stamps_ns`) into `out`; the line comparing the filter's `map` with it.
fn write_batch(
    out: &Path,
    data: &crate::source::dataset::Dataset,
    stamps_ns: &[u64],
    sol: &batch::Solution,
    map: &[FeatureEstimate],
) -> Result<String> {
    let reference: BTreeMap<String, ([f64; 2], [[f64; 2]; 2])> = sol
        .landmarks
        .iter()
        .map(|(id, (m, c))| {
            (
                id.clone(),
                ([m.x, m.y], [[c[(0, 0)], c[(0, 1)]], [c[(1, 0)], c[(1, 1)]]]),
            )
        })
        .collect();
    // The batch's map in map.csv's layout: a point per landmark, its sightings counted.
    let mut sightings_of: BTreeMap<&str, u32> = Default::default();
    for e in &data.events {
        if let Event::Marks(s) = e {
            for m in &s.marks {
                *sightings_of
                    .entry(m.id.as_deref().unwrap_or(""))
                    .or_default() += 1;
            }
        }
    }
    let batch_map: Vec<FeatureEstimate> = reference
        .iter()
        .enumerate()
        .map(|(j, (id, (m, c)))| FeatureEstimate {
            uid: j as u64,
            kind: FeatureKind::Point,
            mean: *m,
            covariance: *c,
            observations: sightings_of.get(id.as_str()).copied().unwrap_or(0),
            confirmed: true,
            label: Some(id.clone()),
            extent: None,
            radius_offset: None,
        })
        .collect();
    crate::outputs::write_file(out, "batch_map.csv", &crate::outputs::map_csv(&batch_map))?;
    crate::outputs::write_file(
        out,
        "batch.tum",
        &crate::eval::tum::to_tum(stamps_ns, &sol.poses),
    )?;
    Ok(match crate::eval::maps::compare(map, &reference) {
        Some(c) => format!(
            "EKF map vs batch     {} landmarks: RMS {:.3} m ({:.3} m after a rigid alignment), max {:.3} m; batch inside the EKF's 95% ellipse {:.0}%, inside both ellipses combined {:.0}%",
            c.common,
            c.rms,
            c.rms_aligned,
            c.max,
            100.0 * c.inside_filter_95,
            100.0 * c.inside_combined_95
        ),
        None => "EKF map vs batch     no landmark in common".to_owned(),
    })
}

/// A source's odometry increments and sightings as the batch's inputs, in order.
pub fn batch_inputs(events: &[Event]) -> Vec<batch::Input<'_>> {
    events
        .iter()
        .filter_map(|e| match e {
            Event::Odometry(o) => o.delta.as_ref().map(batch::Input::Odometry),
            Event::Marks(s) => Some(batch::Input::Scan(s)),
            _ => None,
        })
        .collect()
}
