//! The seam: the testbed's contract with any estimator.
//!
//! An estimator gets only what a robot's software gets: odometry increments with their
//! covariance, and each scan's observations as the testbed's perception gives them (marks and
//! lines with their covariances; ids only where the scenario grants known correspondence). It
//! gives back its pose (with its covariance if it has one), its map, and for each observation
//! the decision it took; if it builds one, its occupancy grid; if it smooths, its final
//! trajectory at the end. No ground truth crosses the seam: nothing in this module's types
//! holds the simulator's truth (`tests/suite/architecture.rs` checks that this module uses only
//! `geometry`, `msg`, `grid` and `estimate`). The testbed (`crate::harness::Harness`) scores the
//! outputs against the truth, measures the step time, and hands everything to the run's sinks.
//!
//! An estimator that needs the truth to work (the EKF's "ideal" linearization, a reference,
//! not a robot's filter) says so through [`Estimator::oracle`]: the testbed then hands it the
//! true pose before each prediction, and flags the run.

use serde::{Deserialize, Serialize};

use crate::estimate::{Association, FeatureEstimate};
use crate::geometry::{FeatureKind, Pose2};
use crate::grid::OccupancyGrid;
use crate::msg::{Imu, LaserScan, LineScan, OdometryDelta, PointScan};

/// What an estimator is told before the first message: the robot and its sensors as the
/// robot's software believes them (the URDF's nominal figures and the sensors' stated noise,
/// not the perturbed truth), and what the scenario grants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Description {
    /// The pose the map frame is anchored at: the robot's start (m, rad).
    pub start: Pose2,
    /// The robot as its URDF describes it.
    pub robot: RobotBelief,
    /// The wheel encoders and their odometry.
    pub encoders: EncoderBelief,
    /// The lidar.
    pub lidar: LidarBelief,
    /// The observations the estimator is given with each scan: `point` (marks), `line`.
    pub features: Vec<FeatureKind>,
    /// Whether marks carry their identity (known correspondence).
    pub known_correspondence: bool,
    /// The radius the mark detector assumes for a pole, m (marks only).
    pub mark_radius: Option<f64>,
    /// The IMU, when the robot has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub imu: Option<ImuBelief>,
}

/// The IMU as its data sheet and its mount state it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ImuBelief {
    /// Readings per second, Hz.
    pub rate: f64,
    /// Where it sits on the base (x, y, z), m; its axes are the base's.
    pub position: [f64; 3],
    /// The gyroscope's error figures, rad/s.
    pub gyro: InertialBelief,
    /// The accelerometer's error figures, m/s².
    pub accel: InertialBelief,
}

/// One inertial sensor's data-sheet figures (IEEE Std 952's terms; "unit" is rad/s for a
/// gyroscope, m/s² for an accelerometer).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct InertialBelief {
    /// White noise density, unit/√Hz (the Allan deviation at τ = 1 s).
    pub noise_density: f64,
    /// Bias instability (the Allan deviation's minimum), unit.
    pub bias_instability: f64,
    /// Correlation time of the bias instability's wandering bias, s.
    pub bias_correlation_time: f64,
    /// Bias random walk, unit/√s.
    pub random_walk: f64,
    /// Turn-on bias (1σ), unit.
    pub turn_on_bias: f64,
    /// Scale factor error (1σ, a fraction).
    pub scale_factor: f64,
    /// Axis misalignment (1σ), rad.
    pub misalignment: f64,
}

/// The robot's geometry as its URDF states it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RobotBelief {
    /// The URDF's robot name.
    pub name: String,
    /// Left and right wheel radius, m.
    pub wheel_radius: [f64; 2],
    /// Distance between the wheels' contact points, m.
    pub track: f64,
    /// Encoder resolution, ticks per wheel revolution (left, right).
    pub ticks_per_revolution: [u32; 2],
}

/// The encoders' rate and the odometry's stated error model (the figures its covariance is
/// computed from).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct EncoderBelief {
    /// Readings per second, Hz.
    pub rate: f64,
    /// Wheel slip, m per √m of wheel travel (1σ).
    pub slip_std: f64,
    /// Sideways skid, m per √(m/s² · s) of lateral acceleration (1σ).
    pub lateral_slip_std: f64,
    /// Tick noise, ticks (1σ).
    pub tick_noise_std: f64,
}

/// The lidar as its data sheet and its mount state it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct LidarBelief {
    /// Its mount in the robot frame.
    pub mount: Pose2,
    /// Scans per second, Hz.
    pub rate: f64,
    /// Beams per scan.
    pub beams: u32,
    /// Field of view, rad.
    pub fov: f64,
    /// Shortest and longest range it reports, m.
    pub range: [f64; 2],
    /// Range noise: σ = `range_noise_std + range_noise_per_m · r`, m.
    pub range_noise_std: f64,
    /// Range noise growing with the range, m per m.
    pub range_noise_per_m: f64,
    /// Whether the beams are cast over the scan period (a rotating lidar: each beam's time is
    /// in the scan's `time_increment`) rather than at one instant.
    pub rotating: bool,
}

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

    /// An IMU reading (a robot with an IMU; checked against [`crate::msg::limits`] first),
    /// before the odometry increment that ends at or after its stamp. An estimator that does
    /// not fuse the IMU ignores it (the default).
    fn imu(&mut self, _reading: &Imu) {}

    /// A raw laser scan as the lidar gave it (the beams' times in `time_increment` when the
    /// lidar rotates), before the testbed's perception turns it into the observations of the
    /// next [`Self::scan`]. A feature-based estimator can ignore it (the default).
    fn laser(&mut self, _scan: &LaserScan) {}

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

    /// The estimator's own occupancy grid, when it builds one (in `nav_msgs/OccupancyGrid`'s
    /// terms, checked by the testbed like every message: [`OccupancyGrid::check`]). The testbed
    /// asks after every scan's step and at the end; once it has one, it maps nothing itself and
    /// scores the estimator's grid. None (the default): the testbed maps the raw scans from the
    /// estimator's poses ([`crate::grid`]).
    fn grid(&self) -> Option<&OccupancyGrid> {
        None
    }

    /// Whether [`Self::end`] gives a final trajectory (a smoother's): the testbed then keeps
    /// the run's raw scans, to map them again from it. Asked once, before the first message.
    fn smoother(&self) -> bool {
        false
    }

    /// The run is over (called once, after the last message): a smoother's final trajectory,
    /// `(stamp ns, pose)` in time order, from which the testbed maps every raw scan again
    /// (each from the trajectory's pose at the scan's step, interpolated between its poses).
    /// None (the default): the poses estimated at each step stand.
    fn end(&mut self) -> Option<Vec<(u64, Pose2)>> {
        None
    }

    /// Why the estimator can go on no longer, once it cannot (a process estimator that died,
    /// hung or answered nonsense): one line naming the estimator, the step and the field. The
    /// testbed asks after every message and ends the run with it, its logs finished.
    fn failure(&self) -> Option<String> {
        None
    }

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
