//! The figures of Monte Carlo evaluations and studies: ANEES and NIS over time with their χ²
//! bands, errors, ATE per run, Allan deviations.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use plotters::prelude::*;

use super::*;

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
                "{}: pose ANEES over {} runs ({:.0}% of steps in the 95% band){}",
                report.scenario,
                report.runs,
                100.0 * report.anees_in_band,
                if report.anees.iter().any(|a| a.1 > top) {
                    format!("; above {top:.0} drawn at the top")
                } else {
                    String::new()
                }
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
    for (i, part) in segments(&report.anees, |a| a.0).into_iter().enumerate() {
        let s = chart
            .draw_series(LineSeries::new(
                part.iter().map(|&(t, a)| (t, a.min(top))),
                SLAM.stroke_width(2),
            ))
            .map_err(draw)?;
        if i == 0 {
            s.label("ANEES")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], SLAM.stroke_width(2)));
        }
    }
    legend(&mut chart).map_err(draw)?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Colours of estimators side by side, in the order of the report.
pub(super) const PALETTE: [RGBColor; 6] = [
    SLAM,
    ESTIMATE,
    RGBColor(40, 160, 80),
    ODOMETRY,
    RGBColor(130, 60, 180),
    RGBColor(0, 150, 170),
];

/// Several estimators' pose ANEES over time on one scenario (same seeds), on a log scale
/// (one inconsistent estimator's hundreds would flatten the others'), with the 95% band.
pub fn estimators_anees_figure(
    reports: &[&crate::eval::monte_carlo::ScenarioReport],
    path: &Path,
) -> Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (1000, 520)).into_drawing_area();
    let draw = |e: DrawingAreaErrorKind<_>| anyhow!("drawing {}: {e}", path.display());
    root.fill(&WHITE).map_err(draw)?;
    let first = reports[0];
    let (lo, hi) = first.anees_band;
    let t_end = reports
        .iter()
        .filter_map(|r| r.anees.last().map(|a| a.0))
        .fold(1e-3, f64::max);
    let values = || reports.iter().flat_map(|r| r.anees.iter().map(|a| a.1));
    let top = values().filter(|v| v.is_finite()).fold(hi, f64::max).min(1e6) * 1.5;
    let bottom = values()
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold(lo, f64::min)
        .max(1e-3)
        / 1.5;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "{}: pose ANEES, {} runs per estimator on the same seeds{}",
                first.scenario,
                first.runs,
                if values().any(|v| v > top) {
                    format!(" (above {:.0e} at the top)", top)
                } else {
                    String::new()
                }
            ),
            ("sans-serif", 20),
        )
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, (bottom..top).log_scale())
        .map_err(draw)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc("ANEES (3 dof)")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(draw)?;
    let grey = RGBColor(120, 120, 120);
    for (v, label) in [(lo, "95% band"), (hi, "")] {
        let s = chart
            .draw_series(LineSeries::new([(0.0, v), (t_end, v)], grey.stroke_width(2)))
            .map_err(draw)?;
        if !label.is_empty() {
            s.label(label).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(2))
            });
        }
    }
    for (k, r) in reports.iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        let inside = format!(
            "{} ({:.0}% in band, mean {})",
            r.estimator_name(),
            100.0 * r.anees_in_band,
            crate::eval::monte_carlo::compact(r.anees_mean)
        );
        for (i, part) in segments(&r.anees, |a| a.0).into_iter().enumerate() {
            let s = chart
                .draw_series(LineSeries::new(
                    part.iter()
                        .filter(|a| a.1.is_finite())
                        .map(|&(t, a)| (t, a.clamp(bottom, top))),
                    colour.stroke_width(2),
                ))
                .map_err(draw)?;
            if i == 0 {
                s.label(inside.clone()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            }
        }
    }
    legend_at(&mut chart, SeriesLabelPosition::UpperLeft).map_err(draw)?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// An IMU sensor's Allan deviation on log-log axes: the measured curve (points), the error
/// model's (a line), and the datasheet's two figures marked: the noise density at τ = 1 s and
/// the bias instability as the floor. For `examples/imu_allan.rs` (so built with `internals`).
#[cfg(feature = "internals")]
pub fn allan_figure(
    title: &str,
    unit: &str,
    measured: &[(f64, f64)],
    model: &[(f64, f64)],
    noise_density: f64,
    bias_instability: f64,
    path: &Path,
) -> Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (900, 560)).into_drawing_area();
    let draw = |e: DrawingAreaErrorKind<_>| anyhow!("drawing {}: {e}", path.display());
    root.fill(&WHITE).map_err(draw)?;
    let all = || measured.iter().chain(model).copied();
    let (t0, t1) = all().fold((f64::INFINITY, 0.0f64), |(a, b), (t, _)| (a.min(t), b.max(t)));
    let (y0, y1) = all()
        .map(|p| p.1)
        .chain([noise_density, bias_instability])
        .filter(|v| *v > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 19))
        .margin(16)
        .x_label_area_size(42)
        .y_label_area_size(80)
        .build_cartesian_2d((t0..t1).log_scale(), (y0 / 1.5..y1 * 1.5).log_scale())
        .map_err(draw)?;
    chart
        .configure_mesh()
        .x_desc("τ (s)")
        .y_desc(format!("Allan deviation ({unit})"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(draw)?;
    let (blue, orange, grey) = (PALETTE[0], PALETTE[3], RGBColor(110, 110, 110));
    chart
        .draw_series(LineSeries::new(model.iter().copied(), orange.stroke_width(2)))
        .map_err(draw)?
        .label("the error model (hw::imu::Model::allan_deviation)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], orange.stroke_width(2)));
    chart
        .draw_series(
            measured
                .iter()
                .map(|&p| Circle::new(p, 3, blue.filled())),
        )
        .map_err(draw)?
        .label("the simulated sensor, measured (overlapping ADEV)")
        .legend(move |(x, y)| Circle::new((x + 10, y), 3, blue.filled()));
    chart
        .draw_series(LineSeries::new(
            [(t0, bias_instability), (t1, bias_instability)],
            grey.stroke_width(1),
        ))
        .map_err(draw)?
        .label(format!("bias instability {bias_instability:.3e} (the datasheet's)"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(1)));
    chart
        .draw_series([Cross::new((1.0, noise_density), 8, BLACK.stroke_width(2))])
        .map_err(draw)?
        .label(format!("noise density {noise_density:.3e}/√Hz at τ = 1 s (the datasheet's)"))
        .legend(|(x, y)| Cross::new((x + 10, y), 6, BLACK.stroke_width(2)));
    legend_at(&mut chart, SeriesLabelPosition::UpperRight).map_err(draw)?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Several estimators' ATE per run on one scenario: a group of bars per seed, one bar per
/// estimator.
pub fn estimators_ate_figure(
    reports: &[&crate::eval::monte_carlo::ScenarioReport],
    path: &Path,
) -> Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (1000, 450)).into_drawing_area();
    let draw = |e: DrawingAreaErrorKind<_>| anyhow!("drawing {}: {e}", path.display());
    root.fill(&WHITE).map_err(draw)?;
    let runs = reports.iter().map(|r| r.per_run.len()).max().unwrap_or(0);
    let ates = || {
        reports
            .iter()
            .flat_map(|r| r.per_run.iter().map(|m| m.ate))
            .filter(|v| v.is_finite() && *v > 0.0)
    };
    let highest = ates().fold(1e-3, f64::max) * 1.5;
    let bottom = ates().fold(highest / 10.0, f64::min) / 1.5;
    // Head room for the legend (one ~20 px row per estimator, of the plot's ~370 px), so that
    // it covers no bar: the bars keep the lower part of the log axis.
    let legend = ((reports.len() as f64 * 20.0 + 20.0) / 370.0).min(0.6);
    let top = bottom * (highest / bottom).powf(1.0 / (1.0 - legend));
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "{}: ATE RMSE per run and estimator (log scale)",
                reports[0].scenario
            ),
            ("sans-serif", 18),
        )
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(-0.5..runs as f64 - 0.5, (bottom..top).log_scale())
        .map_err(draw)?;
    chart
        .configure_mesh()
        .x_desc("run (seed = scenario seed + run)")
        .y_desc("ATE RMSE (m)")
        .label_style(("sans-serif", 13))
        .x_label_formatter(&run_label)
        .draw()
        .map_err(draw)?;
    let width = 0.8 / reports.len() as f64;
    for (k, r) in reports.iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        let label = format!(
            "{} (mean {:.3} m)",
            r.estimator_name(),
            r.metrics.get("ate").map_or(f64::NAN, |s| s.mean)
        );
        chart
            .draw_series(r.per_run.iter().enumerate().map(|(i, m)| {
                let x = i as f64 - 0.4 + k as f64 * width;
                Rectangle::new(
                    [(x, bottom), (x + width * 0.9, m.ate.clamp(bottom, top))],
                    colour.filled(),
                )
            }))
            .map_err(draw)?
            .label(label)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], colour.filled()));
    }
    legend_at(&mut chart, SeriesLabelPosition::UpperRight).map_err(draw)?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// The x, y and θ errors of every run against time (thin blue lines), each between its own
/// ±2σ (thin red lines): a consistent filter keeps about 95% of the blue inside the red.
pub fn errors_figure(report: &crate::eval::monte_carlo::ScenarioReport, path: &Path) -> Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (1000, 900)).into_drawing_area();
    let draw = |e: DrawingAreaErrorKind<_>| anyhow!("drawing {}: {e}", path.display());
    root.fill(&WHITE).map_err(draw)?;
    let (title, panels) = root.split_vertically(40);
    title
        .draw_text(
            &format!(
                "{}: pose errors of {} runs (blue) and their ±2σ (red)",
                report.scenario, report.runs
            ),
            &("sans-serif", 20).into_text_style(&title),
            (16, 10),
        )
        .map_err(draw)?;
    let traces = &report.plot.traces;
    let t_end = traces
        .iter()
        .filter_map(|t| t.last())
        .map(|p| p.t)
        .fold(1e-3, f64::max);
    let names = ["x error (m)", "y error (m)", "θ error (°)"];
    for (axis, area) in panels.split_evenly((3, 1)).iter().enumerate() {
        let scale = if axis == 2 {
            180.0 / std::f64::consts::PI
        } else {
            1.0
        };
        // The scale of the larger of the errors and the 2σ, ignoring the first steps' spikes.
        let mut values: Vec<f64> = traces
            .iter()
            .flatten()
            .flat_map(|p| [p.error[axis].abs(), 2.0 * p.sigma[axis]])
            .map(|v| v * scale)
            .filter(|v| v.is_finite())
            .collect();
        values.sort_by(f64::total_cmp);
        let top = values
            .get(values.len().saturating_sub(1) * 995 / 1000)
            .copied()
            .unwrap_or(1.0)
            .max(1e-6)
            * 1.15;
        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, -top..top)
            .map_err(draw)?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .y_desc(names[axis])
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(draw)?;
        let clip = |v: f64| v.clamp(-top, top);
        for trace in traces.iter().flat_map(|t| segments(t, |p| p.t)) {
            for sign in [-2.0, 2.0] {
                chart
                    .draw_series(LineSeries::new(
                        trace
                            .iter()
                            .map(|p| (p.t, clip(sign * p.sigma[axis] * scale))),
                        ESTIMATE.mix(0.35).stroke_width(1),
                    ))
                    .map_err(draw)?;
            }
            chart
                .draw_series(LineSeries::new(
                    trace.iter().map(|p| (p.t, clip(p.error[axis] * scale))),
                    SLAM.mix(0.35).stroke_width(1),
                ))
                .map_err(draw)?;
        }
    }
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// The NIS of every update of every run, one histogram per observation kind (as a density),
/// against the χ² density with 2 degrees of freedom a consistent filter's NIS follows.
pub fn nis_figure(report: &crate::eval::monte_carlo::ScenarioReport, path: &Path) -> Result<()> {
    use statrs::distribution::{ChiSquared, Continuous, ContinuousCDF};
    register_font();
    let kinds: Vec<_> = report
        .plot
        .nis
        .iter()
        .filter(|(_, v)| !v.is_empty())
        .collect();
    let root =
        BitMapBackend::new(path, (1000, 450 * kinds.len().max(1) as u32)).into_drawing_area();
    let draw = |e: DrawingAreaErrorKind<_>| anyhow!("drawing {}: {e}", path.display());
    root.fill(&WHITE).map_err(draw)?;
    let chi2 = ChiSquared::new(2.0).expect("2 dof");
    // NIS above 12 (χ²(2) tail 0.25%) go to the last bin.
    let (top, bins) = (12.0, 48);
    let width = top / bins as f64;
    for ((kind, values), area) in kinds.iter().zip(root.split_evenly((kinds.len().max(1), 1))) {
        let mut counts = vec![0usize; bins];
        for v in values.iter().filter(|v| v.is_finite()) {
            counts[((v / width) as usize).min(bins - 1)] += 1;
        }
        let n = values.len() as f64;
        let density: Vec<f64> = counts.iter().map(|&c| c as f64 / (n * width)).collect();
        let y_top = density.iter().copied().fold(0.5, f64::max) * 1.1;
        let stats = report.nis.get(kind);
        let mut chart = ChartBuilder::on(&area)
            .caption(
                format!(
                    "{}: NIS of {} {} updates, {} runs: mean {:.2}, expected {:.2}, band [{:.2}, {:.2}] (last bin: ≥ {top})",
                    report.scenario,
                    values.len(),
                    kind.name(),
                    report.runs,
                    stats.map_or(f64::NAN, |s| s.mean),
                    stats.map_or(f64::NAN, |s| s.expected),
                    stats.map_or(f64::NAN, |s| s.band.0),
                    stats.map_or(f64::NAN, |s| s.band.1),
                ),
                ("sans-serif", 17),
            )
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..top, 0.0..y_top)
            .map_err(draw)?;
        chart
            .configure_mesh()
            .x_desc("NIS (2 dof)")
            .y_desc("density")
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(draw)?;
        chart
            .draw_series(density.iter().enumerate().map(|(i, &d)| {
                let x0 = i as f64 * width;
                Rectangle::new(
                    [(x0, 0.0), (x0 + width, d.min(y_top))],
                    SLAM.mix(0.45).filled(),
                )
            }))
            .map_err(draw)?
            .label("observed")
            .legend(|(x, y)| {
                Rectangle::new([(x, y - 5), (x + 20, y + 5)], SLAM.mix(0.45).filled())
            });
        // Gated updates: the χ² density truncated at the gate (zero above it, scaled by 1/F(g)).
        let gate = stats.and_then(|s| s.gate).unwrap_or(f64::INFINITY);
        let kept = if gate.is_finite() {
            chi2.cdf(gate)
        } else {
            1.0
        };
        chart
            .draw_series(LineSeries::new(
                (0..=240).map(|i| {
                    let x = top * i as f64 / 240.0;
                    let d = if x < gate { chi2.pdf(x) / kept } else { 0.0 };
                    (x, d.min(y_top))
                }),
                BLACK.stroke_width(2),
            ))
            .map_err(draw)?
            .label(if gate.is_finite() {
                format!("χ² density, 2 dof, below the gate D² = {gate:.2}")
            } else {
                "χ² density, 2 dof".to_owned()
            })
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        legend(&mut chart).map_err(draw)?;
    }
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// The ATE of every run (bars), with the odometry's ATE of the same run (orange marks).
pub fn ate_figure(report: &crate::eval::monte_carlo::ScenarioReport, path: &Path) -> Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (1000, 450)).into_drawing_area();
    let draw = |e: DrawingAreaErrorKind<_>| anyhow!("drawing {}: {e}", path.display());
    root.fill(&WHITE).map_err(draw)?;
    let runs = &report.per_run;
    let top = runs
        .iter()
        .flat_map(|m| [m.ate, m.odometry_ate])
        .filter(|v| v.is_finite())
        .fold(1e-3, f64::max)
        * 1.15;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "{}: ATE RMSE per run (SLAM bars, odometry marks; mean SLAM {:.3} m)",
                report.scenario,
                report.metrics.get("ate").map_or(f64::NAN, |s| s.mean)
            ),
            ("sans-serif", 18),
        )
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(-0.5..runs.len() as f64 - 0.5, 0.0..top)
        .map_err(draw)?;
    chart
        .configure_mesh()
        .x_desc("run (seed = scenario seed + run)")
        .y_desc("ATE RMSE (m)")
        .label_style(("sans-serif", 13))
        .x_label_formatter(&run_label)
        .draw()
        .map_err(draw)?;
    chart
        .draw_series(runs.iter().enumerate().map(|(i, m)| {
            let x = i as f64;
            Rectangle::new([(x - 0.35, 0.0), (x + 0.35, m.ate.min(top))], SLAM.filled())
        }))
        .map_err(draw)?
        .label("SLAM")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], SLAM.filled()));
    chart
        .draw_series(
            runs.iter().enumerate().map(|(i, m)| {
                Circle::new((i as f64, m.odometry_ate.min(top)), 4, ODOMETRY.filled())
            }),
        )
        .map_err(draw)?
        .label("odometry")
        .legend(|(x, y)| Circle::new((x + 10, y), 4, ODOMETRY.filled()));
    legend(&mut chart).map_err(draw)?;
    root.present()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
