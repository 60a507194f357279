//! The lab's χ² study: a scenario's line SLAM over a grid of association thresholds and
//! min_observations, one run per cell, scored as the lab scores it ("bad lines": lines that
//! stand for no wall, plus every copy of a wall beyond the first).

use std::fmt::Write as _;

use rayon::prelude::*;

use crate::run::Record;
use crate::scenario::{Gate, LoadedScenario, ScenarioError};

/// The study's cells, every gate with every min_observations, each a variant of `base` with the
/// lab's rule that every unmatched line is new, all checked before any of them runs.
pub fn plan(
    base: &LoadedScenario,
    gates: &[Gate],
    min_observations: &[u32],
) -> Result<Vec<(Gate, u32, LoadedScenario)>, ScenarioError> {
    let mut out = Vec::new();
    for &gate in gates {
        for &min_obs in min_observations {
            let mut s = base.clone();
            if let Some(slam) = s.scenario.slam.as_mut() {
                slam.line_gate = gate;
                slam.line_new_gate = None;
                slam.line_min_observations = min_obs;
            }
            s.validate()?;
            out.push((gate, min_obs, s));
        }
    }
    Ok(out)
}

/// Runs every cell of `plan` with `run` (a mission, in the CLI), in parallel, in order.
pub fn run(
    plan: Vec<(Gate, u32, LoadedScenario)>,
    run: impl Fn(LoadedScenario) -> anyhow::Result<Record> + Sync,
) -> anyhow::Result<Vec<Cell>> {
    plan.into_par_iter()
        .map(|(gate, min_observations, s)| {
            Ok(Cell {
                gate,
                min_observations,
                record: run(s)?,
            })
        })
        .collect()
}

/// One cell of the study: its settings and its run.
pub struct Cell {
    /// The line association gate of the cell.
    pub gate: Gate,
    /// The observations a line needs before it is confirmed.
    pub min_observations: u32,
    /// The cell's run.
    pub record: Record,
}

/// What the study measures of one cell.
#[derive(Debug, Clone, PartialEq)]
pub struct CellScore {
    /// Line features in the final map.
    pub lines: usize,
    /// The lab's bad lines (see [`Record::spurious_lines`]).
    pub bad_lines: usize,
    /// Walls over 1 m seen in at least 20 scans.
    pub walls_seen: usize,
    /// Of those, the walls mapped exactly once.
    pub walls_mapped_once: usize,
    /// SLAM ATE RMSE, m.
    pub slam_ate: f64,
    /// Odometry's ATE RMSE, m.
    pub odometry_ate: f64,
    /// Mean |Δρ| (m) and |Δφ| (degrees) of the lines with a true line.
    pub line_error: (f64, f64),
}

impl Cell {
    /// What the study measures of the cell's run.
    pub fn score(&self) -> CellScore {
        let rec = &self.record;
        let nearest = rec.nearest_true_lines();
        let seen = rec.seen_lines(1.0, 20);
        let once = seen
            .iter()
            .filter(|w| {
                nearest
                    .iter()
                    .filter(|(_, n)| n.as_deref() == Some(w.name.as_str()))
                    .count()
                    == 1
            })
            .count();
        let errs = rec.line_errors();
        let n = errs.len().max(1) as f64;
        CellScore {
            lines: nearest.len(),
            bad_lines: rec.spurious_lines(),
            walls_seen: seen.len(),
            walls_mapped_once: once,
            slam_ate: rec.slam_ate(),
            odometry_ate: rec.odometry_ate(),
            line_error: (
                errs.iter().map(|e| e.1).sum::<f64>() / n,
                (errs.iter().map(|e| e.2).sum::<f64>() / n).to_degrees(),
            ),
        }
    }

    /// The gate as the table shows it.
    pub fn label(&self) -> String {
        match self.gate {
            Gate::D2(v) => format!("D² < {v}"),
            Gate::Probability(p) => format!("p = {p} (D² < {:.2})", self.gate.d2()),
        }
    }

    /// The file name of the cell's map.
    pub fn figure_name(&self) -> String {
        match self.gate {
            Gate::D2(v) => format!("d2_{v}_min{}.png", self.min_observations),
            Gate::Probability(p) => format!("p_{p}_min{}.png", self.min_observations),
        }
    }
}

/// The study's table for a terminal.
pub fn table(cells: &[Cell]) -> String {
    let mut out = format!(
        "{:<18} {:>8} {:>6} {:>10} {:>13} {:>9} {:>9} {:>13}\n",
        "gate",
        "min_obs",
        "lines",
        "bad lines",
        "walls mapped",
        "SLAM ATE",
        "odo ATE",
        "line error"
    );
    for c in cells {
        let s = c.score();
        let _ = writeln!(
            out,
            "{:<18} {:>8} {:>6} {:>10} {:>13} {:>8.3}m {:>8.3}m {:>6.3}m {:>4.2}°",
            c.label(),
            c.min_observations,
            s.lines,
            s.bad_lines,
            format!("{}/{}", s.walls_mapped_once, s.walls_seen),
            s.slam_ate,
            s.odometry_ate,
            s.line_error.0,
            s.line_error.1
        );
    }
    out
}

/// The study's table as CSV.
pub fn csv(cells: &[Cell]) -> String {
    let mut out = String::from(
        "gate,d2_threshold,min_observations,lines_mapped,bad_lines,walls_seen,walls_mapped_once,slam_ate_m,odometry_ate_m,mean_rho_error_m,mean_phi_error_deg\n",
    );
    for c in cells {
        let s = c.score();
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{:.4},{:.4},{:.4},{:.3}",
            c.label(),
            c.gate.d2(),
            c.min_observations,
            s.lines,
            s.bad_lines,
            s.walls_seen,
            s.walls_mapped_once,
            s.slam_ate,
            s.odometry_ate,
            s.line_error.0,
            s.line_error.1
        );
    }
    out
}
