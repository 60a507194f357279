//! Bare MuJoCo stepping of the two_rows world against the full skeleton loop (encoders,
//! odometry, lidar, control) and the closed loop with SLAM, over the same simulated time, in one
//! run.
//!
//! `cargo bench --bench skeleton` (or `scripts/dev bench`). Both benches simulate
//! `SIM_SECONDS` of the shipped two_rows scenario; divan reports the wall time per run, so the
//! real-time factor is `SIM_SECONDS / time` and the loop's overhead is the ratio of the two times.

use std::path::PathBuf;

use mjslam::geometry::Pose2;
use mjslam::mission::Mission;
use mjslam::msg::WheelCommand;
use mjslam::robot::RobotDescription;
use mjslam::run::NoSink;
use mjslam::scenario::LoadedScenario;
use mjslam::sim::World;

const SIM_SECONDS: f64 = 60.0;

/// The allocator `mjslam` itself runs with (src/main.rs), so the logs cost here what they cost
/// in a `run`.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() {
    divan::main();
}

fn scenario() -> LoadedScenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/two_rows.toml");
    let mut s = LoadedScenario::load(&path).expect("the shipped scenario loads");
    s.scenario.duration = SIM_SECONDS;
    s
}

/// MuJoCo alone: the same world and robot, a constant forward command, no hardware layer.
#[divan::bench(sample_count = 10)]
fn bare_mujoco_steps(bencher: divan::Bencher) {
    let s = scenario();
    let robot = RobotDescription::load(&s.robot_path).expect("robot");
    let steps = (SIM_SECONDS / s.scenario.physics.timestep).round() as usize;
    bencher
        .with_inputs(|| {
            let st = s.scenario.start;
            let mut w = World::load(
                &s.world_path,
                &robot,
                &s.scenario.perturbation,
                s.scenario.physics.timestep,
                Pose2::new(st[0], st[1], st[2]),
            )
            .expect("world");
            w.set_command(WheelCommand {
                left: 6.0,
                right: 6.0,
            });
            w
        })
        .bench_local_values(|mut w| {
            for _ in 0..steps {
                w.step();
            }
            w
        });
}

/// The whole skeleton: physics, encoders at 100 Hz, odometry, 360-beam lidar at 10 Hz, pure
/// pursuit at 20 Hz (on odometry, no SLAM).
#[divan::bench(sample_count = 10)]
fn full_skeleton_loop(bencher: divan::Bencher) {
    let mut s = scenario();
    s.scenario.slam = None;
    s.scenario.control.steer_by = mjslam::scenario::PoseSource::Odometry;
    bencher
        .with_inputs(|| Mission::new(s.clone()).expect("mission"))
        .bench_local_values(|mut m| {
            m.run(&mut NoSink).expect("run");
            m
        });
}

/// The closed loop of two_rows as shipped: the skeleton plus mark detection and EKF SLAM.
#[divan::bench(sample_count = 10)]
fn closed_loop_with_slam(bencher: divan::Bencher) {
    let s = scenario();
    bencher
        .with_inputs(|| Mission::new(s.clone()).expect("mission"))
        .bench_local_values(|mut m| {
            m.run(&mut NoSink).expect("run");
            m
        });
}

/// The closed loop with both logs on (MCAP and .rrd, to a temporary folder), as
/// `run --mcap --rrd` writes them (each on its own thread, `log::background`): against
/// `closed_loop_with_slam`, what logging costs the simulation.
#[divan::bench(sample_count = 10)]
fn closed_loop_with_slam_and_both_logs(bencher: divan::Bencher) {
    let s = scenario();
    let dir = tempfile::tempdir().expect("a temporary folder");
    bencher
        .with_inputs(|| {
            use mjslam::log::background::Background;
            let mcap = mjslam::log::mcap::McapSink::create(&dir.path().join("b.mcap")).unwrap();
            let rrd = mjslam::log::rrd::RrdSink::create(&dir.path().join("b.rrd")).unwrap();
            let sinks: Vec<Box<dyn mjslam::run::Sink>> = vec![
                Box::new(Background::spawn("b.mcap", mcap).unwrap()),
                Box::new(Background::spawn("b.rrd", rrd).unwrap()),
            ];
            (
                Mission::new(s.clone()).expect("mission"),
                mjslam::run::Tee { sinks },
            )
        })
        .bench_local_values(|(mut m, mut tee)| {
            m.run(&mut tee).expect("run");
            mjslam::run::Sink::finish(&mut tee, None).expect("logs finish");
            m
        });
}

/// The closed loop with the MCAP written on the simulation's own thread (no writer thread):
/// the wall time is then the mission's CPU and the log's together, so against
/// `closed_loop_with_slam` it measures what the MCAP costs in CPU, which the threaded bench
/// above hides on a second core. (The .rrd has no such bench: rerun's SDK writes on threads
/// of its own either way.)
#[divan::bench(sample_count = 10)]
fn closed_loop_with_slam_and_the_mcap_inline(bencher: divan::Bencher) {
    let s = scenario();
    let dir = tempfile::tempdir().expect("a temporary folder");
    bencher
        .with_inputs(|| {
            let mcap = mjslam::log::mcap::McapSink::create(&dir.path().join("i.mcap")).unwrap();
            (Mission::new(s.clone()).expect("mission"), mcap)
        })
        .bench_local_values(|(mut m, mut mcap)| {
            m.run(&mut mcap).expect("run");
            mjslam::run::Sink::finish(&mut mcap, None).expect("log finishes");
            m
        });
}
