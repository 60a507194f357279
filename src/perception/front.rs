//! The perception front end every route shares: a raw scan, the odometry's poses and its
//! increments in, the observations the estimator gets out (de-skewed when the lidar rotates,
//! each carrying the odometry's error from its beams to the reference instant). The mission
//! calls it with the scan it just cast, the ROS 2 bag replay with the bag's scans: one code
//! path, so a bag of a run and the run see the same observations of the same scan.

use super::{DeskewError, deskew, lines, marks, pose_at};
use crate::geometry::Pose2;
use crate::msg::LaserScan;
use crate::scenario::Scenario;

/// Marks and lines from raw scans, with a scenario's `[marks]`, `[lines]`, `[lidar]` and
/// `[perception] deskew` settings, for a lidar mounted at `sensor` on the robot.
pub struct FrontEnd {
    detector: marks::MarkDetector,
    extractor: lines::LineExtractor,
    sensor: Pose2,
    deskew: bool,
}

/// What the front end made of one scan.
#[derive(Debug, Clone, PartialEq)]
pub struct Perceived {
    /// The scan the extractors saw: de-skewed to the reference instant, or the raw one.
    pub scan: LaserScan,
    /// Whether it was de-skewed (a rotating lidar with `[perception] deskew`).
    pub deskewed: bool,
    /// The marks, when asked for: observations with the de-skew's error, and their beams.
    pub marks: Option<Vec<marks::Detection>>,
    /// The lines, when asked for, likewise.
    pub lines: Option<Vec<lines::Segment>>,
}

/// The odometry a scan is de-skewed with: its poses `(stamp, pose)` and its increments
/// `(start, end, covariance)`, in time order, covering the scan's beams and the reference.
#[derive(Debug, Clone, Copy)]
pub struct OdometryTrail<'a> {
    pub poses: &'a [(u64, Pose2)],
    pub increments: &'a [(u64, u64, [[f64; 3]; 3])],
}

impl FrontEnd {
    /// The front end of `scenario`'s perception, its lidar mounted at `sensor`: built from the
    /// lidar the robot's software believes it has (`[lidar.belief]`), not the true one.
    pub fn new(scenario: &Scenario, sensor: Pose2) -> Self {
        let lidar = scenario.lidar.believed();
        Self {
            detector: marks::MarkDetector::new(&scenario.marks, &lidar),
            extractor: lines::LineExtractor::new(&scenario.lines, &lidar),
            sensor,
            deskew: scenario.perception.deskew,
        }
    }

    /// The lidar's mount on the robot.
    pub fn sensor(&self) -> Pose2 {
        self.sensor
    }

    /// Whether `raw` is de-skewed: a rotating lidar's scan with `[perception] deskew`.
    pub fn deskews(&self, raw: &LaserScan) -> bool {
        self.deskew && raw.time_increment > 0.0
    }

    /// The marks (with `points`) and lines (with `lines`) of `raw`, de-skewed into the lidar's
    /// frame at `reference_ns` with the odometry `trail` when [`Self::deskews`]; each
    /// observation then also carries the odometry's error from its beams' mean time to the
    /// reference, which the scan's observations share (`msg::SharedError`).
    pub fn perceive(
        &self,
        raw: &LaserScan,
        reference_ns: u64,
        trail: OdometryTrail<'_>,
        points: bool,
        lines: bool,
    ) -> Perceived {
        let deskewed = self.deskews(raw);
        let scan = if deskewed {
            deskew(raw, |t| pose_at(trail.poses, t), reference_ns, &self.sensor)
        } else {
            raw.clone()
        };
        let error = deskewed.then_some(DeskewError {
            raw,
            reference_ns,
            increments: trail.increments,
            sensor: self.sensor,
        });
        let marks = points.then(|| {
            let mut found = self.detector.detect(&scan);
            if let Some(e) = &error {
                for d in &mut found {
                    e.mark(&mut d.obs, &d.beams);
                }
            }
            found
        });
        let lines = lines.then(|| {
            let mut found = self.extractor.extract(&scan);
            if let Some(e) = &error {
                for s in &mut found {
                    e.line(&mut s.obs, &s.beams);
                }
            }
            found
        });
        Perceived {
            scan,
            deskewed,
            marks,
            lines,
        }
    }
}
