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
use crate::geometry::{Pose2, wrap_angle};
use crate::hw::encoders::Encoders;
use crate::hw::lidar::Lidar;
use crate::hw::noise_rng;
use crate::hw::odometry::Odometry;
use crate::msg::{LaserScan, OdometryDelta, WheelTicks};
use crate::robot::RobotDescription;
use crate::scenario::{LoadedScenario, PoseSource};
use crate::sim::{GroundTruth, RayHit, World};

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
            write!(f, "MuJoCo warnings      none")
        } else {
            let w: Vec<String> = self
                .warnings
                .iter()
                .map(|(k, n)| format!("{k} ×{n}"))
                .collect();
            write!(f, "MuJoCo warnings      {}", w.join(", "))
        }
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
        Ok(Self {
            encoders: Encoders::new(&robot, &s.encoders, noise_rng(s.seed, ENCODER_STREAM)),
            odometry: Odometry::new(&robot, &s.encoders, start),
            lidar: Lidar::new(&s.lidar, noise_rng(s.seed, LIDAR_STREAM)),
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
                }
            }
            if lidar_due.due(now) {
                let hits = self
                    .world
                    .cast_rays(self.lidar.bearings(), self.lidar.max_range());
                let scan = self.lidar.scan(now, &hits);
                sink.scan(&scan, &hits);
            }
            if control_due.due(now) {
                if self.follower.done() {
                    break;
                }
                let pose = match s.control.steer_by {
                    PoseSource::Odometry => self.odometry.pose(),
                    PoseSource::GroundTruth => self.world.truth().pose,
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
        })
    }
}
