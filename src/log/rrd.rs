//! The rerun recording (.rrd, rerun 0.36): the lecture's figure playing out on the `sim_time`
//! timeline.
//!
//! | entity | archetype | what |
//! |---|---|---|
//! | `world/truth/walls`, `world/truth/marks` | LineStrips2D, Points2D (static) | the true world |
//! | `world/truth/path`, `world/odometry/path`, `world/slam/path` | LineStrips2D (every second, and at the end) | the three paths |
//! | `world/truth/robot`, `world/odometry/robot`, `world/slam/robot` | Points2D (every SLAM step) | where each thinks the robot is |
//! | `world/slam/robot/ellipse` | LineStrips2D | the robot's 95% ellipse (Ellipses2D has no rotation) |
//! | `world/slam/map/marks`, `world/slam/map/mark_ellipses`, `world/slam/map/lines` | Points2D, LineStrips2D | the map with 95% ellipses, lines as their seen extent |
//! | `world/scan` | Transform3D + Points2D | the scan's returns in the lidar frame, the lidar placed by the SLAM pose (by the true pose without SLAM) |
//! | `world/perception` | Transform3D | the lidar placed by the SLAM pose |
//! | `world/perception/marks`, `world/perception/lines` | Points2D, LineStrips2D | the scan's detections, in the lidar frame |
//! | `metrics/position_error`, `metrics/robot_sigma`, `metrics/nis`, `metrics/map_size` | Scalars | per step |

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use rerun::{LineStrips2D, Points2D, RecordingStream, RecordingStreamResult, Scalars};

use crate::estimate::{FeatureEstimate, Step};
use crate::geometry::{FeatureKind, Pose2, ellipse95, line_segment, position_block};
use crate::msg::{LaserScan, LineScan, OdometryDelta, PointScan};
use crate::run::{RunEnd, RunStart, Sink};
use crate::truth::{BeamTruth, TrueMap};

pub const TIMELINE: &str = "sim_time";

/// Paths are re-logged whole this often (ns of sim time).
const PATH_PERIOD_NS: u64 = 1_000_000_000;

const TRUTH: u32 = 0x000000FF;
const ODOMETRY: u32 = 0xE67814FF;
const SLAM: u32 = 0x1E5ADCFF;
const MAP: u32 = 0xC8143CFF;
const SCAN: u32 = 0x2CA02CFF;
const PERCEPTION: u32 = 0x9467BDFF;

pub struct RrdSink {
    path: PathBuf,
    rec: RecordingStream,
    sensor: Pose2,
    truth_path: Vec<(f32, f32)>,
    odometry_path: Vec<(f32, f32)>,
    slam_path: Vec<(f32, f32)>,
    last_path_ns: u64,
    truth: Pose2,
    odometry: Pose2,
    scan: Option<LaserScan>,
    marks: Option<PointScan>,
    lines: Option<LineScan>,
    error: Option<anyhow::Error>,
    has_slam: bool,
}

fn pt(x: f64, y: f64) -> (f32, f32) {
    (x as f32, y as f32)
}

fn polyline(v: Vec<(f64, f64)>) -> Vec<(f32, f32)> {
    v.into_iter().map(|(x, y)| pt(x, y)).collect()
}

/// The planar pose as a rerun transform (rotation about z, then translation).
fn transform(p: &Pose2) -> rerun::Transform3D {
    rerun::Transform3D::from_translation_rotation(
        [p.x as f32, p.y as f32, 0.0],
        rerun::RotationAxisAngle::new([0.0, 0.0, 1.0], rerun::Angle::from_radians(p.theta as f32)),
    )
}

impl RrdSink {
    pub fn create(path: &Path) -> Result<Self> {
        let rec = rerun::RecordingStreamBuilder::new("mjslam")
            .save(path)
            .with_context(|| format!("creating the rerun recording {}", path.display()))?;
        Ok(Self {
            path: path.to_owned(),
            rec,
            sensor: Pose2::default(),
            truth_path: Vec::new(),
            odometry_path: Vec::new(),
            slam_path: Vec::new(),
            last_path_ns: 0,
            truth: Pose2::default(),
            odometry: Pose2::default(),
            scan: None,
            marks: None,
            lines: None,
            error: None,
            has_slam: false,
        })
    }

    /// Keeps the first error for `finish` (a sink cannot fail mid-step).
    fn try_(&mut self, r: RecordingStreamResult<()>) {
        if self.error.is_none()
            && let Err(e) = r
        {
            self.error =
                Some(anyhow::Error::new(e).context(format!("writing {}", self.path.display())));
        }
    }

    fn time(&self, ns: u64) {
        self.rec.set_duration_secs(TIMELINE, ns as f64 * 1e-9);
    }

    /// The true walls and marks, static.
    fn log_world(&self, truth: &TrueMap) -> RecordingStreamResult<()> {
        let walls: Vec<Vec<(f32, f32)>> = truth
            .lines
            .iter()
            .flat_map(|l| &l.faces)
            .map(|f| vec![pt(f.start[0], f.start[1]), pt(f.end[0], f.end[1])])
            .collect();
        if !walls.is_empty() {
            self.rec.log_static(
                "world/truth/walls",
                &LineStrips2D::new(walls)
                    .with_colors([0x969696FF])
                    .with_radii([0.03]),
            )?;
        }
        if !truth.marks.is_empty() {
            self.rec.log_static(
                "world/truth/marks",
                &Points2D::new(truth.marks.values().map(|m| pt(m[0], m[1])))
                    .with_radii([0.08])
                    .with_colors([TRUTH])
                    .with_labels(truth.marks.keys().cloned()),
            )?;
        }
        Ok(())
    }

    fn log_paths(&self) -> RecordingStreamResult<()> {
        let strip = |p: &[(f32, f32)], c: u32| LineStrips2D::new([p.to_vec()]).with_colors([c]);
        self.rec
            .log("world/truth/path", &strip(&self.truth_path, TRUTH))?;
        self.rec
            .log("world/odometry/path", &strip(&self.odometry_path, ODOMETRY))?;
        if self.has_slam {
            self.rec
                .log("world/slam/path", &strip(&self.slam_path, SLAM))?;
        }
        Ok(())
    }

    /// The scan's returns in the lidar frame, under the lidar's transform from `robot`.
    fn log_scan(&self, scan: &LaserScan, robot: &Pose2) -> RecordingStreamResult<()> {
        let points = (0..scan.ranges.len())
            .filter(|&i| scan.ranges[i].is_finite())
            .map(|i| {
                let (r, a) = (scan.ranges[i], scan.angle(i));
                pt(r * a.cos(), r * a.sin())
            });
        self.rec
            .log("world/scan", &transform(&robot.oplus(&self.sensor)))?;
        self.rec.log(
            "world/scan",
            &Points2D::new(points).with_radii([0.02]).with_colors([SCAN]),
        )
    }

    /// Where each of truth, odometry and SLAM believes the robot is, with SLAM's 95% ellipse.
    fn log_robots(&self, step: &Step) -> RecordingStreamResult<()> {
        for (entity, p, c) in [
            ("world/truth/robot", self.truth, TRUTH),
            ("world/odometry/robot", self.odometry, ODOMETRY),
            ("world/slam/robot", step.pose, SLAM),
        ] {
            self.rec.log(
                entity,
                &Points2D::new([pt(p.x, p.y)])
                    .with_radii([0.05])
                    .with_colors([c]),
            )?;
        }
        let ellipse = ellipse95(
            [step.pose.x, step.pose.y],
            position_block(&step.pose_covariance),
        );
        self.rec.log(
            "world/slam/robot/ellipse",
            &LineStrips2D::new([polyline(ellipse)]).with_colors([SLAM]),
        )
    }

    /// The map: marks with their 95% ellipses, lines over their seen extent.
    fn log_map(&self, features: &[FeatureEstimate]) -> RecordingStreamResult<()> {
        let (mut marks, mut ellipses, mut lines) = (Vec::new(), Vec::new(), Vec::new());
        for f in features {
            match f.kind {
                FeatureKind::Line => {
                    let [a, b] =
                        line_segment(f.mean[0], f.mean[1], f.extent.unwrap_or([-1.0, 1.0]));
                    lines.push(vec![pt(a[0], a[1]), pt(b[0], b[1])]);
                }
                FeatureKind::Point => {
                    marks.push(pt(f.mean[0], f.mean[1]));
                    ellipses.push(polyline(ellipse95(f.mean, f.covariance)));
                }
            }
        }
        self.rec.log(
            "world/slam/map/marks",
            &Points2D::new(marks).with_radii([0.04]).with_colors([MAP]),
        )?;
        self.rec.log(
            "world/slam/map/mark_ellipses",
            &LineStrips2D::new(ellipses).with_colors([MAP]),
        )?;
        self.rec.log(
            "world/slam/map/lines",
            &LineStrips2D::new(lines)
                .with_colors([MAP])
                .with_radii([0.02]),
        )
    }

    /// The scan's detections in the lidar frame, under the lidar's transform from `robot`.
    fn log_perception(
        &self,
        marks: Option<&PointScan>,
        lines: Option<&LineScan>,
        robot: &Pose2,
    ) -> RecordingStreamResult<()> {
        let marks = marks.map_or(&[][..], |m| &m.marks);
        let lines = lines.map_or(&[][..], |l| &l.lines);
        self.rec
            .log("world/perception", &transform(&robot.oplus(&self.sensor)))?;
        self.rec.log(
            "world/perception/marks",
            &Points2D::new(
                marks
                    .iter()
                    .map(|o| pt(o.range * o.bearing.cos(), o.range * o.bearing.sin())),
            )
            .with_radii([0.06])
            .with_colors([PERCEPTION]),
        )?;
        self.rec.log(
            "world/perception/lines",
            &LineStrips2D::new(
                lines
                    .iter()
                    .map(|o| vec![pt(o.start[0], o.start[1]), pt(o.end[0], o.end[1])]),
            )
            .with_colors([PERCEPTION]),
        )
    }

    fn log_metrics(&self, step: &Step) -> RecordingStreamResult<()> {
        let m = &step.metrics;
        self.rec
            .log("metrics/position_error", &Scalars::single(m.position_error))?;
        self.rec
            .log("metrics/robot_sigma", &Scalars::single(m.robot_sigma))?;
        if let Some(nis) = m.nis {
            self.rec.log("metrics/nis", &Scalars::single(nis))?;
        }
        self.rec
            .log("metrics/map_size", &Scalars::single(m.map_size as f64))
    }
}

impl Sink for RrdSink {
    fn start(&mut self, start: &RunStart) {
        self.sensor = start.sensor;
        let r = self.log_world(&start.truth);
        self.try_(r);
    }

    fn true_pose(&mut self, _stamp_ns: u64, pose: &Pose2) {
        self.truth = *pose;
        self.truth_path.push(pt(pose.x, pose.y));
    }

    fn odometry(&mut self, stamp_ns: u64, _delta: Option<&OdometryDelta>, pose: &Pose2) {
        self.odometry = *pose;
        self.odometry_path.push(pt(pose.x, pose.y));
        if stamp_ns >= self.last_path_ns + PATH_PERIOD_NS {
            self.last_path_ns = stamp_ns;
            self.time(stamp_ns);
            let r = self.log_paths();
            self.try_(r);
        }
    }

    fn scan(&mut self, scan: &LaserScan, _truth: &[BeamTruth]) {
        if self.has_slam {
            self.scan = Some(scan.clone());
        } else {
            self.time(scan.stamp_ns);
            let r = self.log_scan(scan, &self.truth);
            self.try_(r);
        }
    }

    fn marks(&mut self, marks: &PointScan) {
        self.has_slam = true;
        self.marks = Some(marks.clone());
    }

    fn lines(&mut self, lines: &LineScan) {
        self.has_slam = true;
        self.lines = Some(lines.clone());
    }

    fn slam_step(&mut self, step: &Step) {
        self.has_slam = true;
        self.time(step.stamp_ns);
        self.slam_path.push(pt(step.pose.x, step.pose.y));
        let (scan, marks, lines) = (self.scan.take(), self.marks.take(), self.lines.take());
        let r = (|| {
            self.log_robots(step)?;
            self.log_map(&step.features)?;
            if let Some(scan) = &scan {
                self.log_scan(scan, &step.pose)?;
            }
            self.log_perception(marks.as_ref(), lines.as_ref(), &step.pose)?;
            self.log_metrics(step)
        })();
        self.try_(r);
    }

    fn report(&self) -> Option<String> {
        Some(format!("wrote {}", self.path.display()))
    }

    fn finish(&mut self, _end: Option<&RunEnd>) -> Result<()> {
        let r = self.log_paths();
        self.try_(r);
        if let Err(e) = self.rec.flush_blocking()
            && self.error.is_none()
        {
            self.error = Some(anyhow::anyhow!("flushing {}: {e}", self.path.display()));
        }
        match self.error.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}
