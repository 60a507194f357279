//! Your estimator in the testbed's closed loop, in Rust: implement `mjslam::seam::Estimator`
//! and hand a builder of it to `Mission::with_estimator`. The testbed feeds it the odometry
//! and each scan's observations, steers the robot by its pose (`[control] steer_by = "slam"`)
//! and scores it against the truth it keeps to itself, as it scores the built-in estimators.
//!
//! This one is dead reckoning, the smallest estimator there is: it compounds each odometry
//! increment onto its pose and propagates its covariance, and ignores the scans.
//!
//!     cargo run --release --example own_estimator -- scenarios/two_rows.toml

use mjslam::estimate::FeatureEstimate;
use mjslam::geometry::Pose2;
use mjslam::msg::{LaserScan, LineScan, OdometryDelta, PointScan};
use mjslam::seam::{Description, Estimator, ScanReport};
use nalgebra::Matrix3;

/// Dead reckoning: `x ⊕ u`, `P ← J1 P J1ᵀ + J2 Q J2ᵀ`.
pub struct DeadReckoning {
    pose: Pose2,
    p: Matrix3<f64>,
    /// Raw scans seen (the testbed hands every one, before its observations).
    pub scans: usize,
}

impl DeadReckoning {
    /// From what the robot's software knows at the start.
    pub fn new(d: &Description) -> Self {
        Self {
            pose: d.start,
            p: Matrix3::zeros(),
            scans: 0,
        }
    }
}

impl Estimator for DeadReckoning {
    fn odometry(&mut self, delta: &OdometryDelta) {
        let (next, j1, j2) = self
            .pose
            .compose(&Pose2::new(delta.dx, delta.dy, delta.dtheta));
        let q = Matrix3::from_fn(|r, c| delta.covariance[r][c]);
        self.p = j1 * self.p * j1.transpose() + j2 * q * j2.transpose();
        self.pose = next;
    }

    fn laser(&mut self, _scan: &LaserScan) {
        self.scans += 1;
    }

    fn scan(&mut self, _: u64, _: Option<&PointScan>, _: Option<&LineScan>) -> ScanReport {
        ScanReport::default()
    }

    fn pose(&self) -> Pose2 {
        self.pose
    }

    fn pose_covariance(&self) -> Option<[[f64; 3]; 3]> {
        Some(std::array::from_fn(|r| {
            std::array::from_fn(|c| self.p[(r, c)])
        }))
    }

    fn map(&self) -> Vec<FeatureEstimate> {
        Vec::new()
    }

    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

fn main() -> anyhow::Result<()> {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "scenarios/two_rows.toml".to_owned());
    let scenario = mjslam::scenario::LoadedScenario::load(std::path::Path::new(&path))?;
    let mut mission =
        mjslam::mission::Mission::with_estimator(scenario, "my dead reckoning", |d| {
            println!(
                "told: wheels {:?} m, track {} m, lidar {} beams at {} Hz",
                d.robot.wheel_radius, d.robot.track, d.lidar.beams, d.lidar.rate
            );
            Box::new(DeadReckoning::new(d))
        })?;
    let summary = mission.run(&mut mjslam::run::NoSink)?;
    println!("{summary}");
    Ok(())
}
