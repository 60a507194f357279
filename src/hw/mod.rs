//! The simulated hardware: what a real robot's drivers would give. Encoders and the lidar read
//! the simulator's truth and add seeded noise; odometry turns ticks into motion increments with
//! covariance. Everything downstream of here sees only [`crate::msg`] messages.

pub mod encoders;
pub mod imu;
pub mod lidar;
pub mod odometry;
