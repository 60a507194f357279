//! The simulated robot (generated MJCF, compiled by MuJoCo) agrees with the URDF.

use crate::common;

use mjslam::geometry::Pose2;
use mjslam::scenario::Perturbation;
use mjslam::sim::{World, mjcf};
use mujoco_rs::prelude::*;

fn world(p: &Perturbation) -> World {
    let robot = common::robot();
    World::load(
        &common::repo().join("models/worlds/office.xml"),
        &robot,
        p,
        0.002,
        Pose2::new(-5.0, 0.0, 0.0),
    )
    .expect("office loads")
}

fn body(w: &World, name: &str) -> usize {
    w.model()
        .name_to_id(MjtObjBase::mjOBJ_BODY, name)
        .unwrap_or_else(|| panic!("body {name}"))
}

fn geom(w: &World, name: &str) -> usize {
    w.model()
        .name_to_id(MjtObjBase::mjOBJ_GEOM, name)
        .unwrap_or_else(|| panic!("geom {name}"))
}

#[test]
fn unperturbed_mjcf_matches_urdf() {
    let robot = common::robot();
    let w = world(&Perturbation::default());
    let m = w.model();
    let close = |a: f64, b: f64, what: &str| assert!((a - b).abs() < 1e-12, "{what}: {a} vs {b}");

    let left = body(&w, "left_wheel");
    let right = body(&w, "right_wheel");
    close(
        m.body_pos()[left][1] - m.body_pos()[right][1],
        robot.track(),
        "track",
    );
    close(
        m.geom_size()[geom(&w, "left_wheel_tire")][0],
        robot.left_wheel.radius,
        "left radius",
    );
    close(
        m.geom_size()[geom(&w, "right_wheel_tire")][0],
        robot.right_wheel.radius,
        "right radius",
    );
    close(
        m.body_mass()[left],
        robot.left_wheel.inertial.mass,
        "left wheel mass",
    );
    let lidar = body(&w, "lidar");
    for i in 0..3 {
        close(
            m.body_pos()[lidar][i],
            robot.lidar_position[i],
            "lidar mount",
        );
        close(
            m.body_pos()[left][i],
            robot.left_wheel.position[i],
            "left wheel position",
        );
    }
    close(
        m.body_mass()[body(&w, mjcf::BASE_BODY)],
        robot.chassis_inertial.mass,
        "chassis mass",
    );
    let urdf_mass = robot.chassis_inertial.mass
        + robot.left_wheel.inertial.mass
        + robot.right_wheel.inertial.mass
        + robot.lidar_inertial.mass
        + robot.casters.iter().map(|c| c.inertial.mass).sum::<f64>();
    let base = body(&w, mjcf::BASE_BODY);
    let robot_mass: f64 = (0..m.body_mass().len())
        .filter(|&b| m.body_rootid()[b] as usize == base)
        .map(|b| m.body_mass()[b])
        .sum();
    close(robot_mass, urdf_mass, "total mass");
    for (k, v) in robot.chassis_inertial.diag_inertia.iter().enumerate() {
        close(m.body_inertia()[base][k], *v, "chassis inertia");
    }
}

#[test]
fn perturbation_scales_true_radii_and_track() {
    let robot = common::robot();
    let p = Perturbation {
        left_wheel_radius_scale: 1.005,
        right_wheel_radius_scale: 0.998,
        track_scale: 1.02,
    };
    let w = world(&p);
    let m = w.model();
    let left_r = m.geom_size()[geom(&w, "left_wheel_tire")][0];
    let right_r = m.geom_size()[geom(&w, "right_wheel_tire")][0];
    assert!((left_r / robot.left_wheel.radius - 1.005).abs() < 1e-12);
    assert!((right_r / robot.right_wheel.radius - 0.998).abs() < 1e-12);
    let track = m.body_pos()[body(&w, "left_wheel")][1] - m.body_pos()[body(&w, "right_wheel")][1];
    assert!((track / robot.track() - 1.02).abs() < 1e-12);
}
