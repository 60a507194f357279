//! The logs, checked by real clients: the PyPI `mcap` reader with its protobuf decoder, and
//! rerun-sdk 0.36.3, both from the project's `.venv` (scripts/setup.sh --test); the mcap crate
//! for the round trip; replay for determinism; SIGINT and truncation for lost data.

mod common;

use std::path::Path;
use std::process::Command;

use mjslam::estimate::Step as StepLog;
use mjslam::log::OdometryRecord;
use mjslam::log::mcap::{self as topics, McapSink};
use mjslam::log::rrd::RrdSink;
use mjslam::mission::Mission;
use mjslam::msg::Outcome;
use mjslam::msg::{LineScan, OdometryDelta, PointScan};
use mjslam::run::Sink;
use mjslam::run::Tee;
use serde_json::Value;

fn python(script: &str, arg: &Path) -> Value {
    let out = Command::new(common::venv("python"))
        .arg(common::repo().join("tests/py").join(script))
        .arg(arg)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "{script} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the script prints JSON")
}

/// Keeps what the estimator was given and what it produced, to compare with what is read back.
#[derive(Default)]
struct Capture {
    odometry: Vec<OdometryRecord>,
    marks: Vec<PointScan>,
    lines: Vec<LineScan>,
    steps: Vec<StepLog>,
}

impl Sink for Capture {
    fn odometry(
        &mut self,
        stamp_ns: u64,
        delta: Option<&OdometryDelta>,
        pose: &mjslam::geometry::Pose2,
    ) {
        self.odometry.push(OdometryRecord {
            stamp_ns,
            delta: delta.copied(),
            pose: *pose,
        });
    }
    fn marks(&mut self, m: &PointScan) {
        self.marks.push(m.clone());
    }
    fn lines(&mut self, l: &LineScan) {
        self.lines.push(l.clone());
    }
    fn slam_step(&mut self, s: &StepLog) {
        self.steps.push(s.clone());
    }
}

/// Shares a Capture between the Tee (which owns its sinks) and the test.
struct Shared(std::rc::Rc<std::cell::RefCell<Capture>>);
impl Sink for Shared {
    fn odometry(&mut self, t: u64, d: Option<&OdometryDelta>, p: &mjslam::geometry::Pose2) {
        self.0.borrow_mut().odometry(t, d, p);
    }
    fn marks(&mut self, m: &PointScan) {
        self.0.borrow_mut().marks(m);
    }
    fn lines(&mut self, l: &LineScan) {
        self.0.borrow_mut().lines(l);
    }
    fn slam_step(&mut self, s: &StepLog) {
        self.0.borrow_mut().slam_step(s);
    }
}

/// Runs `scenario` for `duration` s into an MCAP at `mcap` (and an .rrd if given); returns the
/// capture and the per-topic counts the writer reports.
fn run_logged(
    scenario: &str,
    duration: f64,
    mcap: &Path,
    rrd: Option<&Path>,
) -> (Capture, std::collections::BTreeMap<String, u64>) {
    let mut s = common::scenario(scenario);
    s.scenario.duration = duration;
    let mut mission = Mission::new(s).expect("mission loads");
    let capture = std::rc::Rc::new(std::cell::RefCell::new(Capture::default()));
    let mut sink = McapSink::create(mcap).expect("mcap file");
    let mut tee = Tee::default();
    tee.sinks.push(Box::new(Shared(capture.clone())));
    if let Some(rrd) = rrd {
        tee.sinks
            .push(Box::new(RrdSink::create(rrd).expect("rrd file")));
    }
    // The MCAP sink stays outside the Tee to read its counts afterwards.
    struct Both<'a>(&'a mut McapSink, &'a mut Tee);
    impl Sink for Both<'_> {
        fn start(&mut self, s: &mjslam::run::RunStart) {
            self.0.start(s);
            self.1.start(s);
        }
        fn truth(&mut self, t: &mjslam::truth::GroundTruth) {
            self.0.truth(t);
            self.1.truth(t);
        }
        fn wheel_ticks(&mut self, t: &mjslam::msg::WheelTicks) {
            self.0.wheel_ticks(t);
            self.1.wheel_ticks(t);
        }
        fn odometry(&mut self, t: u64, d: Option<&OdometryDelta>, p: &mjslam::geometry::Pose2) {
            self.0.odometry(t, d, p);
            self.1.odometry(t, d, p);
        }
        fn scan(&mut self, s: &mjslam::msg::LaserScan, h: &[mjslam::truth::BeamTruth]) {
            self.0.scan(s, h);
            self.1.scan(s, h);
        }
        fn marks(&mut self, m: &PointScan) {
            self.0.marks(m);
            self.1.marks(m);
        }
        fn lines(&mut self, l: &LineScan) {
            self.0.lines(l);
            self.1.lines(l);
        }
        fn observation_truth(&mut self, t: &mjslam::truth::ObservationTruth) {
            self.0.observation_truth(t);
            self.1.observation_truth(t);
        }
        fn slam_step(&mut self, s: &StepLog) {
            self.0.slam_step(s);
            self.1.slam_step(s);
        }
    }
    let summary = mission
        .run(&mut Both(&mut sink, &mut tee))
        .expect("mission runs");
    let end = summary.end.clone();
    sink.finish(Some(&end)).expect("mcap finished");
    tee.finish(Some(&end)).expect("rrd finished");
    let counts = sink
        .counts()
        .iter()
        .map(|(k, v)| (k.to_string(), *v))
        .collect();
    drop(tee);
    let capture = std::rc::Rc::try_unwrap(capture)
        .ok()
        .expect("the tee is gone")
        .into_inner();
    (capture, counts)
}

const ALL_TOPICS: [&str; 14] = [
    topics::RUN_START,
    topics::TRUTH_POSE,
    topics::TRUTH_OBSERVATIONS,
    topics::WHEEL_TICKS,
    topics::ODOMETRY,
    topics::ODOMETRY_POSE,
    topics::LIDAR_SCAN,
    topics::MARKS,
    topics::LINES,
    topics::SLAM_POSE,
    topics::SLAM_STEP,
    topics::TF,
    topics::SCENE,
    topics::RUN_END,
];

#[test]
fn mcap_is_read_by_the_python_reader_with_every_channel_decoded() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mixed.mcap");
    // The mixed scenario has marks and lines: every channel carries messages.
    let (capture, counts) = run_logged("mixed.toml", 30.0, &path, None);
    let r = python("read_mcap.py", &path);
    for topic in ALL_TOPICS {
        let n = counts.get(topic).copied().unwrap_or(0);
        assert!(n > 0, "{topic}: nothing written");
        assert_eq!(
            r["counts"][topic].as_u64(),
            Some(n),
            "{topic}: read back {}",
            r["counts"][topic]
        );
        assert_eq!(
            r["decoded"][topic].as_u64(),
            Some(n),
            "{topic}: not all decoded"
        );
    }
    for (topic, schema) in [
        (topics::LIDAR_SCAN, "foxglove.LaserScan"),
        (topics::TRUTH_POSE, "foxglove.PoseInFrame"),
        (topics::SLAM_POSE, "foxglove.PoseInFrame"),
        (topics::TF, "foxglove.FrameTransforms"),
        (topics::SCENE, "foxglove.SceneUpdate"),
        (topics::SLAM_STEP, "mjslam.StepLog"),
    ] {
        assert_eq!(r["schemas"][topic], schema, "{topic}");
    }
    assert_eq!(
        r["counts"][topics::SLAM_STEP].as_u64(),
        Some(capture.steps.len() as u64)
    );
    assert_eq!(
        r["counts"][topics::ODOMETRY].as_u64(),
        Some(capture.odometry.len() as u64)
    );
    let total: u64 = counts.values().sum();
    assert_eq!(
        r["statistics_messages"].as_u64(),
        Some(total),
        "summary statistics"
    );
    assert!(
        r["chunks"].as_u64().unwrap() > 1,
        "chunked: {}",
        r["chunks"]
    );
    assert_eq!(r["compression"], serde_json::json!(["zstd"]));
    assert_eq!(r["metadata"], serde_json::json!(["mjslam"]));
    assert_eq!(
        r["attachments"],
        serde_json::json!(["scenario.resolved.toml"])
    );
    // The step record carries the map, the associations and the metrics.
    let keys = &r["keys"][topics::SLAM_STEP];
    for k in [
        "associations",
        "features",
        "metrics",
        "pose",
        "pose_covariance",
    ] {
        assert!(
            keys.as_array().unwrap().iter().any(|v| v == k),
            "{k} in {keys}"
        );
    }
}

#[test]
fn mcap_round_trip_gives_identical_messages() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mixed.mcap");
    let (capture, _) = run_logged("mixed.toml", 20.0, &path, None);
    let bytes = std::fs::read(&path).unwrap();
    let (mut odo, mut marks, mut lines, mut steps) = (vec![], vec![], vec![], vec![]);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        match m.channel.topic.as_str() {
            topics::ODOMETRY => {
                odo.push(serde_json::from_slice::<OdometryRecord>(&m.data).unwrap())
            }
            topics::MARKS => marks.push(serde_json::from_slice::<PointScan>(&m.data).unwrap()),
            topics::LINES => lines.push(serde_json::from_slice::<LineScan>(&m.data).unwrap()),
            topics::SLAM_STEP => steps.push(serde_json::from_slice::<StepLog>(&m.data).unwrap()),
            _ => {}
        }
    }
    assert_eq!(odo, capture.odometry);
    assert_eq!(marks, capture.marks);
    assert_eq!(lines, capture.lines);
    assert_eq!(steps, capture.steps);
    // Every association decision carries its D² once there is a feature to compare with.
    let all: Vec<_> = steps.iter().flat_map(|s| &s.associations).collect();
    assert!(
        all.iter()
            .filter(|a| matches!(a.outcome, Outcome::Updated { .. }))
            .all(|a| a.d2.is_some())
    );
    assert!(
        all.iter()
            .any(|a| matches!(a.outcome, Outcome::New { .. }) && a.d2.is_some_and(|d| d > 0.0))
    );
    // One step per scan, t = 0 to 20 s inclusive.
    assert!(!marks.is_empty() && !lines.is_empty() && steps.len() == 201);
}

#[test]
fn rrd_is_loaded_by_rerun_sdk_with_every_entity() {
    let dir = tempfile::tempdir().unwrap();
    let (mcap, rrd) = (dir.path().join("r.mcap"), dir.path().join("r.rrd"));
    let (capture, _) = run_logged("mixed.toml", 20.0, &mcap, Some(&rrd));
    let verify = Command::new(common::repo().join(".venv/bin/rerun"))
        .args(["rrd", "verify"])
        .arg(&rrd)
        .output()
        .expect("the rerun CLI runs");
    assert!(
        verify.status.success(),
        "{}",
        String::from_utf8_lossy(&verify.stderr)
    );
    let r = python("read_rrd.py", &rrd);
    let steps = capture.steps.len() as u64;
    assert_eq!(steps, 201);
    for e in [
        "/world/slam/robot",
        "/world/slam/robot/ellipse",
        "/world/truth/robot",
        "/world/odometry/robot",
        "/world/slam/map/marks",
        "/world/slam/map/mark_ellipses",
        "/world/slam/map/lines",
        "/world/scan",
        "/world/perception/marks",
        "/world/perception/lines",
        "/metrics/position_error",
        "/metrics/robot_sigma",
        "/metrics/map_size",
    ] {
        assert_eq!(r[e]["times"].as_u64(), Some(steps), "{e}: {}", r[e]);
    }
    for e in [
        "/world/truth/path",
        "/world/odometry/path",
        "/world/slam/path",
    ] {
        // Once a second of sim time, and once at the end.
        let t = r[e]["times"].as_u64().unwrap();
        assert!((20..=22).contains(&t), "{e}: {t} time points");
    }
    for e in ["/world/truth/walls", "/world/truth/marks"] {
        assert_eq!(r[e]["static"], true, "{e}: {}", r[e]);
    }
}

/// Bit for bit: f64 equality of every pose and covariance entry, of the map and of every
/// association decision. (The metrics' heading error is left out: it compares with the true
/// heading, which the log keeps as a quaternion.)
fn assert_same_estimates(a: &[StepLog], b: &[StepLog]) {
    assert_eq!(a.len(), b.len(), "step counts");
    for (x, y) in a.iter().zip(b) {
        let t = x.stamp_ns;
        assert_eq!(x.stamp_ns, y.stamp_ns);
        assert!(
            x.pose == y.pose,
            "pose at {t} ns: {:?} vs {:?}",
            x.pose,
            y.pose
        );
        assert!(
            x.pose_covariance == y.pose_covariance,
            "pose covariance at {t} ns"
        );
        assert!(x.features == y.features, "map at {t} ns");
        assert!(x.associations == y.associations, "associations at {t} ns");
    }
}

fn replay_steps(path: &Path) -> mjslam::log::replay::Replay {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    mjslam::log::replay::replay(path, None, &mut mjslam::run::NoSink, &stop).expect("replays")
}

#[test]
fn replay_reproduces_the_online_estimate_bit_for_bit() {
    for (scenario, duration) in [("two_rows.toml", 60.0), ("office.toml", 60.0)] {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let (capture, _) = run_logged(scenario, duration, &path, None);
        let r = replay_steps(&path);
        assert!(r.warning.is_none());
        assert_same_estimates(&r.steps, &capture.steps);
        assert_same_estimates(&r.recorded_steps, &capture.steps);
    }
}

#[test]
fn replay_with_other_settings_gives_the_alternative_run() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("office.mcap");
    run_logged("office.toml", 60.0, &path, None);
    let mut slam = common::scenario("office.toml").scenario.slam.unwrap();
    slam.line_gate = mjslam::scenario::Gate::D2(0.3);
    slam.line_new_gate = None;
    slam.line_min_observations = 0;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let alt =
        mjslam::log::replay::replay(&path, Some(&slam), &mut mjslam::run::NoSink, &stop).unwrap();
    let same = replay_steps(&path);
    let lines =
        |r: &mjslam::log::replay::Replay| r.summary.slam.as_ref().unwrap().final_map().len();
    assert!(
        lines(&alt) > 3 * lines(&same),
        "{} vs {} lines",
        lines(&alt),
        lines(&same)
    );
}

#[test]
fn truncated_logs_replay_up_to_the_last_complete_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("full.mcap");
    run_logged("two_rows.toml", 60.0, &path, None);
    let full = replay_steps(&path);
    let bytes = std::fs::read(&path).unwrap();
    let mut recovered = Vec::new();
    for fraction in [0.3, 0.6, 0.9] {
        let cut = (bytes.len() as f64 * fraction) as usize;
        let part = dir.path().join(format!("cut{cut}.mcap"));
        std::fs::write(&part, &bytes[..cut]).unwrap();
        let r = replay_steps(&part);
        let w = r.warning.as_deref().expect("a warning");
        assert!(w.contains("ends early") && w.contains("replayed"), "{w}");
        assert!(r.summary.end.interrupted, "a cut log counts as interrupted");
        // What was recovered is exactly the start of the full run.
        assert!(!r.steps.is_empty() && r.steps.len() < full.steps.len());
        assert_same_estimates(&r.steps, &full.steps[..r.steps.len()]);
        recovered.push(r.steps.len());
    }
    assert!(recovered.windows(2).all(|w| w[0] < w[1]), "{recovered:?}");
    // Garbage, and a file cut before any message, give a clear error.
    let garbage = dir.path().join("garbage.mcap");
    std::fs::write(&garbage, b"this is not an mcap file at all").unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let e = mjslam::log::replay::replay(&garbage, None, &mut mjslam::run::NoSink, &stop)
        .err()
        .expect("an error");
    let msg = format!("{e:#}");
    assert!(msg.contains("garbage.mcap") && msg.contains("not"), "{msg}");
}

#[test]
fn sigint_finishes_the_logs_and_exits_non_zero() {
    let dir = tempfile::tempdir().unwrap();
    // A route of many laps, so the run is still going when the signal comes.
    let (mcap, rrd, child) = common::long_logged_run(dir.path());
    // Let it run until the log has some chunks.
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&mcap).map(|m| m.len()).unwrap_or(0) < 1_000_000 {
        assert!(t0.elapsed().as_secs() < 120, "the log never grew");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert!(stderr.contains("interrupted at t ="), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let r = python("read_mcap.py", &mcap);
    assert_eq!(
        r["counts"][topics::RUN_END].as_u64(),
        Some(1),
        "the end record"
    );
    let last = r["last_time"][topics::TRUTH_POSE].as_u64().unwrap();
    assert!(
        last > 10_000_000_000,
        "messages up to the interruption: {last} ns"
    );
    // The end record says it was interrupted, and replay agrees with the log.
    let replayed = replay_steps(&mcap);
    assert!(replayed.summary.end.interrupted);
    assert_same_estimates(&replayed.steps, &replayed.recorded_steps);
    common::assert_rrd_verifies(&rrd, "after SIGINT");
}
