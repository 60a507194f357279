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

use crate::control::Follower;
use crate::eval::{MappedFeature, SlamRecord, SlamStep, TrueLine, group_faces};
use crate::geometry::{Pose2, wrap_angle};
use crate::hw::encoders::Encoders;
use crate::hw::lidar::Lidar;
use crate::hw::lines::{LineExtractor, Segment};
use crate::hw::marks::MarkDetector;
use crate::hw::noise_rng;
use crate::hw::odometry::Odometry;
use crate::msg::{LaserScan, LineScan, OdometryDelta, PointScan, WheelTicks};
use crate::robot::RobotDescription;
use crate::scenario::{Correspondence, FeatureSet, LoadedScenario, PoseSource, SlamMode};
use crate::sim::{GroundTruth, RayHit, World};
use crate::slam::{FeatureKind, MapLine, Outcome, Slam, sigma_major};

/// Noise streams, one per source (see [`noise_rng`]).
const ENCODER_STREAM: u64 = 1;
const LIDAR_STREAM: u64 = 2;

/// Receives what the mission produces. Every method defaults to doing nothing, so a sink takes
/// only what it needs.
pub trait Sink {
    fn truth(&mut self, _truth: &GroundTruth) {}
    fn wheel_ticks(&mut self, _ticks: &WheelTicks) {}
    /// An odometry increment and the odometry-only pose after it.
    fn odometry(&mut self, _delta: &OdometryDelta, _pose: &Pose2) {}
    /// A scan and the per-beam truth it was made from.
    fn scan(&mut self, _scan: &LaserScan, _truth: &[RayHit]) {}
    /// The marks found in a scan, as the estimator gets them.
    fn marks(&mut self, _marks: &PointScan) {}
    /// The lines extracted from a scan, as the estimator gets them.
    fn lines(&mut self, _lines: &LineScan) {}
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
    slam: Option<Slam>,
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
        Ok(Self {
            encoders: Encoders::new(&robot, &s.encoders, noise_rng(s.seed, ENCODER_STREAM)),
            odometry: Odometry::new(&robot, &s.encoders, start),
            lidar: Lidar::new(&s.lidar, noise_rng(s.seed, LIDAR_STREAM)),
            detector: MarkDetector::new(&s.marks, &s.lidar),
            extractor: LineExtractor::new(&s.lines, &s.lidar),
            slam: s.slam.as_ref().map(|cfg| match cfg.mode {
                SlamMode::Slam => Slam::new(start, cfg),
                SlamMode::Localization => {
                    let map: Vec<MapLine> = true_lines
                        .iter()
                        .map(|l| MapLine {
                            line: nalgebra::Vector2::new(l.rho, l.phi),
                            label: Some(l.name.clone()),
                            extent: l.extent(),
                        })
                        .collect();
                    Slam::localization(start, cfg, &map)
                }
            }),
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
        let mut record = self.slam.as_ref().map(|_| SlamRecord {
            true_marks: self.world.poles().into_iter().collect(),
            ..SlamRecord::default()
        });
        let sensor = Pose2::new(
            self.robot.lidar_position[0],
            self.robot.lidar_position[1],
            self.robot.lidar_yaw,
        );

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
                if let Some(delta) = self.odometry.update(&ticks) {
                    sink.odometry(&delta, &self.odometry.pose());
                    if let Some(slam) = &mut self.slam {
                        slam.predict(&delta);
                    }
                }
                if let (Some(slam), Some(rec)) = (&self.slam, &mut record) {
                    rec.stamps_ns.push(now);
                    rec.truth.push(truth.pose);
                    rec.odometry.push(self.odometry.pose());
                    rec.slam.push(slam.pose());
                }
            }
            if lidar_due.due(now) {
                let hits = self
                    .world
                    .cast_rays(self.lidar.bearings(), self.lidar.max_range());
                let scan = self.lidar.scan(now, &hits);
                sink.scan(&scan, &hits);
                if let (Some(slam), Some(rec)) = (&mut self.slam, &mut record) {
                    let cfg = s.slam.as_ref().expect("a SLAM has its settings");
                    let truth_pose = self.world.truth().pose;
                    let before = sigmas(slam);
                    let mut outcomes = Vec::new();
                    if cfg.features.contains(&FeatureSet::Points) {
                        let detections = self.detector.detect(&scan);
                        let truth_ids: Vec<Option<String>> = detections
                            .iter()
                            .map(|d| true_mark(&self.world, &hits, &d.beams))
                            .collect();
                        let known = cfg.correspondence == Correspondence::Known;
                        let marks = PointScan {
                            stamp_ns: now,
                            sensor,
                            marks: detections
                                .into_iter()
                                .zip(&truth_ids)
                                .map(|(d, id)| {
                                    let mut obs = d.obs;
                                    // Distinguishable marks: the detector reads the mark's
                                    // identity (the lecture's colour), the simulator's geom name.
                                    obs.id = if known { id.clone() } else { None };
                                    obs
                                })
                                .collect(),
                        };
                        sink.marks(&marks);
                        let o = slam.observe_points(&marks);
                        score_points(rec, &o, &truth_ids);
                        outcomes.extend(o.into_iter().zip(truth_ids));
                    }
                    if cfg.features.contains(&FeatureSet::Lines) {
                        let segments = self.extractor.extract(&scan);
                        let truth_ids: Vec<Option<String>> = segments
                            .iter()
                            .map(|seg| {
                                true_line(&self.true_lines, &hits, seg, &truth_pose, &sensor)
                            })
                            .collect();
                        let lines = LineScan {
                            stamp_ns: now,
                            sensor,
                            lines: segments.into_iter().map(|seg| seg.obs).collect(),
                        };
                        sink.lines(&lines);
                        let o = slam.observe_lines(&lines);
                        score_lines(rec, &o, &truth_ids);
                        outcomes.extend(o.into_iter().zip(truth_ids));
                    }
                    rec.removed.extend(slam.take_removed());
                    rec.fused.extend(slam.take_fused());
                    let after = sigmas(slam);
                    rec.steps.push(SlamStep {
                        stamp_ns: now,
                        robot_sigma_before: before.0,
                        robot_sigma_after: after.0,
                        feature_sigma_before: before.1,
                        feature_sigma_after: after.1,
                        outcomes,
                    });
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
                        .slam
                        .as_ref()
                        .map_or_else(|| self.odometry.pose(), |slam| slam.pose()),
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
        if let (Some(slam), Some(rec)) = (&self.slam, &mut record) {
            let ekf = slam.ekf();
            rec.final_map = ekf
                .features()
                .iter()
                .enumerate()
                .map(|(i, f)| {
                    let m = ekf.feature(i);
                    let c = ekf.feature_covariance(i);
                    MappedFeature {
                        uid: f.uid,
                        kind: f.kind,
                        mean: [m.x, m.y],
                        extent: f.extent,
                        covariance: [[c[(0, 0)], c[(0, 1)]], [c[(1, 0)], c[(1, 1)]]],
                        label: f.label.clone(),
                        truth: match f.kind {
                            // Localization's map lines are the true lines themselves.
                            FeatureKind::Line if f.label.is_some() => f.label.clone(),
                            _ => rec.feature_truth.get(&f.uid).cloned().flatten(),
                        },
                        observations: f.observations,
                    }
                })
                .collect();
            rec.true_lines = self.true_lines.clone();
            let p = ekf.pose_covariance();
            rec.final_pose_covariance = [[p[(0, 0)], p[(0, 1)]], [p[(1, 0)], p[(1, 1)]]];
        }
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

/// The geom most of a detection's beams truly hit, by name: the mark it came from.
fn true_mark(world: &World, hits: &[RayHit], beams: &[usize]) -> Option<String> {
    let mut counts: Vec<(usize, usize)> = Vec::new();
    for g in beams.iter().filter_map(|&b| hits.get(b)?.geom) {
        match counts.iter_mut().find(|(id, _)| *id == g) {
            Some((_, n)) => *n += 1,
            None => counts.push((g, 1)),
        }
    }
    let (g, _) = counts.into_iter().max_by_key(|&(_, n)| n)?;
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
    let mut counts: Vec<(usize, usize)> = Vec::new();
    for g in seg.beams.iter().filter_map(|&b| hits.get(b)?.geom) {
        match counts.iter_mut().find(|(id, _)| *id == g) {
            Some((_, n)) => *n += 1,
            None => counts.push((g, 1)),
        }
    }
    let (g, n) = counts.into_iter().max_by_key(|&(_, n)| n)?;
    // A segment mostly off one geom is a mixture, not a wall.
    if n * 10 < seg.beams.len() * 8 {
        return None;
    }
    let z = nalgebra::Vector2::new(seg.obs.rho, seg.obs.alpha);
    let (w, _, _) = crate::slam::line::invert(truth, sensor, &z);
    lines
        .iter()
        .filter(|l| l.faces.iter().any(|f| f.geom == g))
        .map(|l| {
            let d = (l.rho - w.x).abs() + wrap_angle(l.phi - w.y).abs();
            (l, (l.rho - w.x).abs(), wrap_angle(l.phi - w.y).abs(), d)
        })
        .filter(|&(_, dr, dp, _)| dr < 0.15 && dp < 5f64.to_radians())
        .min_by(|a, b| a.3.total_cmp(&b.3))
        .map(|(l, ..)| l.name.clone())
}

/// Robot position σ and every feature's σ (points: position; lines: ρ), by uid.
fn sigmas(slam: &Slam) -> (f64, Vec<(u64, f64)>) {
    let ekf = slam.ekf();
    let p = ekf.pose_covariance();
    let robot = sigma_major(&p.fixed_view::<2, 2>(0, 0).into_owned());
    let features = ekf
        .features()
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let c = ekf.feature_covariance(i);
            let sigma = match f.kind {
                FeatureKind::Point => sigma_major(&c),
                FeatureKind::Line => c[(0, 0)].max(0.0).sqrt(),
            };
            (f.uid, sigma)
        })
        .collect();
    (robot, features)
}

/// Scores one scan's mark outcomes against the true marks.
fn score_points(rec: &mut SlamRecord, outcomes: &[Outcome], truth_ids: &[Option<String>]) {
    for (o, t) in outcomes.iter().zip(truth_ids) {
        score(rec, o, t);
    }
}

/// Scores one scan's line outcomes against the true lines.
fn score_lines(rec: &mut SlamRecord, outcomes: &[Outcome], truth_ids: &[Option<String>]) {
    for (o, t) in outcomes.iter().zip(truth_ids) {
        if let Some(name) = t {
            *rec.line_sightings.entry(name.clone()).or_insert(0) += 1;
        }
        score(rec, o, t);
    }
}

fn score(rec: &mut SlamRecord, o: &Outcome, truth: &Option<String>) {
    match *o {
        Outcome::New { feature } => {
            rec.feature_truth.insert(feature, truth.clone());
        }
        Outcome::Updated { feature, nis } => {
            rec.nis.push(nis);
            tally(rec, feature, truth);
        }
        Outcome::Counted { feature } => tally(rec, feature, truth),
        Outcome::Ambiguous => rec.ambiguous += 1,
    }
}

fn tally(rec: &mut SlamRecord, feature: u64, truth: &Option<String>) {
    // Localization's map lines carry their true name as the uid's label.
    let expected = rec.feature_truth.get(&feature).cloned().flatten();
    if expected.is_some() && expected == *truth {
        rec.right_associations += 1;
    } else if truth.is_none() || expected.is_none() {
        // Unscorable: a segment across several walls, or a feature of unknown origin.
    } else {
        rec.wrong_associations += 1;
    }
}
