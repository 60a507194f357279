//! The files a run leaves in its output folder, written by one function for every command
//! (`run --out`, `replay` of a ROS 2 bag or a dataset): the trajectories as TUM files, the
//! final map as one CSV layout, the metrics, the figure, the occupancy grids (`map_server`'s
//! PGM + YAML, and the grid over the truth as a PNG).
//!
//! `map.csv` has one row per feature of the final map:
//!
//! ```text
//! kind,uid,label,x_or_rho,y_or_phi,cov_00,cov_01,cov_11,observations,confirmed
//! point,3,tree-17,11.61,-3.07,0.032,-0.0025,0.084,26,true
//! ```
//!
//! `kind` is `point` (x, y in m) or `line` (ρ in m, φ in rad, the polar line of the world
//! frame); `label` is the landmark's id where the source has one (empty otherwise); the
//! covariance is of the two coordinates.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};

use crate::estimate::FeatureEstimate;
use crate::geometry::{FeatureKind, Pose2};
use crate::run::Record;

/// What to write besides the trajectories and the map.
#[derive(Debug, Clone, Default)]
pub struct Outputs {
    /// The figure's title; no figure without one.
    pub figure: Option<String>,
    /// `metrics.json`'s content.
    pub metrics: Option<serde_json::Value>,
    /// The estimated poses to write as `slam.tum` instead of the record's (one per stamp):
    /// e.g. each pose after its scan's update.
    pub slam: Option<Vec<Pose2>>,
}

/// The final map in `map.csv`'s layout (the module's doc).
pub fn map_csv(map: &[FeatureEstimate]) -> String {
    let mut csv = String::from(
        "kind,uid,label,x_or_rho,y_or_phi,cov_00,cov_01,cov_11,observations,confirmed\n",
    );
    for f in map {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{}",
            match f.kind {
                FeatureKind::Point => "point",
                FeatureKind::Line => "line",
            },
            f.uid,
            f.label.as_deref().unwrap_or(""),
            f.mean[0],
            f.mean[1],
            f.covariance[0][0],
            f.covariance[0][1],
            f.covariance[1][1],
            f.observations,
            f.confirmed
        );
    }
    csv
}

/// Writes `text` as `dir/name`; the error names the file.
pub fn write_file(dir: &Path, name: &str, text: &str) -> Result<()> {
    let p = dir.join(name);
    std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
}

/// Writes into `dir` the record's `truth.tum` (where the truth is known), `odometry.tum` and
/// `slam.tum` (`slam` instead of the record's estimate when given); returns the names written.
pub fn write_trajectories(
    dir: &Path,
    rec: &Record,
    slam: Option<&[Pose2]>,
) -> Result<Vec<&'static str>> {
    use crate::eval::tum::to_tum;
    let mut wrote = Vec::new();
    if rec.truth_known && !rec.truth.is_empty() {
        write_file(dir, "truth.tum", &to_tum(&rec.stamps_ns, &rec.truth))?;
        wrote.push("truth.tum");
    }
    write_file(dir, "odometry.tum", &to_tum(&rec.stamps_ns, &rec.odometry))?;
    write_file(
        dir,
        "slam.tum",
        &to_tum(&rec.stamps_ns, slam.unwrap_or(&rec.slam)),
    )?;
    wrote.extend(["odometry.tum", "slam.tum"]);
    Ok(wrote)
}

/// Writes into `dir` the trajectories ([`write_trajectories`]), `map.csv`, what `outputs`
/// asks for (`metrics.json`, `slam.png`) and the grids ([`write_grids`]); returns the names
/// written, in that order.
pub fn write(dir: &Path, rec: &Record, outputs: &Outputs) -> Result<Vec<&'static str>> {
    let mut wrote = write_trajectories(dir, rec, outputs.slam.as_deref())?;
    write_file(dir, "map.csv", &map_csv(rec.final_map()))?;
    wrote.push("map.csv");
    if let Some(m) = &outputs.metrics {
        write_file(dir, "metrics.json", &serde_json::to_string_pretty(m)?)?;
        wrote.push("metrics.json");
    }
    if let Some(title) = &outputs.figure {
        crate::plot::slam_figure(rec, title, &dir.join("slam.png"))?;
        wrote.push("slam.png");
    }
    wrote.extend(write_grids(dir, rec, outputs.figure.as_deref())?);
    Ok(wrote)
}

/// Writes the record's occupancy grid as `map.pgm` + `map.yaml` (`map_server`'s files) and the
/// true grid as `truth_map.pgm` + `truth_map.yaml`, and, with a `title`, `grid.png`: the grid
/// over the truth, the disagreements coloured; returns the names written.
pub fn write_grids(dir: &Path, rec: &Record, title: Option<&str>) -> Result<Vec<&'static str>> {
    let mut wrote = Vec::new();
    let Some(grid) = &rec.grid else {
        return Ok(wrote);
    };
    let write = |g: &crate::grid::OccupancyGrid, stem: &str| {
        g.write(dir, stem)
            .with_context(|| format!("writing {}", dir.join(format!("{stem}.pgm")).display()))
    };
    write(grid, "map")?;
    wrote.extend(["map.pgm", "map.yaml"]);
    if let Some(truth) = &rec.true_grid {
        write(&truth.grid, "truth_map")?;
        wrote.extend(["truth_map.pgm", "truth_map.yaml"]);
        if let (Some(title), Some(scores)) = (title, &rec.grid_scores) {
            crate::plot::grid_figure(grid, &truth.grid, scores, title, &dir.join("grid.png"))?;
            wrote.push("grid.png");
        }
    }
    Ok(wrote)
}

/// "a, b and c".
pub fn listed(names: &[&str]) -> String {
    match names {
        [] => String::new(),
        [one] => (*one).to_owned(),
        [rest @ .., last] => format!("{} and {last}", rest.join(", ")),
    }
}

/// What [`write_reports`] wrote and found.
pub struct Reports {
    /// A line per scenario and a line per file written.
    pub lines: Vec<String>,
    /// The limits not met, each as `scenario: limit`.
    pub failed: Vec<String>,
}

/// Writes an evaluation's `report.json`, `report.md`, the ANEES, errors, ATE and NIS plots of
/// each scenario into `out`, and the JUnit file to `junit` when asked.
pub fn write_reports(
    reports: &[crate::eval::monte_carlo::ScenarioReport],
    out: &Path,
    junit: Option<&Path>,
) -> Result<Reports> {
    use crate::eval::monte_carlo;
    let mut lines = Vec::new();
    let stem_of = |r: &monte_carlo::ScenarioReport| {
        Path::new(&r.scenario)
            .file_stem()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned()
    };
    for r in reports {
        // One estimator's figures: the scenario's name, with the estimator's when named.
        let mut stem = stem_of(r);
        if !r.estimator.is_empty() {
            stem = format!("{stem}_{}", file_safe(&r.estimator));
        }
        crate::plot::anees_figure(r, &out.join(format!("{stem}_anees.png")))?;
        crate::plot::errors_figure(r, &out.join(format!("{stem}_errors.png")))?;
        crate::plot::ate_figure(r, &out.join(format!("{stem}_ate.png")))?;
        if !r.plot.nis.is_empty() {
            crate::plot::nis_figure(r, &out.join(format!("{stem}_nis.png")))?;
        }
        lines.push(format!(
            "eval: {}{}: {} runs; ATE {:.3} m (max {:.3}); pose ANEES in its band at {:.0}% of steps (mean {:.2}, band [{:.2}, {:.2}])",
            r.scenario,
            if r.estimator.is_empty() {
                String::new()
            } else {
                format!(" ({})", r.estimator)
            },
            r.runs,
            r.metrics["ate"].mean,
            r.metrics["ate"].max,
            100.0 * r.anees_in_band,
            r.anees_mean,
            r.anees_band.0,
            r.anees_band.1
        ));
    }
    // Several estimators on one scenario: their figures side by side, and the paired
    // comparisons.
    let mut side_by_side = false;
    let mut done: Vec<&str> = Vec::new();
    for r in reports {
        let mine: Vec<&monte_carlo::ScenarioReport> = reports
            .iter()
            .filter(|o| o.scenario == r.scenario)
            .collect();
        if mine.len() < 2 || done.contains(&r.scenario.as_str()) {
            continue;
        }
        done.push(&r.scenario);
        let stem = stem_of(r);
        crate::plot::estimators_anees_figure(
            &mine,
            &out.join(format!("{stem}_estimators_anees.png")),
        )?;
        crate::plot::estimators_ate_figure(&mine, &out.join(format!("{stem}_estimators_ate.png")))?;
        side_by_side = true;
    }
    write_file(out, "report.json", &serde_json::to_string_pretty(reports)?)?;
    write_file(out, "report.md", &monte_carlo::markdown(reports))?;
    if side_by_side {
        let comparisons = monte_carlo::comparisons(reports);
        write_file(
            out,
            "comparisons.json",
            &serde_json::to_string_pretty(&comparisons)?,
        )?;
        for c in &comparisons {
            lines.push(format!("eval: {}: {}", c.scenario, c.verdict));
        }
    }
    lines.push(format!(
        "wrote report.json, report.md{} and the plots (ANEES, errors, NIS, ATE per scenario{}) in {}",
        if side_by_side { ", comparisons.json" } else { "" },
        if side_by_side {
            " and estimator; the estimators side by side"
        } else {
            ""
        },
        out.display()
    ));
    if let Some(path) = junit {
        std::fs::write(path, monte_carlo::junit(reports)?)
            .with_context(|| format!("--junit: writing {}", path.display()))?;
        lines.push(format!("wrote {}", path.display()));
    }
    let failed = reports
        .iter()
        .flat_map(|r| {
            r.limits
                .iter()
                .filter(|l| !l.passed)
                .map(move |l| format!("{}: {}", r.scenario, l.describe()))
        })
        .collect();
    Ok(Reports { lines, failed })
}

/// A name as a file name's part: letters, digits and `-`, the rest as `_` (`fastslam M=100`
/// → `fastslam_M_100`).
fn file_safe(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect::<String>()
        .split('_')
        .filter(|p| !p.is_empty())
        .collect::<Vec<_>>()
        .join("_")
}

/// A mission's `--out` folder: the resolved scenario, the summary's text and, for a run with
/// an estimate, `sigma.csv`, `metrics.json`, the map figure `slam.png` titled `title` and the
/// grids ([`write_grids`]). Returns the names of the estimate's files it wrote.
pub fn write_run(
    out: &Path,
    resolved_toml: &str,
    summary_text: &str,
    summary: &crate::run::Summary,
    seed: u64,
    title: &str,
) -> Result<Vec<&'static str>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    write_file(out, "scenario.resolved.toml", resolved_toml)?;
    write_file(out, "summary.txt", &format!("{summary_text}\n"))?;
    let Some(slam) = &summary.slam else {
        return Ok(Vec::new());
    };
    write_file(out, "sigma.csv", &slam.sigma_csv())?;
    let metrics = crate::eval::monte_carlo::RunResult::of(0, seed, slam).metrics;
    write_file(
        out,
        "metrics.json",
        &serde_json::to_string_pretty(&metrics)?,
    )?;
    crate::plot::slam_figure(slam, title, &out.join("slam.png"))?;
    let mut wrote = vec!["slam.png"];
    wrote.extend(write_grids(out, slam, Some(title))?);
    Ok(wrote)
}

/// A sweep's `sweep.csv` and one map figure per cell into `out` (titles from the scenario's
/// `stem`); returns the CSV's path.
pub fn write_sweep(
    cells: &[crate::eval::sweep::Cell],
    out: &Path,
    stem: &str,
) -> Result<std::path::PathBuf> {
    for c in cells {
        let title = format!(
            "{stem}: {}, min_observations {}, {} bad lines",
            c.label(),
            c.min_observations,
            c.record.spurious_lines()
        );
        crate::plot::slam_figure(&c.record, &title, &out.join(c.figure_name()))?;
    }
    let csv = out.join("sweep.csv");
    std::fs::write(&csv, crate::eval::sweep::csv(cells))
        .with_context(|| format!("writing {}", csv.display()))?;
    Ok(csv)
}
