//! Wheel encoders: true wheel angles → quantized tick counts, with optional slip and read-out
//! noise from a seeded generator.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::msg::WheelTicks;
use crate::robot::RobotDescription;
use crate::scenario;
use crate::truth::GroundTruth;

/// 2⁶⁴, the span of a tick counter.
const TWO_POW_64: f64 = 18_446_744_073_709_551_616.0;

pub struct Encoders {
    ticks_per_revolution: [f64; 2],
    radius: [f64; 2],
    slip_std: f64,
    tick_noise_std: f64,
    rng: ChaCha8Rng,
    /// Accumulated slip of each wheel as an angle, rad.
    slip: [f64; 2],
    last_angles: Option<[f64; 2]>,
}

impl Encoders {
    pub fn new(robot: &RobotDescription, cfg: &scenario::Encoders, rng: ChaCha8Rng) -> Self {
        Self {
            ticks_per_revolution: [
                robot.left_wheel.ticks_per_revolution as f64,
                robot.right_wheel.ticks_per_revolution as f64,
            ],
            radius: [robot.left_wheel.radius, robot.right_wheel.radius],
            slip_std: cfg.slip_std,
            tick_noise_std: cfg.tick_noise_std,
            rng,
            slip: [0.0; 2],
            last_angles: None,
        }
    }

    /// Reads both encoders at the instant of `truth`.
    pub fn read(&mut self, truth: &GroundTruth) -> WheelTicks {
        let angles = truth.wheel_angles;
        let last = self.last_angles.replace(angles).unwrap_or(angles);
        let mut ticks = [0i64; 2];
        for i in 0..2 {
            // Slip: a random walk in travelled distance whose variance grows with |distance|.
            let travelled = ((angles[i] - last[i]) * self.radius[i]).abs();
            let n: f64 = self.rng.sample(StandardNormal);
            self.slip[i] += self.slip_std * travelled.sqrt() * n / self.radius[i];
            let read_noise: f64 = self.rng.sample(StandardNormal);
            let revolutions = (angles[i] + self.slip[i]) / std::f64::consts::TAU;
            // A 64-bit counter wraps (as `rem_euclid` over 2⁶⁴ does); within the URDF's and
            // the scenario's ranges it would take centuries to.
            let count = (revolutions * self.ticks_per_revolution[i]
                + self.tick_noise_std * read_noise)
                .floor();
            ticks[i] = if count.abs() < 0.5 * TWO_POW_64 {
                count as i64
            } else {
                count.rem_euclid(TWO_POW_64) as u64 as i64
            };
        }
        WheelTicks {
            stamp_ns: truth.stamp_ns,
            left: ticks[0],
            right: ticks[1],
        }
    }
}
