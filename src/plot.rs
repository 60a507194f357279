//! The lecture's figure as a PNG: true, odometry and SLAM paths, true and estimated marks, and
//! 95% error ellipses of the robot and of every mark.

use std::path::Path;
use std::sync::Once;

use anyhow::{Context, Result, anyhow};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::geometry::{FeatureKind, Pose2, ellipse95 as ellipse, line_segment};
use crate::run::Record;

static FONT: Once = Once::new();

/// Registers the embedded DejaVu Sans as plotters' "sans-serif" (no system fonts needed).
fn register_font() {
    FONT.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

const ESTIMATE: RGBColor = RGBColor(200, 20, 60);
const ODOMETRY: RGBColor = RGBColor(230, 120, 20);
const SLAM: RGBColor = RGBColor(30, 90, 220);

/// Writes the figure of a SLAM run to `path`.
pub fn slam_figure(rec: &Record, title: &str, path: &Path) -> Result<()> {
    register_font();
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for p in rec.truth.iter().chain(&rec.odometry).chain(&rec.slam) {
        xs.push(p.x);
        ys.push(p.y);
    }
    for m in rec.true_map.marks.values() {
        xs.push(m[0]);
        ys.push(m[1]);
    }
    let has_lines = rec.final_map().iter().any(|f| f.kind == FeatureKind::Line);
    if has_lines {
        for f in rec.true_map.lines.iter().flat_map(|l| &l.faces) {
            xs.extend([f.start[0], f.end[0]]);
            ys.extend([f.start[1], f.end[1]]);
        }
    }
    let (x0, x1) = bounds(&xs);
    let (y0, y1) = bounds(&ys);
    // Equal scale on both axes.
    let span = (x1 - x0).max(y1 - y0) + 1.0;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (w, h) = (1000u32, 1000u32);

    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    let draw = |e: DrawingAreaErrorKind<_>| anyhow!("drawing {}: {e}", path.display());
    root.fill(&WHITE).map_err(draw)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(
            (cx - span / 2.0)..(cx + span / 2.0),
            (cy - span / 2.0)..(cy + span / 2.0),
        )
        .map_err(draw)?;
    chart
        .configure_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(draw)?;

    if has_lines {
        draw_lines(&mut chart, rec).map_err(draw)?;
    }
    draw_paths(&mut chart, rec).map_err(draw)?;
    if rec.final_map().iter().any(|f| f.kind == FeatureKind::Point) {
        draw_marks(&mut chart, rec).map_err(draw)?;
    }
    draw_robot_uncertainty(&mut chart, rec).map_err(draw)?;
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()
        .map_err(draw)?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

type DrawResult = std::result::Result<
    (),
    DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>,
>;

/// The true walls and the mapped lines over their seen extent.
fn draw_lines(chart: &mut Chart, rec: &Record) -> DrawResult {
    let grey = RGBColor(150, 150, 150);
    let mut first = true;
    for f in rec.true_map.lines.iter().flat_map(|l| &l.faces) {
        let series = chart.draw_series(LineSeries::new(
            [(f.start[0], f.start[1]), (f.end[0], f.end[1])],
            grey.stroke_width(5),
        ))?;
        if first {
            series.label("true walls").legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(5))
            });
            first = false;
        }
    }
    let mut first = true;
    for f in rec
        .final_map()
        .iter()
        .filter(|f| f.kind == FeatureKind::Line)
    {
        let Some(extent) = f.extent else { continue };
        let [a, b] = line_segment(f.mean[0], f.mean[1], extent);
        let series = chart.draw_series(LineSeries::new(
            [(a[0], a[1]), (b[0], b[1])],
            ESTIMATE.stroke_width(2),
        ))?;
        if first {
            series
                .label("estimated lines (seen extent)")
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], ESTIMATE.stroke_width(2))
                });
            first = false;
        }
    }
    Ok(())
}

/// The true, odometry and SLAM paths.
fn draw_paths(chart: &mut Chart, rec: &Record) -> DrawResult {
    let xy = |p: &Pose2| (p.x, p.y);
    for (path, color, label) in [
        (&rec.truth, BLACK, "true path"),
        (&rec.odometry, ODOMETRY, "odometry only"),
        (&rec.slam, SLAM, "SLAM estimate"),
    ] {
        chart
            .draw_series(LineSeries::new(path.iter().map(xy), color.stroke_width(2)))?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    Ok(())
}

/// Ellipses are centimetres across: drawn 10× enlarged to be visible at a room's scale.
fn scaled(c: [[f64; 2]; 2]) -> [[f64; 2]; 2] {
    c.map(|row| row.map(|v| 100.0 * v))
}

/// True marks, estimated marks and their 95% ellipses.
fn draw_marks(chart: &mut Chart, rec: &Record) -> DrawResult {
    let points = || {
        rec.final_map()
            .iter()
            .filter(|f| f.kind == FeatureKind::Point)
    };
    chart
        .draw_series(
            rec.true_map
                .marks
                .values()
                .map(|m| Circle::new((m[0], m[1]), 6, BLACK.filled())),
        )?
        .label("true marks")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
    chart
        .draw_series(
            points().map(|f| Cross::new((f.mean[0], f.mean[1]), 6, ESTIMATE.stroke_width(2))),
        )?
        .label("estimated marks, 95% ellipses (×10)")
        .legend(move |(x, y)| Cross::new((x + 10, y), 5, ESTIMATE.stroke_width(2)));
    for f in points() {
        chart.draw_series(LineSeries::new(
            ellipse(f.mean, scaled(f.covariance)),
            ESTIMATE.stroke_width(1),
        ))?;
    }
    Ok(())
}

/// The robot's uncertainty along the way (every tenth of the run: a circle of its major 95%
/// axis) and its final ellipse.
fn draw_robot_uncertainty(chart: &mut Chart, rec: &Record) -> DrawResult {
    let every = rec.steps.len().div_ceil(10).max(1);
    let mut first = true;
    for s in rec.steps.iter().step_by(every) {
        if let Some(i) = rec.stamps_ns.iter().position(|&t| t >= s.stamp_ns) {
            let p = rec.slam[i];
            let r = s.metrics.robot_sigma;
            let c = [[r * r, 0.0], [0.0, r * r]];
            let series = chart.draw_series(LineSeries::new(
                ellipse([p.x, p.y], scaled(c)),
                SLAM.stroke_width(1),
            ))?;
            if first {
                series
                    .label("robot 95% uncertainty (×10)")
                    .legend(move |(x, y)| Circle::new((x + 10, y), 6, SLAM.stroke_width(1)));
                first = false;
            }
        }
    }
    if let Some(p) = rec.slam.last() {
        chart.draw_series(LineSeries::new(
            ellipse([p.x, p.y], scaled(rec.final_pose_covariance)),
            SLAM.stroke_width(2),
        ))?;
    }
    Ok(())
}

fn bounds(v: &[f64]) -> (f64, f64) {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() {
        (lo, hi)
    } else {
        (-1.0, 1.0)
    }
}

/// The pose ANEES over time of a Monte Carlo evaluation with its 95% χ² band.
pub fn anees_figure(report: &crate::eval::monte_carlo::ScenarioReport, path: &Path) -> Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (1000, 500)).into_drawing_area();
    let draw = |e: DrawingAreaErrorKind<_>| anyhow!("drawing {}: {e}", path.display());
    root.fill(&WHITE).map_err(draw)?;
    let t_end = report.anees.last().map_or(1.0, |a| a.0).max(1e-3);
    let (lo, hi) = report.anees_band;
    let top = report
        .anees
        .iter()
        .map(|a| a.1)
        .fold(hi, f64::max)
        .min(10.0 * hi)
        * 1.1;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "{}: pose ANEES over {} runs ({:.0}% of steps in the 95% band)",
                report.scenario,
                report.runs,
                100.0 * report.anees_in_band
            ),
            ("sans-serif", 20),
        )
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_end, 0.0..top)
        .map_err(draw)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("ANEES (3 dof)")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(draw)?;
    let grey = RGBColor(120, 120, 120);
    for (v, label) in [(lo, "95% band"), (hi, ""), (3.0, "expected (3)")] {
        let style = if label.starts_with("expected") {
            BLACK.stroke_width(1)
        } else {
            grey.stroke_width(2)
        };
        let s = chart
            .draw_series(LineSeries::new([(0.0, v), (t_end, v)], style))
            .map_err(draw)?;
        if !label.is_empty() {
            s.label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
    }
    chart
        .draw_series(LineSeries::new(
            report.anees.iter().map(|&(t, a)| (t, a.min(top))),
            SLAM.stroke_width(2),
        ))
        .map_err(draw)?
        .label("ANEES")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], SLAM.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(draw)?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
