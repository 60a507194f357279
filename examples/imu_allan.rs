//! The simulated IMU's characterization, as IEEE Std 952 describes it: a long static
//! recording of the default `[imu]` (the ADIS16470's figures), its overlapping Allan deviation
//! beside the error model's, and the two datasheet figures read off it.
//!
//! ```text
//! cargo run --release --example imu_allan -- [HOURS] [OUT_DIR]
//! ```
//!
//! (defaults 8 h and `out/imu_allan`): prints σ_A at τ = 1 s and the curve's minimum against the
//! configured noise density and bias instability, and writes `gyro_allan.png` and
//! `accel_allan.png`.

use mjslam::hw::imu::Imu;
use mjslam::scenario;
use rand::SeedableRng;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let hours: f64 = args.next().map_or(Ok(8.0), |a| a.parse())?;
    let out = std::path::PathBuf::from(args.next().unwrap_or_else(|| "out/imu_allan".into()));
    std::fs::create_dir_all(&out)?;
    let cfg = scenario::Imu::default();
    let n = (hours * 3600.0 * cfg.rate) as usize;
    // The draws docs/src/results/imu-allan.md was made with: seed 1 on ChaCha8's stream 7 (a
    // recording of its own, apart from a run's streams, `mjslam::noise::Stream`).
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    rng.set_stream(7);
    let mut imu = Imu::new(&cfg, rng);
    let max_tau = n / 20;
    let build = || {
        allan::Allan::builder()
            .style(allan::Style::Decade125)
            .max_tau(max_tau)
            .data_type(allan::DataType::Frequency)
            .build_allan()
    };
    let (mut gyro, mut accel) = (build(), build());

    for k in 0..n {
        let r = imu.read(
            (k as f64 * 1e9 / cfg.rate) as u64,
            [0.0; 3],
            [0.0, 0.0, 9.80665],
        );
        gyro.record(r.angular_velocity[2]);
        accel.record(r.linear_acceleration[0]);
    }
    for (name, unit, a, model, file) in [
        ("gyro z", "rad/s", &gyro, cfg.gyro.model(), "gyro_allan.png"),
        (
            "accel x",
            "m/s²",
            &accel,
            cfg.accel.model(),
            "accel_allan.png",
        ),
    ] {
        let measured: Vec<(f64, f64)> = a
            .iter()
            .filter_map(|t| Some((t.tau() as f64 / cfg.rate, t.deviation()?)))
            .collect();
        // The white noise's −1/2 slope read at τ = 1 s from the axis's τ nearest it
        // (IEEE Std 952: N = σ_A(τ)·√τ on that segment).
        let at_1s = measured
            .iter()
            .min_by(|a, b| a.0.ln().abs().total_cmp(&b.0.ln().abs()))
            .map_or(f64::NAN, |&(t, s)| s * t.sqrt());
        // The curve at the model's minimum (the axis's τ nearest it): the floor's reading,
        // less biased than the least of a noisy curve.
        let (model_tau, _) = model.allan_minimum();
        let at_floor = measured
            .iter()
            .min_by(|a, b| {
                (a.0 / model_tau)
                    .ln()
                    .abs()
                    .total_cmp(&(b.0 / model_tau).ln().abs())
            })
            .copied()
            .unwrap_or((f64::NAN, f64::NAN));
        let (tau_min, least) =
            measured.iter().copied().fold(
                (f64::NAN, f64::INFINITY),
                |a, b| if b.1 < a.1 { b } else { a },
            );
        println!(
            "{name}: N read at τ = 1 s {at_1s:.4e} {unit}/√Hz against the noise density {:.4e} \
             ({:+.1}%); at the model's minimum (τ = {model_tau:.0} s, read at {} s) {:.4e} \
             against the bias instability {:.4e} ({:+.1}%); the curve's least {least:.4e} at \
             τ = {tau_min} s ({:+.1}%)",
            model.noise_density,
            100.0 * (at_1s / model.noise_density - 1.0),
            at_floor.0,
            at_floor.1,
            model.bias_instability,
            100.0 * (at_floor.1 / model.bias_instability - 1.0),
            100.0 * (least / model.bias_instability - 1.0),
        );
        let t_end = measured.last().map_or(1.0, |p| p.0);
        let modelled: Vec<(f64, f64)> = (0..=200)
            .map(|i| {
                let t = (1.0 / cfg.rate) * (t_end * cfg.rate).powf(i as f64 / 200.0);
                (t, model.allan_deviation(t))
            })
            .collect();
        let path = out.join(file);
        mjslam::plot::allan_figure(
            &format!(
                "{name}: Allan deviation of {hours} h at rest, {} Hz (default [imu]: ADIS16470)",
                cfg.rate
            ),
            unit,
            &measured,
            &modelled,
            model.noise_density,
            model.bias_instability,
            &path,
        )?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
