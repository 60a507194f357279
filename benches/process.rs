//! What the process protocol costs a run: the same 30 s of two_rows (steered by odometry, so
//! every estimator drives the same route: 3000 odometry messages, 300 scans) with the built-in
//! dead reckoning, with a Python process that does no work (`benches/null_estimator.py`: it
//! parses nothing), and with `examples/estimators/odometry.py` (the package's loop, the
//! covariance in pure Python). Compare the three within one run of
//! `cargo bench --bench process` (results: docs/src/protocol.md).

use mjslam::mission::Mission;
use mjslam::run::NoSink;
use mjslam::scenario::{EstimatorKind, EstimatorSettings, LoadedScenario, PoseSource};

fn main() {
    divan::main();
}

fn scenario(estimator: EstimatorSettings) -> LoadedScenario {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut s = LoadedScenario::load(&root.join("scenarios/two_rows.toml")).expect("two_rows");
    s.scenario.duration = 30.0;
    s.scenario.control.steer_by = PoseSource::Odometry;
    s.scenario.estimator = Some(estimator);
    s
}

fn process(script: &str) -> EstimatorSettings {
    let root = env!("CARGO_MANIFEST_DIR");
    EstimatorSettings {
        command: Some(vec!["python3".into(), format!("{root}/{script}")]),
        ..EstimatorSettings::of(EstimatorKind::Process)
    }
}

fn run(s: LoadedScenario) -> f64 {
    let summary = Mission::new(s)
        .expect("mission")
        .run(&mut NoSink)
        .expect("run");
    summary.slam.expect("a record").slam_ate()
}

#[divan::bench(sample_count = 10)]
fn builtin_odometry(b: divan::Bencher) {
    b.with_inputs(|| scenario(EstimatorSettings::of(EstimatorKind::Odometry)))
        .bench_values(run);
}

#[divan::bench(sample_count = 10)]
fn process_doing_nothing(b: divan::Bencher) {
    b.with_inputs(|| scenario(process("benches/null_estimator.py")))
        .bench_values(run);
}

#[divan::bench(sample_count = 10)]
fn process_odometry_py(b: divan::Bencher) {
    b.with_inputs(|| scenario(process("examples/estimators/odometry.py")))
        .bench_values(run);
}
