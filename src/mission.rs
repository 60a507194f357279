//! The closed loop: physics every step, encoders, lidar and control at their own rates.
//!
//! ```text
//! every step:        world.step()
//! encoder rate:      truth → encoders → WheelTicks → odometry → OdometryDelta
//! lidar rate:        rays → lidar → LaserScan
//! control rate:      follower(odometry pose) → wheel commands → world
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

use crate::control::Follower;
use crate::estimator::{Estimator, ObservationTruth, StepLog, TrueMap};
use crate::eval::{SlamRecord, TrueLine, group_faces};
use crate::geometry::{Pose2, wrap_angle};
use crate::hw::encoders::Encoders;
use crate::hw::lidar::Lidar;
use crate::hw::lines::{LineExtractor, Segment};
use crate::hw::marks::MarkDetector;
use crate::hw::noise_rng;
use crate::hw::odometry::Odometry;
use crate::msg::{LaserScan, LineScan, OdometryDelta, PointScan, WheelTicks};
use crate::robot::RobotDescription;
use crate::scenario::{Correspondence, FeatureSet, LoadedScenario, PoseSource};
use crate::sim::{GroundTruth, RayHit, World};

/// Noise streams, one per source (see [`noise_rng`]).
const ENCODER_STREAM: u64 = 1;
const LIDAR_STREAM: u64 = 2;

/// Receives what the mission produces. Every method defaults to doing nothing, so a sink takes
/// only what it needs.
pub trait Sink {
    /// Once, before the first step.
    fn start(&mut self, _start: &RunStart) {}
    fn truth(&mut self, _truth: &GroundTruth) {}
    fn wheel_ticks(&mut self, _ticks: &WheelTicks) {}
    /// Every encoder reading: the increment since the previous one (none at the first) and the
    /// odometry-only pose after it.
    fn odometry(&mut self, _stamp_ns: u64, _delta: Option<&OdometryDelta>, _pose: &Pose2) {}
    /// A scan and the per-beam truth it was made from.
    fn scan(&mut self, _scan: &LaserScan, _truth: &[RayHit]) {}
    /// The marks found in a scan, as the estimator gets them.
    fn marks(&mut self, _marks: &PointScan) {}
    /// The lines extracted from a scan, as the estimator gets them.
    fn lines(&mut self, _lines: &LineScan) {}
    /// The true identities of the scan's marks and lines (for scoring only).
    fn observation_truth(&mut self, _truth: &ObservationTruth) {}
    /// The estimate after a scan's SLAM step.
    fn slam_step(&mut self, _step: &StepLog) {}
    /// Once, at the end, also after an interruption (`end` then says so) or an error (`end` is
    /// `None`): a file sink finishes its file here.
    fn finish(&mut self, _end: Option<&RunEnd>) -> Result<()> {
        Ok(())
    }
    /// A line for the user about what the sink wrote (after `finish`).
    fn report(&self) -> Option<String> {
        None
    }
}

/// What a sink learns before the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunStart {
    /// The resolved scenario (every default filled in), as TOML.
    pub scenario_toml: String,
    /// Where the scenario came from.
    pub scenario_path: String,
    pub start: Pose2,
    /// The lidar in the robot frame.
    pub sensor: Pose2,
    /// The world's true marks and lines.
    pub truth: TrueMap,
}

/// What a run ends with besides the estimator's record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RunEnd {
    pub distance: f64,
    pub sim_time: f64,
    pub steps: u64,
    pub waypoints_reached: usize,
    pub route_done: bool,
    pub final_truth: Pose2,
    pub final_odometry: Pose2,
    pub max_tilt: f64,
    pub warnings: Vec<(String, i32)>,
    pub interrupted: bool,
}

/// A sink that takes nothing.
pub struct NoSink;
impl Sink for NoSink {}

/// What a mission reports at the end.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Distance the robot truly drove, m.
    pub distance: f64,
    pub sim_time: f64,
    pub wall_time: f64,
    pub steps: u64,
    pub waypoints_reached: usize,
    pub route_done: bool,
    pub final_truth: Pose2,
    pub final_odometry: Pose2,
    /// Largest chassis tilt seen, rad.
    pub max_tilt: f64,
    /// MuJoCo warnings raised, (kind, count).
    pub warnings: Vec<(String, i32)>,
    pub interrupted: bool,
    /// The SLAM run's record, when the scenario has a `[slam]` table.
    pub slam: Option<SlamRecord>,
}

impl Summary {
    /// The part of the summary a log keeps (the rest is the estimator's, or the wall clock's).
    pub fn run_end(&self) -> RunEnd {
        RunEnd {
            distance: self.distance,
            sim_time: self.sim_time,
            steps: self.steps,
            waypoints_reached: self.waypoints_reached,
            route_done: self.route_done,
            final_truth: self.final_truth,
            final_odometry: self.final_odometry,
            max_tilt: self.max_tilt,
            warnings: self.warnings.clone(),
            interrupted: self.interrupted,
        }
    }

    /// A summary from a log's end record and a (re-)run estimator's record.
    pub fn from_end(end: &RunEnd, wall_time: f64, slam: Option<SlamRecord>) -> Self {
        Self {
            distance: end.distance,
            sim_time: end.sim_time,
            wall_time,
            steps: end.steps,
            waypoints_reached: end.waypoints_reached,
            route_done: end.route_done,
            final_truth: end.final_truth,
            final_odometry: end.final_odometry,
            max_tilt: end.max_tilt,
            warnings: end.warnings.clone(),
            interrupted: end.interrupted,
            slam,
        }
    }

    pub fn real_time_factor(&self) -> f64 {
        self.sim_time / self.wall_time.max(1e-9)
    }

    /// Odometry's final position error, m.
    pub fn odometry_position_error(&self) -> f64 {
        self.final_odometry.distance(&self.final_truth)
    }

    /// Odometry's final heading error, rad.
    pub fn odometry_heading_error(&self) -> f64 {
        wrap_angle(self.final_odometry.theta - self.final_truth.theta)
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "distance driven      {:.2} m", self.distance)?;
        writeln!(
            f,
            "sim time             {:.1} s ({} steps)",
            self.sim_time, self.steps
        )?;
        writeln!(f, "wall time            {:.2} s", self.wall_time)?;
        writeln!(f, "real-time factor     {:.1}x", self.real_time_factor())?;
        writeln!(
            f,
            "waypoints reached    {}{}",
            self.waypoints_reached,
            if self.route_done {
                " (route done)"
            } else {
                " (route not finished)"
            }
        )?;
        writeln!(
            f,
            "odometry final error {:.3} m, {:.2}°",
            self.odometry_position_error(),
            self.odometry_heading_error().to_degrees()
        )?;
        writeln!(f, "max chassis tilt     {:.2}°", self.max_tilt.to_degrees())?;
        if self.warnings.is_empty() {
            write!(f, "MuJoCo warnings      none")?;
        } else {
            let w: Vec<String> = self
                .warnings
                .iter()
                .map(|(k, n)| format!("{k} ×{n}"))
                .collect();
            write!(f, "MuJoCo warnings      {}", w.join(", "))?;
        }
        if let Some(slam) = &self.slam {
            write!(f, "\n{slam}")?;
        }
        Ok(())
    }
}

/// Fires every `period_ns`, on the first physics step at or after each multiple.
struct Schedule {
    period_ns: u64,
    next_ns: u64,
}

impl Schedule {
    fn hz(rate: f64) -> Self {
        Self {
            period_ns: (1e9 / rate).round() as u64,
            next_ns: 0,
        }
    }

    fn due(&mut self, now_ns: u64) -> bool {
        if now_ns < self.next_ns {
            return false;
        }
        self.next_ns += self.period_ns;
        true
    }
}

/// A mission ready to run.
pub struct Mission {
    pub scenario: LoadedScenario,
    pub robot: RobotDescription,
    pub world: World,
    encoders: Encoders,
    odometry: Odometry,
    lidar: Lidar,
    detector: MarkDetector,
    extractor: LineExtractor,
    /// The world's true lines (for scoring, and the map of localization).
    true_lines: Vec<TrueLine>,
    truth_map: TrueMap,
    estimator: Option<Estimator>,
    follower: Follower,
    stop: Arc<AtomicBool>,
}

impl Mission {
    /// Loads the robot and the world of a scenario.
    pub fn new(scenario: LoadedScenario) -> Result<Self> {
        let s = &scenario.scenario;
        let robot = RobotDescription::load(&scenario.robot_path)?;
        let start = Pose2::new(s.start[0], s.start[1], s.start[2]);
        let world = World::load(
            &scenario.world_path,
            &robot,
            &s.perturbation,
            s.physics.timestep,
            start,
        )?;
        let true_lines = group_faces(&world.wall_faces());
        let truth_map = TrueMap::new(world.poles().into_iter().collect(), &true_lines);
        Ok(Self {
            encoders: Encoders::new(&robot, &s.encoders, noise_rng(s.seed, ENCODER_STREAM)),
            odometry: Odometry::new(&robot, &s.encoders, start),
            lidar: Lidar::new(&s.lidar, noise_rng(s.seed, LIDAR_STREAM)),
            detector: MarkDetector::new(&s.marks, &s.lidar),
            extractor: LineExtractor::new(&s.lines, &s.lidar),
            estimator: s
                .slam
                .as_ref()
                .map(|cfg| Estimator::new(start, cfg, &truth_map)),
            truth_map,
            true_lines,
            follower: Follower::new(&s.route, &s.control, &robot, start),
            stop: Arc::new(AtomicBool::new(false)),
            world,
            robot,
            scenario,
        })
    }

    /// A flag that, once set, ends the run at the next step (for Ctrl-C).
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }

    /// Runs until the route is done or the scenario's duration is reached.
    pub fn run(&mut self, sink: &mut dyn Sink) -> Result<Summary> {
        let s = &self.scenario.scenario;
        let end_ns = (s.duration * 1e9).round() as u64;
        let control_dt = 1.0 / s.control.rate;
        let mut encoder_due = Schedule::hz(s.encoders.rate);
        let mut lidar_due = Schedule::hz(s.lidar.rate);
        let mut control_due = Schedule::hz(s.control.rate);
        let started = Instant::now();
        let mut last_truth = self.world.truth();
        let mut distance = 0.0;
        let mut max_tilt: f64 = 0.0;
        let mut interrupted = false;
        let sensor = Pose2::new(
            self.robot.lidar_position[0],
            self.robot.lidar_position[1],
            self.robot.lidar_yaw,
        );
        sink.start(&RunStart {
            scenario_toml: toml::to_string(s).unwrap_or_default(),
            scenario_path: self.scenario.path.display().to_string(),
            start: Pose2::new(s.start[0], s.start[1], s.start[2]),
            sensor,
            truth: self.truth_map.clone(),
        });

        while self.world.time_ns() <= end_ns {
            let now = self.world.time_ns();
            if encoder_due.due(now) {
                let truth = self.world.truth();
                if self.world.diverged() {
                    bail!(
                        "{}: the physics diverged (NaN state) at t = {:.3} s",
                        self.world.path().display(),
                        now as f64 * 1e-9
                    );
                }
                distance += truth.pose.distance(&last_truth.pose);
                max_tilt = max_tilt.max(truth.tilt);
                last_truth = truth;
                sink.truth(&truth);
                let ticks = self.encoders.read(&truth);
                sink.wheel_ticks(&ticks);
                let delta = self.odometry.update(&ticks);
                sink.odometry(now, delta.as_ref(), &self.odometry.pose());
                if let Some(est) = &mut self.estimator {
                    if let Some(delta) = &delta {
                        est.predict(delta);
                    }
                    est.sample(now, truth.pose, self.odometry.pose());
                }
            }
            if lidar_due.due(now) {
                let hits = self
                    .world
                    .cast_rays(self.lidar.bearings(), self.lidar.max_range());
                let scan = self.lidar.scan(now, &hits);
                sink.scan(&scan, &hits);
                if let Some(est) = &mut self.estimator {
                    let truth_pose = self.world.truth().pose;
                    let mut truth = ObservationTruth {
                        stamp_ns: now,
                        ..ObservationTruth::default()
                    };
                    let marks = est.uses(FeatureSet::Points).then(|| {
                        let detections = self.detector.detect(&scan);
                        truth.marks = detections
                            .iter()
                            .map(|d| true_mark(&self.world, &hits, &d.beams))
                            .collect();
                        let known = est.config().correspondence == Correspondence::Known;
                        PointScan {
                            stamp_ns: now,
                            sensor,
                            marks: detections
                                .into_iter()
                                .zip(&truth.marks)
                                .map(|(d, id)| {
                                    let mut obs = d.obs;
                                    // Distinguishable marks: the detector reads the mark's
                                    // identity (the lecture's colour), the simulator's geom name.
                                    obs.id = if known { id.clone() } else { None };
                                    obs
                                })
                                .collect(),
                        }
                    });
                    let lines = est.uses(FeatureSet::Lines).then(|| {
                        let segments = self.extractor.extract(&scan);
                        truth.lines = segments
                            .iter()
                            .map(|seg| {
                                true_line(&self.true_lines, &hits, seg, &truth_pose, &sensor)
                            })
                            .collect();
                        LineScan {
                            stamp_ns: now,
                            sensor,
                            lines: segments.into_iter().map(|seg| seg.obs).collect(),
                        }
                    });
                    if let Some(m) = &marks {
                        sink.marks(m);
                    }
                    if let Some(l) = &lines {
                        sink.lines(l);
                    }
                    sink.observation_truth(&truth);
                    let step = est.step(now, marks.as_ref(), lines.as_ref(), &truth);
                    sink.slam_step(&step);
                }
            }
            if control_due.due(now) {
                if self.follower.done() {
                    break;
                }
                let pose = match s.control.steer_by {
                    PoseSource::Odometry => self.odometry.pose(),
                    PoseSource::GroundTruth => self.world.truth().pose,
                    PoseSource::Slam => self
                        .estimator
                        .as_ref()
                        .map_or_else(|| self.odometry.pose(), Estimator::pose),
                };
                let cmd = self.follower.command(pose, control_dt);
                self.world.set_command(cmd);
            }
            if self.stop.load(Ordering::Relaxed) {
                interrupted = true;
                break;
            }
            self.world.step();
        }
        let final_truth = self.world.truth();
        distance += final_truth.pose.distance(&last_truth.pose);
        let record = self.estimator.take().map(Estimator::finish);
        Ok(Summary {
            distance,
            sim_time: self.world.time_ns() as f64 * 1e-9,
            wall_time: started.elapsed().as_secs_f64(),
            steps: self.world.time_ns() / self.world.timestep_ns(),
            waypoints_reached: self.follower.reached(),
            route_done: self.follower.done(),
            final_truth: final_truth.pose,
            final_odometry: self.odometry.pose(),
            max_tilt,
            warnings: self.world.warnings(),
            interrupted,
            slam: record,
        })
    }
}

/// The geom most of `beams` truly hit, and how many of them hit it.
fn majority_geom(hits: &[RayHit], beams: &[usize]) -> Option<(usize, usize)> {
    let mut counts: Vec<(usize, usize)> = Vec::new();
    for g in beams.iter().filter_map(|&b| hits.get(b)?.geom) {
        match counts.iter_mut().find(|(id, _)| *id == g) {
            Some((_, n)) => *n += 1,
            None => counts.push((g, 1)),
        }
    }
    counts.into_iter().max_by_key(|&(_, n)| n)
}

/// The geom most of a detection's beams truly hit, by name: the mark it came from.
fn true_mark(world: &World, hits: &[RayHit], beams: &[usize]) -> Option<String> {
    let (g, _) = majority_geom(hits, beams)?;
    Some(
        world
            .geom_name(g)
            .map_or_else(|| format!("geom_{g}"), str::to_owned),
    )
}

/// The true line a segment came from: among the faces of the geom most of its beams hit, the
/// one nearest to the segment's line put in the world by the true pose.
fn true_line(
    lines: &[TrueLine],
    hits: &[RayHit],
    seg: &Segment,
    truth: &Pose2,
    sensor: &Pose2,
) -> Option<String> {
    let (g, n) = majority_geom(hits, &seg.beams)?;
    // A segment mostly off one geom is a mixture, not a wall.
    if n * 10 < seg.beams.len() * 8 {
        return None;
    }
    let z = nalgebra::Vector2::new(seg.obs.rho, seg.obs.alpha);
    let (w, _, _) = crate::slam::line::invert(truth, sensor, &z);
    let s = truth.oplus(sensor);
    // Only the geom's faces that face the sensor can have been seen.
    let visible = |f: &crate::sim::WallFace| {
        f.geom == g && f.normal[0] * (s.x - f.start[0]) + f.normal[1] * (s.y - f.start[1]) > 0.0
    };
    lines
        .iter()
        .filter(|l| l.faces.iter().any(visible))
        .map(|l| {
            let d = (l.rho - w.x).abs() + wrap_angle(l.phi - w.y).abs();
            (l, (l.rho - w.x).abs(), wrap_angle(l.phi - w.y).abs(), d)
        })
        .filter(|&(_, dr, dp, _)| dr < 0.15 && dp < 5f64.to_radians())
        .min_by(|a, b| a.3.total_cmp(&b.3))
        .map(|(l, ..)| l.name.clone())
}
