//! A scenario file's top level: the mission (world, robot, route, duration, seed, physics, the
//! route follower), the people walking through it, what the run is expected to reach, and the
//! loading and writing of the file.

use std::path::{Path, PathBuf};

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::*;

/// A runnable mission.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// MJCF world file (walls, poles, floor), relative to the scenario file. Required.
    pub world: PathBuf,
    /// The robot's URDF, relative to the scenario file. Required.
    pub robot: PathBuf,
    /// Mission length limit in simulated seconds; the mission ends earlier when the route is
    /// done. Required.
    pub duration: f64,
    /// Seed of every random generator of the run (default 0).
    #[serde(default)]
    pub seed: u64,
    /// Start pose of the robot in the world, `[x, y, θ]` in m, m, rad (default `[0, 0, 0]`).
    #[serde(default)]
    pub start: [f64; 3],
    /// `[physics]`: the time step.
    #[serde(default)]
    pub physics: Physics,
    /// `[perturbation]`: how the true robot differs from its URDF (what the estimator believes).
    #[serde(default)]
    pub perturbation: Perturbation,
    /// `[route]`: the waypoints and how the robot follows them.
    pub route: Route,
    /// `[control]`: the follower's gains and the pose it steers by.
    #[serde(default)]
    pub control: Control,
    /// `[encoders]`: the wheel encoders' resolution, rate and noise.
    #[serde(default)]
    pub encoders: Encoders,
    /// `[lidar]`: the lidar's beams, range, rate, noise and timing.
    #[serde(default)]
    pub lidar: Lidar,
    /// `[imu]`: a gyroscope and an accelerometer on the base, with a datasheet's errors (none
    /// by default: the robot has no IMU).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub imu: Option<Imu>,
    /// Mark (pole) detection in the scans (defaults as documented on [`Marks`]).
    #[serde(default)]
    pub marks: Marks,
    /// Line extraction from the scans (defaults as documented on [`Lines`]).
    #[serde(default)]
    pub lines: Lines,
    /// What perception does to a scan before extracting (defaults as documented on
    /// [`Perception`]).
    #[serde(default)]
    pub perception: Perception,
    /// People or boxes that walk routes (the world's `<body mocap="true">`s), seen by the lidar
    /// (none by default).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub walkers: Vec<Walker>,
    /// The EKF SLAM; without this table the mission runs on odometry alone.
    #[serde(default)]
    pub slam: Option<SlamSettings>,
    /// `[estimator]`: which estimator the run tests, fed what `[slam]` says it observes (the
    /// EKF of `[slam]` without this table).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimator: Option<EstimatorSettings>,
    /// `[grid]`: the occupancy grid every estimate is mapped into and scored in against the
    /// world's true grid (defaults as documented on [`GridSettings`]).
    #[serde(default)]
    pub grid: GridSettings,
    /// Accuracy limits `mjslam eval` holds the runs of this scenario to (none by default).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expect: Option<Expect>,
}

/// A moving body: the world's mocap body `body` walks `waypoints` at `speed`, there and back
/// again for the whole run, starting at the first. Its geoms are solid to the lidar only if the
/// world makes them so (e.g. `contype="0" conaffinity="0"`: seen, not collided with).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Walker {
    /// The name of a `<body mocap="true">` of the world.
    pub body: String,
    /// At least two [x, y] points, m.
    pub waypoints: Vec<[f64; 2]>,
    /// m/s.
    pub speed: f64,
}

impl Walker {
    /// Where the walker is `t` s into the run.
    pub fn position(&self, t: f64) -> [f64; 2] {
        let legs: Vec<f64> = self
            .waypoints
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .collect();
        let total: f64 = legs.iter().sum();
        if total <= 0.0 {
            return self.waypoints[0];
        }
        // There and back: a period of twice the route.
        let mut s = (self.speed * t) % (2.0 * total);
        if s > total {
            s = 2.0 * total - s;
        }
        for (w, &leg) in self.waypoints.windows(2).zip(&legs) {
            if s <= leg && leg > 0.0 {
                let f = s / leg;
                return [
                    w[0][0] + f * (w[1][0] - w[0][0]),
                    w[0][1] + f * (w[1][1] - w[0][1]),
                ];
            }
            s -= leg;
        }
        *self.waypoints.last().expect("at least two")
    }

    pub(super) fn validate(&self, c: &Check, i: usize) -> Result<(), ScenarioError> {
        let key = |k: &str| format!("walkers[{i}].{k}");
        if self.waypoints.len() < 2 {
            return Err(c.invalid(
                &key("waypoints"),
                "at least two [x, y] points",
                self.waypoints.len().to_string(),
            ));
        }
        if let Some(k) = self
            .waypoints
            .iter()
            .position(|w| w.iter().any(|v| !v.is_finite() || v.abs() > MAX_COORDINATE))
        {
            return Err(c.invalid(
                &format!("walkers[{i}].waypoints[{k}]"),
                &format!("coordinates within ±{MAX_COORDINATE} m"),
                format!("{:?}", self.waypoints[k]),
            ));
        }
        c.positive(&key("speed"), self.speed, 100.0, " m/s")
    }
}

/// Scan preprocessing.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Perception {
    /// De-skew each scan with the odometry before extracting marks and lines: every beam's
    /// return moved into the lidar's frame at the scan's last beam, through the odometry poses
    /// at the two instants (interpolated between encoder readings); see
    /// `perception::deskew` (default false).
    pub deskew: bool,
}

/// Accuracy limits for `mjslam eval` (each optional): the evaluation fails, naming the limit and
/// the measured value, when one is not met. Limits on a run hold for every run (the worst one is
/// compared).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Expect {
    /// Largest SLAM ATE RMSE of a run, m.
    pub ate_max: Option<f64>,
    /// Largest ratio of a run's SLAM ATE to its odometry's.
    pub ate_ratio_max: Option<f64>,
    /// Largest mean distance of a run's mapped marks from their true marks, m.
    pub map_error_max: Option<f64>,
    /// Smallest fraction of steps whose pose ANEES over the runs is inside its 95% band, 0–1.
    pub anees_in_band_min: Option<f64>,
    /// Most observations associated with a feature of another true mark or line, in a run.
    pub wrong_associations_max: Option<u64>,
    /// Smallest association precision of a run (right over right + wrong), 0–1.
    pub precision_min: Option<f64>,
    /// Smallest occupancy-grid F1 of a run against the true grid, 0–1.
    pub grid_f1_min: Option<f64>,
    /// Largest share of a run's free grid cells inside a true obstacle with no mapped wall
    /// within the tolerance, 0–1.
    pub grid_false_free_max: Option<f64>,
    /// Smallest share of the reachable free space a run's grid calls free, 0–1.
    pub grid_coverage_min: Option<f64>,
}

/// `[physics]`: how MuJoCo steps the world.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Physics {
    /// Physics time step, s (default 0.002).
    pub timestep: f64,
}

impl Default for Physics {
    fn default() -> Self {
        Self { timestep: 0.002 }
    }
}

/// Differences between the true (simulated) robot and its nominal URDF: the source of
/// odometry's systematic error.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Perturbation {
    /// True left wheel radius over nominal (default 1.0; 1.005 is +0.5%).
    pub left_wheel_radius_scale: f64,
    /// True right wheel radius over nominal (default 1.0).
    pub right_wheel_radius_scale: f64,
    /// True track over nominal (default 1.0).
    pub track_scale: f64,
}

impl Default for Perturbation {
    fn default() -> Self {
        Self {
            left_wheel_radius_scale: 1.0,
            right_wheel_radius_scale: 1.0,
            track_scale: 1.0,
        }
    }
}

/// The route the waypoint follower drives.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Route {
    /// Waypoints `[x, y]` in the world frame, m, driven in order. Required, at least one.
    pub waypoints: Vec<[f64; 2]>,
    /// How many times the waypoint list is driven (default 1). Each lap after the first starts
    /// again at the first waypoint.
    #[serde(default = "one")]
    pub laps: u32,
}

fn one() -> u32 {
    1
}

/// The waypoint follower (pure pursuit).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Control {
    /// Control rate, Hz (default 20).
    pub rate: f64,
    /// Cruise speed, m/s (default 0.3).
    pub speed: f64,
    /// Pure-pursuit look-ahead distance, m (default 0.4).
    pub lookahead: f64,
    /// Turn-rate limit, rad/s (default 1.5).
    pub max_turn_rate: f64,
    /// Linear acceleration limit, m/s² (default 0.5).
    pub max_acceleration: f64,
    /// A waypoint counts as reached within this distance, m (default 0.15).
    pub tolerance: f64,
    /// The pose the follower steers by (default `odometry`; `ground_truth` cheats, for tests of
    /// the hardware layer that must stay on the route).
    pub steer_by: PoseSource,
}

/// Where the follower's pose comes from.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PoseSource {
    /// The wheel odometry (dead reckoning).
    #[default]
    Odometry,
    /// The simulator's true pose (an oracle: no robot has it).
    GroundTruth,
    /// The EKF SLAM estimate (needs a `[slam]` table).
    Slam,
}

impl Default for Control {
    fn default() -> Self {
        Self {
            rate: 20.0,
            speed: 0.3,
            lookahead: 0.4,
            max_turn_rate: 1.5,
            max_acceleration: 0.5,
            tolerance: 0.15,
            steer_by: PoseSource::Odometry,
        }
    }
}

/// A scenario with its paths resolved.
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    /// The scenario file.
    pub path: PathBuf,
    /// The scenario as read (with any overrides applied).
    pub scenario: Scenario,
    /// `scenario.world`, resolved.
    pub world_path: PathBuf,
    /// `scenario.robot`, resolved.
    pub robot_path: PathBuf,
}

impl LoadedScenario {
    /// Reads, parses and checks a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ScenarioError::Io {
            path: path.to_owned(),
            cause,
        })?;
        Self::parse(&text, path)
    }

    /// Parses scenario text; `path` names the file in messages and anchors relative paths.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let scenario: Scenario = toml::from_str(text).map_err(|e| parse_error(text, path, &e))?;
        let base = path.parent().unwrap_or(Path::new("."));
        let loaded = Self {
            path: path.to_owned(),
            world_path: base.join(&scenario.world),
            robot_path: base.join(&scenario.robot),
            scenario,
        };
        loaded.validate()?;
        Ok(loaded)
    }

    /// Checks the values serde cannot: ranges, and that the referenced files exist. One check
    /// per table.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let c = Check { path: &self.path };
        for (key, file) in [("world", &self.world_path), ("robot", &self.robot_path)] {
            if !file.is_file() {
                return Err(c.invalid(key, "an existing file", format!("`{}`", file.display())));
            }
        }
        self.scenario.validate_values(&self.path)
    }

    /// The resolved scenario (every default filled in) as TOML.
    pub fn resolved_toml(&self) -> Result<String, ScenarioError> {
        self.scenario.to_toml(&self.path)
    }
}

impl Scenario {
    /// Checks every value against its range (all of [`LoadedScenario::validate`] but the
    /// files: a log's recorded scenario is checked so); `path` names the source in errors.
    pub fn validate_values(&self, path: &Path) -> Result<(), ScenarioError> {
        let s = self;
        let c = Check { path };
        c.positive("duration", s.duration, MAX_DURATION, " s")?;
        if !(s.start[..2].iter().all(|v| v.abs() <= MAX_COORDINATE)
            && s.start[2].abs() <= std::f64::consts::TAU)
        {
            return Err(c.invalid(
                "start",
                &format!("[x, y, θ] with |x|, |y| ≤ {MAX_COORDINATE} m and |θ| ≤ 2π"),
                format!("{:?}", s.start),
            ));
        }
        s.physics.validate(&c)?;
        s.perturbation.validate(&c)?;
        s.route.validate(&c)?;
        s.control.validate(&c)?;
        s.encoders.validate(&c)?;
        s.lidar.validate(&c)?;
        if let Some(imu) = &s.imu {
            imu.validate(&c)?;
        }
        for (i, w) in s.walkers.iter().enumerate() {
            w.validate(&c, i)?;
        }
        s.lines.validate(&c)?;
        s.marks.validate(&c)?;
        s.grid.validate(&c)?;
        if s.estimator.is_some() && s.slam.is_none() {
            return Err(c.invalid(
                "estimator",
                "a [slam] table with it (what the estimator observes: its features and \
                 correspondence)",
                "no [slam] table".into(),
            ));
        }
        if let Some(e) = &s.estimator {
            e.validate(&c, s.slam.as_ref())?;
        }
        if let Some(r) = s.marks.radius_std
            && s.slam.as_ref().map(|c| c.association) == Some(AssociationMethod::Jcbb)
        {
            return Err(c.invalid(
                "marks.radius_std",
                "unset with slam.association = \"jcbb\" (JCBB's joint test does not model the \
                 radius offsets)",
                format!("{:?}", r),
            ));
        }
        if let Some(e) = &s.expect {
            for (key, v) in [
                ("expect.ate_max", e.ate_max),
                ("expect.ate_ratio_max", e.ate_ratio_max),
                ("expect.map_error_max", e.map_error_max),
            ] {
                if let Some(v) = v {
                    c.non_negative(key, v, 1e6, "")?;
                }
            }
            for (key, v) in [
                ("expect.anees_in_band_min", e.anees_in_band_min),
                ("expect.precision_min", e.precision_min),
                ("expect.grid_f1_min", e.grid_f1_min),
                ("expect.grid_false_free_max", e.grid_false_free_max),
                ("expect.grid_coverage_min", e.grid_coverage_min),
            ] {
                if let Some(v) = v {
                    c.non_negative(key, v, 1.0, " (a fraction)")?;
                }
            }
        }
        if let Some(slam) = &s.slam
            && slam.motion == MotionMode::EncodersGyro
            && s.imu.is_none()
        {
            return Err(c.invalid(
                "slam.motion",
                "`encoders` on a robot without an [imu] table (`encoders+gyro` fuses its gyro)",
                "`encoders+gyro`".into(),
            ));
        }
        match &s.slam {
            Some(slam) => slam.validate(&c)?,
            None if s.control.steer_by == PoseSource::Slam => {
                return Err(c.invalid(
                    "control.steer_by",
                    "`odometry` or `ground_truth` when the scenario has no [slam] table",
                    "`slam`".into(),
                ));
            }
            None => {}
        }
        if let Some(imu) = &s.imu {
            let steps = 1.0 / (imu.rate * s.physics.timestep);
            if steps < 1.0 - 1e-9 || (steps - steps.round()).abs() > 1e-6 * steps {
                return Err(c.invalid(
                    "imu.rate",
                    &format!(
                        "a rate whose period is a whole number of physics steps of {} s \
                         (e.g. {} Hz or {} Hz)",
                        s.physics.timestep,
                        1.0 / s.physics.timestep,
                        1.0 / (2.0 * s.physics.timestep)
                    ),
                    format!("{:?}", imu.rate),
                ));
            }
        }
        for (key, rate) in [
            ("encoders.rate", s.encoders.rate),
            ("lidar.rate", s.lidar.rate),
            ("control.rate", s.control.rate),
        ] {
            if rate * s.physics.timestep > 1.0 {
                return Err(c.invalid(
                    key,
                    &format!("at most the physics rate ({} Hz)", 1.0 / s.physics.timestep),
                    format!("{:?}", rate),
                ));
            }
        }
        Ok(())
    }

    /// A scenario from TOML text, checked ([`Self::validate_values`]; not its files): a log's
    /// recorded scenario. `path` names it in the one-line error.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| parse_error(text, path, &e))?;
        s.validate_values(path)?;
        Ok(s)
    }

    /// This scenario as TOML; `path` names it in the error.
    pub fn to_toml(&self, path: &Path) -> Result<String, ScenarioError> {
        toml::to_string(self).map_err(|e| ScenarioError::Serialize {
            path: path.to_owned(),
            message: e.to_string(),
        })
    }
}
