//! The lecture's figure of a run: true, odometry and SLAM paths, true and estimated marks and
//! lines, and 95% error ellipses of the robot and of every mark.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;

use crate::geometry::{FeatureKind, Pose2, ellipse95 as ellipse, line_segment};
use crate::run::Record;

use super::style::DrawResult;
use super::*;

/// Writes the figure of a SLAM run to `path`.
pub fn slam_figure(rec: &Record, title: &str, path: &Path) -> Result<()> {
    register_font();
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    let paths = rec.path_sample.items();
    let known = rec.truth_known;
    for p in paths
        .iter()
        .flat_map(|[t, _, s]| [known.then_some(t), Some(s)])
        .flatten()
    {
        xs.push(p.x);
        ys.push(p.y);
    }
    for m in rec.true_map.marks.values() {
        xs.push(m[0]);
        ys.push(m[1]);
    }
    // Odometry widens the view only while it stays near the rest: one that wanders off (the
    // forest's, tens of metres) would shrink the map to a corner, so it is cut at the frame.
    let (ox, oy) = (bounds(&xs), bounds(&ys));
    let near = |(lo, hi): (f64, f64), v: f64| {
        let margin = 0.25 * (hi - lo).max(1.0);
        (lo - margin..=hi + margin).contains(&v)
    };
    let odometry_clipped = !paths.iter().all(|[_, p, _]| near(ox, p.x) && near(oy, p.y));
    if !odometry_clipped {
        for [_, p, _] in paths {
            xs.push(p.x);
            ys.push(p.y);
        }
    }
    let has_lines = rec.final_map().iter().any(|f| f.kind == FeatureKind::Line);
    if has_lines {
        for f in rec.true_map.lines.iter().flat_map(|l| &l.faces) {
            xs.extend([f.start[0], f.end[0]]);
            ys.extend([f.start[1], f.end[1]]);
        }
        // Without a true map (recorded data), the estimated walls frame the view.
        if rec.true_map.lines.is_empty() {
            for f in rec
                .final_map()
                .iter()
                .filter(|f| f.kind == FeatureKind::Line)
            {
                if let Some(extent) = f.extent {
                    for p in crate::geometry::line_segment(f.mean[0], f.mean[1], extent) {
                        xs.push(p[0]);
                        ys.push(p[1]);
                    }
                }
            }
        }
    }
    let (x0, x1) = bounds(&xs);
    let (y0, y1) = bounds(&ys);
    // Equal scale on both axes.
    let span = (x1 - x0).max(y1 - y0) + 1.0;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (w, h) = (1000u32, 1000u32);
    // Ellipses centimetres across are enlarged to be seen at a room's scale; at a park's, not.
    let enlarge = if span < 50.0 { 10.0 } else { 1.0 };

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
    draw_paths(&mut chart, rec, odometry_clipped).map_err(draw)?;
    if rec.final_map().iter().any(|f| f.kind == FeatureKind::Point) {
        draw_marks(&mut chart, rec, enlarge).map_err(draw)?;
    }
    draw_robot_uncertainty(&mut chart, rec, enlarge).map_err(draw)?;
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

/// The true walls and the mapped lines over their seen extent.
pub(super) fn draw_lines(chart: &mut Chart, rec: &Record) -> DrawResult {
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
pub(super) fn draw_paths(chart: &mut Chart, rec: &Record, odometry_clipped: bool) -> DrawResult {
    let xy = |p: &Pose2| (p.x, p.y);
    let odometry = if odometry_clipped {
        "odometry only (leaves the frame)"
    } else {
        "odometry only"
    };
    let paths = rec.path_sample.items();
    for (i, color, label) in [
        (0, BLACK, "true path"),
        (1, ODOMETRY, odometry),
        (2, SLAM, "SLAM estimate"),
    ] {
        if paths.is_empty() || (i == 0 && !rec.truth_known) {
            continue;
        }
        let path = paths.iter().map(|p| xy(&p[i]));
        chart
            .draw_series(LineSeries::new(path, color.stroke_width(2)))?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    Ok(())
}

/// A covariance whose ellipse is `k` times larger.
pub(super) fn scaled(c: [[f64; 2]; 2], k: f64) -> [[f64; 2]; 2] {
    c.map(|row| row.map(|v| k * k * v))
}

/// " (×k)" for enlarged ellipses.
pub(super) fn times(k: f64) -> String {
    if k == 1.0 {
        String::new()
    } else {
        format!(" (×{k})")
    }
}

/// True marks, estimated marks and their 95% ellipses.
pub(super) fn draw_marks(chart: &mut Chart, rec: &Record, k: f64) -> DrawResult {
    let points = || {
        rec.final_map()
            .iter()
            .filter(|f| f.kind == FeatureKind::Point)
    };
    // Hundreds of marks (the forest) get small symbols, or they merge into one blot.
    let (dot, cross) = if rec.true_map.marks.len() > 200 {
        (2, 3)
    } else {
        (6, 6)
    };
    if !rec.true_map.marks.is_empty() {
        chart
            .draw_series(
                rec.true_map
                    .marks
                    .values()
                    .map(|m| Circle::new((m[0], m[1]), dot, BLACK.filled())),
            )?
            .label("true marks")
            .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
    }
    chart
        .draw_series(points().map(|f| {
            Cross::new(
                (f.mean[0], f.mean[1]),
                cross,
                ESTIMATE.stroke_width(if cross > 3 { 2 } else { 1 }),
            )
        }))?
        .label(format!("estimated marks, 95% ellipses{}", times(k)))
        .legend(move |(x, y)| Cross::new((x + 10, y), 5, ESTIMATE.stroke_width(2)));
    for f in points() {
        chart.draw_series(LineSeries::new(
            ellipse(f.mean, scaled(f.covariance, k)),
            ESTIMATE.stroke_width(1),
        ))?;
    }
    Ok(())
}

/// The robot's uncertainty along the way (every tenth of the run: a circle of its major 95%
/// axis) and its final ellipse.
pub(super) fn draw_robot_uncertainty(chart: &mut Chart, rec: &Record, k: f64) -> DrawResult {
    let steps = rec.pose_sample.items();
    let every = steps.len().div_ceil(10).max(1);
    let mut first = true;
    for (p, r) in steps.iter().step_by(every) {
        let c = [[r * r, 0.0], [0.0, r * r]];
        let series = chart.draw_series(LineSeries::new(
            ellipse([p.x, p.y], scaled(c, k)),
            SLAM.stroke_width(1),
        ))?;
        if first {
            series
                .label(format!("robot 95% uncertainty{}", times(k)))
                .legend(move |(x, y)| Circle::new((x + 10, y), 6, SLAM.stroke_width(1)));
            first = false;
        }
    }
    if let Some([_, _, p]) = rec.last {
        chart.draw_series(LineSeries::new(
            ellipse([p.x, p.y], scaled(rec.final_pose_covariance, k)),
            SLAM.stroke_width(2),
        ))?;
    }
    Ok(())
}
