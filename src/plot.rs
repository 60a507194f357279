//! The lecture's figure as a PNG: true, odometry and SLAM paths, true and estimated marks, and
//! 95% error ellipses of the robot and of every mark.

use std::path::Path;
use std::sync::Once;

use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::eval::SlamRecord;
use crate::slam::FeatureKind;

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

use crate::log::ellipse95 as ellipse;

/// Writes the figure of a SLAM run to `path`.
pub fn slam_figure(rec: &SlamRecord, title: &str, path: &Path) -> Result<()> {
    register_font();
    let xy = |p: &crate::geometry::Pose2| (p.x, p.y);
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for p in rec.truth.iter().chain(&rec.odometry).chain(&rec.slam) {
        xs.push(p.x);
        ys.push(p.y);
    }
    for m in rec.true_marks.values() {
        xs.push(m[0]);
        ys.push(m[1]);
    }
    let has_lines = rec.final_map.iter().any(|f| f.kind == FeatureKind::Line);
    if has_lines {
        for f in rec.true_lines.iter().flat_map(|l| &l.faces) {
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

    let est = RGBColor(200, 20, 60);
    if has_lines {
        let grey = RGBColor(150, 150, 150);
        let mut first = true;
        for f in rec.true_lines.iter().flat_map(|l| &l.faces) {
            let series = chart
                .draw_series(LineSeries::new(
                    [(f.start[0], f.start[1]), (f.end[0], f.end[1])],
                    grey.stroke_width(5),
                ))
                .map_err(draw)?;
            if first {
                series.label("true walls").legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(5))
                });
                first = false;
            }
        }
        let mut first = true;
        for f in rec.final_map.iter().filter(|f| f.kind == FeatureKind::Line) {
            let Some([t0, t1]) = f.extent else { continue };
            let (rho, phi) = (f.mean[0], f.mean[1]);
            let (n, d) = ([phi.cos(), phi.sin()], [-phi.sin(), phi.cos()]);
            let at = |t: f64| (rho * n[0] + t * d[0], rho * n[1] + t * d[1]);
            let series = chart
                .draw_series(LineSeries::new([at(t0), at(t1)], est.stroke_width(2)))
                .map_err(draw)?;
            if first {
                series
                    .label("estimated lines (seen extent)")
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], est.stroke_width(2))
                    });
                first = false;
            }
        }
    }
    let odo_color = RGBColor(230, 120, 20);
    let slam_color = RGBColor(30, 90, 220);
    chart
        .draw_series(LineSeries::new(
            rec.truth.iter().map(xy),
            BLACK.stroke_width(2),
        ))
        .map_err(draw)?
        .label("true path")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(
            rec.odometry.iter().map(xy),
            odo_color.stroke_width(2),
        ))
        .map_err(draw)?
        .label("odometry only")
        .legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 20, y)], odo_color.stroke_width(2))
        });
    chart
        .draw_series(LineSeries::new(
            rec.slam.iter().map(xy),
            slam_color.stroke_width(2),
        ))
        .map_err(draw)?
        .label("SLAM estimate")
        .legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 20, y)], slam_color.stroke_width(2))
        });

    if rec.final_map.iter().any(|f| f.kind == FeatureKind::Point) {
        chart
            .draw_series(
                rec.true_marks
                    .values()
                    .map(|m| Circle::new((m[0], m[1]), 6, BLACK.filled())),
            )
            .map_err(draw)?
            .label("true marks")
            .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
        chart
            .draw_series(
                rec.final_map
                    .iter()
                    .filter(|f| f.kind == FeatureKind::Point)
                    .map(|f| Cross::new((f.mean[0], f.mean[1]), 6, est.stroke_width(2))),
            )
            .map_err(draw)?
            .label("estimated marks, 95% ellipses (×10)")
            .legend(move |(x, y)| Cross::new((x + 10, y), 5, est.stroke_width(2)));
    }
    // The ellipses are centimetres across: drawn 10× enlarged to be visible at this scale.
    let scaled = |c: [[f64; 2]; 2]| {
        [
            [100.0 * c[0][0], 100.0 * c[0][1]],
            [100.0 * c[1][0], 100.0 * c[1][1]],
        ]
    };
    for f in rec
        .final_map
        .iter()
        .filter(|f| f.kind == FeatureKind::Point)
    {
        chart
            .draw_series(LineSeries::new(
                ellipse(f.mean, scaled(f.covariance)),
                est.stroke_width(1),
            ))
            .map_err(draw)?;
    }
    // The robot's uncertainty along the way (every tenth of the run: a circle of its major
    // 95% axis) and its final ellipse.
    let every = rec.steps.len().div_ceil(10).max(1);
    let mut first = true;
    for s in rec.steps.iter().step_by(every) {
        if let Some(i) = rec.stamps_ns.iter().position(|&t| t >= s.stamp_ns) {
            let p = rec.slam[i];
            let r = s.robot_sigma_after;
            let c = [[r * r, 0.0], [0.0, r * r]];
            let series = chart
                .draw_series(LineSeries::new(
                    ellipse([p.x, p.y], scaled(c)),
                    slam_color.stroke_width(1),
                ))
                .map_err(draw)?;
            if first {
                series
                    .label("robot 95% uncertainty (×10)")
                    .legend(move |(x, y)| Circle::new((x + 10, y), 6, slam_color.stroke_width(1)));
                first = false;
            }
        }
    }
    if let Some(p) = rec.slam.last() {
        chart
            .draw_series(LineSeries::new(
                ellipse([p.x, p.y], scaled(rec.final_pose_covariance)),
                slam_color.stroke_width(2),
            ))
            .map_err(draw)?;
    }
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

fn bounds(v: &[f64]) -> (f64, f64) {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() {
        (lo, hi)
    } else {
        (-1.0, 1.0)
    }
}
