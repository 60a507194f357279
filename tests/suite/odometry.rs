//! Odometry against the simulator's ground truth, and its covariance against Monte Carlo.

use crate::common;

use mjslam::geometry::{Pose2, wrap_angle};
use mjslam::hw::encoders::Encoders;
use mjslam::hw::odometry::Odometry;
use mjslam::msg::WheelCommand;
use mjslam::noise::rng as noise_rng;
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
            encoders: Encoders::new(&robot, &cfg, noise_rng(0, mjslam::noise::Stream::Encoders)),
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

/// An encoder reading's truth: only the wheel angles matter to the encoders.
fn wheels_at(stamp_ns: u64, wheel_angles: [f64; 2]) -> GroundTruth {
    GroundTruth {
        stamp_ns,
        pose: Pose2::default(),
        z: 0.0,
        tilt: 0.0,
        wheel_angles,
    }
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
        lateral_slip_std: 0.0,
    };
    let r = robot.left_wheel.radius;
    // An arc: the left wheel travels 0.30 m, the right 0.36 m, in one increment.
    let angles = [0.30 / r, 0.36 / r];
    let n = 20_000;
    let mut samples = Vec::with_capacity(n);
    let mut predicted = None;
    for seed in 0..n as u64 {
        let mut enc = Encoders::new(
            &robot,
            &cfg,
            noise_rng(seed, mjslam::noise::Stream::Encoders),
        );
        let mut odo = Odometry::new(&robot, &cfg, Pose2::default());
        // A random starting phase within a tick, so quantization is uniform as the model says.
        let phase = (seed as f64 * 0.618_033_988_75).fract() * std::f64::consts::TAU / 2048.0;
        odo.update(&enc.read(&wheels_at(0, [phase, phase])));
        let d = odo
            .update(&enc.read(&wheels_at(1, [phase + angles[0], phase + angles[1]])))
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

/// The physics skids sideways out of a turn, and `lateral_slip_std` covers it. The robot drives
/// a steady arc in MuJoCo (v = 0.3 m/s, ω = 1.2 rad/s, centripetal 0.36 m/s²) with noise-free
/// encoders; over windows of 0.2 s of the arc the odometry's lateral error against the truth is
/// measured, and judged against the lateral σ each model propagates: the two-wheel model alone
/// (which claims only the ticks' quantization) is far off, the one with the skid term is not.
#[test]
fn lateral_skid_in_a_turn_is_real_and_covered() {
    use nalgebra::Matrix3;
    let robot = common::robot();
    let plain = scenario::Encoders::default();
    let skid = scenario::Encoders {
        lateral_slip_std: 0.0075,
        ..plain.clone()
    };
    let mut world = World::load(
        &common::repo().join("models/worlds/office.xml"),
        &robot,
        &Perturbation::default(),
        0.002,
        Pose2::new(-5.0, -2.5, 0.0),
    )
    .unwrap();
    let mut encoders = Encoders::new(
        &robot,
        &plain,
        noise_rng(0, mjslam::noise::Stream::Encoders),
    );
    let mut models = [
        Odometry::new(&robot, &plain, Pose2::default()),
        Odometry::new(&robot, &skid, Pose2::default()),
    ];
    // Wheel speeds for v = 0.3 m/s, ω = 1.2 rad/s: (ωr ± ωl) r = 2v and (ωr − ωl) r = ω b.
    let (r, b) = (robot.left_wheel.radius, robot.track());
    let (sum, diff) = (2.0 * 0.3 / r, 1.2 * b / r);
    let cmd = WheelCommand {
        left: 0.5 * (sum - diff),
        right: 0.5 * (sum + diff),
    };
    // Per window: the true relative motion, and each model's composed motion and covariance.
    type Window = (Pose2, [(Pose2, Matrix3<f64>); 2]);
    let mut windows: Vec<Window> = Vec::new();
    let mut current: Option<Window> = None;
    for step in 0..2500u64 {
        // Ramp up over 0.5 s, then the steady arc; windows from 1.5 s on.
        let scale = (step as f64 / 250.0).min(1.0);
        world.set_command(WheelCommand {
            left: cmd.left * scale,
            right: cmd.right * scale,
        });
        if step.is_multiple_of(5) {
            let truth = world.truth();
            let ticks = encoders.read(&truth);
            let deltas = models.each_mut().map(|m| m.update(&ticks));
            if step >= 750 {
                if let (Some(c), [Some(_), Some(_)]) = (&mut current, &deltas) {
                    for (k, d) in deltas.iter().enumerate() {
                        let d = d.as_ref().unwrap();
                        let (p, cov) = &mut c.1[k];
                        let (s, co) = p.theta.sin_cos();
                        #[rustfmt::skip]
                        let j1 = Matrix3::new(
                            1.0, 0.0, -s * d.dx - co * d.dy,
                            0.0, 1.0, co * d.dx - s * d.dy,
                            0.0, 0.0, 1.0,
                        );
                        let j2 = Matrix3::new(co, -s, 0.0, s, co, 0.0, 0.0, 0.0, 1.0);
                        let q = Matrix3::from_fn(|i, j| d.covariance[i][j]);
                        *cov = j1 * *cov * j1.transpose() + j2 * q * j2.transpose();
                        *p = p.oplus(&Pose2::new(d.dx, d.dy, d.dtheta));
                    }
                }
                if (step - 750).is_multiple_of(100) {
                    if let Some((start, m)) = current.take() {
                        windows.push((start.inverse().0.oplus(&truth.pose), m));
                    }
                    current = Some((truth.pose, [(Pose2::default(), Matrix3::zeros()); 2]));
                }
            }
        }
        world.step();
    }
    assert!(windows.len() >= 8, "{} windows", windows.len());
    let mut skid_rate = 0.0;
    let mut worst = [0.0f64; 2];
    for (truth, m) in &windows {
        for (k, (p, cov)) in m.iter().enumerate() {
            // The lateral error in the window's start frame, positive into the turn.
            let e = p.y - truth.y;
            let sigma = cov[(1, 1)].sqrt();
            worst[k] = worst[k].max(e.abs() / sigma);
            if k == 0 {
                skid_rate += e / (0.2 * 0.36) / windows.len() as f64;
            }
        }
    }
    // The odometry places the robot further into the turn than it went: k = e / (a T), m/s per
    // m/s² (README of 18f6fbd "Odometry": ~6 mm/s per m/s²).
    assert!(
        (0.002..0.015).contains(&skid_rate),
        "skid {skid_rate} m/s per m/s²"
    );
    // Measured (2026-12-15): k = 5.9 mm/s per m/s²; worst |e|/σ 8.6 without, 0.38 with.
    assert!(
        worst[0] > 5.0,
        "without the skid term: worst |e|/σ {}",
        worst[0]
    );
    assert!(
        worst[1] < 2.0,
        "with the skid term: worst |e|/σ {}",
        worst[1]
    );
}

/// The odometry's heading error (what the wheels say the robot turned minus what it truly
/// turned), summed over half a second (50 readings, so the tick quantization cancels and slip
/// adds up), RMS over the windows while the robot is in the corridor's middle (|x|, |y| < 0.9
/// m), on the tour of `scenario`; and the number of readings there.
fn corridor_heading_error(scenario: &str) -> (f64, usize) {
    let s = common::scenario(scenario);
    let summary = mjslam::mission::Mission::new(s)
        .unwrap()
        .run(&mut mjslam::run::NoSink)
        .unwrap();
    let rec = summary.slam.unwrap();
    let inside = |p: &mjslam::geometry::Pose2| p.x.abs() < 0.9 && p.y.abs() < 0.9;
    let errors: Vec<f64> = (1..rec.truth.len())
        .filter(|&k| inside(&rec.truth[k - 1]) && inside(&rec.truth[k]))
        .map(|k| {
            let (t0, t1) = (rec.truth[k - 1], rec.truth[k]);
            let (o0, o1) = (rec.odometry[k - 1], rec.odometry[k]);
            mjslam::geometry::wrap_angle((o1.theta - o0.theta) - (t1.theta - t0.theta))
        })
        .collect();
    let sums: Vec<f64> = errors.chunks_exact(50).map(|w| w.iter().sum()).collect();
    let rms = (sums.iter().map(|e| e * e).sum::<f64>() / sums.len() as f64).sqrt();
    (rms, errors.len())
}

#[test]
fn on_a_polished_strip_the_wheels_really_slip() {
    // scenarios/slippery.toml is the office with friction 0.15 over the corridor's middle 2 m:
    // the same tour over the same floor area, with and without the strip.
    let (slippery, n) = corridor_heading_error("slippery.toml");
    let (office, m) = corridor_heading_error("office.toml");
    eprintln!(
        "heading error over 0.5 s in the corridor's middle: {:.2} mrad on the strip ({n} \
         readings), {:.2} mrad without it ({m})",
        1e3 * slippery,
        1e3 * office
    );
    assert!(n > 500 && m > 500, "{n}, {m} readings there");
    assert!(slippery > 2.0 * office, "{slippery:e} vs {office:e}");
}

/// How far each wheel's encoder says it rolled (its true angle change times its true radius)
/// and how far its hub truly moved along the heading, over `steps` physics steps from rest
/// with both wheels commanded at once to `speed` rad/s (no ramp: the motors' full torque), from
/// `start` in the office with the polished strip; no injected slip, all from the ground truth.
fn hard_start(start: Pose2, speed: f64, steps: usize) -> [(f64, f64); 2] {
    let robot = common::robot();
    let mut world = World::load(
        &common::repo().join("models/worlds/office_slippery.xml"),
        &robot,
        &Perturbation::default(),
        0.002,
        start,
    )
    .unwrap();
    // Settle on the wheels first.
    for _ in 0..250 {
        world.step();
    }
    let half_track = robot.track() / 2.0;
    let radius = [robot.left_wheel.radius, robot.right_wheel.radius];
    let hubs =
        |t: &GroundTruth| [half_track, -half_track].map(|y| t.pose.oplus(&Pose2::new(0.0, y, 0.0)));
    let first = world.truth();
    let mut last = first;
    let mut travel = [0.0; 2];
    world.set_command(WheelCommand {
        left: speed,
        right: speed,
    });
    for _ in 0..steps {
        world.step();
        let now = world.truth();
        let (a, b) = (hubs(&last), hubs(&now));
        for w in 0..2 {
            let (s, c) = now.pose.theta.sin_cos();
            travel[w] += (b[w].x - a[w].x) * c + (b[w].y - a[w].y) * s;
        }
        last = now;
    }
    std::array::from_fn(|w| {
        (
            (last.wheel_angles[w] - first.wheel_angles[w]) * radius[w],
            travel[w],
        )
    })
}

#[test]
fn a_hard_start_slips_on_the_strip_and_not_on_the_floor() {
    // 0.3 s from rest at the motors' full torque towards 1 m/s: on the strip (friction 0.15,
    // x in [-1, 1]) and on the office's floor (friction 1), both in the corridor heading +x.
    let strip = hard_start(Pose2::new(-0.8, 0.0, 0.0), 20.0, 150);
    let floor = hard_start(Pose2::new(-4.5, 0.0, 0.0), 20.0, 150);
    let slip = |r: &[(f64, f64); 2]| r.map(|(enc, tru)| enc - tru);
    eprintln!(
        "encoder travel - true wheel travel over a hard start: strip {:?} m (encoders {:.4}, {:.4} m), floor {:?} m (encoders {:.4}, {:.4} m)",
        slip(&strip),
        strip[0].0,
        strip[1].0,
        slip(&floor),
        floor[0].0,
        floor[1].0
    );
    for w in 0..2 {
        assert!(slip(&strip)[w] > 0.02, "strip: {:?}", slip(&strip));
        assert!(
            slip(&strip)[w] > 5.0 * slip(&floor)[w].abs(),
            "strip {:?}, floor {:?}",
            slip(&strip),
            slip(&floor)
        );
    }
}

/// The odometry alone against the truth over windows of `n` readings (disjoint, 10 ms
/// apart): each window's odometry increment (start ⊖ end of the composed deltas), its
/// covariance propagated from the deltas' own, and the NEES of its error against the true
/// increment. Returns the NEES of every window in the corridor's middle (|x|, |y| < 0.9 m at
/// both ends) and of every other one, on the tour of `scenario`.
fn odometry_window_nees(scenario: &str, n: usize) -> (Vec<f64>, Vec<f64>) {
    let s = common::scenario(scenario);
    let mut mission = mjslam::mission::Mission::new(s).unwrap();
    let mut rec = common::Recorder::default();
    mission.run(&mut rec).unwrap();
    let truth: std::collections::HashMap<u64, Pose2> =
        rec.truth.iter().map(|t| (t.stamp_ns, t.pose)).collect();
    let inside = |p: &Pose2| p.x.abs() < 0.9 && p.y.abs() < 0.9;
    let (mut middle, mut elsewhere) = (Vec::new(), Vec::new());
    for window in rec.deltas.chunks_exact(n) {
        let mut pose = Pose2::new(0.0, 0.0, 0.0);
        let mut cov = nalgebra::Matrix3::<f64>::zeros();
        for d in window {
            let (next, j1, j2) = pose.compose(&Pose2::new(d.dx, d.dy, d.dtheta));
            let q = nalgebra::Matrix3::from_fn(|r, c| d.covariance[r][c]);
            cov = j1 * cov * j1.transpose() + j2 * q * j2.transpose();
            pose = next;
        }
        let (t0, t1) = (truth[&window[0].start_ns], truth[&window[n - 1].stamp_ns]);
        let true_increment = t0.inverse().0.oplus(&t1);
        let e = nalgebra::Vector3::new(
            pose.x - true_increment.x,
            pose.y - true_increment.y,
            wrap_angle(pose.theta - true_increment.theta),
        );
        let Some(inv) = cov.try_inverse() else {
            continue;
        };
        let nees = (e.transpose() * inv * e)[0];
        if inside(&t0) && inside(&t1) {
            middle.push(nees);
        } else {
            elsewhere.push(nees);
        }
    }
    (middle, elsewhere)
}

#[test]
fn odometry_nees_over_half_a_second_on_both_floors() {
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (strip, strip_else) = odometry_window_nees("slippery.toml", 50);
    let (floor, floor_else) = odometry_window_nees("office.toml", 50);
    eprintln!(
        "odometry NEES (3 dof) over 0.5 s windows: corridor middle with the strip {:.2} ({} \
         windows), without {:.2} ({}); elsewhere {:.2} ({}) and {:.2} ({})",
        mean(&strip),
        strip.len(),
        mean(&floor),
        floor.len(),
        mean(&strip_else),
        strip_else.len(),
        mean(&floor_else),
        floor_else.len()
    );
    // The 95% band of the mean of N independent 3-dof NEES values: χ²(3N) / N.
    let upper = |n: usize| {
        use statrs::distribution::{ChiSquared, ContinuousCDF};
        ChiSquared::new(3.0 * n as f64).unwrap().inverse_cdf(0.975) / n as f64
    };
    eprintln!(
        "95% band tops: {:.2} ({} windows), {:.2} ({})",
        upper(floor.len()),
        floor.len(),
        upper(floor_else.len()),
        floor_else.len()
    );
    assert!(floor.len() > 20 && strip.len() > 20);
    // On the office's floor the model covers the odometry's error (not overconfident: a mean
    // NEES above the band's top would say so), in the corridor's middle and elsewhere.
    assert!(mean(&floor) < upper(floor.len()), "{}", mean(&floor));
    assert!(
        mean(&floor_else) < upper(floor_else.len()),
        "{}",
        mean(&floor_else)
    );
    // On the strip it does not: the slip is in the physics, not in the covariance.
    assert!(
        mean(&strip) > 2.0 * upper(strip.len()),
        "strip: {} vs band top {}",
        mean(&strip),
        upper(strip.len())
    );
}

#[test]
fn the_read_out_error_over_a_scan_interval_is_one_increments_not_ten() {
    // Quantization and read-out noise, no slip: the robot drives an arc in 10 readings (one
    // scan interval at 100 Hz / 10 Hz), each wheel from a random phase within a tick. The
    // motion summed over the 10 increments is off by the first and last readings' errors only:
    // its sampled covariance against the model's summed over the 10 increments, with the
    // read-out spread over 10 readings (`with_readings_per_update(10)`) and without (each
    // increment's taken as its own: 10 times too much).
    let robot = common::robot();
    let cfg = scenario::Encoders {
        rate: 100.0,
        slip_std: 0.0,
        tick_noise_std: 0.3,
        lateral_slip_std: 0.0,
    };
    let r = robot.left_wheel.radius;
    let step = [0.004 / r, 0.005 / r];
    let summed = |odo: &mut Odometry, enc: &mut Encoders, phase: [f64; 2]| {
        odo.update(&enc.read(&wheels_at(0, phase)));
        let mut pose = Pose2::default();
        let mut cov = nalgebra::Matrix3::<f64>::zeros();
        for k in 1..=10u64 {
            let a = [0, 1].map(|w| phase[w] + k as f64 * step[w]);
            let d = odo.update(&enc.read(&wheels_at(k, a))).unwrap();
            let (next, j1, j2) = pose.compose(&Pose2::new(d.dx, d.dy, d.dtheta));
            let q = nalgebra::Matrix3::from_fn(|i, j| d.covariance[i][j]);
            cov = j1 * cov * j1.transpose() + j2 * q * j2.transpose();
            pose = next;
        }
        (pose, cov)
    };
    let n = 20_000;
    let (mut samples, mut spread, mut own) = (Vec::with_capacity(n), None, None);
    for seed in 0..n as u64 {
        let tick = std::f64::consts::TAU / 2048.0;
        let phase = [
            (seed as f64 * 0.618_033_988_75).fract() * tick,
            (seed as f64 * 0.414_213_562_37).fract() * tick,
        ];
        let mut enc = Encoders::new(
            &robot,
            &cfg,
            noise_rng(seed, mjslam::noise::Stream::Encoders),
        );
        let mut odo = Odometry::new(&robot, &cfg, Pose2::default()).with_readings_per_update(10);
        let (pose, cov) = summed(&mut odo, &mut enc, phase);
        spread.get_or_insert(cov);
        samples.push([pose.x, pose.y, pose.theta]);
        if own.is_none() {
            let mut enc = Encoders::new(
                &robot,
                &cfg,
                noise_rng(seed, mjslam::noise::Stream::Encoders),
            );
            let mut odo = Odometry::new(&robot, &cfg, Pose2::default());
            own = Some(summed(&mut odo, &mut enc, phase).1);
        }
    }
    let (spread, own) = (spread.unwrap(), own.unwrap());
    // Along the path (x) and the heading (θ): y is second order for an arc this short.
    for i in [0, 2] {
        let mean = samples.iter().map(|s| s[i]).sum::<f64>() / n as f64;
        let var = samples.iter().map(|s| (s[i] - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let ratio = var / spread[(i, i)];
        eprintln!(
            "axis {i}: sampled {var:e}, spread over 10 readings {:e} (ratio {ratio:.3}), each its own {:e}",
            spread[(i, i)],
            own[(i, i)]
        );
        assert!((0.85..1.15).contains(&ratio), "axis {i}: ratio {ratio}");
        assert!((own[(i, i)] / var - 10.0).abs() < 1.5, "axis {i}");
    }
}
