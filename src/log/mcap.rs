//! The MCAP log: one chunked, LZ4-compressed file with summary and indexes; log time (and
//! publish time) is simulated time in ns.
//!
//! Topics, a stable interface (`json` = JSON with a published JSON Schema; `foxglove.*` =
//! Foxglove's well-known protobuf schemas, shown by Foxglove's panels as they are; `protobuf` =
//! our own protobuf schema, carried in the file):
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/run/start` | json `RunStart` | the resolved scenario (TOML), start pose, lidar mount, true map |
//! | `/truth/pose` | foxglove.PoseInFrame | ground-truth base pose, frame `world` |
//! | `/truth/observations` | json `ObservationTruth` | the true identity of every mark and line of a scan |
//! | `/wheel_ticks` | json `WheelTicks` | cumulative encoder counts |
//! | `/imu` | json `Imu` | each IMU reading: angular velocity (rad/s) and specific force (m/s²) in the IMU frame, each axis's white-noise variance (only a robot with an `[imu]`: the channel is added at its first reading) |
//! | `/odometry` | protobuf `mjslam.OdometryRecord` ([`super::proto`]) | the increment (+ covariance) and the odometry-only pose, at every encoder reading |
//! | `/odometry/pose` | foxglove.PoseInFrame | the odometry-only pose, for Foxglove's 3D panel, at 10 Hz ([`ODOMETRY_POSE_PERIOD_NS`]; every pose is on `/odometry`) |
//! | `/lidar/scan` | foxglove.LaserScan | the scan, frame `lidar` (+inf: no return, NaN: dropout) |
//! | `/perception/marks` | json `PointScan` | marks: range, bearing, covariance |
//! | `/perception/lines` | json `LineScan` | lines: ρ, α, covariance, end points |
//! | `/slam/pose` | foxglove.PoseInFrame | the SLAM pose |
//! | `/slam/step` | json `Step` (schema `mjslam.StepLog`) | pose covariance, the map (features, covariance, uid, confirmation), association decisions with D², metrics |
//! | `/tf` | foxglove.FrameTransforms | `world → base_link` and `base_link → lidar` at every scan: the SLAM estimate, or the true pose in a run without `[slam]` |
//! | `/scene/world` | foxglove.SceneUpdate | the true walls and marks (entity `truth`; poles standing on the floor), at t = 0 and again every 5 s of simulated time, so a player that restores only each topic's latest message after a seek still has the world |
//! | `/truth/walkers` | json `[WalkerTruth]` | where the world's walkers (moving people, boxes) are and their size, at the lidar's rate (only in a world that has walkers) |
//! | `/scene/walkers` | foxglove.SceneUpdate | the walkers as cylinders standing on the floor (entity `walkers`), with `/truth/walkers` |
//! | `/scene/map` | foxglove.SceneUpdate | every SLAM step the robot's 95% ellipse (entity `slam_robot`); the map with 95% ellipses (entity `slam`, kept until replaced) on the map's schedule (below) |
//! | `/map` | foxglove.Grid | the occupancy grid the estimate implies (field `occupancy`, int8: −1 unknown, 0–100 percent occupied, as `nav_msgs/OccupancyGrid`), frame `world`, every 5 s of simulated time (less often for grids of over 250 000 cells) and at the end |
//! | `/truth/map` | foxglove.Grid | the world's true grid (100 occupied, 0 free) at the lidar's scan plane, once at the start |
//! | `/run/end` | json `RunEnd` | how the run ended (written by `finish`, also after Ctrl-C) |
//!
//! (`/slam/step` carries the map and its σ, and `/scene/map` the map, every 0.5 s of simulated
//! time, less often for maps of over 100 features (`MapSchedule`); between them the map's keys
//! are absent from `/slam/step`.)
//!
//! The resolved scenario is also a metadata record `mjslam` and an attachment
//! `scenario.resolved.toml`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use foxglove::Encode;
use foxglove::messages as fg;
use mcap::write::NoSeek;

use crate::estimate::Step;
use crate::geometry::{FeatureKind, Pose2, ellipse95_with, line_segment, position_block};
use crate::msg::{LaserScan, LineScan, OdometryDelta, PointScan, WheelTicks};
use crate::run::OdometryReading;
use crate::run::{Event, Kind, RunEnd, RunStart, Sink};
use crate::truth::{BeamTruth, ObservationTruth};

mod messages;
use messages::*;

/// The run's start (JSON, `mjslam.RunStart`): the resolved scenario, the start pose, the lidar's mount, the true map, the encoders; first in every log.
pub const RUN_START: &str = "/run/start";
/// The simulator's true base pose (protobuf `foxglove.PoseInFrame`), at every physics step.
pub const TRUTH_POSE: &str = "/truth/pose";
/// What the simulator knew of one scan's observations (JSON): the true feature behind each, written after the scan's marks and lines.
pub const TRUTH_OBSERVATIONS: &str = "/truth/observations";
/// The encoders' counts (JSON, `mjslam.WheelTicks`).
pub const WHEEL_TICKS: &str = "/wheel_ticks";
/// The IMU's readings (JSON, `mjslam.Imu`).
pub const IMU: &str = "/imu";
/// Each odometry reading (protobuf, `mjslam.OdometryRecord`): the increment with its covariance and the odometry-only pose.
pub const ODOMETRY: &str = "/odometry";
/// The odometry-only pose for display (protobuf `foxglove.PoseInFrame`), every [`ODOMETRY_POSE_PERIOD_NS`].
pub const ODOMETRY_POSE: &str = "/odometry/pose";
/// The raw laser scan (protobuf `foxglove.LaserScan`).
pub const LIDAR_SCAN: &str = "/lidar/scan";
/// The marks perception found in a scan, with their covariances (JSON, `mjslam.PointScan`).
pub const MARKS: &str = "/perception/marks";
/// The lines perception extracted from a scan, with their covariances (JSON, `mjslam.LineScan`).
pub const LINES: &str = "/perception/lines";
/// The estimated pose (protobuf `foxglove.PoseInFrame`) after each prediction and update.
pub const SLAM_POSE: &str = "/slam/pose";
/// The estimate after each scan (JSON, `mjslam.StepLog`): pose and covariance, the associations, the map when it is due.
pub const SLAM_STEP: &str = "/slam/step";
/// The frames `world → base_link` (the estimate in a run with SLAM, else the truth) and
/// `base_link → lidar` (protobuf `foxglove.FrameTransforms`), for Foxglove.
pub const TF: &str = "/tf";
/// The world's geometry for Foxglove's 3D panel (protobuf `foxglove.SceneUpdate`).
pub const SCENE_WORLD: &str = "/scene/world";
/// The estimated map with its 95% ellipses, for Foxglove (protobuf `foxglove.SceneUpdate`).
pub const SCENE_MAP: &str = "/scene/map";
/// The occupancy grid the estimate implies (protobuf `foxglove.Grid`).
pub const MAP: &str = "/map";
/// The world's true occupancy grid (protobuf `foxglove.Grid`), once at the start.
pub const TRUTH_MAP: &str = "/truth/map";
/// The walkers' true positions and sizes (JSON), where the scenario has walkers.
pub const TRUTH_WALKERS: &str = "/truth/walkers";
/// The walkers for Foxglove's 3D panel (protobuf `foxglove.SceneUpdate`).
pub const SCENE_WALKERS: &str = "/scene/walkers";

/// `/odometry/pose` is written this often, ns of simulated time: it repeats `/odometry`'s pose
/// for display, and at the encoders' 100 Hz it was a fifth of the file's messages (a trail at
/// 10 Hz is a point every 3 cm at 0.3 m/s).
pub const ODOMETRY_POSE_PERIOD_NS: u64 = 100_000_000;

/// The world is re-sent this often, ns of simulated time.
const WORLD_PERIOD_NS: u64 = 5_000_000_000;
/// The run's end (JSON, `mjslam.RunEnd`): distance, time, waypoints, the final poses, the warnings; last in a log that was finished.
pub const RUN_END: &str = "/run/end";

/// Chunks of at most 256 KiB, and one at least every simulated second ([`FLUSH_PERIOD_NS`]),
/// when the file's buffer is written out too: a killed run (SIGKILL) loses at most what came
/// after the last whole simulated second.
const CHUNK_SIZE: u64 = 256 * 1024;

/// The open chunk is written out this often, ns of simulated time.
const FLUSH_PERIOD_NS: u64 = 1_000_000_000;

pub(super) type McapWriter = mcap::Writer<NoSeek<BufWriter<File>>>;

/// One MCAP file being written, as both profiles write it (this one and ROS 2's,
/// [`super::ros2`]): LZ4 chunks of at most [`CHUNK_SIZE`], cut at least every simulated second
/// ([`FLUSH_PERIOD_NS`]), a sequence number per message, the count per topic, and the first
/// error kept for `finish` (a sink cannot fail mid-step).
pub(super) struct McapFile {
    path: PathBuf,
    writer: Option<McapWriter>,
    /// The channel of each topic.
    pub channels: BTreeMap<&'static str, u16>,
    /// Each topic written to so far, with its channel and how many messages went to it, in
    /// the order first written: found by the topic's address first (topics are constants),
    /// where the channel table costs a few string comparisons a message.
    topics: Vec<(&'static str, u16, u64)>,
    sequence: u32,
    error: Option<anyhow::Error>,
    last_flush_ns: u64,
}

impl McapFile {
    pub fn create(path: &Path, profile: &str) -> Result<Self> {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let writer = mcap::WriteOptions::new()
            // LZ4: zstd (even at level 1) was the largest single cost of logging.
            .compression(Some(mcap::Compression::Lz4))
            .chunk_size(Some(CHUNK_SIZE))
            .profile(profile)
            .library(format!("mjslam {}", env!("CARGO_PKG_VERSION")))
            // Each chunk is built in memory and written whole, through a buffer of a chunk's
            // size: with seeking, the writer sought back over every chunk's header and asked
            // for the position after each record, and each ask flushed the buffer (a write(2)
            // and an lseek(2) per message index: ~4 000 write and lseek calls for two_rows,
            // now ~110).
            .disable_seeking(true)
            .create(NoSeek::new(BufWriter::with_capacity(
                CHUNK_SIZE as usize,
                file,
            )))
            .with_context(|| format!("starting the MCAP file {}", path.display()))?;
        Ok(Self {
            path: path.to_owned(),
            writer: Some(writer),
            channels: BTreeMap::new(),
            topics: Vec::new(),
            sequence: 0,
            error: None,
            last_flush_ns: 0,
        })
    }

    /// Runs `f` on the open writer and the channel table, unless an error came first; keeps
    /// the first error.
    pub fn with(
        &mut self,
        f: impl FnOnce(&mut McapWriter, &mut BTreeMap<&'static str, u16>) -> Result<()>,
    ) {
        if self.error.is_some() {
            return;
        }
        let w = self.writer.as_mut().expect("open until finish");
        if let Err(e) = f(w, &mut self.channels) {
            self.fail(e);
        }
    }

    /// Keeps `e` as the file's error, unless one came first.
    pub fn fail(&mut self, e: anyhow::Error) {
        if self.error.is_none() {
            self.error = Some(e.context(format!("writing {}", self.path.display())));
        }
    }

    /// Writes one message on `topic`'s channel; cuts the chunk when a simulated second has
    /// passed since the last cut.
    pub fn write(&mut self, topic: &'static str, stamp_ns: u64, data: &[u8]) {
        self.sequence += 1;
        let slot = match self.topics.iter().position(|t| std::ptr::eq(t.0, topic)) {
            Some(i) => i,
            None => match self.topics.iter().position(|t| t.0 == topic) {
                Some(i) => i,
                None => {
                    self.topics.push((topic, self.channels[topic], 0));
                    self.topics.len() - 1
                }
            },
        };
        let header = mcap::records::MessageHeader {
            channel_id: self.topics[slot].1,
            sequence: self.sequence,
            log_time: stamp_ns,
            publish_time: stamp_ns,
        };
        let flush = stamp_ns >= self.last_flush_ns + FLUSH_PERIOD_NS;
        if flush {
            self.last_flush_ns = stamp_ns;
        }
        let mut written = false;
        self.with(|w, _| {
            if flush {
                w.flush()?;
            }
            w.write_to_known_channel(&header, data)?;
            written = true;
            Ok(())
        });
        if written {
            self.topics[slot].2 += 1;
        }
    }

    /// Messages written so far, per topic.
    pub fn counts(&self) -> BTreeMap<&'static str, u64> {
        let mut counts = BTreeMap::new();
        for (topic, _, n) in &self.topics {
            *counts.entry(*topic).or_insert(0) += n;
        }
        counts.retain(|_, n| *n > 0);
        counts
    }

    /// "wrote PATH (WHAT N messages: /topic n, …)".
    pub fn report(&self, what: &str) -> String {
        let counts = self.counts();
        let total: u64 = counts.values().sum();
        let per: Vec<String> = counts.iter().map(|(t, n)| format!("{t} {n}")).collect();
        format!(
            "wrote {} ({what}{total} messages: {})",
            self.path.display(),
            per.join(", ")
        )
    }

    /// Writes the summary and closes the file; the first error the file met, if any.
    pub fn finish(&mut self) -> Result<()> {
        if let Some(mut w) = self.writer.take() {
            let done = w
                .finish()
                .with_context(|| format!("finishing {}", self.path.display()));
            if self.error.is_none()
                && let Err(e) = done
            {
                self.error = Some(e);
            }
        }
        self.error.take().map_or(Ok(()), Err)
    }
}

/// Writes a run to an MCAP file.
pub struct McapSink {
    file: McapFile,
    sensor: Pose2,
    last_truth_ns: u64,
    last_odometry_pose_ns: Option<u64>,
    /// The buffer messages are encoded into.
    buf: Vec<u8>,
    /// The true world's scene, re-sent every [`WORLD_PERIOD_NS`].
    world: Option<fg::SceneUpdate>,
    last_world_ns: u64,
    /// The run has a `[slam]` table: `/tf` comes from its steps, else from the truth at scans.
    has_slam: bool,
    /// Whether the `/imu` channel is there (added at the first reading).
    has_imu: bool,
    last_truth: Pose2,
    /// When the map is written (on `/slam/step` and `/scene/map`).
    map: super::MapSchedule,
}

impl McapSink {
    /// A log at `path` (created or replaced), written as the run goes.
    pub fn create(path: &Path) -> Result<Self> {
        let mut sink = Self {
            file: McapFile::create(path, "")?,
            sensor: Pose2::default(),
            last_truth_ns: 0,
            last_odometry_pose_ns: None,
            buf: Vec::with_capacity(4096),
            world: None,
            last_world_ns: 0,
            map: super::MapSchedule::default(),
            has_slam: false,
            has_imu: false,
            last_truth: Pose2::default(),
        };
        sink.file.with(add_channels);
        Ok(sink)
    }

    /// Messages written so far, per topic.
    pub fn counts(&self) -> BTreeMap<&'static str, u64> {
        self.file.counts()
    }

    /// `world → base_link` (`robot`) and `base_link → lidar` at `ns`.
    fn tf(&mut self, ns: u64, robot: &Pose2) {
        let tf = |parent: &str, child: &str, p: &Pose2| {
            let fp = fg_pose(p);
            fg::FrameTransform {
                timestamp: Some(timestamp(ns)),
                parent_frame_id: parent.into(),
                child_frame_id: child.into(),
                translation: fp.position,
                rotation: fp.orientation,
            }
        };
        let msg = fg::FrameTransforms {
            transforms: vec![
                tf("world", "base_link", robot),
                tf("base_link", "lidar", &self.sensor),
            ],
        };
        self.proto(TF, ns, &msg);
    }

    fn write_bytes(&mut self, topic: &'static str, stamp_ns: u64, data: &[u8]) {
        self.file.write(topic, stamp_ns, data);
    }

    /// Serializes `msg` into the sink's buffer (reused: a message's growing allocation was a
    /// twentieth of what the file cost) and writes it.
    fn json<T: serde::Serialize>(&mut self, topic: &'static str, stamp_ns: u64, msg: &T) {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        match serde_json::to_writer(&mut buf, msg) {
            Ok(()) => self.write_bytes(topic, stamp_ns, &buf),
            Err(e) => self.file.fail(e.into()),
        }
        self.buf = buf;
    }

    fn proto<T: Encode>(&mut self, topic: &'static str, stamp_ns: u64, msg: &T) {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        match msg.encode(&mut buf) {
            Ok(()) => self.write_bytes(topic, stamp_ns, &buf),
            Err(e) => {
                self.file
                    .fail(anyhow::anyhow!("encoding a {topic} message: {e}"));
            }
        }
        self.buf = buf;
    }
}

/// The foxglove profile's schemas and channels.
fn add_channels(w: &mut McapWriter, channels: &mut BTreeMap<&'static str, u16>) -> Result<()> {
    let json = |w: &mut McapWriter, name: &str, schema: schemars::Schema| -> Result<u16> {
        let data = serde_json::to_vec(&schema)?;
        Ok(w.add_schema(name, "jsonschema", &data)?)
    };
    let fox = |w: &mut McapWriter, s: Option<foxglove::Schema>| -> Result<u16> {
        let s = s.expect("foxglove's well-known messages (and ours) have schemas");
        Ok(w.add_schema(&s.name, &s.encoding, &s.data)?)
    };
    let none = BTreeMap::new();
    let pose = fox(w, fg::PoseInFrame::get_schema())?;
    let json_topics: [(&'static str, &str, schemars::Schema); 8] = [
        (
            RUN_START,
            "mjslam.RunStart",
            schemars::schema_for!(RunStartSchema),
        ),
        (
            TRUTH_OBSERVATIONS,
            "mjslam.ObservationTruth",
            schemars::schema_for!(ObservationTruth),
        ),
        (
            WHEEL_TICKS,
            "mjslam.WheelTicks",
            schemars::schema_for!(WheelTicks),
        ),
        (MARKS, "mjslam.PointScan", schemars::schema_for!(PointScan)),
        (LINES, "mjslam.LineScan", schemars::schema_for!(LineScan)),
        (SLAM_STEP, "mjslam.StepLog", schemars::schema_for!(Step)),
        (RUN_END, "mjslam.RunEnd", schemars::schema_for!(RunEnd)),
        (
            TRUTH_WALKERS,
            "mjslam.Walkers",
            schemars::schema_for!(Vec<crate::truth::WalkerTruth>),
        ),
    ];
    for (topic, name, schema) in json_topics {
        let id = json(w, name, schema)?;
        let ch = w.add_channel(id, topic, "json", &none)?;
        channels.insert(topic, ch);
    }
    let odometry = fox(w, OdometryReading::get_schema())?;
    channels.insert(
        ODOMETRY,
        w.add_channel(odometry, ODOMETRY, "protobuf", &none)?,
    );
    for topic in [TRUTH_POSE, ODOMETRY_POSE, SLAM_POSE] {
        let ch = w.add_channel(pose, topic, "protobuf", &none)?;
        channels.insert(topic, ch);
    }
    let scan = fox(w, fg::LaserScan::get_schema())?;
    channels.insert(
        LIDAR_SCAN,
        w.add_channel(scan, LIDAR_SCAN, "protobuf", &none)?,
    );
    let tf = fox(w, fg::FrameTransforms::get_schema())?;
    channels.insert(TF, w.add_channel(tf, TF, "protobuf", &none)?);
    let scene = fox(w, fg::SceneUpdate::get_schema())?;
    for topic in [SCENE_WORLD, SCENE_MAP, SCENE_WALKERS] {
        channels.insert(topic, w.add_channel(scene, topic, "protobuf", &none)?);
    }
    let grid = fox(w, fg::Grid::get_schema())?;
    for topic in [MAP, TRUTH_MAP] {
        channels.insert(topic, w.add_channel(grid, topic, "protobuf", &none)?);
    }
    Ok(())
}

/// The JSON Schema of `/run/start` (RunStart holds the true map, whose types need no schema of
/// their own elsewhere).
#[derive(schemars::JsonSchema)]
#[allow(dead_code)]
struct RunStartSchema {
    scenario_toml: String,
    scenario_path: String,
    start: Pose2,
    sensor: Pose2,
    truth: serde_json::Value,
    encoders: Vec<(String, u32)>,
    description: Option<crate::seam::Description>,
    true_grid: Option<serde_json::Value>,
}

/// `/slam/step` between map records: the step without the map and the map's σ.
#[derive(serde::Serialize)]
pub(super) struct LeanStep<'a> {
    stamp_ns: u64,
    pose: &'a Pose2,
    pose_covariance: &'a [[f64; 3]; 3],
    associations: &'a [crate::estimate::Association],
    metrics: crate::estimate::StepMetrics,
}

pub(super) fn lean(step: &Step) -> LeanStep<'_> {
    LeanStep {
        stamp_ns: step.stamp_ns,
        pose: &step.pose,
        pose_covariance: &step.pose_covariance,
        associations: &step.associations,
        metrics: step.metrics.without_feature_sigma(),
    }
}

/// The map as a scene entity: lines over their seen extent, marks as 95% ellipses.
fn map_entity(step: &Step) -> fg::SceneEntity {
    let mut slam = entity(step.stamp_ns, "slam");
    let red = (0.8, 0.1, 0.25, 1.0);
    for f in &step.features {
        match f.kind {
            FeatureKind::Line => {
                let [a, b] = line_segment(f.mean[0], f.mean[1], f.extent.unwrap_or([-1.0, 1.0]));
                slam.lines
                    .push(line(&[(a[0], a[1]), (b[0], b[1])], red, 0.03));
            }
            FeatureKind::Point => {
                slam.lines
                    .push(line(&ellipse95_with(f.mean, f.covariance, 24), red, 0.01));
            }
        }
    }
    slam
}

fn entity(ns: u64, id: &str) -> fg::SceneEntity {
    fg::SceneEntity {
        timestamp: Some(timestamp(ns)),
        frame_id: "world".into(),
        id: id.into(),
        ..Default::default()
    }
}

impl McapSink {
    fn on_start(&mut self, start: &RunStart) {
        self.sensor = start.sensor;
        self.json(RUN_START, 0, start);
        if let Some(t) = &start.true_grid {
            self.proto(TRUTH_MAP, 0, &fg_grid(0, &t.grid));
        }
        self.file.with(|w, _| {
            w.write_metadata(&mcap::records::Metadata {
                name: "mjslam".into(),
                metadata: BTreeMap::from([
                    ("scenario_path".into(), start.scenario_path.clone()),
                    ("scenario_toml".into(), start.scenario_toml.clone()),
                    ("version".into(), env!("CARGO_PKG_VERSION").into()),
                ]),
            })?;
            w.attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: "scenario.resolved.toml".into(),
                media_type: "application/toml".into(),
                data: std::borrow::Cow::Borrowed(start.scenario_toml.as_bytes()),
            })?;
            Ok(())
        });
        // The true world, once.
        let mut truth = entity(0, "truth");
        for l in &start.truth.lines {
            for f in &l.faces {
                let (a, b) = (f.start, f.end);
                truth.lines.push(line(
                    &[(a[0], a[1]), (b[0], b[1])],
                    (0.5, 0.5, 0.5, 1.0),
                    0.05,
                ));
            }
        }
        for m in start.truth.marks.values() {
            // A pole 1.2 m tall standing on the floor: the cylinder's centre at half its height.
            let mut pose = fg_pose(&Pose2::new(m[0], m[1], 0.0));
            if let Some(p) = pose.position.as_mut() {
                p.z = 0.6;
            }
            truth.cylinders.push(fg::CylinderPrimitive {
                pose: Some(pose),
                size: Some(fg::Vector3 {
                    x: 0.16,
                    y: 0.16,
                    z: 1.2,
                }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: color(0.1, 0.1, 0.1, 1.0),
            });
        }
        let world = fg::SceneUpdate {
            deletions: Vec::new(),
            entities: vec![truth],
        };
        self.proto(SCENE_WORLD, 0, &world);
        self.world = Some(world);
        self.has_slam = toml::from_str::<toml::Table>(&start.scenario_toml)
            .is_ok_and(|t| t.contains_key("slam"));
    }

    fn on_walkers(&mut self, stamp_ns: u64, walkers: &[crate::truth::WalkerTruth]) {
        self.json(TRUTH_WALKERS, stamp_ns, &walkers);
        // Each walker a cylinder standing on the floor; the entity replaced at every message.
        let mut people = entity(stamp_ns, "walkers");
        for w in walkers {
            let mut pose = fg_pose(&Pose2::new(w.position[0], w.position[1], 0.0));
            if let Some(p) = pose.position.as_mut() {
                p.z = 0.5 * w.height;
            }
            people.cylinders.push(fg::CylinderPrimitive {
                pose: Some(pose),
                size: Some(fg::Vector3 {
                    x: 2.0 * w.radius,
                    y: 2.0 * w.radius,
                    z: w.height,
                }),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color: color(0.9, 0.78, 0.3, 0.8),
            });
        }
        let update = fg::SceneUpdate {
            deletions: Vec::new(),
            entities: vec![people],
        };
        self.proto(SCENE_WALKERS, stamp_ns, &update);
    }

    fn on_true_pose(&mut self, stamp_ns: u64, pose: &Pose2) {
        self.last_truth_ns = stamp_ns;
        self.proto(TRUTH_POSE, stamp_ns, &pose_in_frame(stamp_ns, pose));
        self.last_truth = *pose;
        if stamp_ns >= self.last_world_ns + WORLD_PERIOD_NS
            && let Some(mut world) = self.world.take()
        {
            self.last_world_ns = stamp_ns;
            for e in &mut world.entities {
                e.timestamp = Some(timestamp(stamp_ns));
            }
            self.proto(SCENE_WORLD, stamp_ns, &world);
            self.world = Some(world);
        }
    }

    fn on_wheel_ticks(&mut self, ticks: &WheelTicks) {
        self.json(WHEEL_TICKS, ticks.stamp_ns, ticks);
    }

    fn on_imu(&mut self, reading: &crate::msg::Imu) {
        if !self.has_imu {
            self.has_imu = true;
            self.file.with(|w, channels| {
                let data = serde_json::to_vec(&schemars::schema_for!(crate::msg::Imu))?;
                let id = w.add_schema("mjslam.Imu", "jsonschema", &data)?;
                channels.insert(IMU, w.add_channel(id, IMU, "json", &BTreeMap::new())?);
                Ok(())
            });
        }
        self.json(IMU, reading.stamp_ns, reading);
    }

    fn on_odometry(&mut self, stamp_ns: u64, delta: Option<&OdometryDelta>, pose: &Pose2) {
        let rec = OdometryReading {
            stamp_ns,
            delta: delta.copied(),
            pose: *pose,
        };
        self.proto(ODOMETRY, stamp_ns, &rec);
        if self
            .last_odometry_pose_ns
            .is_none_or(|last| stamp_ns >= last + ODOMETRY_POSE_PERIOD_NS)
        {
            self.last_odometry_pose_ns = Some(stamp_ns);
            self.proto(ODOMETRY_POSE, stamp_ns, &pose_in_frame(stamp_ns, pose));
        }
    }

    fn on_scan(&mut self, scan: &LaserScan, _truth: &[BeamTruth]) {
        let n = scan.ranges.len();
        let msg = fg::LaserScan {
            timestamp: Some(timestamp(scan.stamp_ns)),
            frame_id: "lidar".into(),
            pose: Some(fg_pose(&Pose2::default())),
            start_angle: scan.angle_min,
            end_angle: scan.angle(n.saturating_sub(1)),
            ranges: scan.ranges.clone(),
            intensities: Vec::new(),
        };
        self.proto(LIDAR_SCAN, scan.stamp_ns, &msg);
        if !self.has_slam {
            let truth = self.last_truth;
            self.tf(scan.stamp_ns, &truth);
        }
    }

    fn on_marks(&mut self, marks: &PointScan) {
        self.json(MARKS, marks.stamp_ns, marks);
    }

    fn on_lines(&mut self, lines: &LineScan) {
        self.json(LINES, lines.stamp_ns, lines);
    }

    fn on_observation_truth(&mut self, truth: &ObservationTruth) {
        self.json(TRUTH_OBSERVATIONS, truth.stamp_ns, truth);
    }

    fn on_slam_step(&mut self, step: &Step) {
        let ns = step.stamp_ns;
        self.proto(SLAM_POSE, ns, &pose_in_frame(ns, &step.pose));
        // The map (and its σ) on its schedule (`MapSchedule`); the pose, its covariance, the
        // associations and the metrics at every step.
        let map_due = self.map.due(ns, step.features.len());
        if map_due {
            self.json(SLAM_STEP, ns, step);
        } else {
            self.json(SLAM_STEP, ns, &lean(step));
        }
        self.tf(ns, &step.pose);
        // The robot's ellipse at every step; the map (entity `slam`, which stays until
        // replaced) with `/slam/step`'s.
        // (24 segments, as the map's ellipses and the .rrd's: this line was a third of the
        // file's bytes at 48.)
        let mut robot = entity(ns, "slam_robot");
        robot.lines.push(line(
            &ellipse95_with(
                [step.pose.x, step.pose.y],
                position_block(&step.pose_covariance),
                24,
            ),
            (0.1, 0.35, 0.85, 1.0),
            0.01,
        ));
        let mut entities = vec![robot];
        if map_due {
            entities.push(map_entity(step));
        }
        self.proto(
            SCENE_MAP,
            ns,
            &fg::SceneUpdate {
                deletions: Vec::new(),
                entities,
            },
        );
    }
}

impl Sink for McapSink {
    fn event(&mut self, event: &Event) {
        match event {
            Event::Start(s) => self.on_start(s),
            Event::Truth(_) | Event::TruePose { .. } => {
                if let Some((ns, p)) = event.truth_pose() {
                    self.on_true_pose(ns, p);
                }
            }
            Event::Walkers { stamp_ns, walkers } => self.on_walkers(*stamp_ns, walkers),
            Event::WheelTicks(t) => self.on_wheel_ticks(t),
            Event::Imu(r) => self.on_imu(r),
            Event::Odometry(o) => self.on_odometry(o.stamp_ns, o.delta.as_ref(), &o.pose),
            Event::Scan(s) => self.on_scan(&s.scan, &s.truth),
            Event::Marks(m) => self.on_marks(m),
            Event::Lines(l) => self.on_lines(l),
            Event::ObservationTruth(t) => self.on_observation_truth(t),
            Event::SlamStep(s) => self.on_slam_step(s),
            Event::Grid { stamp_ns, grid } => self.proto(MAP, *stamp_ns, &fg_grid(*stamp_ns, grid)),
            _ => {}
        }
    }

    fn wants(&self, kind: Kind) -> bool {
        !matches!(kind, Kind::BeamTruth | Kind::SlamPose)
    }
    fn report(&self) -> Option<String> {
        Some(self.file.report(""))
    }
    fn finish(&mut self, end: Option<&RunEnd>) -> Result<()> {
        if let Some(end) = end {
            let ns = self.last_truth_ns;
            self.json(RUN_END, ns, end);
        }
        self.file.finish()
    }
}
