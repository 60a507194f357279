//! The simulated IMU (`[imu]`, src/hw/imu.rs): its errors are the datasheet's, as an IMU's
//! characterization measures them (IEEE Std 952: the Allan deviation of a long static
//! recording), and the sensor MuJoCo realises on the robot reads the robot's true motion.

use crate::common;

use mjslam::hw::imu::Imu;
use mjslam::noise::rng as noise_rng;
use mjslam::scenario;

/// Readings per second of the recordings below: the default `[imu]`'s.
const RATE: f64 = 250.0;

/// `n` static readings (at rest, level: no rotation, +g up) of the default IMU, seeded `seed`.
fn static_recording(cfg: &scenario::Imu, seed: u64, n: usize) -> (Vec<f64>, Vec<f64>) {
    assert_eq!(cfg.rate, RATE);
    let mut imu = Imu::new(cfg, noise_rng(seed, mjslam::noise::Stream::Imu));
    let mut gyro_z = Vec::with_capacity(n);
    let mut accel_x = Vec::with_capacity(n);
    for k in 0..n {
        let r = imu.read(
            (k as f64 * 1e9 / RATE) as u64,
            [0.0; 3],
            [0.0, 0.0, 9.80665],
        );
        gyro_z.push(r.angular_velocity[2]);
        accel_x.push(r.linear_acceleration[0]);
    }
    (gyro_z, accel_x)
}

/// The overlapping Allan deviation of rate samples at `RATE`, as (τ s, σ_A) for every τ of
/// the 1-2-…-9 × 10ᵏ series up to a twentieth of the recording (at least 20 clusters).
fn allan(samples: &[f64]) -> Vec<(f64, f64)> {
    let max_tau = samples.len() / 20;
    let mut a = allan::Allan::builder()
        .style(allan::Style::DecadeDeci)
        .max_tau(max_tau)
        .data_type(allan::DataType::Frequency)
        .build_allan();
    for &s in samples {
        a.record(s);
    }
    a.iter()
        .filter_map(|t| Some((t.tau() as f64 / RATE, t.deviation()?)))
        .collect()
}

/// Four hours at 250 Hz: the angle (velocity) random walk read at τ = 1 s and the bias
/// instability read at the curve's floor are the configured figures, the ADIS16470's by
/// default. As IEEE Std 952 reads them: the noise density off the −1/2 slope at τ = 1 s
/// (`σ_A(τ)·√τ` at the axis's τ nearest 1 s, 0.8 s); the bias instability at the floor (the
/// axis's τ nearest the model's minimum, 200 s: the least point of the measured curve is
/// biased low, −16% on this recording). Tolerances: 5% at 1 s (~1% scatter: 18 000
/// clusters), 15% at the floor (~72 clusters of 200 s: ~7% scatter); measured +0.1%/−4.8%
/// (gyro z) and +0.9%/−2.0% (accel x), as `cargo run --release --example imu_allan -- 4`
/// prints them.
#[test]
fn a_four_hour_static_recording_shows_the_datasheets_figures_in_its_allan_deviation() {
    let cfg = scenario::Imu::default();
    let (gyro_z, accel_x) = static_recording(&cfg, 1, (4.0 * 3600.0 * RATE) as usize);
    for (name, samples, model) in [
        ("gyro z", &gyro_z, cfg.gyro.model()),
        ("accel x", &accel_x, cfg.accel.model()),
    ] {
        let curve = allan(samples);
        let nearest = |tau: f64| {
            curve
                .iter()
                .copied()
                .min_by(|a, b| (a.0 / tau).ln().abs().total_cmp(&(b.0 / tau).ln().abs()))
                .unwrap()
        };
        let (t1, s1) = nearest(1.0);
        let n = s1 * t1.sqrt();
        let rel = n / model.noise_density - 1.0;
        assert!(
            rel.abs() < 0.05,
            "{name}: N = σ_A({t1} s)·√τ = {n:.4e}, the noise density is {:.4e} ({:+.1}%)",
            model.noise_density,
            100.0 * rel
        );
        // The model's minimum is where the figure says (its Gauss–Markov σ is solved for it).
        let (model_tau, model_least) = model.allan_minimum();
        assert!(
            (model_least / model.bias_instability - 1.0).abs() < 1e-6,
            "{name}: {model_least} at {model_tau}"
        );
        let (tf, floor) = nearest(model_tau);
        let rel = floor / model.bias_instability - 1.0;
        assert!(
            rel.abs() < 0.15,
            "{name}: the Allan deviation at its floor (τ = {tf} s) is {floor:.4e}, the bias \
             instability {:.4e} ({:+.1}%)",
            model.bias_instability,
            100.0 * rel
        );
    }
}

/// The bias random walk's variance grows linearly with time: over 400 independent IMUs with
/// only that error, the variance of the gyro's z reading after t is K²·t, inside the χ² band
/// of the sample variance (399 degrees of freedom, 99%) at each of five times.
#[test]
fn the_bias_random_walks_variance_grows_linearly_with_time() {
    let mut cfg = scenario::Imu::default();
    let k = 1e-4; // rad/s per √s
    cfg.gyro = scenario::Gyro {
        noise_density: 0.0,
        bias_instability: 0.0,
        random_walk: k,
        turn_on_bias: 0.0,
        scale_factor: 0.0,
        misalignment: 0.0,
        ..cfg.gyro
    };
    let runs = 400;
    let checkpoints = [1.0, 10.0, 30.0, 60.0, 120.0];
    let last = (checkpoints[checkpoints.len() - 1] * RATE) as usize;
    let mut at: Vec<Vec<f64>> = vec![Vec::with_capacity(runs); checkpoints.len()];
    for seed in 0..runs as u64 {
        let mut imu = Imu::new(&cfg, noise_rng(1000 + seed, mjslam::noise::Stream::Imu));
        for step in 0..=last {
            let r = imu.read((step as f64 * 1e9 / RATE) as u64, [0.0; 3], [0.0; 3]);
            for (i, t) in checkpoints.iter().enumerate() {
                if step == (t * RATE) as usize {
                    at[i].push(r.angular_velocity[2]);
                }
            }
        }
    }
    // The sample variance s² of n draws of N(0, σ²): (n − 1) s²/σ² ~ χ²(n − 1). The 0.5% and
    // 99.5% quantiles of χ²(399), by the Wilson–Hilferty approximation (exact to ~0.1 here).
    let dof = (runs - 1) as f64;
    let wh = |z: f64| dof * (1.0 - 2.0 / (9.0 * dof) + z * (2.0 / (9.0 * dof)).sqrt()).powi(3);
    let (lo, hi) = (wh(-2.5758) / dof, wh(2.5758) / dof);
    for (i, t) in checkpoints.iter().enumerate() {
        let v = &at[i];
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let s2 = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / dof;
        // The reading at step k holds the walk of k steps: t·RATE steps of K²/RATE.
        let expected = k * k * t;
        let ratio = s2 / expected;
        assert!(
            (lo..=hi).contains(&ratio),
            "after {t} s: variance {s2:.4e}, K²t = {expected:.4e} (ratio {ratio:.3}, band \
             [{lo:.3}, {hi:.3}])"
        );
    }
}

/// The turn-on errors are drawn once per start, with their configured spread: the turn-on
/// bias over 2000 starts has the configured σ (χ² band), and a reading at rest holds it.
#[test]
fn the_turn_on_bias_is_drawn_per_start_with_its_configured_spread() {
    let cfg = scenario::Imu {
        gyro: scenario::Gyro {
            noise_density: 0.0,
            bias_instability: 0.0,
            random_walk: 0.0,
            ..scenario::Gyro::default()
        },
        ..scenario::Imu::default()
    };
    let n = 2000;
    let draws: Vec<f64> = (0..n)
        .map(|seed| {
            let mut imu = Imu::new(&cfg, noise_rng(seed, mjslam::noise::Stream::Imu));
            let a = imu.read(0, [0.0; 3], [0.0; 3]).angular_velocity[0];
            let b = imu.read(5_000_000, [0.0; 3], [0.0; 3]).angular_velocity[0];
            assert_eq!(a, b, "a turn-on bias does not wander");
            a
        })
        .collect();
    let var = draws.iter().map(|x| x * x).sum::<f64>() / n as f64;
    let sigma = cfg.gyro.turn_on_bias;
    let ratio = var / (sigma * sigma);
    // n·s²/σ² ~ χ²(n): 99% band ±2.576·√(2/n).
    let half = 2.576 * (2.0 / n as f64).sqrt();
    assert!(
        (ratio - 1.0).abs() < half,
        "turn-on bias variance {var:.4e}, σ² = {:.4e} (ratio {ratio:.3})",
        sigma * sigma
    );
}

/// Scale factor and misalignment: with them alone, a rotation about z reads as
/// `(1 + s)·(M ω)` — across 2000 starts the z reading's spread is `scale_factor`·ω and the
/// x reading's `misalignment`·ω (χ² bands).
#[test]
fn scale_factor_and_misalignment_scale_and_couple_the_true_rate() {
    let cfg = scenario::Imu {
        gyro: scenario::Gyro {
            noise_density: 0.0,
            bias_instability: 0.0,
            random_walk: 0.0,
            turn_on_bias: 0.0,
            scale_factor: 0.01,
            misalignment: 0.005,
            ..scenario::Gyro::default()
        },
        ..scenario::Imu::default()
    };
    let omega = 2.0;
    let n = 2000;
    let (mut z2, mut x2) = (0.0, 0.0);
    for seed in 0..n {
        let mut imu = Imu::new(&cfg, noise_rng(seed, mjslam::noise::Stream::Imu));
        let r = imu.read(0, [0.0, 0.0, omega], [0.0; 3]);
        z2 += (r.angular_velocity[2] - omega).powi(2);
        // x reads (1 + s_x)·e_xz·ω: its spread is misalignment·ω to first order.
        x2 += r.angular_velocity[0].powi(2);
    }
    let half = 2.576 * (2.0 / n as f64).sqrt() + 0.005;
    for (name, v, sigma) in [
        ("z (scale factor)", z2 / n as f64, 0.01 * omega),
        ("x (misalignment)", x2 / n as f64, 0.005 * omega),
    ] {
        let ratio = v / (sigma * sigma);
        assert!((ratio - 1.0).abs() < half, "{name}: ratio {ratio:.3}");
    }
}

/// The IMU MuJoCo realises on the robot (a site with `gyro` and `accelerometer` sensors, from
/// the scenario's `[imu]`) reads the robot's motion: driving two_rows, the true gyro z
/// integrates to the true heading change (to 1 mrad over the run), and at the start, at rest,
/// the accelerometer reads +g up.
#[test]
fn the_imu_on_the_simulated_robot_reads_its_true_motion() {
    let path = common::repo().join("scenarios/two_rows.toml");
    let mut loaded = scenario::LoadedScenario::load(&path).unwrap();
    loaded.scenario.imu = Some(scenario::Imu::default());
    loaded.scenario.duration = 20.0;
    let s = &loaded.scenario;
    let robot = mjslam::robot::RobotDescription::load(&loaded.robot_path).unwrap();
    let start = mjslam::Pose2::new(s.start[0], s.start[1], s.start[2]);
    let mut world = mjslam::sim::World::load_with_imu(
        &loaded.world_path,
        &robot,
        &s.perturbation,
        s.physics.timestep,
        start,
        Some([0.0, 0.0, 0.05]),
    )
    .unwrap();
    let dt = s.physics.timestep;
    // Settle at rest, then read the accelerometer.
    for _ in 0..500 {
        world.step();
    }
    let (_, f) = world.imu_truth().expect("an IMU");
    assert!(
        f[0].abs() < 0.05 && f[1].abs() < 0.05 && (f[2] - 9.81).abs() < 0.05,
        "at rest: {f:?}"
    );
    let before = world.truth().pose.theta;
    let mut integrated = 0.0;
    let mut unwrapped = 0.0;
    let mut last = before;
    // Turn in place, then drive an arc: the wheels at different speeds.
    for k in 0..5000 {
        let (l, r) = if k < 2500 { (-5.0, 5.0) } else { (6.0, 9.0) };
        world.set_command(mjslam::msg::WheelCommand { left: l, right: r });
        world.step();
        let (w, _) = world.imu_truth().unwrap();
        // MuJoCo's sensors are the step's start: the rate over the step just taken.
        integrated += w[2] * dt;
        let th = world.truth().pose.theta;
        unwrapped += mjslam::geometry::wrap_angle(th - last);
        last = th;
    }
    assert!(unwrapped.abs() > 3.0, "the robot turned {unwrapped} rad");
    assert!(
        (integrated - unwrapped).abs() < 1e-3,
        "∫ gyro z = {integrated:.5} rad, the true heading change {unwrapped:.5} rad"
    );
}

/// two_rows with the default `[imu]`, as a scenario file in `dir`.
fn two_rows_with_imu(dir: &std::path::Path) -> std::path::PathBuf {
    let repo = common::repo();
    let text = std::fs::read_to_string(repo.join("scenarios/two_rows.toml"))
        .unwrap()
        .replace("\"../models/", &format!("\"{}/models/", repo.display()));
    let path = dir.join("two_rows_imu.toml");
    std::fs::write(&path, format!("{text}\n[imu]\n")).unwrap();
    path
}

/// A run with an IMU logs every reading on `/imu` in both profiles: the foxglove profile's
/// JSON read back by the testbed's own reader (one reading per 5 ms, checked, its variance the
/// data sheet's N²·rate), the ROS 2 profile's `sensor_msgs/msg/Imu` read by rosbags with the
/// same values (covariance diagonals, no orientation: `orientation_covariance[0] = -1`); the
/// .rrd plots the yaw rates; and the run replays to the bit.
#[test]
fn a_run_with_an_imu_logs_it_on_imu_in_both_profiles_and_replays_to_the_bit() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = two_rows_with_imu(dir.path());
    let (fox, bag) = (
        dir.path().join("run.mcap"),
        dir.path().join("run_ros2.mcap"),
    );
    let rrd = dir.path().join("run.rrd");
    for (log, profile) in [(&fox, "foxglove"), (&bag, "ros2")] {
        let o = common::mjslam()
            .arg("run")
            .arg(&scenario)
            .args(["--duration", "10", "--mcap-profile", profile, "--mcap"])
            .arg(log)
            .args(["--rrd"])
            .arg(&rrd)
            .output()
            .unwrap();
        common::assert_ok(&o);
    }
    // The .rrd plots the yaw rates: every gyro reading, and the wheels' at every encoder
    // reading after the first (rerun-sdk reads them).
    let r = common::python("read_rrd.py", &[&rrd]);
    assert_eq!(r["/metrics/yaw_rate/gyro"]["times"], 2501, "{r}");
    assert_eq!(r["/metrics/yaw_rate/odometry"]["times"], 1000, "{r}");
    let mut readings = Vec::new();
    for r in mjslam::source::mcap::open(&fox).unwrap() {
        if let mjslam::run::Event::Imu(i) = r.unwrap() {
            readings.push(i);
        }
    }
    // 10 s at 250 Hz, from t = 0 to t = 10 s inclusive, evenly.
    assert_eq!(readings.len(), 2501);
    assert!(
        readings
            .windows(2)
            .all(|w| w[1].stamp_ns - w[0].stamp_ns == 4_000_000)
    );
    let n = scenario::Gyro::default().noise_density;
    assert!(
        (readings[0].angular_velocity_variance / (n * n * RATE) - 1.0).abs() < 1e-12,
        "{}",
        readings[0].angular_velocity_variance
    );
    let r = common::python("read_ros2.py", &[&bag]);
    assert_eq!(r["counts"]["/imu"], 2501, "{}", r["counts"]);
    for (k, m) in r["imu"].as_array().unwrap().iter().enumerate() {
        let f = &readings[k];
        let v = |key: &str, i: usize| m[key][i].as_f64().unwrap();
        assert_eq!(m["stamp_ns"].as_u64(), Some(f.stamp_ns));
        assert_eq!(m["frame_id"], "base_link");
        for i in 0..3 {
            assert_eq!(v("angular_velocity", i), f.angular_velocity[i]);
            assert_eq!(v("linear_acceleration", i), f.linear_acceleration[i]);
        }
        for (i, want) in [(0, 1.0), (4, 1.0), (8, 1.0), (1, 0.0), (3, 0.0)] {
            assert_eq!(
                v("angular_velocity_covariance", i),
                want * f.angular_velocity_variance
            );
            assert_eq!(
                v("linear_acceleration_covariance", i),
                want * f.linear_acceleration_variance
            );
        }
        assert_eq!(v("orientation_covariance", 0), -1.0);
    }
    let out = common::replay(&fox, &[]);
    assert!(
        out.contains("the estimate is the recorded one, bit for bit"),
        "{out}"
    );
}

/// The gyro on the slippery floors, 20 runs each on the same seeds against the same robot's
/// filter on the wheels alone (`--estimator ekf:encoders,ekf:gyro`, one eval): the ATE at
/// most half of the wheels-only one's (paired over the seeds: the interval of the difference
/// below zero), and the pose ANEES inside its 95% band at ≥ 80% of the steps (the wheels
/// alone: under half). Measured (docs/src/imu.md): ATE 2.2 against 89.5 mm (realistic office) and
/// 1.7 against 87.7 mm (slippery); ANEES in band at 81% and 94% of the steps against 47% and
/// 46%.
#[test]
fn the_gyro_halves_the_ate_on_the_slippery_floors_and_keeps_the_filter_honest() {
    for scenario in ["realistic_office.toml", "slippery.toml"] {
        let dir = tempfile::tempdir().unwrap();
        let o = common::mjslam()
            .args(["eval", &format!("scenarios/{scenario}"), "--runs", "20"])
            .args(["--estimator", "ekf:encoders,ekf:gyro", "--out"])
            .arg(dir.path())
            .current_dir(common::repo())
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        let reports: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join("report.json"))
                .unwrap_or_else(|e| panic!("{scenario}: {e}: {stderr}")),
        )
        .unwrap();
        let by = |name: &str| {
            reports
                .as_array()
                .unwrap()
                .iter()
                .find(|r| r["estimator"] == name)
                .unwrap_or_else(|| panic!("{scenario}: no {name} in {reports}"))
        };
        let (wheels, gyro) = (by("ekf:encoders"), by("ekf:gyro"));
        let ate = |r: &serde_json::Value| r["metrics"]["ate"]["mean"].as_f64().unwrap();
        assert!(
            ate(gyro) <= 0.5 * ate(wheels),
            "{scenario}: ATE {} with the gyro, {} on the wheels",
            ate(gyro),
            ate(wheels)
        );
        let comparisons: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join("comparisons.json")).unwrap(),
        )
        .unwrap();
        let c = comparisons
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["a"] == "ekf:encoders" && c["b"] == "ekf:gyro" && c["metric"] == "ate")
            .expect("the paired ATE comparison");
        assert!(
            c["interval"][0].as_f64().unwrap() > 0.0,
            "{scenario}: {}",
            c["verdict"]
        );
        let in_band = |r: &serde_json::Value| r["anees_in_band"].as_f64().unwrap();
        assert!(
            in_band(gyro) >= 0.8 && in_band(wheels) < 0.5,
            "{scenario}: ANEES in band at {} with the gyro, {} on the wheels",
            in_band(gyro),
            in_band(wheels)
        );
    }
}

/// A ROS 2 bag of the slippery corridor replayed with `--imu-topic /imu` (its
/// `sensor_msgs/msg/Imu`, the scenario's `[imu]` for the figures) fuses the gyro as the run
/// did: its trajectory's ATE against the run's truth is the online estimate's to within 2 mm,
/// and under half that of the same bag replayed on the wheels alone (measured: 3.6 mm online
/// 3.0, wheels alone 95 mm). The replay is not the run bit for bit: a bag's odometry is poses,
/// turned back into increments with the twist's covariance, and its de-skew uses the wheels.
/// Without the topic, or with it and a filter that does not fuse it, the replay is refused.
#[test]
fn a_ros2_bag_replayed_with_its_imu_topic_fuses_the_gyro_as_the_run_did() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("slippery.mcap");
    let online = dir.path().join("online");
    let slippery = common::repo().join("scenarios/slippery.toml");
    let o = common::mjslam()
        .arg("run")
        .arg(&slippery)
        .args(["--mcap-profile", "ros2", "--mcap"])
        .arg(&bag)
        .arg("--tum")
        .arg(&online)
        .output()
        .unwrap();
    common::assert_ok(&o);
    let wheels_toml = dir.path().join("wheels.toml");
    std::fs::write(
        &wheels_toml,
        std::fs::read_to_string(&slippery)
            .unwrap()
            .replace("motion = \"encoders+gyro\"", "motion = \"encoders\"")
            .replace(
                "\"../models/",
                &format!("\"{}/models/", common::repo().display()),
            ),
    )
    .unwrap();
    let replay = |scenario: &std::path::Path, extra: &[&str], out: &str| {
        common::mjslam()
            .arg("replay")
            .arg(&bag)
            .arg("--scenario")
            .arg(scenario)
            .args(extra)
            .arg("--out")
            .arg(dir.path().join(out))
            .output()
            .unwrap()
    };
    common::assert_ok(&replay(&slippery, &["--imu-topic", "/imu"], "gyro"));
    common::assert_ok(&replay(&wheels_toml, &[], "wheels"));
    let truth = mjslam::eval::tum::read_tum(&online.join("truth.tum")).unwrap();
    let ate = |file: std::path::PathBuf| {
        let poses = mjslam::eval::tum::read_tum(&file).unwrap();
        assert_eq!(poses.len(), truth.len(), "{}", file.display());
        let sum: f64 = poses
            .iter()
            .zip(&truth)
            .map(|((t, p), (u, q))| {
                assert!((t - u).abs() < 1e-9);
                (p.x - q.x).powi(2) + (p.y - q.y).powi(2)
            })
            .sum();
        (sum / poses.len() as f64).sqrt()
    };
    let (run, gyro, wheels) = (
        ate(online.join("slam.tum")),
        ate(dir.path().join("gyro/slam.tum")),
        ate(dir.path().join("wheels/slam.tum")),
    );
    assert!(
        (gyro - run).abs() < 0.002 && gyro < 0.5 * wheels,
        "ATE: the run {run:.4} m, the bag with its IMU {gyro:.4} m, on the wheels {wheels:.4} m"
    );
    for (scenario, extra, words) in [
        (
            &slippery,
            &[][..],
            "give the bag's IMU topic with --imu-topic",
        ),
        (
            &wheels_toml,
            &["--imu-topic", "/imu"][..],
            "which does not use the IMU",
        ),
    ] {
        let o = replay(scenario, extra, "refused");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{stderr}");
        assert!(
            stderr.contains(words) && stderr.lines().count() == 1,
            "{stderr}"
        );
    }
}

/// A run that fuses the gyro (slippery, 60 s) replays from its MCAP to the bit: the logged
/// IMU readings are fed again before the increments they belong to, the filter told the IMU's
/// figures and the robot's track from the recorded scenario and its URDF.
#[test]
fn a_run_that_fuses_the_gyro_replays_to_the_bit() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("slippery.mcap");
    let o = common::mjslam()
        .args([
            "run",
            "scenarios/slippery.toml",
            "--duration",
            "60",
            "--mcap",
        ])
        .arg(&mcap)
        .current_dir(common::repo())
        .output()
        .unwrap();
    common::assert_ok(&o);
    let out = common::replay(&mcap, &[]);
    assert!(
        out.contains("the estimate is the recorded one, bit for bit"),
        "{out}"
    );
}
