//! Scenario files: what a mission runs (world, robot, route, rates, noise, seed).
//!
//! A scenario is TOML, parsed with serde; unknown keys are rejected and every value is checked
//! before anything reaches MuJoCo, so a mistake is a one-line message naming the file, the place
//! and what was expected. Relative paths are resolved against the scenario file's folder. Every
//! field documents its unit and default; a file only overrides what it needs.
//!
//! Every number has a physical range, and a value outside it is an error (the message gives the
//! range): durations up to a simulated week ([`MAX_DURATION`]), physics steps of 10 µs to 10 ms,
//! rates from 1 mHz ([`MIN_RATE`]) to 100 kHz ([`MAX_RATE`]), coordinates within ±10 km, lidar
//! ranges up to 1 km and up to [`MAX_BEAMS`] beams, noise figures up to 1 m/√m of slip, 10⁴
//! ticks, 10 m of range noise and π rad, D² gates up to 10¹²; the line extractor's covariance
//! floors (`lines.rho_std`, `lines.alpha_std`) above zero, so that every observation's
//! covariance is positive definite. Numbers beyond these overflow the noise models (a slip of
//! 1e150 m/√m squares to infinity) or the integer clock (a step under 0.5 ns rounds to none).
//! The robot's own ranges (wheel radius, track, encoder resolution, how its parts stand on the
//! ground) are the URDF's: `crate::robot`; what may enter the estimator from any source:
//! [`crate::msg::limits`].

use std::path::{Path, PathBuf};

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::geometry::FeatureKind;

/// A scenario that cannot be read, parsed, written or run: the file, the key, what was expected.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// The file cannot be read.
    #[error("{path}: cannot read the scenario: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The reason.
        cause: std::io::Error,
    },
    /// The TOML does not parse, or does not fit the scenario's tables.
    #[error("{path}:{line}:{column}: {key}{message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The line, from 1.
        line: usize,
        /// The column, from 1.
        column: usize,
        /// The key the error is about (`key: `), or empty.
        key: String,
        /// The parser's words.
        message: String,
    },
    /// The resolved scenario cannot be written as TOML.
    #[error("{path}: cannot write the resolved scenario as TOML: {message}")]
    Serialize {
        /// The file named.
        path: PathBuf,
        /// The serializer's words.
        message: String,
    },
    /// A value outside its range.
    #[error("{path}: {key}: expected {expected}, found {found}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The key, e.g. `lidar.rate`.
        key: String,
        /// What the key allows.
        expected: String,
        /// What the file holds.
        found: String,
    },
}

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

    fn validate(&self, c: &Check, i: usize) -> Result<(), ScenarioError> {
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
}

/// `[estimator]`: the estimator behind the seam ([`crate::seam`]).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EstimatorSettings {
    /// Which estimator (default `"ekf"`).
    #[serde(default)]
    pub kind: EstimatorKind,
    /// `fastslam`: number of particles (default 100).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub particles: Option<usize>,
    /// `fastslam`: resample when the effective sample size falls below this fraction of the
    /// particles (default 0.5; 0: never).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resample_below: Option<f64>,
    /// `fastslam`: the seed of its random draws (default: the scenario's `seed`; the stream is
    /// its own, independent of the sensors' noise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// `process`: the estimator's command line, program first (relative paths from the
    /// scenario's folder are not resolved: they are the working directory's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command: Option<Vec<String>>,
    /// `process`: how long the estimator may take to answer a scan, s (default 5).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timeout: Option<f64>,
}

impl EstimatorSettings {
    /// The settings of `kind` with every default.
    pub fn of(kind: EstimatorKind) -> Self {
        Self {
            kind,
            ..Self::default()
        }
    }

    /// FastSLAM's number of particles (`particles`, default 100).
    pub fn particles(&self) -> usize {
        self.particles.unwrap_or(100)
    }

    /// FastSLAM's resampling threshold (`resample_below`, default 0.5).
    pub fn resample_below(&self) -> f64 {
        self.resample_below.unwrap_or(0.5)
    }

    /// What names the estimator in summaries and reports: its kind, with FastSLAM's
    /// particles (`fastslam M=100`).
    pub fn label(&self) -> String {
        match self.kind {
            EstimatorKind::Fastslam => format!("fastslam M={}", self.particles()),
            EstimatorKind::Process => {
                // The script an interpreter runs, else the program: `python3 x/ekf.py` → ekf.py.
                let argv = self.command.clone().unwrap_or_default();
                let script = argv.iter().skip(1).find(|a| {
                    [".py", ".js", ".rb", ".jl", ".R", ".sh", ".lua", ".m"]
                        .iter()
                        .any(|e| a.ends_with(e))
                });
                let name = script.or(argv.first()).map_or("process", String::as_str);
                std::path::Path::new(name)
                    .file_name()
                    .map_or_else(|| name.to_owned(), |n| n.to_string_lossy().into_owned())
            }
            other => other.name().to_owned(),
        }
    }

    /// A process estimator's command as a user can read it and check it: each argument in
    /// backquotes as a shell would take it (`shlex`'s quoting, so `sh -c 'touch x'` reads
    /// back as typed), control characters escaped, at most 400 characters; `(none)` without
    /// one.
    pub fn shown_command(&self) -> String {
        let argv = self.command.clone().unwrap_or_default();
        if argv.is_empty() {
            return "(none)".to_owned();
        }
        let quoted: Vec<String> = argv
            .iter()
            .map(|a| shlex::try_quote(a).map_or_else(|_| format!("{a:?}"), |q| q.into_owned()))
            .collect();
        format!("`{}`", one_line(&quoted.join(" "), 400))
    }

    /// A process estimator's answer timeout (`timeout`, default 5 s).
    pub fn timeout(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64(self.timeout.unwrap_or(5.0))
    }

    fn validate(&self, c: &Check, slam: Option<&SlamSettings>) -> Result<(), ScenarioError> {
        // Each kind's own keys, refused with another kind.
        for (key, set, owner) in [
            (
                "estimator.command",
                self.command.is_some(),
                EstimatorKind::Process,
            ),
            (
                "estimator.timeout",
                self.timeout.is_some(),
                EstimatorKind::Process,
            ),
            (
                "estimator.particles",
                self.particles.is_some(),
                EstimatorKind::Fastslam,
            ),
            (
                "estimator.resample_below",
                self.resample_below.is_some(),
                EstimatorKind::Fastslam,
            ),
            (
                "estimator.seed",
                self.seed.is_some(),
                EstimatorKind::Fastslam,
            ),
        ] {
            if set && self.kind != owner {
                return Err(c.invalid(
                    key,
                    &format!("unset unless estimator.kind = {:?}", owner.name()),
                    format!("set with kind = {:?}", self.kind.name()),
                ));
            }
        }
        if self.kind == EstimatorKind::Process
            && self
                .command
                .as_ref()
                .is_none_or(|c| c.is_empty() || c[0].is_empty())
        {
            return Err(c.invalid(
                "estimator.command",
                "the estimator's command line, e.g. [\"python3\", \"my_estimator.py\"]",
                format!("{:?}", self.command),
            ));
        }
        if let Some(t) = self.timeout {
            c.positive("estimator.timeout", t, 3600.0, " s")?;
        }
        if let Some(m) = self.particles
            && !(1..=100_000).contains(&m)
        {
            return Err(c.invalid(
                "estimator.particles",
                "a number of particles in [1, 100000]",
                m.to_string(),
            ));
        }
        if let Some(r) = self.resample_below {
            c.non_negative("estimator.resample_below", r, 1.0, " (a fraction)")?;
        }
        if self.kind == EstimatorKind::Fastslam
            && let Some(slam) = slam
            && slam.features != [FeatureKind::Point]
        {
            return Err(c.invalid(
                "slam.features",
                "[\"points\"] with estimator.kind = \"fastslam\" (it maps point marks only)",
                format!(
                    "{:?}",
                    slam.features
                        .iter()
                        .map(|f| format!("{}s", f.name()))
                        .collect::<Vec<_>>()
                ),
            ));
        }
        Ok(())
    }
}

/// The built-in estimators.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorKind {
    /// The EKF SLAM with the `[slam]` settings.
    #[default]
    Ekf,
    /// Dead reckoning: the odometry's increments compounded, with their covariance propagated;
    /// no map. The baseline every estimator should beat.
    Odometry,
    /// FastSLAM 2.0 over point marks (`crate::slam::fastslam`), with `[slam]`'s gates for
    /// unknown correspondence.
    Fastslam,
    /// An estimator in a child process (`command`), speaking the process protocol
    /// (`crate::protocol`).
    Process,
}

impl EstimatorKind {
    /// The name the scenario and the summaries use.
    pub fn name(self) -> &'static str {
        match self {
            EstimatorKind::Ekf => "ekf",
            EstimatorKind::Odometry => "odometry",
            EstimatorKind::Fastslam => "fastslam",
            EstimatorKind::Process => "process",
        }
    }
}

/// An estimator as the command line names it (`--estimator`): `ekf`, `ekf:standard`,
/// `ekf:fej`, `ekf:oc` (the EKF with that `[slam] linearization`), `ekf:encoders`,
/// `ekf:gyro` (with that `[slam] motion`: the wheels alone, or the wheels and the gyro), both
/// (`ekf:fej:gyro`), `odometry`, `fastslam` or `fastslam:M` (M particles).
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorSpec {
    /// The spec as written: what names the estimator in an evaluation's report.
    pub name: String,
    /// The `[estimator]` table it stands for.
    pub settings: EstimatorSettings,
    /// The `[slam] linearization` it replaces, for `ekf:…`.
    pub linearization: Option<Linearization>,
    /// The `[slam] motion` it replaces, for `ekf:encoders` and `ekf:gyro`.
    pub motion: Option<MotionMode>,
}

impl std::str::FromStr for EstimatorSpec {
    type Err = String;

    fn from_str(text: &str) -> Result<Self, String> {
        let (kind, option) = match text.split_once(':') {
            Some((k, o)) => (k, Some(o)),
            None => (text, None),
        };
        let expected = "expected ekf, ekf:standard|fej|oc, ekf:encoders|gyro (or both, \
                        ekf:fej:gyro), odometry, fastslam or fastslam:M (M particles, 1 to \
                        100000)";
        let bad = || format!("`{text}`: {expected}");
        let mut spec = EstimatorSpec {
            name: text.to_owned(),
            settings: EstimatorSettings::default(),
            linearization: None,
            motion: None,
        };
        match (kind, option) {
            ("ekf", None) => {}
            ("ekf", Some(options)) => {
                for o in options.split(':') {
                    match o {
                        o if spec.linearization.is_none()
                            && <Linearization as clap::ValueEnum>::from_str(o, false).is_ok() =>
                        {
                            spec.linearization =
                                <Linearization as clap::ValueEnum>::from_str(o, false).ok();
                        }
                        "encoders" | "gyro" if spec.motion.is_none() => {
                            spec.motion = Some(if o == "gyro" {
                                MotionMode::EncodersGyro
                            } else {
                                MotionMode::Encoders
                            })
                        }
                        _ => return Err(bad()),
                    }
                }
            }
            ("odometry", None) => spec.settings.kind = EstimatorKind::Odometry,
            ("fastslam", m) => {
                spec.settings.kind = EstimatorKind::Fastslam;
                if let Some(m) = m {
                    match m.parse::<usize>() {
                        Ok(m) if (1..=100_000).contains(&m) => spec.settings.particles = Some(m),
                        _ => return Err(bad()),
                    }
                }
            }
            _ => return Err(bad()),
        }
        Ok(spec)
    }
}

impl EstimatorSpec {
    /// A process estimator from its command line as a shell would split it
    /// (`--estimator-cmd "python3 my_estimator.py --fast"`), named by its program's file.
    pub fn process(command: &str) -> Result<Self, String> {
        let argv = shlex::split(command)
            .filter(|a| !a.is_empty())
            .ok_or_else(|| {
                format!("`{command}`: expected a command line, e.g. \"python3 my_estimator.py\"")
            })?;
        let settings = EstimatorSettings {
            command: Some(argv),
            ..EstimatorSettings::of(EstimatorKind::Process)
        };
        Ok(Self {
            name: settings.label(),
            settings,
            linearization: None,
            motion: None,
        })
    }

    /// The scenario with this estimator: its `[estimator]` table replaced (FastSLAM's seed and
    /// resampling threshold kept when the scenario set them), and for `ekf:…` its
    /// `[slam] linearization` and `motion`.
    pub fn apply(&self, s: &mut Scenario) {
        let mut settings = self.settings.clone();
        if let Some(old) = &s.estimator
            && old.kind == settings.kind
        {
            settings.seed = old.seed;
            settings.resample_below = old.resample_below;
            settings.particles = settings.particles.or(old.particles);
        }
        s.estimator = Some(settings);
        if let (Some(l), Some(slam)) = (self.linearization, s.slam.as_mut()) {
            slam.linearization = l;
        }
        if let (Some(m), Some(slam)) = (self.motion, s.slam.as_mut()) {
            slam.motion = m;
        }
    }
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

/// Wheel encoders. The odometry's covariance model uses the same numbers (the sensor's data
/// sheet), so the estimator's belief is honest about the random part of the error; the
/// perturbation above is the part it does not know.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Encoders {
    /// Rate of `WheelTicks` messages, Hz (default 100).
    pub rate: f64,
    /// Wheel slip as a random walk of each wheel's travelled distance: the standard deviation
    /// after 1 m of wheel travel, m/√m (default 0: none). Its variance grows with |distance|,
    /// as in the odometry error model of Siegwart & Nourbakhsh.
    pub slip_std: f64,
    /// Gaussian read-out noise added to each tick count, ticks (default 0: none).
    pub tick_noise_std: f64,
    /// Lateral skid, in the odometry's covariance model only (the physics makes the skid): the
    /// robot slides sideways, out of a turn, in proportion to its centripetal acceleration
    /// a = v·ω, which wheel encoders cannot see. Modelled as a lateral random walk whose
    /// standard deviation after 1 s at a = 1 m/s² is this many metres, s^(3/2)
    /// (default 0: none). See `hw::odometry::Odometry::delta`.
    pub lateral_slip_std: f64,
}

impl Default for Encoders {
    fn default() -> Self {
        Self {
            rate: 100.0,
            slip_std: 0.0,
            tick_noise_std: 0.0,
            lateral_slip_std: 0.0,
        }
    }
}

/// The IMU (`[imu]`): a gyroscope and an accelerometer on the robot's base, read at one rate,
/// each with a MEMS datasheet's error terms (`[imu.gyro]`, `[imu.accel]`; the model is
/// `hw::imu`'s). Without the table the robot has no IMU.
///
/// The defaults are Analog Devices' ADIS16470 (data sheet Rev. C, features list): gyro rate
/// noise density 0.008 °/s/√Hz, in-run bias stability 8 °/h; accelerometer in-run bias
/// stability 13 µg. The other figures are not on that list and are this crate's assumptions
/// for a factory-calibrated MEMS IMU of that class (see each key).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Imu {
    /// Readings per second, Hz (default 250). Its period must be a whole number of physics
    /// steps (4 ms is two of the default 2 ms): the IMU samples at even intervals.
    pub rate: f64,
    /// Where the IMU sits on the base, `[x, y, z]` in the base frame, m (default
    /// `[0, 0, 0.05]`). Its axes are the base's.
    pub position: [f64; 3],
    /// `[imu.gyro]`: the gyroscope's errors, rad/s.
    pub gyro: Gyro,
    /// `[imu.accel]`: the accelerometer's errors, m/s².
    pub accel: Accel,
}

impl Default for Imu {
    fn default() -> Self {
        Self {
            rate: 250.0,
            position: [0.0, 0.0, 0.05],
            gyro: Gyro::default(),
            accel: Accel::default(),
        }
    }
}

/// One sensor's error figures (`[imu.gyro]` in rad/s, `[imu.accel]` in m/s²; "unit" below).
macro_rules! imu_sensor {
    ($(#[$doc:meta])* $name:ident, $unit:literal, [$nd:expr, $bi:expr, $tc:expr, $rw:expr, $tb:expr, $sf:expr, $ma:expr]) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, JsonSchema)]
        #[serde(deny_unknown_fields, default)]
        pub struct $name {
            #[doc = concat!("White noise density, ", $unit, "/√Hz: the angle (velocity) random walk, the Allan deviation at τ = 1 s. A datasheet's °/√h is this in °/s/√Hz × 60; µg/√Hz × 9.80665e-6 is m/s²/√Hz.")]
            pub noise_density: f64,
            #[doc = concat!("Bias instability, ", $unit, ": the minimum of the Allan deviation (a datasheet's \"in-run bias stability\"; °/h × π/648000 is rad/s). 0: none.")]
            pub bias_instability: f64,
            /// Correlation time of the wandering bias that makes the bias instability (a
            /// first-order Gauss–Markov process), s (assumed: 30 for the gyro, 100 for the
            /// accelerometer).
            pub bias_correlation_time: f64,
            #[doc = concat!("Bias random walk (rate random walk), ", $unit, "/√s, i.e. ", $unit, " per s per √Hz (kalibr's `random_walk`): the Allan deviation's +1/2 slope, K·√(τ/3).")]
            pub random_walk: f64,
            #[doc = concat!("Turn-on bias, σ of the bias drawn at each start, ", $unit, ".")]
            pub turn_on_bias: f64,
            /// Scale factor error, σ of each axis's gain error drawn at each start (a fraction:
            /// 0.001 is 0.1%).
            pub scale_factor: f64,
            /// Axis misalignment, σ of each cross-axis coupling drawn at each start, rad.
            pub misalignment: f64,
        }

        impl $name {
            /// The figures as the error model's.
            pub fn model(&self) -> crate::inertial::Model {
                crate::inertial::Model {
                    noise_density: self.noise_density,
                    bias_instability: self.bias_instability,
                    bias_correlation_time: self.bias_correlation_time,
                    random_walk: self.random_walk,
                    turn_on_bias: self.turn_on_bias,
                    scale_factor: self.scale_factor,
                    misalignment: self.misalignment,
                }
            }
        }

        impl Default for $name {
            fn default() -> Self {
                Self {
                    noise_density: $nd,
                    bias_instability: $bi,
                    bias_correlation_time: $tc,
                    random_walk: $rw,
                    turn_on_bias: $tb,
                    scale_factor: $sf,
                    misalignment: $ma,
                }
            }
        }
    };
}

imu_sensor!(
    /// The gyroscope's errors, rad/s. Defaults: noise density 0.008 °/s/√Hz and bias
    /// instability 8 °/h (ADIS16470); assumed: correlation time 30 s, random walk 3e-6
    /// rad/s²/√Hz (the curve's minimum then a flat bottom from ~30 s to ~300 s, as a
    /// datasheet's plot shows it), turn-on bias 0.1 °/s, scale factor 0.1%, misalignment
    /// 1 mrad.
    Gyro,
    "rad/s",
    [
        0.008 * std::f64::consts::PI / 180.0,
        8.0 * std::f64::consts::PI / 648_000.0,
        30.0,
        3e-6,
        0.1 * std::f64::consts::PI / 180.0,
        0.001,
        0.001
    ]
);

imu_sensor!(
    /// The accelerometer's errors, m/s². Defaults: bias instability 13 µg (ADIS16470);
    /// assumed: noise density 100 µg/√Hz, correlation time 100 s, random walk 1e-5 m/s³/√Hz,
    /// turn-on bias 2 mg, scale factor 0.1%, misalignment 1 mrad.
    Accel,
    "m/s²",
    [
        100e-6 * 9.80665,
        13e-6 * 9.80665,
        100.0,
        1e-5,
        2e-3 * 9.80665,
        0.001,
        0.001
    ]
);

/// The planar lidar.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Lidar {
    /// Scan rate, Hz (default 10).
    pub rate: f64,
    /// Beams per scan (default 360).
    pub beams: u32,
    /// Field of view, degrees, centred on the lidar's x axis (default 360).
    pub fov_deg: f64,
    /// Returns beyond this are reported as +inf, m (default 8).
    pub max_range: f64,
    /// Returns closer than this are reported as +inf too (the sensor cannot see them), m
    /// (default 0.05).
    pub min_range: f64,
    /// Standard deviation of the Gaussian range noise, m (default 0: none).
    pub range_noise_std: f64,
    /// Range noise that grows with the range: σ(r) = `range_noise_std` + this · r, m per m
    /// (default 0: the same σ at every range).
    pub range_noise_per_m: f64,
    /// Probability that a beam's return is lost (reported as NaN), 0–1 (default 0).
    pub dropout_probability: f64,
    /// Mixed pixels: the probability that a beam at a depth discontinuity (a neighbouring beam's
    /// surface more than 0.1 m nearer or farther) returns a range between the two surfaces,
    /// uniformly, as a real lidar's spot that falls on both does (default 0: none).
    pub mixed_pixels: f64,
    /// A rotating lidar: the beams are spread over the scan period (1 / `rate`), each cast from
    /// the robot's pose at its own physics step, so a scan taken while the robot moves is
    /// skewed as a real one is (default false: every beam of a scan at one instant, as before).
    pub skew: bool,
    /// Sensor outages: [start, end] s of simulated time in which the lidar gives no scan at all
    /// (a stalled driver, a blinded sensor), e.g. `[[60.0, 75.0]]`; the odometry runs on
    /// (default none).
    pub outages: Vec<[f64; 2]>,
    /// What the robot's software believes of its lidar (`[lidar.belief]`): the data sheet's
    /// noise figures, which perception and the estimator are given, where the figures above are
    /// the true lidar's that the simulation draws from (default: the true ones).
    #[serde(skip_serializing_if = "LidarBelief::is_nominal")]
    pub belief: LidarBelief,
}

/// `[lidar.belief]`: the lidar's noise as the robot's software believes it, like the robot's
/// URDF against the true robot (`[perturbation]`). Each figure defaults to the true one, so a
/// robot knows its lidar unless the scenario says otherwise.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct LidarBelief {
    /// The range noise's standard deviation the software assumes, m (default: the true
    /// `range_noise_std`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub range_noise_std: Option<f64>,
    /// The growth of the range noise with range the software assumes, m per m (default: the
    /// true `range_noise_per_m`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub range_noise_per_m: Option<f64>,
}

impl LidarBelief {
    /// Whether the belief is the true lidar's (nothing stated).
    pub fn is_nominal(&self) -> bool {
        self == &Self::default()
    }
}

impl Lidar {
    /// The lidar as the robot's software believes it: these figures with the believed noise
    /// ([`LidarBelief`]) in place of the true one. What perception and the estimator's
    /// description are built from; the simulated lidar draws from the true figures.
    pub fn believed(&self) -> Lidar {
        Lidar {
            range_noise_std: self.belief.range_noise_std.unwrap_or(self.range_noise_std),
            range_noise_per_m: self
                .belief
                .range_noise_per_m
                .unwrap_or(self.range_noise_per_m),
            belief: LidarBelief::default(),
            ..self.clone()
        }
    }

    /// The range noise's standard deviation at range `r`, m.
    pub fn range_sigma(&self, r: f64) -> f64 {
        self.range_noise_std + self.range_noise_per_m * r
    }

    /// Whether the lidar is out at `t` s (inside one of [`Lidar::outages`]).
    pub fn out_at(&self, t: f64) -> bool {
        self.outages.iter().any(|&[a, b]| (a..b).contains(&t))
    }
}

impl Default for Lidar {
    fn default() -> Self {
        Self {
            rate: 10.0,
            beams: 360,
            fov_deg: 360.0,
            max_range: 8.0,
            min_range: 0.05,
            range_noise_std: 0.0,
            range_noise_per_m: 0.0,
            dropout_probability: 0.0,
            mixed_pixels: 0.0,
            skew: false,
            outages: Vec::new(),
            belief: LidarBelief::default(),
        }
    }
}

/// Finding marks (poles) in a scan: clusters of returns of about a pole's size.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Marks {
    /// Only poles whose centre is within this range are reported, m (default 2.5): the
    /// lecture's limited sensing range, which makes the map grow as the robot drives.
    pub max_range: f64,
    /// Radius of the poles, m (default 0.08): the detector fits a circle of this radius.
    pub radius: f64,
    /// Poles of varied radius (tree trunks): when set, the detector fits the radius too,
    /// within [`radius`, `radius_max`] m (default: unset, every pole has `radius`).
    pub radius_max: Option<f64>,
    /// Adjacent returns further apart than this belong to different clusters, m (default 0.15).
    pub cluster_gap: f64,
    /// A cluster wider than this is not a pole (a wall, say), m (default 0.3).
    pub max_width: f64,
    /// Fewest returns a cluster needs to count as a pole (default 3): fewer cannot fix both
    /// coordinates of the centre.
    pub min_points: u32,
    /// A cluster whose returns' RMS distance from the fitted circle exceeds this (plus twice
    /// the lidar's range noise) is not a pole, m (default 0.01).
    pub max_fit_residual: f64,
    /// A bearing noise floor added to the fit's own covariance, rad (default 0.001).
    pub bearing_std: f64,
    /// A range noise floor added to the fit's own covariance, m (default 0.001).
    pub range_std: f64,
    /// Smallest |cos| of a beam's incidence on the pole that the fit's weights count, 0–1
    /// (default 0.3): a return near the pole's edge moves little off the circle with range
    /// noise, so its weight grows as 1/cos², but the linear model behind that weight holds only
    /// within a few mm of the edge. Thin poles seen by three or four beams need more (the
    /// orchard's 5 cm poles: 0.5; `perception::marks`).
    pub min_incidence: f64,
    /// The spread (σ) of the poles' radii about `radius`, m (default: unset). When set, the
    /// detector reports how its fitted centre moves with the radius, and the SLAM keeps each
    /// pole's radius offset in its state (prior N(0, radius_std²)), so that a pole thicker or
    /// thinner than `radius` does not bias every sighting of it along the ray (README of 18f6fbd "The
    /// forest"). Not with `radius_max` (the detector fits the radius itself then) nor with
    /// `[slam] association = "jcbb"`.
    pub radius_std: Option<f64>,
}

impl Default for Marks {
    fn default() -> Self {
        Self {
            max_range: 2.5,
            radius: 0.08,
            radius_max: None,
            cluster_gap: 0.15,
            max_width: 0.3,
            min_points: 3,
            max_fit_residual: 0.01,
            bearing_std: 0.001,
            range_std: 0.001,
            min_incidence: 0.3,
            radius_std: None,
        }
    }
}

/// Split-and-merge line extraction (see `perception::lines`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Lines {
    /// Neighbouring returns further apart than this start a new run, m (default 0.25).
    pub range_gap: f64,
    /// A segment is split while a point lies further than this from its chord, and merged with
    /// its neighbour while their joint fit stays within it, m (default 0.06: well above the
    /// range noise, or noise alone splits walls).
    pub split_distance: f64,
    /// Fewest returns in a line (default 15).
    pub min_points: u32,
    /// Shortest line, m (default 0.8): shorter segments are too easily bent by a corner's or a
    /// door edge's returns.
    pub min_length: f64,
    /// A ρ noise floor added to the propagated covariance, m (default 0.002).
    pub rho_std: f64,
    /// An α noise floor added to the propagated covariance, rad (default 0.002).
    pub alpha_std: f64,
    /// Segments whose residuals fail a χ²(N − 2) test at this probability are dropped (bent
    /// round a corner or a door edge); 0 (default) keeps them.
    pub residual_confidence: f64,
}

impl Default for Lines {
    fn default() -> Self {
        Self {
            range_gap: 0.25,
            split_distance: 0.06,
            min_points: 15,
            min_length: 0.8,
            rho_std: 0.002,
            alpha_std: 0.002,
            residual_confidence: 0.0,
        }
    }
}

/// What the estimator does with its map (`[slam] mode`, and `run --mode`).
#[derive(
    Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default, JsonSchema, clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum SlamMode {
    /// Build the map while localizing in it.
    #[default]
    Slam,
    /// EKF localization on the true map of wall lines read from the world (the lab's baseline):
    /// no augmentation. Needs `features` to include `"lines"`.
    Localization,
}

/// A χ² association threshold for lines, given either way the literature does.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Gate {
    /// The gate's probability: the χ²₂ quantile at this confidence, 0–1 (0.99 → D² < 9.21).
    Probability(f64),
    /// The squared Mahalanobis distance D² itself, as the lab's "χ² = 0.7".
    D2(f64),
}

impl Gate {
    /// The threshold on D² = νᵀ S⁻¹ ν (for a probability: the χ² quantile with 2 degrees of
    /// freedom, the dimension of a point's or a line's innovation).
    ///
    /// ```
    /// use mjslam::scenario::Gate;
    /// assert_eq!(Gate::D2(0.7).d2(), 0.7);
    /// // χ²₂ has the closed form F⁻¹(p) = −2 ln(1 − p).
    /// assert!((Gate::Probability(0.99).d2() - 9.2103).abs() < 1e-4);
    /// ```
    pub fn d2(&self) -> f64 {
        match *self {
            Gate::D2(v) => v,
            Gate::Probability(p) => {
                use statrs::distribution::{ChiSquared, ContinuousCDF};
                ChiSquared::new(2.0)
                    .expect("2 degrees of freedom is a valid χ²")
                    .inverse_cdf(p)
            }
        }
    }
}

/// Whether the estimator is told which mark it sees.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Correspondence {
    /// Every mark is distinguishable (the lecture's "different colours"): the id comes with it.
    #[default]
    Known,
    /// No ids: the estimator associates by Mahalanobis distance.
    Unknown,
}

/// How a new feature's covariance is initialized.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum InitializationMode {
    /// From the inverse observation model's Jacobians, with cross-covariances (the lab).
    #[default]
    Jacobian,
    /// An uncorrelated block of `large_variance` (the lecture's shortcut, for comparison).
    LargeVariance,
}

/// What the EKF's prediction is made of (`[slam] motion`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default, JsonSchema)]
pub enum MotionMode {
    /// The wheel odometry's increments alone (the lab's).
    #[default]
    #[serde(rename = "encoders")]
    Encoders,
    /// The wheels for distance, the gyro for heading, its bias in the state (a scenario with
    /// an `[imu]`): see `estimator::GyroFusion`.
    #[serde(rename = "encoders+gyro")]
    EncodersGyro,
}

// The estimator's settings are the estimator's own enums (one per setting), taken as they are.
pub use crate::slam::{AssociationMethod, Linearization, Update};

/// A feature kind as a scenario file may spell it (the schema's view of [`FeatureKind`], whose
/// serde aliases schemars does not see).
#[derive(JsonSchema)]
#[serde(rename_all = "snake_case")]
#[allow(dead_code)]
enum FeatureName {
    /// Point marks (poles), seen by range and bearing.
    Points,
    /// Lines (walls), seen as (ρ, α).
    Lines,
    /// The same as `points`.
    Point,
    /// The same as `lines`.
    Line,
}

/// The EKF SLAM's settings (the `[slam]` table).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SlamSettings {
    /// `known` (default) or `unknown` data association.
    pub correspondence: Correspondence,
    /// Confidence of the χ² gate under which the nearest feature is accepted, 0–1 (default 0.99).
    pub association_confidence: f64,
    /// Confidence of the χ² gate above which an observation starts a new feature; between the
    /// two gates it is dropped as ambiguous, 0–1 (default 0.9999).
    pub new_feature_confidence: f64,
    /// Confidence of the χ² gate under which two point features (marks without ids) are fused
    /// as one landmark, their difference tested under its covariance, 0–1 (default: unset, the
    /// association gate). Up to `new_feature_confidence`: two features no further apart than a
    /// sighting must be to start a new one.
    pub duplicate_confidence: Option<f64>,
    /// Observations (the first sighting included) a feature needs before it takes part in
    /// updates (default 1: from its second sighting on; the lab uses 5).
    pub min_observations: u32,
    /// `jacobian` (default) or `large_variance`.
    pub initialization: InitializationMode,
    /// The EKF's prediction: `encoders` (default: the wheel odometry) or `encoders+gyro` (the
    /// wheels for distance, the IMU's gyro for heading with its bias estimated; needs an
    /// `[imu]`). Other estimators take the IMU's readings as they choose.
    pub motion: MotionMode,
    /// Where the Jacobians are evaluated: `standard` (default), `fej`, `oc`, or `ideal` (at
    /// the simulator's true state: the literature's reference, simulation only).
    pub linearization: Linearization,
    /// How marks are associated under unknown correspondence: `nn` (default, nearest
    /// neighbour) or `jcbb`.
    pub association: AssociationMethod,
    /// How a scan's accepted observations update the filter: `batch` (default, one update per
    /// scan) or `sequential` (one per observation, the lab's loop).
    pub update: Update,
    /// Iterations of each scan's update (default 1: the EKF). More make it an iterated EKF
    /// (Gauss–Newton on the scan's observations, relinearized at each iterate; Bell & Cathey
    /// 1993): it matters when one scan corrects the pose by much more than its linearization
    /// holds, as when a loop closes after a long stretch out of sight; with
    /// `association = "jcbb"` the joint compatibility test is relinearized the same way
    /// (`slam::jcbb::joint_d2_iterated`). With `update = "batch"` and
    /// `linearization = "standard"` only (`slam::Slam::run_batch`).
    pub iterations: u32,
    /// The variance of `large_variance` initialization, m² (default 100).
    pub large_variance: f64,
    /// `slam` (default) or `localization`.
    pub mode: SlamMode,
    /// The feature kinds used: `"points"` (marks), `"lines"` (walls), in the singular too
    /// (default `["point"]`).
    #[schemars(with = "Vec<FeatureName>")]
    pub features: Vec<FeatureKind>,
    /// Lines: a map line is associated when its D² is the smallest and below this gate; an
    /// unmatched line starts a new feature (the lab). `{ probability = 0.99 }` (default) or
    /// `{ d2 = 0.7 }`.
    pub line_gate: Gate,
    /// Lines: an unmatched line starts a new feature only when its least D² is above this gate;
    /// between the two gates it is dropped as ambiguous (default: unset, the lab's rule that
    /// every unmatched line is new).
    pub line_new_gate: Option<Gate>,
    /// Lines: associations (the first sighting included) a line needs before it takes part in
    /// updates (default 5, the lab's; 0 or 1 use every line at once).
    pub line_min_observations: u32,
    /// Features not yet confirmed that go unseen this long are dropped, s (default 1).
    pub unconfirmed_timeout: f64,
    /// Marks with ids (known correspondence): an identified sighting whose D² is above this
    /// gate is dropped as an outlier (a wrong id, a gross error) instead of updating the filter
    /// (default: unset, every identified sighting is used, as in simulation). For real data,
    /// e.g. `{ probability = 0.9999 }`.
    pub identified_gate: Option<Gate>,
}

impl Default for SlamSettings {
    fn default() -> Self {
        Self {
            correspondence: Correspondence::Known,
            association_confidence: 0.99,
            new_feature_confidence: 0.9999,
            duplicate_confidence: None,
            min_observations: 1,
            initialization: InitializationMode::Jacobian,
            motion: MotionMode::Encoders,
            linearization: Linearization::Standard,
            association: AssociationMethod::NearestNeighbour,
            update: Update::Batch,
            iterations: 1,
            large_variance: 100.0,
            mode: SlamMode::Slam,
            features: vec![FeatureKind::Point],
            line_gate: Gate::Probability(0.99),
            line_new_gate: None,
            line_min_observations: 5,
            unconfirmed_timeout: 1.0,
            identified_gate: None,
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

/// The longest mission, s (a simulated week).
pub const MAX_DURATION: f64 = 604_800.0;
/// The shortest physics step, s: time is kept in integer nanoseconds of steps.
pub const MIN_TIMESTEP: f64 = 1e-5;
/// The most beams of a scenario's lidar.
pub const MAX_BEAMS: u32 = 100_000;
/// The fastest stage rate, Hz.
pub const MAX_RATE: f64 = 1e5;
/// The slowest stage rate, Hz (one reading in 1000 s).
pub const MIN_RATE: f64 = 1e-3;
/// The largest world coordinate, m.
const MAX_COORDINATE: f64 = 1e4;

/// The checks of [`LoadedScenario::validate`]: errors that name the file and the key.
struct Check<'a> {
    path: &'a Path,
}

impl Check<'_> {
    fn invalid(&self, key: &str, expected: &str, found: String) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.path.to_owned(),
            key: key.to_owned(),
            expected: expected.to_owned(),
            found: clip(&found),
        }
    }

    /// A number in (0, max]: every quantity has a physical range, and numbers beyond it
    /// overflow the noise models (1e150 m/√m of slip squares to infinity).
    fn positive(&self, key: &str, v: f64, max: f64, unit: &str) -> Result<(), ScenarioError> {
        if v.is_finite() && v > 0.0 && v <= max {
            Ok(())
        } else {
            Err(self.invalid(
                key,
                &format!("a number in (0, {max}]{unit}"),
                format!("{:?}", v),
            ))
        }
    }

    /// A stage's rate in [[`MIN_RATE`], [`MAX_RATE`]] Hz: one whose period the nanosecond clock
    /// holds, and that fires at least once in a long mission.
    fn rate(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && (MIN_RATE..=MAX_RATE).contains(&v) {
            Ok(())
        } else {
            Err(self.invalid(
                key,
                &format!("a rate in [{MIN_RATE}, {MAX_RATE}] Hz"),
                format!("{v:?}"),
            ))
        }
    }

    /// A number in [0, max].
    fn non_negative(&self, key: &str, v: f64, max: f64, unit: &str) -> Result<(), ScenarioError> {
        if v.is_finite() && (0.0..=max).contains(&v) {
            Ok(())
        } else {
            Err(self.invalid(
                key,
                &format!("a number in [0, {max}]{unit}"),
                format!("{:?}", v),
            ))
        }
    }

    fn at_least(&self, key: &str, v: u32, min: u32) -> Result<(), ScenarioError> {
        if v >= min {
            Ok(())
        } else {
            Err(self.invalid(key, &format!("at least {min}"), v.to_string()))
        }
    }

    fn probability_open(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v > 0.0 && v < 1.0 {
            Ok(())
        } else {
            Err(self.invalid(key, "a probability in (0, 1)", format!("{:?}", v)))
        }
    }
}

impl Physics {
    fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.positive("physics.timestep", self.timestep, 0.01, " s")?;
        if self.timestep < MIN_TIMESTEP {
            return Err(c.invalid(
                "physics.timestep",
                &format!("at least {MIN_TIMESTEP} s (and at most 0.01 s: the robot's contacts need small steps)"),
                format!("{:?}", self.timestep),
            ));
        }
        Ok(())
    }
}

impl Perturbation {
    fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        for (key, v) in [
            (
                "perturbation.left_wheel_radius_scale",
                self.left_wheel_radius_scale,
            ),
            (
                "perturbation.right_wheel_radius_scale",
                self.right_wheel_radius_scale,
            ),
            ("perturbation.track_scale", self.track_scale),
        ] {
            if !(v.is_finite() && (0.5..=1.5).contains(&v)) {
                return Err(c.invalid(key, "a scale between 0.5 and 1.5", format!("{:?}", v)));
            }
        }
        Ok(())
    }
}

impl Route {
    fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        if self.waypoints.is_empty() {
            return Err(c.invalid(
                "route.waypoints",
                "at least one [x, y] waypoint",
                "none".into(),
            ));
        }
        if let Some(i) = self
            .waypoints
            .iter()
            .position(|w| w.iter().any(|v| !v.is_finite() || v.abs() > MAX_COORDINATE))
        {
            return Err(c.invalid(
                &format!("route.waypoints[{i}]"),
                &format!("coordinates within ±{MAX_COORDINATE} m"),
                format!("{:?}", self.waypoints[i]),
            ));
        }
        c.at_least("route.laps", self.laps, 1)
    }
}

impl Control {
    fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.rate("control.rate", self.rate)?;
        c.positive("control.speed", self.speed, 10.0, " m/s")?;
        c.positive("control.lookahead", self.lookahead, 100.0, " m")?;
        c.positive("control.max_turn_rate", self.max_turn_rate, 100.0, " rad/s")?;
        c.positive(
            "control.max_acceleration",
            self.max_acceleration,
            100.0,
            " m/s²",
        )?;
        c.positive("control.tolerance", self.tolerance, 100.0, " m")
    }
}

impl Encoders {
    fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.rate("encoders.rate", self.rate)?;
        c.non_negative("encoders.slip_std", self.slip_std, 1.0, " m/√m")?;
        c.non_negative(
            "encoders.tick_noise_std",
            self.tick_noise_std,
            1e4,
            " ticks",
        )?;
        c.non_negative(
            "encoders.lateral_slip_std",
            self.lateral_slip_std,
            1.0,
            " s^(3/2)",
        )
    }
}

impl Imu {
    fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.rate("imu.rate", self.rate)?;
        for (i, v) in self.position.iter().enumerate() {
            if !(v.is_finite() && v.abs() <= 10.0) {
                return Err(c.invalid(
                    &format!("imu.position[{i}]"),
                    "a number within ±10 m (on the robot)",
                    format!("{v:?}"),
                ));
            }
        }
        for (name, m) in [("gyro", self.gyro.model()), ("accel", self.accel.model())] {
            let key = |k: &str| format!("imu.{name}.{k}");
            // Bounds past any MEMS part's, and under what squares to infinity.
            c.non_negative(&key("noise_density"), m.noise_density, 10.0, "")?;
            c.non_negative(&key("bias_instability"), m.bias_instability, 10.0, "")?;
            c.positive(
                &key("bias_correlation_time"),
                m.bias_correlation_time,
                1e7,
                " s",
            )?;
            c.non_negative(&key("random_walk"), m.random_walk, 10.0, "")?;
            c.non_negative(&key("turn_on_bias"), m.turn_on_bias, 10.0, "")?;
            c.non_negative(&key("scale_factor"), m.scale_factor, 0.5, " (a fraction)")?;
            c.non_negative(&key("misalignment"), m.misalignment, 0.5, " rad")?;
            if let Some(floor) = m.floor_above_instability() {
                return Err(c.invalid(
                    &key("bias_instability"),
                    &format!(
                        "at least {floor:.3e}, the least Allan deviation that noise_density and \
                         random_walk give on their own (the bias instability is the minimum)"
                    ),
                    format!("{:?}", m.bias_instability),
                ));
            }
        }
        Ok(())
    }
}

impl Lidar {
    fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.rate("lidar.rate", self.rate)?;
        if self.beams < 2 || self.beams > MAX_BEAMS {
            return Err(c.invalid(
                "lidar.beams",
                &format!("between 2 and {MAX_BEAMS}"),
                self.beams.to_string(),
            ));
        }
        if !(self.fov_deg.is_finite() && self.fov_deg > 0.0 && self.fov_deg <= 360.0) {
            return Err(c.invalid(
                "lidar.fov_deg",
                "a field of view in (0, 360]",
                format!("{:?}", self.fov_deg),
            ));
        }
        c.positive("lidar.max_range", self.max_range, 1000.0, " m")?;
        c.non_negative("lidar.min_range", self.min_range, 1000.0, " m")?;
        if self.min_range >= self.max_range {
            return Err(c.invalid(
                "lidar.min_range",
                &format!("less than lidar.max_range ({})", self.max_range),
                format!("{:?}", self.min_range),
            ));
        }
        c.non_negative("lidar.range_noise_std", self.range_noise_std, 10.0, " m")?;
        c.non_negative(
            "lidar.range_noise_per_m",
            self.range_noise_per_m,
            1.0,
            " m per m",
        )?;
        if let Some(v) = self.belief.range_noise_std {
            c.non_negative("lidar.belief.range_noise_std", v, 10.0, " m")?;
        }
        if let Some(v) = self.belief.range_noise_per_m {
            c.non_negative("lidar.belief.range_noise_per_m", v, 1.0, " m per m")?;
        }
        if !(0.0..=1.0).contains(&self.dropout_probability) {
            return Err(c.invalid(
                "lidar.dropout_probability",
                "a probability in [0, 1]",
                format!("{:?}", self.dropout_probability),
            ));
        }
        for (i, &[a, b]) in self.outages.iter().enumerate() {
            if !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b && b <= MAX_DURATION) {
                return Err(c.invalid(
                    &format!("lidar.outages[{i}]"),
                    &format!("[start, end] s with 0 ≤ start < end ≤ {MAX_DURATION}"),
                    format!("{:?}", [a, b]),
                ));
            }
        }
        Ok(())
    }
}

impl Lines {
    fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.positive("lines.range_gap", self.range_gap, 100.0, " m")?;
        c.positive("lines.split_distance", self.split_distance, 10.0, " m")?;
        c.positive("lines.min_length", self.min_length, 1000.0, " m")?;
        // Positive: they keep every line's covariance positive definite, also from a noiseless
        // lidar's perfect fit.
        c.positive("lines.rho_std", self.rho_std, 100.0, " m")?;
        c.positive(
            "lines.alpha_std",
            self.alpha_std,
            std::f64::consts::PI,
            " rad",
        )?;
        if !(0.0..1.0).contains(&self.residual_confidence) {
            return Err(c.invalid(
                "lines.residual_confidence",
                "a probability in [0, 1)",
                format!("{:?}", self.residual_confidence),
            ));
        }
        c.at_least("lines.min_points", self.min_points, 3)
    }
}

impl Marks {
    fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.positive("marks.max_range", self.max_range, 1000.0, " m")?;
        c.positive("marks.radius", self.radius, 100.0, " m")?;
        if let Some(r) = self.radius_max {
            c.positive("marks.radius_max", r, 100.0, " m")?;
            if r < self.radius {
                return Err(c.invalid(
                    "marks.radius_max",
                    &format!("at least marks.radius ({} m)", self.radius),
                    format!("{:?}", r),
                ));
            }
        }
        c.positive("marks.cluster_gap", self.cluster_gap, 100.0, " m")?;
        c.positive("marks.max_width", self.max_width, 1000.0, " m")?;
        c.positive("marks.max_fit_residual", self.max_fit_residual, 100.0, " m")?;
        c.at_least("marks.min_points", self.min_points, 2)?;
        c.positive(
            "marks.bearing_std",
            self.bearing_std,
            std::f64::consts::PI,
            " rad",
        )?;
        c.positive("marks.range_std", self.range_std, 100.0, " m")?;
        if let Some(s) = self.radius_std {
            c.positive(
                "marks.radius_std",
                s,
                self.radius,
                " m (at most marks.radius)",
            )?;
            if self.radius_max.is_some() {
                return Err(c.invalid(
                    "marks.radius_std",
                    "unset when marks.radius_max is set (the detector fits the radius then)",
                    format!("{:?}", s),
                ));
            }
        }
        c.positive("marks.min_incidence", self.min_incidence, 1.0, "")
    }
}

impl Gate {
    fn validate(&self, c: &Check, key: &str) -> Result<(), ScenarioError> {
        match *self {
            Gate::Probability(p) => c.probability_open(&format!("{key}.probability"), p),
            Gate::D2(v) => c.positive(&format!("{key}.d2"), v, 1e12, ""),
        }
    }
}

impl SlamSettings {
    fn validate(&self, c: &Check) -> Result<(), ScenarioError> {
        c.probability_open("slam.association_confidence", self.association_confidence)?;
        c.probability_open("slam.new_feature_confidence", self.new_feature_confidence)?;
        if self.new_feature_confidence < self.association_confidence {
            return Err(c.invalid(
                "slam.new_feature_confidence",
                &format!(
                    "at least slam.association_confidence ({})",
                    self.association_confidence
                ),
                format!("{:?}", self.new_feature_confidence),
            ));
        }
        if let Some(d) = self.duplicate_confidence {
            c.probability_open("slam.duplicate_confidence", d)?;
            if d > self.new_feature_confidence {
                return Err(c.invalid(
                    "slam.duplicate_confidence",
                    &format!(
                        "at most slam.new_feature_confidence ({})",
                        self.new_feature_confidence
                    ),
                    format!("{:?}", d),
                ));
            }
        }
        c.at_least("slam.min_observations", self.min_observations, 1)?;
        if !(1..=50).contains(&self.iterations) {
            return Err(c.invalid(
                "slam.iterations",
                "a whole number in [1, 50]",
                self.iterations.to_string(),
            ));
        }
        if self.iterations > 1 && self.update != Update::Batch {
            return Err(c.invalid(
                "slam.iterations",
                "1 with update = \"sequential\" (the iterated update is the batch one)",
                self.iterations.to_string(),
            ));
        }
        if self.iterations > 1 && self.linearization != Linearization::Standard {
            return Err(c.invalid(
                "slam.iterations",
                "1 with linearization other than \"standard\" (FEJ and OC fix the Jacobians the iterations would move)",
                self.iterations.to_string(),
            ));
        }
        c.positive("slam.large_variance", self.large_variance, 1e12, " m²")?;
        c.positive(
            "slam.unconfirmed_timeout",
            self.unconfirmed_timeout,
            MAX_DURATION,
            " s",
        )?;
        self.line_gate.validate(c, "slam.line_gate")?;
        if let Some(g) = &self.line_new_gate {
            g.validate(c, "slam.line_new_gate")?;
        }
        if let Some(g) = &self.identified_gate {
            g.validate(c, "slam.identified_gate")?;
        }
        if self.features.is_empty() {
            return Err(c.invalid(
                "slam.features",
                "at least one of \"points\", \"lines\"",
                "[]".into(),
            ));
        }
        if self.mode == SlamMode::Localization && !self.features.contains(&FeatureKind::Line) {
            return Err(c.invalid(
                "slam.mode",
                "`slam` unless slam.features includes \"lines\" (localization uses the true wall lines)",
                "`localization`".into(),
            ));
        }
        Ok(())
    }
}

/// Input echoed in a message: control characters escaped (a message stays one line and cannot
/// drive the terminal), cut to 120 characters.
pub fn clip(text: &str) -> String {
    one_line(text, 120)
}

/// `text` as one line: control characters escaped, cut to `max` characters.
pub fn one_line(text: &str, max: usize) -> String {
    let mut out = String::new();
    for (n, c) in text.chars().enumerate() {
        if n == max {
            out.push_str(&format!("… ({} characters in all)", text.chars().count()));
            break;
        }
        if c.is_control() {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// Turns a toml error into one line: `file:line:col: table.key: message`.
fn parse_error(text: &str, path: &Path, e: &toml::de::Error) -> ScenarioError {
    let offset = e.span().map(|s| s.start).unwrap_or(0).min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    ScenarioError::Parse {
        path: path.to_owned(),
        line,
        column,
        key: key_at(text, line, e.message().starts_with("missing field"))
            .map(|k| format!("{}: ", clip(&k)))
            .unwrap_or_default(),
        message: clip(e.message().replace('\n', " ").trim()),
    }
}

/// The dotted key defined on `line` (1-based), prefixed by the table header above it; with
/// `table_only` (a missing field: toml points at the table that lacks it), only a header.
fn key_at(text: &str, line: usize, table_only: bool) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let this = lines.get(line.checked_sub(1)?)?.trim();
    let header = |l: &str| {
        l.strip_prefix('[')
            .map(|h| h.trim_matches(['[', ']', ' ']).to_owned())
    };
    if let Some(h) = header(this) {
        return Some(h);
    }
    if table_only {
        return None;
    }
    let key = this
        .split_once('=')
        .map(|(k, _)| k.trim().to_owned())
        .filter(|k| !k.is_empty())?;
    let table = lines[..line - 1]
        .iter()
        .rev()
        .find_map(|l| header(l.trim()));
    Some(match table {
        Some(t) => format!("{t}.{key}"),
        None => key,
    })
}
