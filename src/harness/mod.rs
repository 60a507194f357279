//! The harness: the bench an estimator sits on in a run. It builds the estimator a scenario
//! names (the EKF, FastSLAM, dead reckoning, a process) or takes yours
//! ([`Harness::custom`]), feeds it through one path, scores its outputs against the truth and
//! times its steps.
//!
//! - `feed.rs`: [`Harness`] (feeding, scoring, timing, the record) and [`describe`] (what the
//!   estimator is told);
//! - `builtin.rs`: the built-in estimators behind the seam, and the filter's parameters from
//!   the `[slam]` table;
//! - `gyro.rs`: the gyro's fusion into the EKF's prediction;
//! - `grid.rs`: the occupancy grid the estimate implies (the raw scans mapped from its poses),
//!   scored against the world's true grid.

mod builtin;
mod feed;
mod grid;
mod gyro;

pub use feed::{FeedError, Harness, describe};
internal! {
/// For the tests and benchmarks: the filter's parameters from a `[slam]` table.
#[cfg_attr(not(feature = "internals"), allow(unused_imports))]
pub use builtin::params;
}
