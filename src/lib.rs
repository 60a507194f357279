//! mjslam: a MuJoCo testbed for EKF SLAM.
//!
//! A differential-drive robot (`robot`) drives through a MuJoCo world (`sim`); a simulated
//! hardware layer (`hw`) turns the physics into the messages a real robot gives ([`msg`]);
//! `perception` finds marks and lines in the scans (its `perception::front` end is every
//! route's); an estimator behind the [`seam`] (the EKF SLAM, `slam`, FastSLAM, dead reckoning, yours in
//! Rust, or one in a child process speaking the [`protocol`], [`process`])
//! estimates pose and map from those messages alone, fed and scored by the [`harness`]; [`mission`] runs the loop a [`scenario`] describes, handing everything to
//! the [`run`]'s sinks ([`log`]: MCAP, rerun); [`replay`] feeds the estimator from a recording
//! instead ([`source`]: a ROS 2 bag, a dataset; or an mjslam MCAP log); [`eval`] scores a run's
//! [`run::Record`] against the simulator's [`truth`]; [`outputs`] writes a run's files.
//! `docs/src/architecture.md` draws the modules and what each may use. The inner parts (`robot`,
//! `sim`, `hw`, `perception`, `slam`, `control`, `plot`) are private to the crate (public only
//! to its own tests, through the `internals` feature): they are no API.
//!
//! A mission from Rust: the first seconds of the two_rows route, its ATE printed (needs
//! MuJoCo, as the tests do; run from the repository's root):
//!
//! ```
//! use mjslam::{LoadedScenario, Mission, NoSink};
//! let mut scenario = LoadedScenario::load("scenarios/two_rows.toml".as_ref())?;
//! scenario.scenario.duration = 5.0;
//! let summary = Mission::new(scenario)?.run(&mut NoSink)?;
//! let record = summary.slam.as_ref().expect("two_rows has a [slam] table");
//! println!("SLAM ATE {:.3} m, odometry {:.3} m", record.slam_ate(), record.odometry_ate());
//! assert!(record.slam_ate() < 0.05, "{} m", record.slam_ate());
//! # Ok::<(), anyhow::Error>(())
//! ```

#![warn(missing_docs)]

/// An item public to the crate's own tests and benchmarks (the `internals` feature, which only
/// the crate's dev-dependency on itself turns on), private to the crate otherwise.
macro_rules! internal {
    ($(#[$meta:meta])* pub $($item:tt)*) => {
        #[cfg(feature = "internals")]
        $(#[$meta])*
        #[doc(hidden)]
        pub $($item)*
        #[cfg(not(feature = "internals"))]
        $(#[$meta])*
        pub(crate) $($item)*
    };
}

// The library's surface: what a user of the testbed needs to load a scenario, run a mission or
// a replay, receive its messages (`run::Sink`), and score and write the results.
pub mod estimate;
pub mod eval;
pub mod geometry;
pub mod grid;
pub mod harness;
pub mod inertial;
pub mod log;
pub mod mission;
pub mod msg;
pub mod outputs;
pub mod process;
pub mod protocol;
pub mod replay;
pub mod run;
pub mod scenario;
pub mod seam;
pub mod source;
pub mod truth;

// The testbed's inner parts, private to the crate. The tests and benchmarks check them one by
// one (Jacobians against finite differences, the physics, the extractors), through the
// `internals` feature: they are no API and change without notice.
internal! { pub mod control; }
internal! { pub mod graph; }
internal! { pub mod hw; }
internal! { pub mod noise; }
internal! { pub mod perception; }
internal! { pub mod plot; }
internal! { pub mod robot; }
internal! { pub mod sim; }
internal! { pub mod slam; }

pub use estimate::Step;
pub use geometry::{FeatureKind, Pose2};
pub use harness::Harness;
pub use mission::Mission;
pub use run::{NoSink, Record, RunEnd, RunStart, Sink, Summary, Tee};
pub use scenario::{LoadedScenario, Scenario};
pub use seam::Estimator;
pub use truth::{GroundTruth, ObservationTruth, TrueMap};
