//! mjslam: a MuJoCo testbed for EKF SLAM.
//!
//! A differential-drive robot ([`robot`]) drives through a MuJoCo world ([`sim`]); a simulated
//! hardware layer ([`hw`]) turns the physics into the messages a real robot gives ([`msg`]);
//! [`mission`] runs the loop a [`scenario`] describes.

pub mod control;
pub mod estimator;
pub mod eval;
pub mod geometry;
pub mod hw;
pub mod log;
pub mod mission;
pub mod msg;
pub mod plot;
pub mod robot;
pub mod scenario;
pub mod sim;
pub mod slam;
