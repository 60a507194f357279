//! Run logs: MCAP ([`mcap`]) for Foxglove and for replay, rerun recordings ([`rrd`]), and
//! [`replay`], which re-runs the estimator from an MCAP's sensor channels alone.
//!
//! Every format is a [`Sink`]; [`Tee`] hands each message to all the enabled ones, so a run
//! without `--mcap` / `--rrd` pays nothing.

pub mod mcap;
pub mod replay;
pub mod rrd;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use crate::estimator::{ObservationTruth, StepLog};
use crate::geometry::Pose2;
use crate::mission::{RunEnd, RunStart, Sink};
use crate::msg::{LaserScan, LineScan, OdometryDelta, PointScan, WheelTicks};
use crate::sim::{GroundTruth, RayHit};

/// One encoder reading's odometry: the increment since the previous reading (none at the first)
/// and the odometry-only pose after it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct OdometryRecord {
    pub stamp_ns: u64,
    pub delta: Option<OdometryDelta>,
    pub pose: Pose2,
}

/// The 95% ellipse of a 2×2 covariance around `centre`, as a closed polyline of 49 points.
pub fn ellipse95(centre: [f64; 2], c: [[f64; 2]; 2]) -> Vec<(f64, f64)> {
    // χ²₂ quantile at 0.95.
    let k = 5.991_464_547_107_979_f64.sqrt();
    let m = nalgebra::Matrix2::new(c[0][0], c[0][1], c[1][0], c[1][1]);
    let eig = nalgebra::SymmetricEigen::new(0.5 * (m + m.transpose()));
    (0..=48)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 48.0;
            let u = nalgebra::Vector2::new(
                k * eig.eigenvalues[0].max(0.0).sqrt() * a.cos(),
                k * eig.eigenvalues[1].max(0.0).sqrt() * a.sin(),
            );
            let p = eig.eigenvectors * u;
            (centre[0] + p.x, centre[1] + p.y)
        })
        .collect()
}

/// Hands everything to every sink it holds.
#[derive(Default)]
pub struct Tee {
    pub sinks: Vec<Box<dyn Sink>>,
}

impl Sink for Tee {
    fn start(&mut self, start: &RunStart) {
        self.sinks.iter_mut().for_each(|s| s.start(start));
    }
    fn truth(&mut self, truth: &GroundTruth) {
        self.sinks.iter_mut().for_each(|s| s.truth(truth));
    }
    fn wheel_ticks(&mut self, ticks: &WheelTicks) {
        self.sinks.iter_mut().for_each(|s| s.wheel_ticks(ticks));
    }
    fn odometry(&mut self, stamp_ns: u64, delta: Option<&OdometryDelta>, pose: &Pose2) {
        self.sinks
            .iter_mut()
            .for_each(|s| s.odometry(stamp_ns, delta, pose));
    }
    fn scan(&mut self, scan: &LaserScan, truth: &[RayHit]) {
        self.sinks.iter_mut().for_each(|s| s.scan(scan, truth));
    }
    fn marks(&mut self, marks: &PointScan) {
        self.sinks.iter_mut().for_each(|s| s.marks(marks));
    }
    fn lines(&mut self, lines: &LineScan) {
        self.sinks.iter_mut().for_each(|s| s.lines(lines));
    }
    fn observation_truth(&mut self, truth: &ObservationTruth) {
        self.sinks
            .iter_mut()
            .for_each(|s| s.observation_truth(truth));
    }
    fn slam_step(&mut self, step: &StepLog) {
        self.sinks.iter_mut().for_each(|s| s.slam_step(step));
    }
    /// Finishes every sink, even when one fails; reports the first failure.
    fn finish(&mut self, end: Option<&RunEnd>) -> Result<()> {
        let mut first = None;
        for s in &mut self.sinks {
            if let Err(e) = s.finish(end)
                && first.is_none()
            {
                first = Some(e);
            }
        }
        first.map_or(Ok(()), Err)
    }
    fn report(&self) -> Option<String> {
        let lines: Vec<String> = self.sinks.iter().filter_map(|s| s.report()).collect();
        (!lines.is_empty()).then(|| lines.join("\n"))
    }
}
