//! The closed loop: physics every step, encoders, lidar and control at their own rates.
//!
//! ```text
//! every step:        world.step()
//! IMU rate:          true rates → IMU → Imu → estimator (a robot with an `[imu]`)
//! encoder rate:      truth → encoders → WheelTicks → odometry → OdometryDelta → estimator
//! lidar rate:        rays → lidar → LaserScan → perception (marks, lines) → estimator
//! control rate:      follower(pose of control.steer_by: odometry, SLAM or the truth)
//!                    → wheel commands → world
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Result, bail};

use crate::control::{Drive, Follower};
use crate::geometry::{FeatureKind, Pose2};
use crate::harness::{FeedError, Harness};
use crate::hw::encoders::Encoders;
use crate::hw::imu::Imu;
use crate::hw::lidar::Lidar;
use crate::hw::odometry::Odometry;
use crate::msg::{LineScan, PointObs, PointScan};
use crate::noise::Stream;
use crate::noise::rng as noise_rng;
use crate::perception::front::{FrontEnd, OdometryTrail};
use crate::robot::RobotDescription;
use crate::run::{Event, Kind, OdometryReading, RunEnd, RunStart, Scan, Sink, Summary};
use crate::scenario::{Correspondence, LoadedScenario, PoseSource};
use crate::seam;
pub use crate::sim::route_mujoco_messages;
use crate::sim::{Labeller, World};
use crate::truth::{BeamTruth, GroundTruth, ObservationTruth};

/// Fires every `period_ns`, on the first physics step at or after each multiple.
#[derive(Debug)]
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
        self.next_ns = self.next_ns.saturating_add(self.period_ns);
        true
    }
}

/// A chassis tilted further than this has tipped over (or climbed something it should not):
/// the run ends with an error, rad.
pub const MAX_TILT: f64 = 30.0 * std::f64::consts::PI / 180.0;
/// A base that rose or sank further than this from its start height has left the floor (no
/// floor, gravity pointing up, wheels of the wrong size): the run ends with an error, m.
pub const MAX_HEIGHT_CHANGE: f64 = 0.2;

/// What the loop accumulates about the true motion.
struct Motion {
    start_z: f64,
    last: GroundTruth,
    distance: f64,
    max_tilt: f64,
}

/// A mission ready to run.
pub struct Mission {
    /// The scenario as loaded (with any overrides applied).
    pub scenario: LoadedScenario,
    /// The robot as its URDF describes it (what the estimator believes; the true robot is this
    /// with the scenario's `[perturbation]`). Public to the crate's tests only.
    #[cfg(feature = "internals")]
    pub robot: RobotDescription,
    #[cfg(not(feature = "internals"))]
    pub(crate) robot: RobotDescription,
    /// The MuJoCo world the robot drives in. Public to the crate's tests only.
    #[cfg(feature = "internals")]
    pub world: World,
    #[cfg(not(feature = "internals"))]
    pub(crate) world: World,
    encoders: Encoders,
    odometry: Odometry,
    lidar: Lidar,
    /// The IMU, with a scenario's `[imu]`.
    imu: Option<Imu>,
    /// With `[slam] motion = "encoders+gyro"`, the robot's software de-skews its scans with
    /// the wheels' distance along the gyro's heading (as it predicts): the gyro integrated, and
    /// that odometry's pose.
    deskew_gyro: Option<(crate::inertial::Integrator, Pose2)>,
    /// Perception: raw scans to the estimator's observations.
    front: FrontEnd,
    /// The world's true map, and the labels of detections (for scoring and logs only).
    labeller: Labeller,
    estimator: Option<Harness>,
    follower: Follower,
    /// The lidar in the robot frame.
    sensor: Pose2,
    stop: Arc<AtomicBool>,
    /// The scenario's walkers, each with its mocap index in the world.
    walkers: Vec<(crate::scenario::Walker, usize)>,
    /// A rotating lidar's scan being cast: when its first beam was, and the beams so far.
    open_scan: Option<(u64, Vec<BeamTruth>)>,
    /// The odometry poses of the last second, for de-skewing (`perception.deskew`), and the
    /// increments' covariances over it: (start, end, covariance).
    odometry_trail: std::collections::VecDeque<(u64, Pose2)>,
    increment_trail: std::collections::VecDeque<(u64, u64, [[f64; 3]; 3])>,
    /// The world's true occupancy grid (a run with a `[slam]` table), for the start's record.
    true_grid: Option<crate::grid::TrueGrid>,
}

/// The world's true grid at `[grid] resolution`, over the route (the grid every estimate is
/// mapped into is scored against it).
fn true_grid(scenario: &LoadedScenario, world: &World) -> Result<crate::grid::TrueGrid> {
    let s = &scenario.scenario;
    let mut route = s.route.waypoints.clone();
    route.push([s.start[0], s.start[1]]);
    world
        .true_grid(s.grid.resolution, &route)
        .map_err(|e| anyhow::anyhow!("{}: grid.resolution: {e}", scenario.path.display()))
}

/// A builder of a user's estimator from what the robot's software knows at the start.
type MakeEstimator<'a> = Box<dyn FnOnce(&seam::Description) -> Box<dyn seam::Estimator> + 'a>;

impl Mission {
    /// Loads the robot and the world of a scenario, with the estimator its `[estimator]` table
    /// names.
    pub fn new(scenario: LoadedScenario) -> Result<Self> {
        Self::build(scenario, None)
    }

    /// [`Self::new`] with your estimator in the loop instead of the scenario's: `make` builds
    /// it from what the robot's software knows at the start ([`seam::Description`]). It is fed
    /// what the `[slam]` table says it observes (the scenario needs one), scored against the
    /// truth like the built-ins, named `name` in the summary; with `[control] steer_by =
    /// "slam"` the robot steers by its estimate.
    pub fn with_estimator(
        scenario: LoadedScenario,
        name: &str,
        make: impl FnOnce(&seam::Description) -> Box<dyn seam::Estimator>,
    ) -> Result<Self> {
        if scenario.scenario.slam.is_none() {
            anyhow::bail!(
                "{}: an estimator in the loop needs a [slam] table (what it observes: its \
                 features and correspondence)",
                scenario.path.display()
            );
        }
        let make: MakeEstimator<'_> = Box::new(make);
        Self::build(scenario, Some((name, make)))
    }

    /// The robot and sensors as the estimator is told they are: the URDF's, the scenario's
    /// stated noise figures and grants.
    pub fn description(&self) -> seam::Description {
        describe(&self.scenario.scenario, &self.robot, self.sensor)
    }

    fn build(scenario: LoadedScenario, custom: Option<(&str, MakeEstimator<'_>)>) -> Result<Self> {
        let s = &scenario.scenario;
        let robot = RobotDescription::load(&scenario.robot_path)?;
        let start = Pose2::new(s.start[0], s.start[1], s.start[2]);
        let sensor = Pose2::new(
            robot.lidar_position[0],
            robot.lidar_position[1],
            robot.lidar_yaw,
        );
        let world = World::load_with_imu(
            &scenario.world_path,
            &robot,
            &s.perturbation,
            s.physics.timestep,
            start,
            s.imu.as_ref().map(|i| i.position),
        )?;
        let labeller = Labeller::new(&world);
        let bodies = world.walkers();
        let walkers =
            s.walkers
                .iter()
                .enumerate()
                .map(|(i, w)| {
                    let (_, m) = bodies.iter().find(|(b, _)| *b == w.body).ok_or_else(|| {
                    anyhow::anyhow!(
                        "{}: walkers[{i}].body: `{}` is no mocap body of {} (expected the name of \
                         a <body mocap=\"true\">{})",
                        scenario.path.display(),
                        crate::scenario::clip(&w.body),
                        scenario.world_path.display(),
                        if bodies.is_empty() {
                            ": it has none".to_owned()
                        } else {
                            format!(
                                ": {}",
                                bodies.iter().map(|b| b.0.as_str()).collect::<Vec<_>>().join(", ")
                            )
                        }
                    )
                })?;
                    Ok((w.clone(), *m))
                })
                .collect::<Result<Vec<_>>>()?;
        let true_grid = match s.slam {
            Some(_) => Some(true_grid(&scenario, &world)?),
            None => None,
        };
        let mut estimator = match (s.slam.as_ref(), custom) {
            (None, _) => None,
            (Some(cfg), Some((name, make))) => {
                let est = make(&describe(s, &robot, sensor));
                Some(Harness::custom(est, name, cfg, start, labeller.true_map()))
            }
            (Some(cfg), None) => {
                let settings = s.estimator.clone().unwrap_or_default();
                let d = describe(s, &robot, sensor);
                Some(
                    Harness::of_kind(&settings, s.seed, start, cfg, labeller.true_map(), Some(&d))
                        .map_err(|e| anyhow::anyhow!("{}: {e}", scenario.path.display()))?,
                )
            }
        };
        if let Some(h) = &mut estimator {
            h.map_grid(s, true_grid.clone(), sensor);
        }
        Ok(Self {
            true_grid,
            encoders: Encoders::new(&robot, &s.encoders, noise_rng(s.seed, Stream::Encoders)),
            odometry: Odometry::new(&robot, &s.encoders, start)
                .with_readings_per_update((s.encoders.rate / s.lidar.rate).round().max(1.0) as u32),
            lidar: Lidar::new(&s.lidar, noise_rng(s.seed, Stream::Lidar)),
            imu: s
                .imu
                .as_ref()
                .map(|cfg| Imu::new(cfg, noise_rng(s.seed, Stream::Imu))),
            deskew_gyro: s
                .slam
                .as_ref()
                .filter(|c| c.motion == crate::scenario::MotionMode::EncodersGyro)
                .map(|_| (Default::default(), start)),
            front: FrontEnd::new(s, sensor),
            estimator,
            labeller,
            follower: Follower::new(
                &s.route,
                &s.control,
                Drive {
                    wheel_radius: [robot.left_wheel.radius, robot.right_wheel.radius],
                    track: robot.track(),
                },
                start,
            ),
            sensor,
            stop: Arc::new(AtomicBool::new(false)),
            walkers,
            open_scan: None,
            odometry_trail: Default::default(),
            increment_trail: Default::default(),
            world,
            robot,
            scenario,
        })
    }

    /// Whether the SLAM record keeps the run's history besides its scores
    /// ([`crate::run::Record::history`]; on by default). Without it the run's memory stays flat
    /// however long it runs.
    pub fn with_history(mut self, keep: bool) -> Self {
        if let Some(e) = &mut self.estimator {
            e.keep_history(keep);
        }
        self
    }

    /// A flag that, once set, ends the run at the next step (for Ctrl-C).
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        self.stop.clone()
    }

    /// Ends the run at the next step once `stop` is set (a flag set by a signal handler that
    /// was installed before the mission was built).
    pub fn with_stop(mut self, stop: Arc<AtomicBool>) -> Self {
        self.stop = stop;
        self
    }

    /// Runs until the route is done or the scenario's duration is reached.
    pub fn run(&mut self, sink: &mut dyn Sink) -> Result<Summary> {
        let s = &self.scenario.scenario;
        let end_ns = (s.duration * 1e9).round() as u64;
        let mut encoder_due = Schedule::hz(s.encoders.rate);
        let mut imu_due = s.imu.as_ref().map(|i| Schedule::hz(i.rate));
        let mut lidar_due = Schedule::hz(s.lidar.rate);
        let mut control_due = Schedule::hz(s.control.rate);
        // The walkers, for the logs: where they are at the lidar's rate.
        let mut walkers_due = Schedule::hz(s.lidar.rate);
        let mut walkers: Vec<crate::truth::WalkerTruth> = self
            .walkers
            .iter()
            .map(|(w, m)| {
                let (radius, height) = self.world.walker_shape(*m);
                crate::truth::WalkerTruth {
                    name: w.body.clone(),
                    position: w.position(0.0),
                    radius,
                    height,
                }
            })
            .collect();
        let control_dt = 1.0 / s.control.rate;
        let started = Instant::now();
        sink.event(&Event::Start(Box::new(RunStart {
            scenario_toml: self.scenario.resolved_toml()?,
            scenario_path: self.scenario.path.display().to_string(),
            start: Pose2::new(s.start[0], s.start[1], s.start[2]),
            sensor: self.sensor,
            truth: self.labeller.true_map().clone(),
            encoders: [&self.robot.left_wheel, &self.robot.right_wheel]
                .map(|w| (w.joint.clone(), w.ticks_per_revolution))
                .to_vec(),
            // What the estimator is told, so that the log replays alone.
            description: s.slam.is_some().then(|| self.description()),
            true_grid: self.true_grid.clone(),
        })));
        let mut motion = Motion {
            start_z: self.world.truth().z,
            last: self.world.truth(),
            distance: 0.0,
            max_tilt: 0.0,
        };
        let mut interrupted = false;
        while self.world.time_ns() <= end_ns {
            let now = self.world.time_ns();
            for (k, (w, m)) in self.walkers.iter().enumerate() {
                let p = w.position(now as f64 * 1e-9);
                self.world.set_walker(*m, p);
                walkers[k].position = p;
            }
            if !walkers.is_empty() && walkers_due.due(now) {
                sink.event(&Event::Walkers {
                    stamp_ns: now,
                    walkers: walkers.clone(),
                });
            }
            // The IMU first: an odometry increment ending now holds the reading of now.
            if imu_due.as_mut().is_some_and(|d| d.due(now)) {
                self.on_imu(now, sink)?;
            }
            if encoder_due.due(now) {
                self.on_encoders(now, &mut motion, sink)?;
            }
            if self.lidar.rotating() {
                // The open scan's beams due by now (it completes before the next one opens).
                self.cast_due_beams(now, sink)?;
                if lidar_due.due(now) && !self.lidar_out(now) {
                    self.open_scan = Some((now, Vec::with_capacity(self.lidar.bearings().len())));
                    self.cast_due_beams(now, sink)?;
                }
            } else if lidar_due.due(now) && !self.lidar_out(now) {
                let hits = self
                    .world
                    .cast_rays(self.lidar.bearings(), self.lidar.max_range());
                self.on_scan(now, now, hits, sink)?;
            }
            if control_due.due(now) && !self.on_control(control_dt) {
                break;
            }
            if self.stop.load(Ordering::Relaxed) {
                interrupted = true;
                break;
            }
            self.world.step();
        }
        if let Some(h) = &mut self.estimator {
            h.end(sink).map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        let final_truth = self.world.truth();
        motion.distance += final_truth.pose.distance(&motion.last.pose);
        Ok(Summary {
            end: RunEnd {
                distance: motion.distance,
                sim_time: self.world.time_ns() as f64 * 1e-9,
                steps: self.world.time_ns() / self.world.timestep_ns(),
                waypoints_reached: self.follower.reached(),
                route_done: self.follower.done(),
                final_truth: final_truth.pose,
                final_odometry: self.odometry.pose(),
                max_tilt: motion.max_tilt,
                warnings: self.world.warnings(),
                interrupted,
            },
            wall_time: started.elapsed().as_secs_f64(),
            step_time: self
                .estimator
                .as_ref()
                .map_or_else(Vec::new, Harness::step_time),
            slam: self.estimator.take().map(Harness::finish),
        })
    }

    /// An encoder reading: the truth, the ticks, the odometry and the estimator's prediction.
    fn on_encoders(&mut self, now: u64, motion: &mut Motion, sink: &mut dyn Sink) -> Result<()> {
        let truth = self.world.truth();
        if self.world.diverged() {
            bail!(
                "{}: the physics diverged (NaN state) at t = {:.3} s",
                self.world.path().display(),
                now as f64 * 1e-9
            );
        }
        let at = || format!("at t = {:.3} s", now as f64 * 1e-9);
        if truth.tilt > MAX_TILT {
            bail!(
                "{}: the robot tipped over: chassis tilt {:.0}° {} (the limit is {:.0}°)",
                self.world.path().display(),
                truth.tilt.to_degrees(),
                at(),
                MAX_TILT.to_degrees()
            );
        }
        if (truth.z - motion.start_z).abs() > MAX_HEIGHT_CHANGE {
            bail!(
                "{}: the robot left the floor: its base is at z = {:.3} m {}, {:.3} m at the \
                 start (a floor missing, gravity pointing up, or wheels that do not fit?)",
                self.world.path().display(),
                truth.z,
                at(),
                motion.start_z
            );
        }
        motion.distance += truth.pose.distance(&motion.last.pose);
        motion.max_tilt = motion.max_tilt.max(truth.tilt);
        motion.last = truth;
        self.feed(Event::Truth(truth), sink)?;
        let ticks = self.encoders.read(&truth);
        self.feed(Event::WheelTicks(ticks), sink)?;
        let delta = self.odometry.update(&ticks);
        let deskew_pose = match (&mut self.deskew_gyro, &delta) {
            (Some((gyro, pose)), Some(d)) => {
                if let Some(phi) = gyro.take(d.stamp_ns) {
                    let chord = d.dx.hypot(d.dy).copysign(d.dx);
                    let (s, c) = (0.5 * phi).sin_cos();
                    *pose = pose.compose(&Pose2::new(chord * c, chord * s, phi)).0;
                } else {
                    *pose = pose.compose(&Pose2::new(d.dx, d.dy, d.dtheta)).0;
                }
                *pose
            }
            (Some((_, pose)), None) => *pose,
            (None, _) => self.odometry.pose(),
        };
        self.odometry_trail.push_back((now, deskew_pose));
        if let Some(d) = &delta {
            self.increment_trail
                .push_back((d.start_ns, d.stamp_ns, d.covariance));
        }
        let old = |t: u64| t + 1_000_000_000 < now;
        while self.odometry_trail.front().is_some_and(|e| old(e.0)) {
            self.odometry_trail.pop_front();
        }
        while self.increment_trail.front().is_some_and(|e| old(e.1)) {
            self.increment_trail.pop_front();
        }
        let odometry = OdometryReading {
            stamp_ns: now,
            delta,
            pose: self.odometry.pose(),
        };
        self.feed(Event::Odometry(odometry), sink)
    }

    /// An IMU reading: the simulator's true rates through the IMU's errors, to the sinks and
    /// the estimator.
    fn on_imu(&mut self, now: u64, sink: &mut dyn Sink) -> Result<()> {
        let (Some(imu), Some((omega, force))) = (&mut self.imu, self.world.imu_truth()) else {
            return Ok(());
        };
        let reading = imu.read(now, omega, force);
        if let Some((gyro, _)) = &mut self.deskew_gyro {
            gyro.reading(reading.stamp_ns, reading.angular_velocity[2]);
        }
        self.feed(Event::Imu(reading), sink)
    }

    /// Whether the lidar is in one of its outages at `now` ns (`[lidar] outages`).
    fn lidar_out(&self, now: u64) -> bool {
        self.scenario.scenario.lidar.out_at(now as f64 * 1e-9)
    }

    /// A rotating lidar: casts the open scan's beams whose time has come, from the robot's pose
    /// now; the scan, once whole, goes on as any scan.
    fn cast_due_beams(&mut self, now: u64, sink: &mut dyn Sink) -> Result<()> {
        let Some((first, hits)) = &mut self.open_scan else {
            return Ok(());
        };
        let (first, n, interval) = (
            *first,
            self.lidar.bearings().len(),
            self.lidar.beam_interval_ns(),
        );
        let elapsed = (now - first) as f64;
        let due = ((elapsed / interval + 1e-9).floor() as usize + 1).min(n);
        if due > hits.len() {
            // The beams whose time fell in the last physics step, from the pose at its end.
            let from = hits.len();
            let new = self
                .world
                .cast_rays(&self.lidar.bearings()[from..due], self.lidar.max_range());
            hits.extend(new);
        }
        if hits.len() == n {
            let (first, hits) = self.open_scan.take().expect("open");
            self.on_scan(first, now, hits, sink)?;
        }
        Ok(())
    }

    /// A lidar scan whose first beam was cast at `first` and last by `now`: the scan,
    /// perception of what the estimator uses (labelled with the truth; on the scan de-skewed to
    /// `now` with `perception.deskew`) and the estimator's step at `now`.
    fn on_scan(
        &mut self,
        first: u64,
        now: u64,
        hits: Vec<BeamTruth>,
        sink: &mut dyn Sink,
    ) -> Result<()> {
        let raw = self.lidar.read(first, &hits);
        let Some(est) = &self.estimator else {
            let scan = Scan {
                scan: raw,
                truth: hits,
            };
            return self.feed(Event::Scan(Box::new(scan)), sink);
        };
        let uses = [FeatureKind::Point, FeatureKind::Line].map(|k| est.uses(k));
        let known = est.settings().correspondence == Correspondence::Known;
        // De-skewed to `now` (when the lidar rotates), with the odometry of the last second.
        let trail = OdometryTrail {
            poses: self.odometry_trail.make_contiguous(),
            increments: self.increment_trail.make_contiguous(),
        };
        let seen = self.front.perceive(&raw, now, trail, uses[0], uses[1]);
        let truth_pose = self.world.truth().pose;
        let mut truth = ObservationTruth {
            stamp_ns: now,
            ..ObservationTruth::default()
        };
        let marks = seen.marks.map(|detections| {
            truth.marks = detections
                .iter()
                .map(|d| self.labeller.mark(&hits, &d.beams))
                .collect();
            PointScan {
                stamp_ns: now,
                sensor: self.sensor,
                marks: detections
                    .into_iter()
                    .zip(&truth.marks)
                    .map(|(d, id)| {
                        // Distinguishable marks: the detector reads the mark's identity (the
                        // lecture's colour), the simulator's geom name.
                        PointObs {
                            id: if known { id.clone() } else { None },
                            ..d.obs
                        }
                    })
                    .collect(),
            }
        });
        let lines = seen.lines.map(|segments| {
            truth.lines = segments
                .iter()
                .map(|seg| {
                    self.labeller
                        .line(&hits, &seg.beams, &seg.obs, &truth_pose, &self.sensor)
                })
                .collect();
            LineScan {
                stamp_ns: now,
                sensor: self.sensor,
                lines: segments.into_iter().map(|seg| seg.obs).collect(),
            }
        });
        let scan = Scan {
            scan: raw,
            truth: hits,
        };
        self.feed(Event::Scan(Box::new(scan)), sink)?;
        if let Some(m) = marks {
            self.feed(Event::Marks(Box::new(m)), sink)?;
        }
        if let Some(l) = lines {
            self.feed(Event::Lines(Box::new(l)), sink)?;
        }
        self.feed(Event::ObservationTruth(Box::new(truth)), sink)
    }

    /// Hands `event` on: to the estimator's harness, which hands it and what the estimator
    /// made of it to `sink`, or, without a `[slam]` table, to `sink` alone. What the harness
    /// refuses is an error naming the file the message came from and its time.
    fn feed(&mut self, event: Event, sink: &mut dyn Sink) -> Result<()> {
        let Some(est) = &mut self.estimator else {
            sink.event(&event);
            return Ok(());
        };
        let (kind, stamp_ns) = (event.kind(), event.stamp_ns().unwrap_or(0));
        est.feed(event, sink).map_err(|e| match e {
            FeedError::Estimator(f) => anyhow::anyhow!(f),
            FeedError::Invalid(e) => {
                let (file, what) = match kind {
                    Kind::Odometry => {
                        (self.scenario.robot_path.as_path(), "the odometry increment")
                    }
                    Kind::Imu => (self.scenario.path.as_path(), "the IMU reading"),
                    _ => (self.world.path(), "the perception of the scan"),
                };
                anyhow::anyhow!(
                    "{}: {what} at t = {:.3} s: {e}",
                    file.display(),
                    stamp_ns as f64 * 1e-9
                )
            }
        })?;
        Ok(())
    }

    /// The follower's wheel commands; false once the route is done.
    fn on_control(&mut self, dt: f64) -> bool {
        if self.follower.done() {
            return false;
        }
        let pose = match self.scenario.scenario.control.steer_by {
            PoseSource::Odometry => self.odometry.pose(),
            PoseSource::GroundTruth => self.world.truth().pose,
            PoseSource::Slam => self
                .estimator
                .as_ref()
                .map_or_else(|| self.odometry.pose(), Harness::pose),
        };
        let cmd = self.follower.command(pose, dt);
        self.world.set_command(cmd);
        true
    }
}

/// What [`export_mjcf`] wrote, and what a user of the file should know.
pub struct Exported {
    /// What was written, and how to open it.
    pub lines: Vec<String>,
    /// Where MuJoCo's rangefinders differ from mjslam's lidar for this scenario.
    pub notes: Vec<String>,
}

/// Writes the scenario's composed model (its world, the robot as the URDF and the scenario's
/// perturbation make it, the lidar as a ring of MuJoCo rangefinders) as one MJCF file at `out`
/// (`mjslam export-mjcf`).
pub fn export_mjcf(loaded: &LoadedScenario, out: &std::path::Path) -> Result<Exported> {
    use anyhow::Context;
    let s = &loaded.scenario;
    let robot = RobotDescription::load(&loaded.robot_path)?;
    let lidar = Lidar::new(&s.lidar, noise_rng(s.seed, Stream::Export));
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let glass = crate::sim::export_mjcf(
        &loaded.world_path,
        &robot,
        &s.perturbation,
        s.physics.timestep,
        &crate::sim::mjcf::LidarRing {
            start: s.start,
            bearings: lidar.bearings(),
        },
        out,
    )?;
    let n = lidar.bearings().len();
    let lines = vec![
        format!(
            "wrote {}: {} with the robot {} at ({}, {}, {} rad); its lidar {} rangefinders {}..{} \
             (one per beam, along the site's z axis, distance in m or -1 for no hit; mjslam's scan \
             reports returns outside [{}, {}] m as +inf and adds its noise)",
            out.display(),
            loaded.world_path.display(),
            loaded.robot_path.display(),
            s.start[0],
            s.start[1],
            s.start[2],
            n,
            crate::sim::mjcf::beam_name(0),
            crate::sim::mjcf::beam_name(n.saturating_sub(1)),
            s.lidar.min_range,
            s.lidar.max_range
        ),
        format!(
            "open it with: python -m mujoco.viewer --mjcf {}",
            out.display()
        ),
    ];
    let mut notes = Vec::new();
    if !glass.is_empty() {
        notes.push(format!(
            "the world's glass geoms ({}) are invisible to mjslam's lidar but not to MuJoCo's \
             rangefinders, which read every visible geom outside the lidar's body",
            glass.join(", ")
        ));
    }
    if s.lidar.skew {
        notes.push(
            "the scenario's lidar is rotating (lidar.skew): mjslam casts each beam at its own \
             instant, MuJoCo's sensors read every beam at once"
                .to_owned(),
        );
    }
    Ok(Exported { lines, notes })
}

/// The robot and sensors of `s` as the estimator believes them (see [`seam::Description`]).
fn describe(
    s: &crate::scenario::Scenario,
    robot: &RobotDescription,
    mount: Pose2,
) -> seam::Description {
    crate::harness::describe(s, robot.belief(), mount)
}

#[cfg(test)]
mod tests {
    use super::Schedule;

    #[test]
    fn schedule_fires_on_the_first_step_at_or_after_each_period() {
        // 30 Hz on 2 ms steps: the period 33.333 ms rounds to 33 333 333 ns, so the stage
        // fires at 0, 34, 68, 100 ms (the first step at or after 0, 33.3, 66.7, 100 ms).
        let mut s = Schedule::hz(30.0);
        let fired: Vec<u64> = (0..=50u64)
            .map(|k| k * 2_000_000)
            .filter(|&t| s.due(t))
            .collect();
        assert_eq!(fired, vec![0, 34_000_000, 68_000_000, 100_000_000], "{s:?}");
    }

    #[test]
    fn schedule_keeps_its_rate_when_steps_are_coarser() {
        // 100 Hz on 4 ms steps cannot fire every 10 ms exactly; it fires at 0, 12, 20, 32, 40 …
        // and so keeps 100 firings per simulated second on average.
        let mut s = Schedule::hz(100.0);
        let n = (0..250u64).filter(|&k| s.due(k * 4_000_000)).count();
        assert_eq!(n, 100);
    }
}
