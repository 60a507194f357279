//! Odometry against the simulator's ground truth, and its covariance against Monte Carlo.

mod common;

use mjslam::geometry::{Pose2, wrap_angle};
use mjslam::hw::encoders::Encoders;
use mjslam::hw::noise_rng;
use mjslam::hw::odometry::Odometry;
use mjslam::msg::WheelCommand;
use mjslam::scenario::{self, Perturbation};
use mjslam::sim::World;
use mjslam::truth::GroundTruth;

const START: Pose2 = Pose2::new(-5.0, 0.0, 0.3);

struct Rig {
    world: World,
    encoders: Encoders,
    odometry: Odometry,
}

impl Rig {
    fn new() -> Self {
        let robot = common::robot();
        let cfg = scenario::Encoders::default();
        assert_eq!(
            (cfg.slip_std, cfg.tick_noise_std),
            (0.0, 0.0),
            "defaults are noise-free"
        );
        let world = World::load(
            &common::repo().join("models/worlds/office.xml"),
            &robot,
            &Perturbation::default(),
            0.002,
            START,
        )
        .unwrap();
        Self {
            world,
            encoders: Encoders::new(&robot, &cfg, noise_rng(0, 1)),
            odometry: Odometry::new(&robot, &cfg, START),
        }
    }

    /// Steps with `cmd` (ramped up and down over half a second, as a motion controller
    /// would) until `stop` says so, reading encoders every 5 steps (100 Hz), then holds the
    /// wheels still for a second to settle.
    fn drive(&mut self, cmd: WheelCommand, mut stop: impl FnMut(&GroundTruth) -> bool) {
        const RAMP: f64 = 250.0; // steps
        let mut step = 0u64;
        let mut stopped_at = None;
        loop {
            if step.is_multiple_of(5) {
                let truth = self.world.truth();
                let ticks = self.encoders.read(&truth);
                self.odometry.update(&ticks);
                if stopped_at.is_none() && stop(&truth) {
                    stopped_at = Some(step);
                }
                if stopped_at.is_some_and(|s| step >= s + 750) {
                    return;
                }
            }
            let scale = match stopped_at {
                None => (step as f64 / RAMP).min(1.0),
                Some(s) => (1.0 - (step - s) as f64 / RAMP).max(0.0),
            };
            self.world.set_command(WheelCommand {
                left: cmd.left * scale,
                right: cmd.right * scale,
            });
            self.world.step();
            step += 1;
            assert!(step < 100_000, "the manoeuvre did not finish");
        }
    }
}

#[test]
fn straight_two_metres() {
    let mut rig = Rig::new();
    rig.drive(
        WheelCommand {
            left: 5.0,
            right: 5.0,
        },
        |t| t.pose.distance(&START) >= 2.0,
    );
    let truth = rig.world.truth().pose;
    let odo = rig.odometry.pose();
    let driven = truth.distance(&START);
    assert!(driven > 1.99, "drove {driven} m");
    let err = odo.distance(&truth);
    assert!(
        err <= 0.01 * driven,
        "position error {err} m over {driven} m"
    );
    let heading = wrap_angle(odo.theta - truth.theta).abs();
    assert!(
        heading <= 1f64.to_radians(),
        "heading error {}°",
        heading.to_degrees()
    );
}

#[test]
fn turn_in_place_full_circle() {
    let mut rig = Rig::new();
    let mut turned = 0.0;
    let mut last = START.theta;
    rig.drive(
        WheelCommand {
            left: -4.0,
            right: 4.0,
        },
        |t| {
            turned += wrap_angle(t.pose.theta - last);
            last = t.pose.theta;
            turned >= std::f64::consts::TAU
        },
    );
    let truth = rig.world.truth().pose;
    let odo = rig.odometry.pose();
    let heading = wrap_angle(odo.theta - truth.theta).abs();
    assert!(
        heading <= 1f64.to_radians(),
        "heading error {}°",
        heading.to_degrees()
    );
    // Turning in place drives no distance; allow 1% of the wheels' path (π·track).
    let wheel_path = std::f64::consts::PI * common::robot().track();
    let err = odo.distance(&truth);
    assert!(err <= 0.01 * wheel_path, "position error {err} m");
}

/// The covariance the odometry predicts for a noisy increment matches the spread of the
/// increments the noisy encoders actually give, over many independent draws.
#[test]
fn odometry_covariance_matches_monte_carlo() {
    let robot = common::robot();
    let cfg = scenario::Encoders {
        rate: 100.0,
        slip_std: 0.01,
        tick_noise_std: 0.3,
    };
    let r = robot.left_wheel.radius;
    // An arc: the left wheel travels 0.30 m, the right 0.36 m, in one increment.
    let angles = [0.30 / r, 0.36 / r];
    let truth = |stamp_ns, a: [f64; 2]| GroundTruth {
        stamp_ns,
        pose: Pose2::default(),
        z: 0.0,
        tilt: 0.0,
        wheel_angles: a,
    };
    let n = 20_000;
    let mut samples = Vec::with_capacity(n);
    let mut predicted = None;
    for seed in 0..n as u64 {
        let mut enc = Encoders::new(&robot, &cfg, noise_rng(seed, 1));
        let mut odo = Odometry::new(&robot, &cfg, Pose2::default());
        // A random starting phase within a tick, so quantization is uniform as the model says.
        let phase = (seed as f64 * 0.618_033_988_75).fract() * std::f64::consts::TAU / 2048.0;
        odo.update(&enc.read(&truth(0, [phase, phase])));
        let d = odo
            .update(&enc.read(&truth(1, [phase + angles[0], phase + angles[1]])))
            .expect("second reading gives a delta");
        predicted.get_or_insert(d.covariance);
        samples.push([d.dx, d.dy, d.dtheta]);
    }
    let mean: Vec<f64> = (0..3)
        .map(|i| samples.iter().map(|s| s[i]).sum::<f64>() / n as f64)
        .collect();
    let predicted = predicted.unwrap();
    for i in 0..3 {
        let var = samples
            .iter()
            .map(|s| (s[i] - mean[i]).powi(2))
            .sum::<f64>()
            / (n - 1) as f64;
        let ratio = var / predicted[i][i];
        assert!(
            (0.9..1.1).contains(&ratio),
            "axis {i}: empirical {var:e}, predicted {:e}",
            predicted[i][i]
        );
    }
}
