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

mod check;
mod error;
mod estimator;
mod file;
mod perception;
mod sensors;
mod slam_settings;

/// `[grid]`, the grid mapper's own settings, taken as they are.
pub use crate::grid::GridSettings;
pub use check::*;
pub use error::*;
pub use estimator::*;
pub use file::*;
pub use perception::*;
pub use sensors::*;
pub use slam_settings::*;
