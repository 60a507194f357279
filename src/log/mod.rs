//! Run logs: MCAP ([`mcap`]) for Foxglove and for replay (`replay::mcap` reads it), a ROS 2
//! bag ([`ros2`]), rerun recordings ([`rrd`]).
//!
//! Every format is a [`crate::run::Sink`]; [`crate::run::Tee`] hands each message to all the
//! enabled ones, so a run without `--mcap` / `--rrd` pays nothing. The CLI runs each file
//! sink on a thread of its own ([`background::Background`]), beside the simulation.

pub mod background;
pub mod mcap;
mod outputs;
pub mod proto;
pub mod ros2;
pub mod rrd;

pub use outputs::*;
