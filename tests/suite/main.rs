//! The integration tests, one crate (one build, one link) with a module per subject; `cargo
//! test --test suite MODULE::` runs one module's tests (e.g. `cargo test --test suite docs::`).
//! `tests/memory.rs` stays a binary of its own: it measures its own process's memory.

#[path = "../common/mod.rs"]
mod common;

mod architecture;
mod association_score;
mod bad_input;
mod cli_errors;
mod cli_outputs;
mod consistency;
mod dataset;
mod determinism;
mod docs;
mod ekf_covariance;
mod estimators;
mod eval;
mod export_mjcf;
mod fastslam;
mod forest;
mod fuzz;
mod graph_slam;
mod grids;
mod gtsam;
mod imu;
mod jacobians;
mod lidar;
mod lines;
mod logs;
mod odometry;
mod paired;
mod people;
mod pose_graph;
mod process;
mod realistic;
mod robot_model;
mod ros2;
mod scan_matching;
mod schemas;
mod skew;
mod slam_office;
mod slam_two_rows;
mod stability;
mod tum_score;
