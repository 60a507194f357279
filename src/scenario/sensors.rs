//! `[encoders]`, `[imu]` and `[lidar]`: the simulated sensors' true figures, and what the robot
//! believes of its lidar (`[lidar.belief]`).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Wheel encoders. The odometry's covariance model uses the same numbers (the sensor's data
/// sheet), so the estimator's belief is honest about the random part of the error; the
/// perturbation (`[perturbation]`) is the part it does not know.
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
