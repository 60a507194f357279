//! `mjslam replay BAG.mcap --scenario S`: the estimator on a ROS 2 bag from any robot, its
//! scans through the same perception front end as a mission's (`perception::front`), its
//! odometry poses as increments (`hw::odometry`), with the scenario's robot, perception and
//! `[slam]` settings. A bag has no ground truth.

use std::path::Path;

use anyhow::Result;

use crate::geometry::{FeatureKind, Pose2};
use crate::harness::Harness;
use crate::msg::{LineScan, OdometryDelta, OdometryPose, PointScan};
use crate::perception::front::{FrontEnd, OdometryTrail};
use crate::run::{Event, Kind, OdometryReading, Record, RunStart, Sink};
use crate::scenario::{LoadedScenario, SlamSettings};
use crate::source::ros2;
use crate::truth::{ObservationTruth, TrueMap};

/// Which topics of a bag to read.
#[derive(Debug, Clone)]
pub struct Topics {
    /// The `sensor_msgs/msg/LaserScan` topic.
    pub scan: String,
    /// The `nav_msgs/msg/Odometry` topic.
    pub odometry: String,
    /// The `sensor_msgs/msg/Imu` topic, for `[slam] motion = "encoders+gyro"`.
    pub imu: Option<String>,
}

/// A bag replayed: the estimator's record and what it was fed.
pub struct BagRun {
    /// The estimator's record (`truth_known` false).
    pub record: Record,
    /// Odometry messages, and how many of their increments took the scenario's odometry
    /// model's covariance (the bag's was missing or implausible).
    pub readings: usize,
    /// Increments whose covariance is the scenario's odometry model's.
    pub modelled: usize,
    /// Scans, and how many were de-skewed.
    pub scans: usize,
    /// Scans de-skewed (a rotating lidar's, with `[perception] deskew`).
    pub deskewed: usize,
    /// The scans' frame, and whether the laser's mount came from the bag's `/tf_static` (else
    /// from the scenario's robot).
    pub scan_frame: String,
    /// Whether the laser's mount came from `/tf_static` (else from the scenario's robot).
    pub mount_from_tf: bool,
    /// Wall time of the filter, s.
    pub seconds: f64,
}

/// Replays the bag open as `file` (its `path` names it in errors) with `scenario`'s settings
/// (it has a `[slam]` table), handing everything to `sink` and finishing it.
pub fn replay(
    file: std::fs::File,
    path: &Path,
    scenario: &LoadedScenario,
    topics: &Topics,
    sink: &mut dyn Sink,
) -> Result<BagRun> {
    let s = &scenario.scenario;
    let cfg = slam_settings(scenario, topics)?;
    let robot = crate::robot::RobotDescription::load(&scenario.robot_path)?;
    let data = {
        use std::io::Seek;
        let mut file = file;
        anyhow::Context::with_context(file.rewind(), || format!("reading {}", path.display()))?;
        ros2::read_from(
            file,
            path,
            &topics.scan,
            &topics.odometry,
            topics.imu.as_deref(),
        )?
    };
    let sensor = data.laser_mount.unwrap_or(Pose2::new(
        robot.lidar_position[0],
        robot.lidar_position[1],
        robot.lidar_yaw,
    ));
    let front = FrontEnd::new(s, sensor);
    let odoms: Vec<OdometryPose> = data
        .events
        .iter()
        .filter_map(|e| match e {
            Event::OdometryPose(o) => Some(*o),
            _ => None,
        })
        .collect();
    // The bag's odometry messages per scan: the readings between two of the filter's updates.
    let scans_in_bag = data.events.len() - odoms.len();
    let model = crate::hw::odometry::Odometry::new(&robot, &s.encoders, Pose2::default())
        .with_readings_per_update(
            (odoms.len() as f64 / scans_in_bag.max(1) as f64)
                .round()
                .max(1.0) as u32,
        );
    let (deltas, modelled) = model.increments_from_poses(&odoms);
    // For de-skewing a rotating lidar's scans: the odometry's poses and its increments'
    // covariances over the whole bag.
    let poses: Vec<(u64, Pose2)> = odoms.iter().map(|o| (o.stamp_ns, o.pose)).collect();
    let increments: Vec<(u64, u64, [[f64; 3]; 3])> = deltas
        .iter()
        .map(|d| (d.start_ns, d.stamp_ns, d.covariance))
        .collect();
    let trail = OdometryTrail {
        poses: &poses,
        increments: &increments,
    };
    let mut stage = Perception {
        front: &front,
        trail,
        deltas: &deltas,
        uses: [FeatureKind::Point, FeatureKind::Line].map(|k| cfg.features.contains(&k)),
        readings: 0,
        scans: 0,
        deskewed: 0,
    };
    let mut est: Option<Harness> = None;
    let started = std::time::Instant::now();
    for raw in data.events {
        for event in stage.adapt(raw) {
            let est = match &mut est {
                Some(est) => est,
                None => {
                    let Event::Odometry(first) = &event else {
                        continue; // an IMU reading before it
                    };
                    let harness = start(scenario, &robot, sensor, &cfg, first.pose, sink)?;
                    est.insert(harness)
                }
            };
            let (kind, stamp_ns) = (event.kind(), event.stamp_ns().unwrap_or(0));
            est.feed(event, sink).map_err(|e| {
                let (topic, what) = match kind {
                    Kind::Odometry => (topics.odometry.as_str(), "the increment to the message"),
                    Kind::Imu => (topics.imu.as_deref().unwrap_or_default(), "the reading"),
                    _ => (topics.scan.as_str(), "the perception of the scan"),
                };
                anyhow::anyhow!(
                    "{}: {topic}: {what} stamped {:.9} s: {e}",
                    path.display(),
                    stamp_ns as f64 * 1e-9
                )
            })?;
        }
    }
    let Perception {
        readings,
        scans,
        deskewed,
        ..
    } = stage;
    let Some(mut est) = est else {
        anyhow::bail!("{}: no odometry on {}", path.display(), topics.odometry);
    };
    let seconds = started.elapsed().as_secs_f64();
    est.end(sink).map_err(|e| anyhow::anyhow!("{e}"))?;
    sink.finish(None)?;
    let record = est.finish();
    Ok(BagRun {
        record,
        readings,
        modelled,
        scans,
        deskewed,
        scan_frame: data.scan_frame,
        mount_from_tf: data.laser_mount.is_some(),
        seconds,
    })
}

/// The scenario's `[slam]` settings, refused with the IMU topic given where the motion model
/// does not use it or missing where it does.
fn slam_settings(scenario: &LoadedScenario, topics: &Topics) -> Result<SlamSettings> {
    let Some(cfg) = scenario.scenario.slam.clone() else {
        anyhow::bail!(
            "{}: has no [slam] table to replay with",
            scenario.path.display()
        );
    };
    let gyro = cfg.motion == crate::scenario::MotionMode::EncodersGyro;
    match (&topics.imu, gyro) {
        (None, true) => anyhow::bail!(
            "{}: slam.motion is \"encoders+gyro\": give the bag's IMU topic with --imu-topic \
             (e.g. /imu), or set motion = \"encoders\"",
            scenario.path.display()
        ),
        (Some(t), false) => anyhow::bail!(
            "--imu-topic {t}: {}'s slam.motion is \"encoders\", which does not use the IMU; set \
             motion = \"encoders+gyro\" (and an [imu] table for its figures)",
            scenario.path.display()
        ),
        _ => Ok(cfg),
    }
}

/// The harness at the bag's first odometry pose (`at`), with the estimator told what the
/// robot's software is (the scenario's robot and sensors, the laser at `sensor`); the sink
/// gets the run's start.
fn start(
    scenario: &LoadedScenario,
    robot: &crate::robot::RobotDescription,
    sensor: Pose2,
    cfg: &SlamSettings,
    at: Pose2,
    sink: &mut dyn Sink,
) -> Result<Harness> {
    let s = &scenario.scenario;
    let description = crate::harness::describe(s, robot.belief(), sensor);
    let mut harness = Harness::of_kind(
        &crate::scenario::EstimatorSettings::default(),
        s.seed,
        at,
        cfg,
        &TrueMap::default(),
        Some(&description),
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", scenario.path.display()))?
    .without_truth();
    // The grid the estimate implies (no truth to score it against: the bag has none).
    harness.map_grid(s, None, sensor);
    let start = Event::Start(Box::new(RunStart {
        scenario_toml: scenario.resolved_toml()?,
        scenario_path: scenario.path.display().to_string(),
        start: at,
        sensor,
        truth: TrueMap::default(),
        encoders: Vec::new(),
        description: Some(description),
        true_grid: None,
    }));
    harness.feed(start, sink)?;
    Ok(harness)
}

/// The bag's raw events as the harness takes them (the adapter between a bag and the
/// harness): each odometry pose as its increment ([`Event::Odometry`]), each raw scan after
/// the first odometry as the scan, its marks and lines from the perception front end and an
/// [`Event::ObservationTruth`] of no truth; IMU readings as they are.
struct Perception<'a> {
    front: &'a FrontEnd,
    trail: OdometryTrail<'a>,
    /// The increments between consecutive odometry poses (`hw::odometry`).
    deltas: &'a [OdometryDelta],
    /// Whether the settings use marks and lines.
    uses: [bool; 2],
    /// Odometry messages, scans and de-skewed scans so far.
    readings: usize,
    scans: usize,
    deskewed: usize,
}

impl Perception<'_> {
    fn adapt(&mut self, raw: Event) -> Vec<Event> {
        match raw {
            Event::OdometryPose(o) => {
                self.readings += 1;
                let delta = (self.readings > 1).then(|| self.deltas[self.readings - 2]);
                vec![Event::Odometry(OdometryReading {
                    stamp_ns: o.stamp_ns,
                    delta,
                    pose: o.pose,
                })]
            }
            // Before the first odometry: no pose to map from.
            Event::Scan(_) if self.readings == 0 => Vec::new(),
            Event::Scan(scan) => {
                self.scans += 1;
                // De-skewed into the lidar's frame at the scan's stamp (its first beam), where
                // the estimator is.
                let stamp_ns = scan.scan.stamp_ns;
                let (marks, lines, was_deskewed) =
                    observe(self.front, &scan.scan, stamp_ns, self.trail, self.uses);
                self.deskewed += usize::from(was_deskewed);
                let truth = ObservationTruth {
                    stamp_ns,
                    marks: vec![None; marks.as_ref().map_or(0, |m| m.marks.len())],
                    lines: vec![None; lines.as_ref().map_or(0, |l| l.lines.len())],
                };
                let mut events = vec![Event::Scan(scan)];
                events.extend(marks.map(|m| Event::Marks(Box::new(m))));
                events.extend(lines.map(|l| Event::Lines(Box::new(l))));
                events.push(Event::ObservationTruth(Box::new(truth)));
                events
            }
            e => vec![e],
        }
    }
}

internal! {
/// A scan's observations as a replay gives them to the estimator: marks and lines (those of
/// `[points, lines]` asked for) from the front end, de-skewed to `reference_ns` with the
/// odometry `trail` where the lidar rotates, stamped `reference_ns`; and whether it was
/// de-skewed. (No ids: a bag's marks carry none.)
pub fn observe(
    front: &FrontEnd,
    raw: &crate::msg::LaserScan,
    reference_ns: u64,
    trail: OdometryTrail<'_>,
    [points, lines]: [bool; 2],
) -> (Option<PointScan>, Option<LineScan>, bool) {
    let seen = front.perceive(raw, reference_ns, trail, points, lines);
    let sensor = front.sensor();
    let marks = seen.marks.map(|found| PointScan {
        stamp_ns: reference_ns,
        sensor,
        marks: found.into_iter().map(|d| d.obs).collect(),
    });
    let lines = seen.lines.map(|found| LineScan {
        stamp_ns: reference_ns,
        sensor,
        lines: found.into_iter().map(|s| s.obs).collect(),
    });
    (marks, lines, seen.deskewed)
}
}

impl BagRun {
    /// The replay's summary: what was read, the map, the final poses, the NIS, the time.
    pub fn summary(&self, path: &Path, topics: &Topics) -> String {
        let rec = &self.record;
        let map = rec.final_map();
        let count = |k| map.iter().filter(|f| f.kind == k).count();
        let odometry = rec.last.map_or(Pose2::default(), |l| l[1]);
        let slam = rec.last.map_or(Pose2::default(), |l| l[2]);
        [
            format!(
                "ROS 2 bag {}: {} odometry messages on {} ({} without a covariance: the \
                 scenario's model), {} scans on {} ({} de-skewed; frame `{}`, laser mount {})",
                path.display(),
                self.readings,
                topics.odometry,
                self.modelled,
                self.scans,
                topics.scan,
                self.deskewed,
                self.scan_frame,
                if self.mount_from_tf {
                    "from /tf_static"
                } else {
                    "from the scenario's robot"
                }
            ),
            format!(
                "map                  {} marks, {} lines",
                count(FeatureKind::Point),
                count(FeatureKind::Line)
            ),
            format!(
                "final pose           SLAM ({:.3}, {:.3}, {:.2}°), odometry ({:.3}, {:.3}, {:.2}°): {:.3} m apart",
                slam.x,
                slam.y,
                slam.theta.to_degrees(),
                odometry.x,
                odometry.y,
                odometry.theta.to_degrees(),
                slam.distance(&odometry)
            ),
            format!(
                "mean NIS             {:.2} over {} updates (2 dof: expected {})",
                rec.mean_nis(),
                rec.updates(),
                rec.expected_nis()
                    .map_or("2".to_owned(), |e| format!("{e:.2} under the gates"))
            ),
            format!("filter time          {:.2} s", self.seconds),
        ]
        .join("\n")
    }
}
