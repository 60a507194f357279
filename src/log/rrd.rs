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
//! | `world/scan` | Points2D | the scan's returns placed by the SLAM pose (by the true pose without SLAM) |
//! | `world/perception/marks`, `world/perception/lines` | Points2D, LineStrips2D | what the scan's detections were, placed by the SLAM pose |
//! | `metrics/position_error`, `metrics/robot_sigma`, `metrics/nis`, `metrics/map_size` | Scalars | per step |

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use rerun::{LineStrips2D, Points2D, RecordingStream, Scalars};

use super::ellipse95;
use crate::estimator::StepLog;
use crate::geometry::Pose2;
use crate::mission::{RunEnd, RunStart, Sink};
use crate::msg::{LaserScan, LineScan, OdometryDelta, PointScan};
use crate::sim::{GroundTruth, RayHit};

pub const TIMELINE: &str = "sim_time";

/// Paths are re-logged whole this often (ns of sim time).
const PATH_PERIOD_NS: u64 = 1_000_000_000;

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

    fn try_(&mut self, r: rerun::RecordingStreamResult<()>) {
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

    fn log_paths(&mut self) {
        let r = (|| {
            self.rec.log(
                "world/truth/path",
                &LineStrips2D::new([self.truth_path.clone()]).with_colors([0x000000FF]),
            )?;
            self.rec.log(
                "world/odometry/path",
                &LineStrips2D::new([self.odometry_path.clone()]).with_colors([0xE67814FF]),
            )?;
            if self.has_slam {
                self.rec.log(
                    "world/slam/path",
                    &LineStrips2D::new([self.slam_path.clone()]).with_colors([0x1E5ADCFF]),
                )?;
            }
            Ok(())
        })();
        self.try_(r);
    }

    /// Points of a scan in the world, from the sensor pose `world_from_robot ⊕ sensor`.
    fn scan_points(&self, scan: &LaserScan, world_from_robot: &Pose2) -> Vec<(f32, f32)> {
        let s = world_from_robot.oplus(&self.sensor);
        scan.ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_finite())
            .map(|(i, r)| {
                let a = scan.angle(i);
                let p = s.transform_point([r * a.cos(), r * a.sin()]);
                pt(p[0], p[1])
            })
            .collect()
    }
}

impl Sink for RrdSink {
    fn start(&mut self, start: &RunStart) {
        self.sensor = start.sensor;
        let walls: Vec<Vec<(f32, f32)>> = start
            .truth
            .lines
            .iter()
            .flat_map(|l| {
                l.faces
                    .iter()
                    .map(|(_, a, b)| vec![pt(a[0], a[1]), pt(b[0], b[1])])
            })
            .collect();
        let marks: Vec<(f32, f32)> = start.truth.marks.values().map(|m| pt(m[0], m[1])).collect();
        let labels: Vec<String> = start.truth.marks.keys().cloned().collect();
        let r = (|| {
            if !walls.is_empty() {
                self.rec.log_static(
                    "world/truth/walls",
                    &LineStrips2D::new(walls)
                        .with_colors([0x969696FF])
                        .with_radii([0.03]),
                )?;
            }
            if !marks.is_empty() {
                self.rec.log_static(
                    "world/truth/marks",
                    &Points2D::new(marks)
                        .with_radii([0.08])
                        .with_colors([0x000000FF])
                        .with_labels(labels),
                )?;
            }
            Ok(())
        })();
        self.try_(r);
    }

    fn truth(&mut self, truth: &GroundTruth) {
        self.truth = truth.pose;
        self.truth_path.push(pt(truth.pose.x, truth.pose.y));
    }

    fn odometry(&mut self, stamp_ns: u64, _delta: Option<&OdometryDelta>, pose: &Pose2) {
        self.odometry = *pose;
        self.odometry_path.push(pt(pose.x, pose.y));
        if stamp_ns >= self.last_path_ns + PATH_PERIOD_NS {
            self.last_path_ns = stamp_ns;
            self.time(stamp_ns);
            self.log_paths();
        }
    }

    fn scan(&mut self, scan: &LaserScan, _truth: &[RayHit]) {
        if self.has_slam {
            self.scan = Some(scan.clone());
        } else {
            self.time(scan.stamp_ns);
            let points = self.scan_points(scan, &self.truth.clone());
            let r = self.rec.log(
                "world/scan",
                &Points2D::new(points)
                    .with_radii([0.02])
                    .with_colors([0x2CA02CFF]),
            );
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

    fn slam_step(&mut self, step: &StepLog) {
        self.has_slam = true;
        self.time(step.stamp_ns);
        let pose = step.pose;
        self.slam_path.push(pt(pose.x, pose.y));
        let sensor_world = pose.oplus(&self.sensor);
        let scan = self.scan.take().map(|s| self.scan_points(&s, &pose));
        let seen_marks: Vec<(f32, f32)> = self
            .marks
            .take()
            .map(|m| {
                m.marks
                    .iter()
                    .map(|o| {
                        let p = sensor_world.transform_point([
                            o.range * o.bearing.cos(),
                            o.range * o.bearing.sin(),
                        ]);
                        pt(p[0], p[1])
                    })
                    .collect()
            })
            .unwrap_or_default();
        let seen_lines: Vec<Vec<(f32, f32)>> = self
            .lines
            .take()
            .map(|l| {
                l.lines
                    .iter()
                    .map(|o| {
                        let (a, b) = (
                            sensor_world.transform_point(o.start),
                            sensor_world.transform_point(o.end),
                        );
                        vec![pt(a[0], a[1]), pt(b[0], b[1])]
                    })
                    .collect()
            })
            .unwrap_or_default();
        let as_f32 = |v: Vec<(f64, f64)>| v.into_iter().map(|(x, y)| pt(x, y)).collect::<Vec<_>>();
        let mut mark_points = Vec::new();
        let mut mark_ellipses = Vec::new();
        let mut map_lines = Vec::new();
        for f in &step.features {
            if f.kind == "line" {
                let (rho, phi) = (f.mean[0], f.mean[1]);
                let [t0, t1] = f.extent.unwrap_or([-1.0, 1.0]);
                let at = |t: f64| {
                    pt(
                        rho * phi.cos() - t * phi.sin(),
                        rho * phi.sin() + t * phi.cos(),
                    )
                };
                map_lines.push(vec![at(t0), at(t1)]);
            } else {
                mark_points.push(pt(f.mean[0], f.mean[1]));
                mark_ellipses.push(as_f32(ellipse95(f.mean, f.covariance)));
            }
        }
        let p = step.pose_covariance;
        let robot_ellipse = as_f32(ellipse95(
            [pose.x, pose.y],
            [[p[0][0], p[0][1]], [p[1][0], p[1][1]]],
        ));
        let (truth, odometry) = (self.truth, self.odometry);
        let m = step.metrics.clone();
        let r = (|| {
            let rec = &self.rec;
            rec.log(
                "world/truth/robot",
                &Points2D::new([pt(truth.x, truth.y)])
                    .with_radii([0.05])
                    .with_colors([0x000000FF]),
            )?;
            rec.log(
                "world/odometry/robot",
                &Points2D::new([pt(odometry.x, odometry.y)])
                    .with_radii([0.05])
                    .with_colors([0xE67814FF]),
            )?;
            rec.log(
                "world/slam/robot",
                &Points2D::new([pt(pose.x, pose.y)])
                    .with_radii([0.05])
                    .with_colors([0x1E5ADCFF]),
            )?;
            rec.log(
                "world/slam/robot/ellipse",
                &LineStrips2D::new([robot_ellipse]).with_colors([0x1E5ADCFF]),
            )?;
            rec.log(
                "world/slam/map/marks",
                &Points2D::new(mark_points)
                    .with_radii([0.04])
                    .with_colors([0xC8143CFF]),
            )?;
            rec.log(
                "world/slam/map/mark_ellipses",
                &LineStrips2D::new(mark_ellipses).with_colors([0xC8143CFF]),
            )?;
            rec.log(
                "world/slam/map/lines",
                &LineStrips2D::new(map_lines)
                    .with_colors([0xC8143CFF])
                    .with_radii([0.02]),
            )?;
            if let Some(scan) = scan {
                rec.log(
                    "world/scan",
                    &Points2D::new(scan)
                        .with_radii([0.02])
                        .with_colors([0x2CA02CFF]),
                )?;
            }
            rec.log(
                "world/perception/marks",
                &Points2D::new(seen_marks)
                    .with_radii([0.06])
                    .with_colors([0x9467BDFF]),
            )?;
            rec.log(
                "world/perception/lines",
                &LineStrips2D::new(seen_lines).with_colors([0x9467BDFF]),
            )?;
            rec.log("metrics/position_error", &Scalars::single(m.position_error))?;
            rec.log("metrics/robot_sigma", &Scalars::single(m.robot_sigma))?;
            if let Some(nis) = m.nis {
                rec.log("metrics/nis", &Scalars::single(nis))?;
            }
            rec.log("metrics/map_size", &Scalars::single(m.map_size as f64))?;
            Ok(())
        })();
        self.try_(r);
    }

    fn report(&self) -> Option<String> {
        Some(format!("wrote {}", self.path.display()))
    }

    fn finish(&mut self, _end: Option<&RunEnd>) -> Result<()> {
        self.log_paths();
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
