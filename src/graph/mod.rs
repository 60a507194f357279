//! The third family: lidar SLAM as lidar robots run it. A correlative scan matcher against a
//! local map of recent scans ([`matcher`]); keyframes in an SE(2) pose graph (to come).

pub mod matcher;
