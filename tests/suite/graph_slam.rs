//! The graph SLAM (`--estimator graph`, src/graph/slam.rs) in the closed loop, as far as issue
//! 50 has it: scan matching against a local map, keyframes in a pose graph, loop closures.

use crate::common;

use mjslam::mission::Mission;
use mjslam::run::NoSink;
use mjslam::scenario::{EstimatorKind, EstimatorSettings};

/// `office`, three seeds: the graph's ATE is at most a fifth of the odometry's on each, and the
/// grid mapped again from its final trajectory matches the walls (F1 ≥ 0.9, false free ≤ 1%).
#[test]
fn the_graph_slam_on_office_beats_the_odometry_fivefold_and_maps_the_walls() {
    for seed in 1..4 {
        let mut s = common::scenario("office.toml");
        s.scenario.seed = seed;
        s.scenario.estimator = Some(EstimatorSettings {
            kind: EstimatorKind::Graph,
            ..Default::default()
        });
        let summary = Mission::new(s).unwrap().run(&mut NoSink).unwrap();
        let rec = summary.slam.unwrap();
        let (ate, odometry) = (rec.slam_ate(), rec.odometry_ate());
        assert!(
            ate <= odometry / 5.0,
            "seed {seed}: the graph's ATE {ate:.4} m, the odometry's {odometry:.4} m"
        );
        let g = rec.grid_scores.expect("a scored grid");
        assert!(
            g.f1 >= 0.9 && g.false_free <= 0.01,
            "seed {seed}: grid F1 {:.3}, false free {:.4}",
            g.f1,
            g.false_free
        );
    }
}

/// A graph run's log replays to the recorded estimate bit for bit: the matcher, the keyframes
/// and the graph are deterministic functions of the events (office, 60 s).
#[test]
fn a_graph_run_replays_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("graph.mcap");
    let o = common::mjslam()
        .args(["run", "scenarios/office.toml", "--duration", "60"])
        .args(["--estimator", "graph", "--mcap"])
        .arg(&mcap)
        .current_dir(common::repo())
        .output()
        .unwrap();
    common::assert_ok(&o);
    let text = common::replay(&mcap, &[]);
    assert!(
        text.contains("the estimate is the recorded one, bit for bit"),
        "{text}"
    );
}
