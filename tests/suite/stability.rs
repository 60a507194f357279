//! Ten simulated minutes of the office route: no NaN, no MuJoCo warning, no tilt over 2°.

use crate::common;

use mjslam::mission::Mission;
use mjslam::scenario::PoseSource;

#[test]
fn ten_minutes_of_office_route() {
    let mut s = common::scenario("office.toml");
    s.scenario.duration = 600.0;
    s.scenario.route.laps = 100;
    // Steer by the truth so the robot stays on the route for the whole ten minutes (this
    // tests the physics, not the odometry).
    s.scenario.control.steer_by = PoseSource::GroundTruth;
    let mut mission = Mission::new(s).unwrap();
    let mut rec = common::Recorder::default();
    let summary = mission.run(&mut rec).expect("the physics does not diverge");
    assert!(
        summary.end.sim_time >= 600.0,
        "stopped at {} s",
        summary.end.sim_time
    );
    assert!(
        summary.end.warnings.is_empty(),
        "MuJoCo warnings: {:?}",
        summary.end.warnings
    );
    assert!(
        summary.end.max_tilt < 2f64.to_radians(),
        "tilt {}°",
        summary.end.max_tilt.to_degrees()
    );
    // It drove, and turned: several laps of a route with 90° and 180° turns.
    assert!(
        summary.end.distance > 120.0,
        "drove only {} m",
        summary.end.distance
    );
    assert!(
        summary.end.waypoints_reached >= 30,
        "{} waypoints",
        summary.end.waypoints_reached
    );
    assert!(
        rec.truth
            .iter()
            .all(|t| t.pose.x.is_finite() && t.z.abs() < 0.1)
    );
}
