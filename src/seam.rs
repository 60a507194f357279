//! The seam: the testbed's contract with any estimator.
//!
//! An estimator gets only what a robot's software gets: odometry increments with their
//! covariance, and each scan's observations as the testbed's perception gives them (marks and
//! lines with their covariances; ids only where the scenario grants known correspondence). It
//! gives back its pose (with its covariance if it has one), its map, and for each observation
//! the decision it took. No ground truth crosses the seam: nothing in this module's types
//! holds the simulator's truth (`tests/architecture.rs` checks that this module uses only
//! `geometry`, `msg` and `estimate`). The testbed (`crate::estimator::Estimator`) scores the
//! outputs against the truth, measures the step time, and hands everything to the run's sinks.
//!
//! An estimator that needs the truth to work (the EKF's "ideal" linearization, a reference,
//! not a robot's filter) says so through [`Estimator::oracle`]: the testbed then hands it the
//! true pose before each prediction, and flags the run.

use crate::estimate::{Association, FeatureEstimate};
use crate::geometry::Pose2;
use crate::msg::{LineScan, OdometryDelta, PointScan};

/// What an estimator says after a scan, beyond its pose and map.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScanReport {
    /// The decision on each observation: marks first (by index in their scan), then lines.
    pub decisions: Vec<Association>,
    /// The D² an observation had to be under to update the estimate, per kind, when some
    /// update of this scan passed one (a gated update's NIS is χ² truncated there).
    pub gates: Vec<(crate::geometry::FeatureKind, f64)>,
    /// Uids of features dropped from the map (unconfirmed ones that timed out).
    pub removed: Vec<u64>,
    /// `(fused, into)` uids of duplicate features merged.
    pub fused: Vec<(u64, u64)>,
    /// Observations refused so far because the map is full.
    pub refused_for_size: u64,
    /// Features this scan's marks started that the decisions do not show: `(uid, index of the
    /// mark)`. A particle filter's other hypotheses start features its reported one did not;
    /// when one of them is reported later, the testbed still knows which observation (and so
    /// which true mark) started it.
    pub started: Vec<(u64, usize)>,
}

/// An estimator in the testbed's loop.
pub trait Estimator {
    /// Predicts with an odometry increment (checked against [`crate::msg::limits`] by the
    /// testbed first).
    fn odometry(&mut self, delta: &OdometryDelta);

    /// One scan's observations: marks, then lines (checked first; kinds the scenario does not
    /// use are not given). Returns the decisions.
    fn scan(
        &mut self,
        stamp_ns: u64,
        marks: Option<&PointScan>,
        lines: Option<&LineScan>,
    ) -> ScanReport;

    /// The current pose estimate.
    fn pose(&self) -> Pose2;

    /// Its covariance (x, y, θ), if the estimator has one.
    fn pose_covariance(&self) -> Option<[[f64; 3]; 3]>;

    /// The current map: every feature with its uid, kind, mean and covariance.
    fn map(&self) -> Vec<FeatureEstimate>;

    /// The estimator as an oracle, when it needs the truth (see the module's doc).
    fn oracle(&mut self) -> Option<&mut dyn Oracle> {
        None
    }

    /// The estimator as `Any`, for the tests to reach a concrete estimator's insides.
    fn as_any(&self) -> &dyn std::any::Any;
}

/// An estimator that is handed the truth: a reference, flagged as an oracle wherever its
/// results are shown.
pub trait Oracle {
    /// The true pose now, before the next prediction.
    fn true_pose(&mut self, pose: Pose2);
}
