//! The third family: lidar SLAM as lidar robots run it. A correlative scan matcher against a
//! local map of recent scans ([`matcher`]); keyframes in an SE(2) pose graph solved by
//! Levenberg–Marquardt on its sparse normal equations ([`pose_graph`]).

// Until `--estimator graph` (issue 50) uses them, the binary does not: only the tests do.
#![cfg_attr(not(feature = "internals"), allow(dead_code))]

pub mod matcher;
pub mod pose_graph;
pub mod slam;
