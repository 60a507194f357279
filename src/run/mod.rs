//! The run contract: what a run (a mission, or a replay of its log) hands to its sinks, and
//! what it ends with.
//!
//! What happens in a run is one stream of [`Event`]s; every log format is a [`Sink`] of them,
//! and [`Tee`] hands each event to all the enabled ones, so a run without logs pays nothing.

pub mod tally;

use anyhow::Result;
use serde::{Deserialize, Serialize};

use crate::estimate::Step;
use crate::geometry::{Pose2, wrap_angle};
use crate::msg::{Imu, LaserScan, LineScan, OdometryDelta, OdometryPose, PointScan, WheelTicks};
use crate::truth::{BeamTruth, GroundTruth, ObservationTruth, TrueMap, WalkerTruth};

/// Everything that happens in a run, in the order it happens: what the mission makes and what
/// the sources (an MCAP log, a ROS 2 bag, a dataset) yield, what the harness makes of it (the
/// estimate), and what the logs record. The one vocabulary of a run: every [`Sink`] takes it
/// through [`Sink::event`], and the harness is fed it (`harness::Harness::feed`).
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// Once, before the first reading: the scenario, the truth, what the estimator is told.
    Start(Box<RunStart>),
    /// The simulator's whole truth about the robot at an encoder reading (a mission only: a
    /// log keeps only the pose, [`Event::TruePose`]).
    Truth(GroundTruth),
    /// The robot's true pose at an encoder reading (a log's `/truth/pose`).
    TruePose {
        /// Its time, ns.
        stamp_ns: u64,
        /// The pose.
        pose: Pose2,
    },
    /// Where the world's walkers are (at the lidar's rate, in a world that has any).
    Walkers {
        /// Its time, ns.
        stamp_ns: u64,
        /// The walkers.
        walkers: Vec<WalkerTruth>,
    },
    /// An encoder reading's cumulative ticks.
    WheelTicks(WheelTicks),
    /// An IMU reading (a robot with an `[imu]`, a bag's `sensor_msgs/msg/Imu`).
    Imu(Imu),
    /// An odometry pose with its twist's covariance, as a bag's `nav_msgs/msg/Odometry` gives
    /// it: the increments the estimator takes come from consecutive ones
    /// (`hw::odometry::increments_from_poses`), as [`Event::Odometry`].
    OdometryPose(OdometryPose),
    /// An encoder reading's odometry: the increment since the previous reading and the
    /// odometry-only pose after it.
    Odometry(OdometryReading),
    /// The estimate after an encoder reading's prediction: the pose and its covariance
    /// (x, y, θ).
    SlamPose {
        /// Its time, ns.
        stamp_ns: u64,
        /// The pose.
        pose: Pose2,
        /// Its covariance.
        covariance: [[f64; 3]; 3],
    },
    /// A raw scan, and the per-beam truth it was made from (empty when unknown, as in a
    /// replay, or when the sink does not want it: [`Kind::BeamTruth`]).
    Scan(Box<Scan>),
    /// The marks found in a scan, as the estimator gets them.
    Marks(Box<PointScan>),
    /// The lines extracted from a scan, as the estimator gets them.
    Lines(Box<LineScan>),
    /// The true identities of the scan's marks and lines (for scoring only), after them: the
    /// moment the estimator observes the scan.
    ObservationTruth(Box<ObservationTruth>),
    /// The estimate after a scan's step.
    SlamStep(Box<Step>),
    /// The occupancy grid the estimate implies so far (`grid::Mapper`), on a schedule and at
    /// the end.
    Grid {
        /// Its time, ns.
        stamp_ns: u64,
        /// The grid.
        grid: Box<crate::grid::OccupancyGrid>,
    },
    /// How the run ended, as a log recorded it (a sink is told the end by [`Sink::finish`]).
    End(Box<RunEnd>),
}

/// A raw scan and the truth of its beams ([`Event::Scan`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// The scan.
    pub scan: LaserScan,
    /// Each beam's truth (empty when unknown).
    pub truth: Vec<BeamTruth>,
}

/// An encoder reading's odometry ([`Event::Odometry`]): the increment since the previous
/// reading (none at the first) and the odometry-only pose after it. On the MCAP's `/odometry`
/// in protobuf (`log::proto`); the serde form reads the JSON of logs written before
/// 2026-12-21.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OdometryReading {
    /// Time of the reading, ns.
    pub stamp_ns: u64,
    /// The increment since the previous reading (none at the first).
    pub delta: Option<OdometryDelta>,
    /// The odometry-only pose after it.
    pub pose: Pose2,
}

/// The kind of an [`Event`] (and the beams' truth that comes with a scan), for
/// [`Sink::wants`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// [`Event::Start`].
    Start,
    /// [`Event::Truth`] and [`Event::TruePose`].
    Truth,
    /// [`Event::Walkers`].
    Walkers,
    /// [`Event::WheelTicks`].
    WheelTicks,
    /// [`Event::Imu`].
    Imu,
    /// [`Event::OdometryPose`].
    OdometryPose,
    /// [`Event::Odometry`].
    Odometry,
    /// [`Event::SlamPose`].
    SlamPose,
    /// [`Event::Scan`]'s scan.
    Scan,
    /// The per-beam truth beside [`Event::Scan`]'s scan.
    BeamTruth,
    /// [`Event::Marks`].
    Marks,
    /// [`Event::Lines`].
    Lines,
    /// [`Event::ObservationTruth`].
    ObservationTruth,
    /// [`Event::SlamStep`].
    SlamStep,
    /// [`Event::Grid`].
    Grid,
    /// [`Event::End`].
    End,
}

impl Kind {
    /// Every kind, in declaration order.
    pub const ALL: [Kind; 16] = [
        Kind::Start,
        Kind::Truth,
        Kind::Walkers,
        Kind::WheelTicks,
        Kind::Imu,
        Kind::OdometryPose,
        Kind::Odometry,
        Kind::SlamPose,
        Kind::Scan,
        Kind::BeamTruth,
        Kind::Marks,
        Kind::Lines,
        Kind::ObservationTruth,
        Kind::SlamStep,
        Kind::Grid,
        Kind::End,
    ];
}

impl Event {
    /// Its kind (a scan's is [`Kind::Scan`], whatever its beams' truth).
    pub fn kind(&self) -> Kind {
        match self {
            Event::Start(_) => Kind::Start,
            Event::Truth(_) | Event::TruePose { .. } => Kind::Truth,
            Event::Walkers { .. } => Kind::Walkers,
            Event::WheelTicks(_) => Kind::WheelTicks,
            Event::Imu(_) => Kind::Imu,
            Event::OdometryPose(_) => Kind::OdometryPose,
            Event::Odometry(_) => Kind::Odometry,
            Event::SlamPose { .. } => Kind::SlamPose,
            Event::Scan(_) => Kind::Scan,
            Event::Marks(_) => Kind::Marks,
            Event::Lines(_) => Kind::Lines,
            Event::ObservationTruth(_) => Kind::ObservationTruth,
            Event::SlamStep(_) => Kind::SlamStep,
            Event::Grid { .. } => Kind::Grid,
            Event::End(_) => Kind::End,
        }
    }

    /// Its time, ns (none for the start and the end).
    pub fn stamp_ns(&self) -> Option<u64> {
        Some(match self {
            Event::Start(_) | Event::End(_) => return None,
            Event::Truth(t) => t.stamp_ns,
            Event::TruePose { stamp_ns, .. }
            | Event::Walkers { stamp_ns, .. }
            | Event::Grid { stamp_ns, .. }
            | Event::SlamPose { stamp_ns, .. } => *stamp_ns,
            Event::WheelTicks(t) => t.stamp_ns,
            Event::Imu(r) => r.stamp_ns,
            Event::OdometryPose(o) => o.stamp_ns,
            Event::Odometry(o) => o.stamp_ns,
            Event::Scan(s) => s.scan.stamp_ns,
            Event::Marks(m) => m.stamp_ns,
            Event::Lines(l) => l.stamp_ns,
            Event::ObservationTruth(t) => t.stamp_ns,
            Event::SlamStep(s) => s.stamp_ns,
        })
    }

    /// The robot's true pose, of [`Event::Truth`] and [`Event::TruePose`]: (stamp, pose).
    pub fn truth_pose(&self) -> Option<(u64, &Pose2)> {
        match self {
            Event::Truth(t) => Some((t.stamp_ns, &t.pose)),
            Event::TruePose { stamp_ns, pose } => Some((*stamp_ns, pose)),
            _ => None,
        }
    }

    /// A copy holding only what a sink that `wants` takes: none when it does not take the
    /// kind, a scan without its beams' truth when it does not take that.
    pub fn copy_for(&self, wants: impl Fn(Kind) -> bool) -> Option<Event> {
        if !wants(self.kind()) {
            return None;
        }
        Some(match self {
            Event::Scan(s) if !wants(Kind::BeamTruth) => Event::Scan(Box::new(Scan {
                scan: s.scan.clone(),
                truth: Vec::new(),
            })),
            e => e.clone(),
        })
    }
}

/// Receives what a run produces: every [`Event`], through one method, and the end.
pub trait Sink {
    /// One event, in the run's order. By default ignored, so a sink takes only what it needs.
    fn event(&mut self, _event: &Event) {}
    /// Whether the sink uses a kind of event (by default, all). A sink on a thread of its
    /// own (`log::background`) is handed a copy only of what it uses: the logs do not write
    /// the beams' truth (copying it for them was 17 MB of a two_rows run's hand-over), nor does
    /// the MCAP the SLAM pose of every encoder reading, nor the .rrd the wheel ticks.
    fn wants(&self, _kind: Kind) -> bool {
        true
    }
    /// Once, at the end, also after an interruption (`end` then says so) or an error (`end` is
    /// `None`): a file sink finishes its file here.
    fn finish(&mut self, _end: Option<&RunEnd>) -> Result<()> {
        Ok(())
    }
    /// Starts finishing without waiting for it (a sink writing on a thread of its own hands
    /// the end over); [`Sink::finish`] follows and waits. [`Tee`] starts all its sinks' ends
    /// before it waits for any, so they finish side by side.
    fn begin_finish(&mut self, _end: Option<&RunEnd>) {}
    /// A line for the user about what the sink wrote (after `finish`).
    fn report(&self) -> Option<String> {
        None
    }
}

/// A sink that takes nothing.
pub struct NoSink;
impl Sink for NoSink {}

/// Hands everything to every sink it holds.
#[derive(Default)]
pub struct Tee {
    /// The sinks, each handed every event in turn.
    pub sinks: Vec<Box<dyn Sink>>,
}

impl Sink for Tee {
    fn event(&mut self, event: &Event) {
        self.sinks.iter_mut().for_each(|s| s.event(event));
    }
    fn wants(&self, kind: Kind) -> bool {
        self.sinks.iter().any(|s| s.wants(kind))
    }
    fn begin_finish(&mut self, end: Option<&RunEnd>) {
        self.sinks.iter_mut().for_each(|s| s.begin_finish(end));
    }
    /// Finishes every sink, even when one fails (all begun first, then each waited for);
    /// reports the first failure.
    fn finish(&mut self, end: Option<&RunEnd>) -> Result<()> {
        self.begin_finish(end);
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

/// What a sink learns before the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunStart {
    /// The resolved scenario (every default filled in), as TOML.
    pub scenario_toml: String,
    /// Where the scenario came from.
    pub scenario_path: String,
    /// The robot's start pose in the world (the map frame's origin for the estimate).
    pub start: Pose2,
    /// The lidar in the robot frame.
    pub sensor: Pose2,
    /// The world's true marks and lines.
    pub truth: TrueMap,
    /// The wheel encoders: (joint name, ticks per revolution), left then right (for ROS 2's
    /// `/joint_states`; empty in logs written before it was recorded).
    #[serde(default)]
    pub encoders: Vec<(String, u32)>,
    /// What the estimator was told before the first message ([`crate::seam::Description`]:
    /// the robot's nominal figures from its URDF, the sensors, the IMU), so that a replay needs
    /// nothing but the log. `None` in logs written before it was recorded (2026-12-25), and in
    /// a run without a `[slam]` table.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<crate::seam::Description>,
    /// The world's true occupancy grid at the lidar's scan plane (`[grid] resolution`), what a
    /// run's grid is scored against; `None` in logs written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_grid: Option<crate::grid::TrueGrid>,
}

/// How a run ended (what a log keeps of it; the estimator's part is the [`Record`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RunEnd {
    /// Distance the robot truly drove, m.
    pub distance: f64,
    /// Simulated time at the end, s.
    pub sim_time: f64,
    /// Physics steps taken.
    pub steps: u64,
    /// Waypoints the follower reached (over every lap).
    pub waypoints_reached: u64,
    /// Whether the route was driven to its end.
    pub route_done: bool,
    /// The robot's true pose at the end.
    pub final_truth: Pose2,
    /// The odometry-only pose at the end.
    pub final_odometry: Pose2,
    /// Largest chassis tilt seen, rad.
    pub max_tilt: f64,
    /// MuJoCo warnings raised, (kind, count).
    pub warnings: Vec<(String, i32)>,
    /// Whether the run was stopped early (a signal, or a log cut short).
    pub interrupted: bool,
}

/// Everything a SLAM run records for scoring.
///
/// The scores are running tallies ([`tally`]), updated at every encoder reading and SLAM step,
/// and what the figures draw is a bounded, evenly thinned sample, so a run's memory does not
/// grow with its length once its map is complete. The *history* (every sample of the three
/// paths, every step, every observation's truth) is kept only when [`Record::history`] is set:
/// the library's default, and what the Monte Carlo evaluation (per-step NEES) and the TUM files
/// need; `mjslam run` keeps none unless `--tum` asks for the paths.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// The estimator the run tested (`[estimator] kind`; empty: the EKF, as before the table).
    pub estimator: String,
    /// Whether the estimator was an oracle, handed the truth (`seam::Oracle`: the EKF's
    /// "ideal" linearization): a reference, not a robot's filter.
    pub oracle: bool,
    /// Whether the history fields (`stamps_ns` … `nees`) are filled.
    pub history: bool,
    /// Whether the "true" poses are the truth (false for recorded data without any: a dataset
    /// or a ROS 2 bag, where the odometry stands in for it and nothing is scored against it).
    pub truth_known: bool,
    /// History: the encoder readings' stamps and the three paths at each.
    pub stamps_ns: Vec<u64>,
    /// History: the true path.
    pub truth: Vec<Pose2>,
    /// History: the odometry path.
    pub odometry: Vec<Pose2>,
    /// History: the SLAM path (each encoder reading's prediction or update).
    pub slam: Vec<Pose2>,
    /// History: one per scan, in order, without the map: each step's `features` and
    /// `metrics.feature_sigma_before` are empty here (the logs and sinks get them whole).
    pub steps: Vec<Step>,
    /// History: the true identities of each step's observations, one per step.
    pub observation_truth: Vec<ObservationTruth>,
    /// History: NEES of the pose against the truth after every SLAM step whose pose covariance
    /// is invertible (3 degrees of freedom).
    pub nees: Vec<f64>,
    /// The map after the last step.
    pub final_map: Vec<crate::estimate::FeatureEstimate>,
    /// Every feature's kind and label (the label is set at creation and does not change).
    pub feature_kinds:
        std::collections::BTreeMap<u64, (crate::geometry::FeatureKind, Option<String>)>,
    /// Uids of unconfirmed features the estimator dropped.
    pub removed: Vec<u64>,
    /// `(fused, into)` uids of duplicate features the estimator fused.
    pub fused: Vec<(u64, u64)>,
    /// The world's true marks and lines.
    pub true_map: TrueMap,
    /// The D² gate each kind's updates had to pass, for the kinds whose updates were gated
    /// (lines always; marks without ids): their NIS is χ² truncated at the gate. A kind absent
    /// here was updated whatever its D² (identified marks). A run whose marks are identified
    /// only in part is judged as gated.
    pub nis_gates: std::collections::BTreeMap<crate::geometry::FeatureKind, f64>,
    /// The robot's final position covariance (x, y).
    pub final_pose_covariance: [[f64; 2]; 2],
    /// The last encoder reading's poses: (truth, odometry, SLAM).
    pub last: Option<[Pose2; 3]>,
    /// ATE of the SLAM and the odometry paths, over every encoder reading.
    pub slam_errors: tally::PathErrors,
    /// ATE of the odometry path.
    pub odometry_errors: tally::PathErrors,
    /// The SLAM path's RPE over 1 m and 5 m of true path.
    pub rpe: [tally::RelativeErrors; 2],
    /// The associations scored against the truth, step by step.
    pub associations: tally::AssociationTally,
    /// NIS of the updates, by kind.
    pub nis_tally: std::collections::BTreeMap<crate::geometry::FeatureKind, tally::Mean>,
    /// Pose NEES of the steps.
    pub nees_tally: tally::Mean,
    /// The paths for the figure: (truth, odometry, SLAM) at the encoder readings, thinned.
    pub path_sample: tally::Thinned<[Pose2; 3]>,
    /// Steps for the figure's uncertainty circles: the pose and its position σ (major axis,
    /// m), thinned.
    pub pose_sample: tally::Thinned<(Pose2, f64)>,
    /// The uncertainties over time (`sigma.csv`): (stamp, robot σ, every feature's
    /// `(uid, σ)`), thinned to at most [`SIGMA_ROWS`] rows and [`SIGMA_ENTRIES`] values.
    pub sigma_sample: tally::Thinned<SigmaRow>,
    /// Observations that would have started a feature, dropped because the state was full
    /// (`slam::MAX_STATE`).
    pub refused_for_size: u64,
    /// The occupancy grid the estimate's poses imply (`grid::Mapper`, `[grid]`); none when
    /// the run mapped no scan.
    pub grid: Option<crate::grid::OccupancyGrid>,
    /// The world's true grid it is scored against (none without a truth: a bag, a dataset).
    pub true_grid: Option<crate::grid::TrueGrid>,
    /// The grid's scores against the true grid.
    pub grid_scores: Option<crate::grid::GridScores>,
}

/// One step's uncertainties: stamp (ns), the robot's position σ (m), every feature's `(uid, σ)`.
pub type SigmaRow = (u64, f64, Vec<(u64, f32)>);

/// Figure paths: at most this many readings (two_rows's 9 650 are all kept).
pub const PATH_SAMPLES: usize = 20_000;
/// `sigma.csv`: at most this many rows…
pub const SIGMA_ROWS: usize = 8192;
/// …and this many values in all (a 1000-feature map: ~1000 rows).
pub const SIGMA_ENTRIES: usize = 1 << 20;

impl Default for Record {
    fn default() -> Self {
        Self {
            estimator: String::new(),
            oracle: false,
            history: true,
            truth_known: true,
            stamps_ns: Vec::new(),
            truth: Vec::new(),
            odometry: Vec::new(),
            slam: Vec::new(),
            steps: Vec::new(),
            observation_truth: Vec::new(),
            nees: Vec::new(),
            final_map: Vec::new(),
            feature_kinds: Default::default(),
            removed: Vec::new(),
            fused: Vec::new(),
            true_map: TrueMap::default(),
            nis_gates: Default::default(),
            final_pose_covariance: [[0.0; 2]; 2],
            last: None,
            slam_errors: Default::default(),
            odometry_errors: Default::default(),
            rpe: [
                tally::RelativeErrors::new(1.0),
                tally::RelativeErrors::new(5.0),
            ],
            refused_for_size: 0,
            grid: None,
            true_grid: None,
            grid_scores: None,
            associations: Default::default(),
            nis_tally: Default::default(),
            nees_tally: Default::default(),
            path_sample: tally::Thinned::new(PATH_SAMPLES),
            pose_sample: tally::Thinned::new(1024),
            sigma_sample: tally::Thinned::weighted(SIGMA_ROWS, SIGMA_ENTRIES),
        }
    }
}

impl Record {
    /// The map at the end: the last step's (predictions leave the map as it is).
    pub fn final_map(&self) -> &[crate::estimate::FeatureEstimate] {
        &self.final_map
    }

    /// An encoder reading: the true, odometry-only and SLAM poses.
    pub fn push_sample(&mut self, stamp_ns: u64, truth: Pose2, odometry: Pose2, slam: Pose2) {
        self.slam_errors.push(&slam, &truth);
        self.odometry_errors.push(&odometry, &truth);
        for r in &mut self.rpe {
            r.push(&slam, &truth);
        }
        self.path_sample.push([truth, odometry, slam]);
        self.last = Some([truth, odometry, slam]);
        if self.history {
            self.stamps_ns.push(stamp_ns);
            self.truth.push(truth);
            self.odometry.push(odometry);
            self.slam.push(slam);
        }
    }

    /// Keeps `step` and its observations' truth: in the tallies, and in the history (without
    /// its map, as [`Self::steps`] keeps it) when that is kept.
    pub fn push_step(&mut self, step: &Step, truth: ObservationTruth) {
        use crate::geometry::FeatureKind;
        for f in &step.features {
            self.feature_kinds
                .entry(f.uid)
                .or_insert_with(|| (f.kind, f.label.clone()));
        }
        for a in &step.associations {
            if let crate::msg::Outcome::Updated { nis, .. } = a.outcome {
                self.nis_tally.entry(a.kind).or_default().push(nis);
            }
        }
        if let Some(nees) = step.metrics.nees {
            self.nees_tally.push(nees);
            if self.history {
                self.nees.push(nees);
            }
        }
        self.associations.step(
            &step.associations,
            |kind, i| {
                match kind {
                    FeatureKind::Point => truth.marks.get(i),
                    FeatureKind::Line => truth.lines.get(i),
                }
                .and_then(Option::as_ref)
            },
            step.features.iter().map(|f| {
                let own = (f.kind == FeatureKind::Line)
                    .then_some(f.label.as_ref())
                    .flatten();
                (f.uid, f.confirmed, own)
            }),
        );
        self.pose_sample.push((step.pose, step.metrics.robot_sigma));
        let sigmas: Vec<(u64, f32)> = step
            .features
            .iter()
            .map(|f| (f.uid, f.sigma() as f32))
            .collect();
        let n = sigmas.len() + 1;
        self.sigma_sample
            .push_weighted((step.stamp_ns, step.metrics.robot_sigma, sigmas), n);
        self.final_map.clone_from(&step.features);
        if self.history {
            self.steps.push(Step {
                stamp_ns: step.stamp_ns,
                pose: step.pose,
                pose_covariance: step.pose_covariance,
                features: Vec::new(),
                associations: step.associations.clone(),
                metrics: step.metrics.without_feature_sigma(),
            });
            self.observation_truth.push(truth);
        }
    }
}

/// What a run reports at the end.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// How the run ended.
    pub end: RunEnd,
    /// Wall time of the run, s.
    pub wall_time: f64,
    /// The SLAM run's record, when the scenario has a `[slam]` table.
    pub slam: Option<Record>,
    /// Wall time of the SLAM steps by map size (see [`StepTime`]).
    pub step_time: Vec<StepTime>,
}

/// The SLAM steps taken while the map had `from` to `from + 99` features: how many, and their
/// total wall time (association, updates, augmentation; not perception), s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepTime {
    /// The smallest map size of the bin.
    pub from: usize,
    /// Steps taken with a map of that size.
    pub steps: u64,
    /// Their total wall time, s.
    pub seconds: f64,
}

impl Summary {
    /// The first number of the summary that is not finite, by name (a run must not report NaN
    /// or infinity as a result).
    pub fn non_finite(&self) -> Option<&'static str> {
        let e = &self.end;
        let pose = |p: &Pose2| [p.x, p.y, p.theta].iter().all(|v| v.is_finite());
        let slam_ok = self.slam.as_ref().is_none_or(|r| {
            r.last.iter().flatten().all(pose)
                && r.slam_errors.rmse().is_finite()
                && r.odometry_errors.rmse().is_finite()
                && r.nees_tally.mean().is_finite()
        });
        [
            ("distance", e.distance.is_finite()),
            ("max tilt", e.max_tilt.is_finite()),
            ("final true pose", pose(&e.final_truth)),
            ("final odometry pose", pose(&e.final_odometry)),
            ("SLAM estimate", slam_ok),
        ]
        .into_iter()
        .find(|(_, ok)| !ok)
        .map(|(name, _)| name)
    }

    /// Simulated seconds per wall-clock second.
    pub fn real_time_factor(&self) -> f64 {
        self.end.sim_time / self.wall_time.max(1e-9)
    }

    /// Odometry's final position error, m.
    pub fn odometry_position_error(&self) -> f64 {
        self.end.final_odometry.distance(&self.end.final_truth)
    }

    /// Odometry's final heading error, rad.
    pub fn odometry_heading_error(&self) -> f64 {
        wrap_angle(self.end.final_odometry.theta - self.end.final_truth.theta)
    }
}
