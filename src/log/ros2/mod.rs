//! The run as a ROS 2 bag: an MCAP file of profile `ros2` (`run --mcap-profile ros2`), with
//! `ros2msg` schemas (`msgs/`) and CDR-encoded messages, which `ros2 bag play`, `rosbags` and
//! evo read as any rosbag2 recording, beside the ground truth.
//!
//! | topic | type | what |
//! |---|---|---|
//! | `/scan` | `sensor_msgs/msg/LaserScan` | the scan, frame `laser` (+inf: no return, NaN: dropout), stamped at its first beam; `time_increment` 0 for an instant scan, the time between beams for a rotating one (`lidar.skew`) |
//! | `/odom` | `nav_msgs/msg/Odometry` | every encoder reading: the odometry-only pose in `odom` with its covariance (the increments' covariances propagated), the twist in `base_link` (the increment over its interval) with its covariance |
//! | `/joint_states` | `sensor_msgs/msg/JointState` | the wheels' angles from the encoder ticks, and their rates |
//! | `/imu` | `sensor_msgs/msg/Imu` | each IMU reading (a robot with an `[imu]`; the channel is added at the first), frame `base_link` (the IMU's axes are the base's): angular velocity and linear acceleration with their white-noise covariances; no orientation (`orientation_covariance[0] = -1`, as REP 145 says) |
//! | `/tf` | `tf2_msgs/msg/TFMessage` | `odom → base_link` (odometry) at every encoder reading; `map → odom` (the SLAM correction, so that `map → base_link` is the SLAM pose) at every SLAM step, identity at every scan without `[slam]` |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` | `base_link → laser`, once (QoS transient local) |
//! | `/ground_truth/pose` | `geometry_msgs/msg/PoseWithCovarianceStamped` | the true pose in `map` at every encoder reading (zero covariance) |
//! | `/slam/pose` | `geometry_msgs/msg/PoseWithCovarianceStamped` | the SLAM pose in `map` with its covariance at every encoder reading (the prediction; updated at each scan) |
//! | `/slam/map` | `visualization_msgs/msg/MarkerArray` | the map on its schedule (`MapSchedule`): lines over their seen extent, marks as 95% ellipses |
//! | `/ground_truth/map` | `visualization_msgs/msg/MarkerArray` | the true walls and poles, once (transient local) |
//! | `/map` | `nav_msgs/msg/OccupancyGrid` | the occupancy grid the estimate implies, frame `map`, every 5 s of simulated time (less often for grids of over 250 000 cells) and at the end (transient local, as `map_server` and slam_toolbox publish it) |
//! | `/truth/map` | `nav_msgs/msg/OccupancyGrid` | the world's true grid at the lidar's scan plane (100 occupied, 0 free), once (transient local) |
//! | `/mjslam/run_start`, `/mjslam/observation_truth`, `/mjslam/marks`, `/mjslam/lines`, `/mjslam/slam_step`, `/mjslam/run_end` | `mjslam_msgs/msg/Record` | our own records, each as the JSON of the foxglove profile's channel (`/run/start` …) |
//!
//! The map frame is the simulator's world frame (the SLAM map starts at the true start pose).
//! Covariances are over (x, y, z, roll, pitch, yaw); z, roll and pitch, which a planar robot
//! does not estimate, get a variance of 1e6 on the diagonal, as ROS 2's planar drivers do.

pub mod msgs;

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use nalgebra::Matrix3;

use super::mcap::{McapFile, McapWriter};
use crate::estimate::Step;
use crate::geometry::{FeatureKind, Pose2, ellipse95_with, line_segment};
use crate::msg::{LaserScan, LineScan, OdometryDelta, PointScan, WheelTicks};
use crate::run::{Event, Kind, RunEnd, RunStart, Sink};
use crate::truth::{BeamTruth, ObservationTruth};
use msgs::*;

/// The laser scan (`sensor_msgs/msg/LaserScan`).
pub const SCAN: &str = "/scan";
/// The wheel odometry (`nav_msgs/msg/Odometry`), with the increment's covariance as the twist's.
pub const ODOM: &str = "/odom";
/// The wheels' angles from the encoders (`sensor_msgs/msg/JointState`).
pub const JOINT_STATES: &str = "/joint_states";
/// The IMU's readings (`sensor_msgs/msg/Imu`).
pub const IMU: &str = "/imu";
/// `odom → base_link` from the odometry and `map → odom` from the estimate (`tf2_msgs/msg/TFMessage`).
pub const TF: &str = "/tf";
/// `base_link → laser`, the lidar's mount (`tf2_msgs/msg/TFMessage`).
pub const TF_STATIC: &str = "/tf_static";
/// The simulator's true pose (`geometry_msgs/msg/PoseWithCovarianceStamped`).
pub const GROUND_TRUTH_POSE: &str = "/ground_truth/pose";
/// The estimated pose with its covariance (`geometry_msgs/msg/PoseWithCovarianceStamped`).
pub const SLAM_POSE: &str = "/slam/pose";
/// The estimated map with its ellipses (`visualization_msgs/msg/MarkerArray`).
pub const SLAM_MAP: &str = "/slam/map";
/// The true map (`visualization_msgs/msg/MarkerArray`).
pub const GROUND_TRUTH_MAP: &str = "/ground_truth/map";
/// The occupancy grid the estimate implies (`nav_msgs/msg/OccupancyGrid`).
pub const MAP: &str = "/map";
/// The world's true occupancy grid (`nav_msgs/msg/OccupancyGrid`).
pub const TRUTH_MAP: &str = "/truth/map";
/// mjslam's run start as JSON in a string message, for `replay` of the bag.
pub const RUN_START: &str = "/mjslam/run_start";
/// mjslam's observation truth as JSON in a string message.
pub const OBSERVATION_TRUTH: &str = "/mjslam/observation_truth";
/// mjslam's marks as JSON in a string message.
pub const MARKS: &str = "/mjslam/marks";
/// mjslam's lines as JSON in a string message.
pub const LINES: &str = "/mjslam/lines";
/// mjslam's estimate after each scan as JSON in a string message.
pub const SLAM_STEP: &str = "/mjslam/slam_step";
/// mjslam's run end as JSON in a string message.
pub const RUN_END: &str = "/mjslam/run_end";

/// Variance for the dimensions a planar robot does not estimate (z, roll, pitch).
const UNKNOWN_VARIANCE: f64 = 1e6;

/// rosbag2's QoS for latched topics (`/tf_static`, maps sent once): transient local.
const LATCHED_QOS: &str = "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n";

/// Writes a run as a ROS 2 bag (see the module's documentation).
pub struct Ros2Sink {
    /// The file, written as the foxglove profile's is (chunks, flushes, errors).
    file: McapFile,
    last_ns: u64,
    has_slam: bool,
    /// Whether the `/imu` channel is there (added at the first reading).
    has_imu: bool,
    scan_time: f32,
    encoders: Vec<(String, u32)>,
    last_ticks: Option<WheelTicks>,
    /// The odometry-only pose's covariance, propagated through the increments.
    odometry_covariance: Matrix3<f64>,
    odometry: Pose2,
    map: super::MapSchedule,
}

impl Ros2Sink {
    /// A ROS 2 bag at `path` (created or replaced), written as the run goes.
    pub fn create(path: &Path) -> Result<Self> {
        let mut sink = Self {
            file: McapFile::create(path, "ros2")?,
            last_ns: 0,
            has_slam: false,
            has_imu: false,
            scan_time: 0.0,
            encoders: Vec::new(),
            last_ticks: None,
            odometry_covariance: Matrix3::zeros(),
            odometry: Pose2::default(),
            map: super::MapSchedule::default(),
        };
        sink.file.with(add_channels);
        Ok(sink)
    }

    /// Messages written so far, per topic.
    pub fn counts(&self) -> BTreeMap<&'static str, u64> {
        self.file.counts()
    }

    fn write<T: Ros2Message>(&mut self, topic: &'static str, stamp_ns: u64, msg: &T) {
        match to_cdr(msg) {
            Ok(data) => self.file.write(topic, stamp_ns, &data),
            Err(e) => self
                .file
                .fail(anyhow::anyhow!("encoding a {topic} message: {e}")),
        }
        self.last_ns = self.last_ns.max(stamp_ns);
    }

    fn record<T: serde::Serialize>(&mut self, topic: &'static str, stamp_ns: u64, value: &T) {
        match serde_json::to_string(value) {
            Ok(json) => self.write(
                topic,
                stamp_ns,
                &Record {
                    stamp: Time::from_ns(stamp_ns),
                    json,
                },
            ),
            Err(e) => self.file.fail(e.into()),
        }
    }
    fn tf(&mut self, topic: &'static str, ns: u64, transforms: &[(&str, &str, Pose2)]) {
        let msg = TfMessage {
            transforms: transforms
                .iter()
                .map(|(parent, child, p)| TransformStamped {
                    header: Header::new(ns, parent),
                    child_frame_id: (*child).into(),
                    transform: Transform {
                        translation: Vector3 {
                            x: p.x,
                            y: p.y,
                            z: 0.0,
                        },
                        rotation: Quaternion::yaw(p.theta),
                    },
                })
                .collect(),
        };
        self.write(topic, ns, &msg);
    }
}

/// The ROS 2 profile's schemas and channels.
fn add_channels(w: &mut McapWriter, channels: &mut BTreeMap<&'static str, u16>) -> Result<()> {
    let mut schemas: BTreeMap<&'static str, u16> = BTreeMap::new();
    let mut schema = |w: &mut McapWriter, name: &'static str, text: &str| -> Result<u16> {
        if let Some(&id) = schemas.get(name) {
            return Ok(id);
        }
        let id = w.add_schema(name, "ros2msg", text.as_bytes())?;
        schemas.insert(name, id);
        Ok(id)
    };
    fn of<T: Ros2Message>() -> (&'static str, &'static str) {
        (T::NAME, T::DEFINITION)
    }
    let topics: [(&'static str, (&'static str, &'static str), bool); 17] = [
        (SCAN, of::<msgs::LaserScan>(), false),
        (ODOM, of::<Odometry>(), false),
        (JOINT_STATES, of::<JointState>(), false),
        (TF, of::<TfMessage>(), false),
        (TF_STATIC, of::<TfMessage>(), true),
        (GROUND_TRUTH_POSE, of::<PoseWithCovarianceStamped>(), false),
        (SLAM_POSE, of::<PoseWithCovarianceStamped>(), false),
        (SLAM_MAP, of::<MarkerArray>(), false),
        (GROUND_TRUTH_MAP, of::<MarkerArray>(), true),
        (MAP, of::<OccupancyGrid>(), true),
        (TRUTH_MAP, of::<OccupancyGrid>(), true),
        (RUN_START, of::<Record>(), true),
        (OBSERVATION_TRUTH, of::<Record>(), false),
        (MARKS, of::<Record>(), false),
        (LINES, of::<Record>(), false),
        (SLAM_STEP, of::<Record>(), false),
        (RUN_END, of::<Record>(), false),
    ];
    for (topic, (name, text), latched) in topics {
        let id = schema(w, name, text)?;
        let metadata = if latched {
            BTreeMap::from([("offered_qos_profiles".into(), LATCHED_QOS.into())])
        } else {
            BTreeMap::new()
        };
        let ch = w.add_channel(id, topic, "cdr", &metadata)?;
        channels.insert(topic, ch);
    }
    Ok(())
}

/// An occupancy grid as `nav_msgs/OccupancyGrid`, frame `map`, stamped `ns` (its load time
/// too).
fn occupancy_grid(ns: u64, g: &crate::grid::OccupancyGrid) -> OccupancyGrid {
    OccupancyGrid {
        header: Header::new(ns, "map"),
        info: MapMetaData {
            map_load_time: Time::from_ns(ns),
            resolution: g.resolution as f32,
            width: g.width,
            height: g.height,
            origin: pose(&Pose2::new(g.origin[0], g.origin[1], 0.0)),
        },
        data: g.data.clone(),
    }
}

/// A planar pose as a ROS pose.
pub fn pose(p: &Pose2) -> Pose {
    Pose {
        position: Vector3 {
            x: p.x,
            y: p.y,
            z: 0.0,
        },
        orientation: Quaternion::yaw(p.theta),
    }
}

/// A planar (x, y, θ) covariance as ROS's 6×6 over (x, y, z, roll, pitch, yaw), with
/// `unknown` on the diagonal of z, roll and pitch.
pub fn covariance6(c: &[[f64; 3]; 3], unknown: f64) -> [f64; 36] {
    const INDEX: [usize; 3] = [0, 1, 5];
    let mut out = [0.0; 36];
    for (r, &i) in INDEX.iter().enumerate() {
        for (k, &j) in INDEX.iter().enumerate() {
            out[6 * i + j] = c[r][k];
        }
    }
    for i in [2, 3, 4] {
        out[6 * i + i] = unknown;
    }
    out
}

/// The planar (x, y, θ) block of a ROS 6×6 covariance.
pub fn covariance3(c: &[f64; 36]) -> [[f64; 3]; 3] {
    const INDEX: [usize; 3] = [0, 1, 5];
    INDEX.map(|i| INDEX.map(|j| c[6 * i + j]))
}

fn color(r: f32, g: f32, b: f32) -> ColorRgba {
    ColorRgba { r, g, b, a: 1.0 }
}

fn point(x: f64, y: f64) -> Vector3 {
    Vector3 { x, y, z: 0.02 }
}

impl Ros2Sink {
    fn on_start(&mut self, start: &RunStart) {
        self.record(RUN_START, 0, start);
        let scenario = toml::from_str::<toml::Table>(&start.scenario_toml).ok();
        self.has_slam = scenario.as_ref().is_some_and(|t| t.contains_key("slam"));
        self.scan_time = scenario
            .as_ref()
            .and_then(|t| t.get("lidar")?.get("rate")?.as_float())
            .map_or(0.0, |hz| (1.0 / hz) as f32);
        self.encoders.clone_from(&start.encoders);
        self.odometry = start.start;
        self.tf(TF_STATIC, 0, &[("base_link", "laser", start.sensor)]);
        // The true world, once: walls as a line list, poles as cylinders.
        let mut walls = Marker::new(0, "map", "walls", 0, Marker::LINE_LIST);
        walls.scale.x = 0.05;
        walls.color = color(0.5, 0.5, 0.5);
        for f in start.truth.lines.iter().flat_map(|l| &l.faces) {
            walls.points.push(point(f.start[0], f.start[1]));
            walls.points.push(point(f.end[0], f.end[1]));
        }
        let mut markers = vec![walls];
        for (i, m) in start.truth.marks.values().enumerate() {
            let mut pole = Marker::new(0, "map", "poles", i as i32, Marker::CYLINDER);
            pole.pose = pose(&Pose2::new(m[0], m[1], 0.0));
            pole.pose.position.z = 0.6;
            pole.scale = Vector3 {
                x: 0.16,
                y: 0.16,
                z: 1.2,
            };
            pole.color = color(0.1, 0.1, 0.1);
            markers.push(pole);
        }
        self.write(GROUND_TRUTH_MAP, 0, &MarkerArray { markers });
        if let Some(t) = &start.true_grid {
            self.write(TRUTH_MAP, 0, &occupancy_grid(0, &t.grid));
        }
    }

    fn on_true_pose(&mut self, stamp_ns: u64, p: &Pose2) {
        let msg = PoseWithCovarianceStamped {
            header: Header::new(stamp_ns, "map"),
            pose: PoseWithCovariance {
                pose: pose(p),
                covariance: [0.0; 36],
            },
        };
        self.write(GROUND_TRUTH_POSE, stamp_ns, &msg);
    }

    fn on_wheel_ticks(&mut self, ticks: &WheelTicks) {
        if self.encoders.len() != 2 {
            return;
        }
        let angle = |t: i64, tpr: u32| std::f64::consts::TAU * t as f64 / tpr as f64;
        let (tl, tr) = (self.encoders[0].1, self.encoders[1].1);
        let position = vec![angle(ticks.left, tl), angle(ticks.right, tr)];
        let velocity = match self.last_ticks {
            Some(last) if ticks.stamp_ns > last.stamp_ns => {
                let dt = (ticks.stamp_ns - last.stamp_ns) as f64 * 1e-9;
                vec![
                    angle(ticks.left - last.left, tl) / dt,
                    angle(ticks.right - last.right, tr) / dt,
                ]
            }
            _ => vec![0.0, 0.0],
        };
        self.last_ticks = Some(*ticks);
        let msg = JointState {
            header: Header::new(ticks.stamp_ns, ""),
            name: self.encoders.iter().map(|e| e.0.clone()).collect(),
            position,
            velocity,
            effort: Vec::new(),
        };
        self.write(JOINT_STATES, ticks.stamp_ns, &msg);
    }

    fn on_imu(&mut self, r: &crate::msg::Imu) {
        if !self.has_imu {
            self.has_imu = true;
            self.file.with(|w, channels| {
                let id = w.add_schema(Imu::NAME, "ros2msg", Imu::DEFINITION.as_bytes())?;
                channels.insert(IMU, w.add_channel(id, IMU, "cdr", &BTreeMap::new())?);
                Ok(())
            });
        }
        let diagonal = |v: f64| [v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v];
        let vector = |v: [f64; 3]| Vector3 {
            x: v[0],
            y: v[1],
            z: v[2],
        };
        let mut orientation_covariance = [0.0; 9];
        orientation_covariance[0] = -1.0;
        let msg = Imu {
            header: Header::new(r.stamp_ns, "base_link"),
            orientation: Quaternion::yaw(0.0),
            orientation_covariance,
            angular_velocity: vector(r.angular_velocity),
            angular_velocity_covariance: diagonal(r.angular_velocity_variance),
            linear_acceleration: vector(r.linear_acceleration),
            linear_acceleration_covariance: diagonal(r.linear_acceleration_variance),
        };
        self.write(IMU, r.stamp_ns, &msg);
    }

    fn on_odometry(&mut self, stamp_ns: u64, delta: Option<&OdometryDelta>, p: &Pose2) {
        // The pose's covariance: P ← J₁ P J₁ᵀ + J₂ Q J₂ᵀ over the composition with the increment.
        let mut twist = Twist {
            linear: Vector3::default(),
            angular: Vector3::default(),
        };
        let mut twist_covariance = [[0.0; 3]; 3];
        if let Some(d) = delta {
            let step = Pose2::new(d.dx, d.dy, d.dtheta);
            let (_, j1, j2) = self.odometry.compose(&step);
            let q = Matrix3::from_fn(|r, c| d.covariance[r][c]);
            self.odometry_covariance =
                j1 * self.odometry_covariance * j1.transpose() + j2 * q * j2.transpose();
            let dt = d.stamp_ns.saturating_sub(d.start_ns) as f64 * 1e-9;
            if dt > 0.0 {
                twist.linear.x = d.dx / dt;
                twist.linear.y = d.dy / dt;
                twist.angular.z = d.dtheta / dt;
                twist_covariance = d.covariance.map(|row| row.map(|v| v / (dt * dt)));
            }
        }
        self.odometry = *p;
        let c = self.odometry_covariance;
        let covariance = [0, 1, 2].map(|r| [0, 1, 2].map(|k| c[(r, k)]));
        let msg = Odometry {
            header: Header::new(stamp_ns, "odom"),
            child_frame_id: "base_link".into(),
            pose: PoseWithCovariance {
                pose: pose(p),
                covariance: covariance6(&covariance, UNKNOWN_VARIANCE),
            },
            twist: TwistWithCovariance {
                twist,
                covariance: covariance6(&twist_covariance, UNKNOWN_VARIANCE),
            },
        };
        self.write(ODOM, stamp_ns, &msg);
        self.tf(TF, stamp_ns, &[("odom", "base_link", *p)]);
    }

    fn on_slam_pose(&mut self, stamp_ns: u64, p: &Pose2, covariance: &[[f64; 3]; 3]) {
        let msg = PoseWithCovarianceStamped {
            header: Header::new(stamp_ns, "map"),
            pose: PoseWithCovariance {
                pose: pose(p),
                covariance: covariance6(covariance, UNKNOWN_VARIANCE),
            },
        };
        self.write(SLAM_POSE, stamp_ns, &msg);
    }

    fn on_scan(&mut self, scan: &LaserScan, _truth: &[BeamTruth]) {
        let n = scan.ranges.len();
        let msg = msgs::LaserScan {
            header: Header::new(scan.stamp_ns, "laser"),
            angle_min: scan.angle_min as f32,
            angle_max: scan.angle(n.saturating_sub(1)) as f32,
            angle_increment: scan.angle_increment as f32,
            time_increment: scan.time_increment as f32,
            scan_time: if scan.scan_time > 0.0 {
                scan.scan_time as f32
            } else {
                self.scan_time
            },
            range_min: scan.range_min as f32,
            range_max: scan.range_max as f32,
            ranges: scan.ranges.iter().map(|&r| r as f32).collect(),
            intensities: Vec::new(),
        };
        self.write(SCAN, scan.stamp_ns, &msg);
        if !self.has_slam {
            self.tf(TF, scan.stamp_ns, &[("map", "odom", Pose2::default())]);
        }
    }

    fn on_marks(&mut self, marks: &PointScan) {
        self.record(MARKS, marks.stamp_ns, marks);
    }

    fn on_lines(&mut self, lines: &LineScan) {
        self.record(LINES, lines.stamp_ns, lines);
    }

    fn on_observation_truth(&mut self, truth: &ObservationTruth) {
        self.record(OBSERVATION_TRUTH, truth.stamp_ns, truth);
    }

    fn on_slam_step(&mut self, step: &Step) {
        let ns = step.stamp_ns;
        // map → odom = (map → base_link) ∘ (odom → base_link)⁻¹.
        let correction = step.pose.oplus(&self.odometry.inverse().0);
        self.tf(TF, ns, &[("map", "odom", correction)]);
        if self.map.due(ns, step.features.len()) {
            self.record(SLAM_STEP, ns, step);
            let red = color(0.8, 0.1, 0.25);
            let mut lines = Marker::new(ns, "map", "slam_lines", 0, Marker::LINE_LIST);
            lines.scale.x = 0.03;
            lines.color = red;
            let mut markers = vec![Marker::new(ns, "map", "", 0, Marker::DELETEALL)];
            for f in &step.features {
                match f.kind {
                    FeatureKind::Line => {
                        let [a, b] =
                            line_segment(f.mean[0], f.mean[1], f.extent.unwrap_or([-1.0, 1.0]));
                        lines.points.push(point(a[0], a[1]));
                        lines.points.push(point(b[0], b[1]));
                    }
                    FeatureKind::Point => {
                        let mut m =
                            Marker::new(ns, "map", "slam_marks", f.uid as i32, Marker::LINE_STRIP);
                        m.scale.x = 0.01;
                        m.color = red;
                        m.points = ellipse95_with(f.mean, f.covariance, 24)
                            .into_iter()
                            .map(|(x, y)| point(x, y))
                            .collect();
                        markers.push(m);
                    }
                }
            }
            markers.push(lines);
            self.write(SLAM_MAP, ns, &MarkerArray { markers });
        } else {
            self.record(SLAM_STEP, ns, &super::mcap::lean(step));
        }
    }
}

impl Sink for Ros2Sink {
    fn event(&mut self, event: &Event) {
        match event {
            Event::Start(s) => self.on_start(s),
            Event::Truth(_) | Event::TruePose { .. } => {
                if let Some((ns, p)) = event.truth_pose() {
                    self.on_true_pose(ns, p);
                }
            }
            Event::WheelTicks(t) => self.on_wheel_ticks(t),
            Event::Imu(r) => self.on_imu(r),
            Event::Odometry(o) => self.on_odometry(o.stamp_ns, o.delta.as_ref(), &o.pose),
            Event::SlamPose {
                stamp_ns,
                pose,
                covariance,
            } => self.on_slam_pose(*stamp_ns, pose, covariance),
            Event::Scan(s) => self.on_scan(&s.scan, &s.truth),
            Event::Marks(m) => self.on_marks(m),
            Event::Lines(l) => self.on_lines(l),
            Event::ObservationTruth(t) => self.on_observation_truth(t),
            Event::SlamStep(s) => self.on_slam_step(s),
            Event::Grid { stamp_ns, grid } => {
                self.write(MAP, *stamp_ns, &occupancy_grid(*stamp_ns, grid));
            }
            _ => {}
        }
    }

    fn wants(&self, kind: Kind) -> bool {
        !matches!(kind, Kind::BeamTruth | Kind::Walkers)
    }
    fn report(&self) -> Option<String> {
        Some(self.file.report("ROS 2, "))
    }
    fn finish(&mut self, end: Option<&RunEnd>) -> Result<()> {
        if let Some(end) = end {
            let ns = self.last_ns;
            self.record(RUN_END, ns, end);
        }
        self.file.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planar_covariances_go_to_x_y_and_yaw_of_ros_6x6_and_back() {
        let c = [[1.0, 2.0, 3.0], [2.0, 5.0, 6.0], [3.0, 6.0, 9.0]];
        let six = covariance6(&c, 1e6);
        assert_eq!(six[0], 1.0);
        assert_eq!(six[1], 2.0);
        assert_eq!(six[5], 3.0);
        assert_eq!(six[6 * 5 + 5], 9.0);
        assert_eq!(six[6 * 5 + 1], 6.0);
        assert_eq!(six[6 * 2 + 2], 1e6);
        assert_eq!(six[6 * 3 + 3], 1e6);
        assert_eq!(six[6 * 2 + 3], 0.0);
        assert_eq!(covariance3(&six), c);
    }
}
