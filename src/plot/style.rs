//! What every figure shares: the embedded font, the colours, the legend, the axes' bounds.

use std::sync::Once;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;

/// What drawing on a bitmap returns.
pub(super) type DrawResult = std::result::Result<
    (),
    DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>,
>;

static FONT: Once = Once::new();

/// Registers the embedded DejaVu Sans as plotters' "sans-serif" (no system fonts needed).
pub(super) fn register_font() {
    FONT.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

pub(super) type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

pub(super) const ESTIMATE: RGBColor = RGBColor(200, 20, 60);
pub(super) const ODOMETRY: RGBColor = RGBColor(230, 120, 20);
pub(super) const SLAM: RGBColor = RGBColor(30, 90, 220);

/// The series' legend, upper right, as every figure here draws it.
pub(super) fn legend<'a, 'b: 'a>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
) -> DrawResult {
    legend_at(chart, SeriesLabelPosition::UpperRight)
}

/// The series' legend at `position`, on any axes (the log-scale figures' too).
pub(super) fn legend_at<'a, 'b: 'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, Cartesian2d<X, Y>>,
    position: SeriesLabelPosition,
) -> DrawResult {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
}

/// A run axis' tick label: the run's number, none between runs (a few runs' axis has ticks at
/// halves, which `{:.0}` would label twice with the same run).
pub(super) fn run_label(x: &f64) -> String {
    if (x - x.round()).abs() < 1e-6 {
        format!("{:.0}", x.round().abs())
    } else {
        String::new()
    }
}

pub(super) fn bounds(v: &[f64]) -> (f64, f64) {
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if lo.is_finite() {
        (lo, hi)
    } else {
        (-1.0, 1.0)
    }
}

/// A time series cut where its samples are more than ten times their median interval apart
/// (a lidar outage, a stretch without scans), so that no line is drawn across time without
/// estimates.
pub(super) fn segments<T>(points: &[T], t: impl Fn(&T) -> f64) -> Vec<&[T]> {
    let mut dt: Vec<f64> = points.windows(2).map(|w| t(&w[1]) - t(&w[0])).collect();
    dt.sort_by(f64::total_cmp);
    let gap = 10.0 * dt.get(dt.len() / 2).copied().unwrap_or(0.0);
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..points.len() {
        if gap > 0.0 && t(&points[i]) - t(&points[i - 1]) > gap {
            out.push(&points[start..i]);
            start = i;
        }
    }
    if start < points.len() {
        out.push(&points[start..]);
    }
    out
}
