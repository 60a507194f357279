//! Perception: what a robot's software makes of a laser scan. Both extractors work in the
//! sensor frame, on the scan alone ([`crate::msg::LaserScan`]), and give observations with
//! covariances ([`crate::msg::LineObs`], [`crate::msg::PointObs`]).

pub mod lines;
pub mod marks;

use nalgebra::Vector2;

use crate::msg::LaserScan;

/// Beam `i`'s return as a point in the sensor frame, m.
pub fn point(scan: &LaserScan, i: usize) -> Vector2<f64> {
    let (s, c) = scan.angle(i).sin_cos();
    Vector2::new(scan.ranges[i] * c, scan.ranges[i] * s)
}

/// The scan's returns cut into runs, as beam indices in beam order: two returns are in one run
/// when they are neighbours (or one lost beam apart: a single dropout does not split a run) and
/// at most `max_gap` metres apart. On a full-circle scan the last run continues into the first.
pub fn clusters(scan: &LaserScan, max_gap: f64) -> Vec<Vec<usize>> {
    let n = scan.ranges.len();
    let joins = |a: usize, b: usize| {
        let step = (b + n - a) % n;
        (1..=2).contains(&step) && (point(scan, a) - point(scan, b)).norm() <= max_gap
    };
    let mut runs: Vec<Vec<usize>> = Vec::new();
    for i in (0..n).filter(|&i| scan.ranges[i].is_finite() && scan.ranges[i] > 0.0) {
        match runs.last_mut() {
            Some(r) if joins(*r.last().expect("runs are never empty"), i) => r.push(i),
            _ => runs.push(vec![i]),
        }
    }
    let full = (scan.angle_increment * n as f64 - std::f64::consts::TAU).abs() < 1e-9;
    if full && runs.len() > 1 {
        let last = *runs[runs.len() - 1].last().expect("runs are never empty");
        if joins(last, runs[0][0]) {
            let mut tail = runs.pop().expect("more than one run");
            tail.append(&mut runs[0]);
            runs[0] = tail;
        }
    }
    runs
}
