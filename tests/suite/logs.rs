//! The logs, checked by real clients: the PyPI `mcap` reader with its protobuf decoder, and
//! rerun-sdk 0.36.3, both from the project's `.venv` (scripts/setup.sh --test); the mcap crate
//! for the round trip; replay for determinism; SIGINT and truncation for lost data.

use crate::common;

use std::path::Path;
use std::process::Command;

use mjslam::estimate::Step as StepLog;
use mjslam::log::mcap::{self as topics, McapSink};
use mjslam::log::rrd::RrdSink;
use mjslam::mission::Mission;
use mjslam::msg::Outcome;
use mjslam::msg::{LineScan, OdometryDelta, PointScan};
use mjslam::run::OdometryReading;
use mjslam::run::Tee;
use mjslam::run::{Event, Sink};
use serde_json::Value;

fn python(script: &str, arg: &Path) -> Value {
    common::python(script, &[arg])
}

/// Keeps what the estimator was given and what it produced, to compare with what is read back.
#[derive(Default)]
struct Capture {
    odometry: Vec<OdometryReading>,
    marks: Vec<PointScan>,
    lines: Vec<LineScan>,
    steps: Vec<StepLog>,
}

impl Capture {
    fn odometry(
        &mut self,
        stamp_ns: u64,
        delta: Option<&OdometryDelta>,
        pose: &mjslam::geometry::Pose2,
    ) {
        self.odometry.push(OdometryReading {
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

impl Sink for Capture {
    fn event(&mut self, event: &Event) {
        match event {
            Event::Odometry(o) => self.odometry(o.stamp_ns, o.delta.as_ref(), &o.pose),
            Event::Marks(m) => self.marks(m),
            Event::Lines(l) => self.lines(l),
            Event::SlamStep(s) => self.slam_step(s),
            _ => {}
        }
    }
}

/// Shares a Capture between the Tee (which owns its sinks) and the test.
struct Shared(std::rc::Rc<std::cell::RefCell<Capture>>);
impl Sink for Shared {
    fn event(&mut self, e: &Event) {
        self.0.borrow_mut().event(e);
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
        fn event(&mut self, e: &Event) {
            self.0.event(e);
            self.1.event(e);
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

const ALL_TOPICS: [&str; 15] = [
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
    topics::SCENE_WORLD,
    topics::SCENE_MAP,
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
        (topics::SCENE_WORLD, "foxglove.SceneUpdate"),
        (topics::SCENE_MAP, "foxglove.SceneUpdate"),
        (topics::SLAM_STEP, "mjslam.StepLog"),
        (topics::ODOMETRY, "mjslam.OdometryRecord"),
    ] {
        assert_eq!(r["schemas"][topic], schema, "{topic}");
    }
    assert_eq!(r["encodings"][topics::ODOMETRY], "protobuf/protobuf");
    // Every /odometry message, as Python's protobuf decoded it against the schema the file
    // carries, is the record the run handed the log, bit for bit.
    let rows = r["odometry"].as_array().unwrap();
    assert_eq!(rows.len(), capture.odometry.len());
    for (row, rec) in rows.iter().zip(&capture.odometry) {
        let row: Vec<serde_json::Value> = row.as_array().unwrap().clone();
        let int = |i: usize| row[i].as_u64();
        let float = |i: usize| row[i].as_f64().map(f64::to_bits);
        assert_eq!(int(0), Some(rec.stamp_ns), "{row:?}");
        let pose = [rec.pose.x, rec.pose.y, rec.pose.theta].map(|v| Some(v.to_bits()));
        assert_eq!([float(1), float(2), float(3)], pose, "{row:?}");
        match &rec.delta {
            None => assert_eq!(row.len(), 4, "{row:?}"),
            Some(d) => {
                assert_eq!(row.len(), 4 + 5 + 9, "{row:?}");
                assert_eq!([int(4), int(5)], [Some(d.start_ns), Some(d.stamp_ns)]);
                let mut want = vec![d.dx, d.dy, d.dtheta];
                want.extend(d.covariance.as_flattened());
                let got: Vec<_> = (6..row.len()).map(float).collect();
                let want: Vec<_> = want.iter().map(|v| Some(v.to_bits())).collect();
                assert_eq!(got, want, "{row:?}");
            }
        }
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
    // The summary indexes every chunk the file holds (the patched writer keeps the indexes as
    // their encoded records: vendor/mcap/PATCHED.md, 5), and its statistics agree.
    assert_eq!(
        r["chunks"], r["chunk_records"],
        "chunk indexes against chunks"
    );
    assert_eq!(
        r["chunks"], r["statistics_chunks"],
        "statistics' chunk count"
    );
    assert_eq!(r["compression"], serde_json::json!(["lz4"]));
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
            topics::ODOMETRY => odo.push(mjslam::log::proto::decode(&m.data).unwrap()),
            topics::MARKS => marks.push(serde_json::from_slice::<PointScan>(&m.data).unwrap()),
            topics::LINES => lines.push(serde_json::from_slice::<LineScan>(&m.data).unwrap()),
            topics::SLAM_STEP => steps.push(serde_json::from_slice::<StepLog>(&m.data).unwrap()),
            _ => {}
        }
    }
    assert_eq!(odo, capture.odometry);
    assert_eq!(marks, capture.marks);
    assert_eq!(lines, capture.lines);
    assert_eq!(steps, as_logged(&capture.steps));
    // The map is on the log every 0.5 s (41 times in 20 s, the first at t = 0 while empty).
    let maps = steps.iter().filter(|s| !s.features.is_empty()).count();
    assert!(
        (40..=41).contains(&maps),
        "{maps} maps in {} steps",
        steps.len()
    );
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
    common::assert_ok(&verify);
    let r = python("read_rrd.py", &rrd);
    let steps = capture.steps.len() as u64;
    assert_eq!(steps, 201);
    for e in [
        "/world/slam/robot",
        "/world/slam/robot_ellipse",
        "/world/truth/robot",
        "/world/odometry/robot",
        "/world/scan",
        "/metrics/position",
        "/metrics/robot_sigma",
        "/metrics/map_size",
    ] {
        assert_eq!(r[e]["times"].as_u64(), Some(steps), "{e}: {}", r[e]);
    }
    // The map: every 0.5 s of the 20 s (41 times), not at every step.
    for e in ["/world/slam/map/lines", "/world/slam/map/line_bands"] {
        let t = r[e]["times"].as_u64().unwrap();
        assert!((40..=41).contains(&t), "{e}: {t} of {steps}");
    }
    // Detections and mapped marks: at the steps that have some, and once when there are none
    // (an empty entity is not logged again and again).
    for e in [
        "/world/perception/marks",
        "/world/perception/lines",
        "/world/slam/map/marks",
        "/world/slam/map/mark_ellipses",
    ] {
        let t = r[e]["times"].as_u64().unwrap();
        assert!(t >= 1 && t <= steps, "{e}: {t} of {steps}");
    }
    assert!(r["/world/perception/lines"]["times"].as_u64().unwrap() > steps / 2);
    for e in [
        "/world/truth/walls",
        "/world/truth/marks",
        "/world",
        "/world/truth/grid",
    ] {
        assert_eq!(r[e]["static"], true, "{e}: {}", r[e]);
    }
    // The estimate's occupancy grid every 5 s of the 20 s (and again at the end, at 20 s).
    assert_eq!(
        r["/world/slam/grid"]["times"].as_u64(),
        Some(4),
        "{}",
        r["/world/slam/grid"]
    );
}

/// Relative luminance (sRGB, 0–1) of an RGBA colour given as 0xRRGGBBAA.
fn luminance(rgba: u64) -> f64 {
    let c = |shift: u32| {
        let v = ((rgba >> shift) & 0xFF) as f64 / 255.0;
        if v <= 0.04045 {
            v / 12.92
        } else {
            ((v + 0.055) / 1.055).powf(2.4)
        }
    };
    0.2126 * c(24) + 0.7152 * c(16) + 0.0722 * c(8)
}

#[test]
fn rrd_shows_the_world_upright_with_estimates_above_a_visible_truth_and_a_blueprint() {
    let dir = tempfile::tempdir().unwrap();
    let (mcap, rrd) = (dir.path().join("r.mcap"), dir.path().join("r.rrd"));
    let (capture, counts) = run_logged("two_rows.toml", 20.0, &mcap, Some(&rrd));
    let v = python("read_rrd_view.py", &rrd);
    // A layout: the world in a 2D view, four time series, on the sim_time timeline.
    let b = &v["blueprint"];
    assert_eq!(b["present"], true, "{b}");
    let views: Vec<&str> = b["views"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|x| x.as_str())
        .collect();
    assert_eq!(views.iter().filter(|&&c| c == "2D").count(), 1, "{views:?}");
    assert_eq!(
        views.iter().filter(|&&c| c == "TimeSeries").count(),
        4,
        "{views:?}"
    );
    assert_eq!(b["timeline"], "sim_time");
    // Upright: rerun's 2D views put +y down, and /world mirrors y, so mark_1 (y = +1.25 in the
    // world) has the smaller view y, i.e. is drawn above mark_5 (y = −1.25).
    let scale_y = v["world_scale"][1].as_f64().unwrap();
    let view_y = |m: &str| scale_y * v["true_marks"][m][1].as_f64().unwrap();
    assert!((v["true_marks"]["mark_1"][1].as_f64().unwrap() - 1.25).abs() < 1e-6);
    assert!(view_y("mark_1") < view_y("mark_5"), "{}", v["true_marks"]);
    // Colours that read on rerun's dark background (luminance ≥ 0.15, the background's is
    // about 0.005) and tell truth, odometry and SLAM apart.
    let color = |e: &str| {
        v["color"][e]
            .as_u64()
            .unwrap_or_else(|| panic!("{e}: no colour in {}", v["color"]))
    };
    let (truth, odo, slam, map) = (
        color("/world/truth/robot"),
        color("/world/odometry/robot"),
        color("/world/slam/robot"),
        color("/world/slam/map/marks"),
    );
    for (what, c) in [
        ("truth", truth),
        ("odometry", odo),
        ("slam", slam),
        ("map", map),
        ("true path", color("/world/truth/path/00")),
    ] {
        assert!(luminance(c) >= 0.15, "{what}: {c:#010x}");
    }
    let rgb = |c: u64| c >> 8;
    assert!(
        rgb(truth) != rgb(slam)
            && rgb(truth) != rgb(map)
            && rgb(slam) != rgb(map)
            && rgb(odo) != rgb(slam),
        "colours must differ"
    );
    // Estimates above the truth.
    let order = |e: &str| v["draw_order"][e].as_f64().unwrap_or_else(|| panic!("{e}"));
    let truth_top = [
        "/world/truth/marks",
        "/world/truth/robot",
        "/world/truth/path/00",
    ]
    .map(order)
    .into_iter()
    .fold(f64::MIN, f64::max);
    for e in [
        "/world/slam/robot",
        "/world/slam/robot_ellipse",
        "/world/slam/map/marks",
        "/world/slam/map/mark_ellipses",
        "/world/slam/path/00",
    ] {
        assert!(order(e) > truth_top, "{e}: {} ≤ {truth_top}", order(e));
    }
    // Ellipses and estimated marks sized in screen points (negative radii), so a 5 mm ellipse
    // stays visible when zoomed in.
    for e in [
        "/world/slam/robot_ellipse",
        "/world/slam/map/mark_ellipses",
        "/world/slam/map/marks",
    ] {
        assert!(
            v["radius"][e].as_f64().unwrap() < 0.0,
            "{e}: {}",
            v["radius"][e]
        );
    }
    // Every pose sample is on the paths (not one a second).
    assert_every_pose_sample_in_its_path(&v, counts[topics::TRUTH_POSE], &capture);
    // Scrubbed to any time, the viewer draws the whole path up to then (pieces and tail).
    assert_eq!(
        v["truth_path_incomplete_at"],
        serde_json::json!([]),
        "times at which the drawn path lacks samples"
    );
    // One piece every PIECE_S simulated seconds over the 20 s (and the sample at 20 s opens
    // one), each on a slot of its own, and no block yet.
    let pieces = 20 / mjslam::log::rrd::PIECE_S + 1;
    let mut expect: Vec<String> = (0..pieces)
        .map(|i| format!("/world/truth/path/{i:02}"))
        .collect();
    expect.push("/world/truth/path/tail".into());
    assert_eq!(v["path_entities"]["truth"], serde_json::json!(expect));
}

/// Each drawn path (read_rrd_view.py's `path_samples`) holds every pose sample of its source
/// once: the true poses logged, the odometry's and the SLAM steps' of the run.
fn assert_every_pose_sample_in_its_path(
    v: &serde_json::Value,
    truth_samples: u64,
    capture: &Capture,
) {
    assert_eq!(
        v["path_samples"]["truth"].as_u64(),
        Some(truth_samples),
        "{v}"
    );
    assert_eq!(
        v["path_samples"]["odometry"].as_u64(),
        Some(capture.odometry.len() as u64)
    );
    assert_eq!(
        v["path_samples"]["slam"].as_u64(),
        Some(capture.steps.len() as u64)
    );
}

/// Longer than two of the paths' blocks: the slots are reused and the blocks keep what they
/// drew, so the viewer still draws the whole path at every time, every pose sample is in it
/// once, and the number of path entities is the slots', the tail's and the blocks'.
#[test]
fn rrd_path_of_a_long_run_is_whole_at_every_time_on_a_bounded_set_of_entities() {
    use mjslam::log::rrd::{BLOCK_S, SLOTS};
    let dir = tempfile::tempdir().unwrap();
    let (mcap, rrd) = (dir.path().join("l.mcap"), dir.path().join("l.rrd"));
    let seconds = 2 * BLOCK_S + 25;
    let (capture, counts) = run_logged("office_long.toml", seconds as f64, &mcap, Some(&rrd));
    let v = common::python(
        "read_rrd_view.py",
        &[&rrd, Path::new("2.9"), Path::new(&BLOCK_S.to_string())],
    );
    assert_eq!(
        v["truth_path_incomplete_at"],
        serde_json::json!([]),
        "times at which the drawn path lacks samples"
    );
    assert_every_pose_sample_in_its_path(&v, counts[topics::TRUTH_POSE], &capture);
    for who in ["truth", "odometry", "slam"] {
        assert_eq!(
            v["path_blocks"][who], 2,
            "{who}: {}",
            v["path_entities"][who]
        );
        assert_eq!(
            v["path_entities"][who].as_array().unwrap().len() as u64,
            SLOTS + 1 + 2,
            "{who}: {}",
            v["path_entities"][who]
        );
    }
}

/// `rerun rrd compare --unordered X Y`: whether two recordings hold the same chunks.
fn rrd_compare(x: &Path, y: &Path) -> std::process::Output {
    Command::new(common::venv("rerun"))
        .args(["rrd", "compare", "--unordered"])
        .args([x, y])
        .output()
        .unwrap()
}

/// Asserts that rerun finds the same content in `x` and `y` (the start of its report if not).
fn assert_same_rrd_content(x: &Path, y: &Path) {
    let same = rrd_compare(x, y);
    assert!(
        same.status.success(),
        "{}",
        String::from_utf8_lossy(&same.stderr)
            .chars()
            .take(2000)
            .collect::<String>()
    );
}

#[test]
fn same_seed_same_rrd_content_and_another_seed_differs() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = common::repo().join("scenarios/two_rows.toml");
    let run = |name: &str, seed: &str| {
        let rrd = dir.path().join(name);
        let o = common::mjslam()
            .args([
                "run",
                scenario.to_str().unwrap(),
                "--duration",
                "15",
                "--seed",
                seed,
            ])
            .arg("--rrd")
            .arg(&rrd)
            .output()
            .unwrap();
        common::assert_ok(&o);
        rrd
    };
    let (a, b, c) = (run("a.rrd", "7"), run("b.rrd", "7"), run("c.rrd", "8"));
    assert_same_rrd_content(&a, &b);
    assert!(
        !rrd_compare(&a, &c).status.success(),
        "another seed must differ"
    );
    // The recording id comes from the scenario and seed.
    let ids = |p: &Path| {
        let o = Command::new(common::venv("python"))
            .arg("-c")
            .arg("import sys, rerun.experimental as r; print(r.RrdReader(sys.argv[1]).recordings()[0].recording_id)")
            .arg(p)
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout).trim().to_owned()
    };
    let (ia, ib, ic) = (ids(&a), ids(&b), ids(&c));
    assert!(!ia.is_empty());
    assert_eq!(ia, ib);
    assert_ne!(ia, ic);
}

/// `--rrd-no-footer`: the same recording without rerun's footer. Rerun reads it whole (the
/// content compares equal to the run with a footer), `rerun rrd verify` names the missing
/// footer and passes without the footer check, and `rerun rrd optimize` makes a copy that
/// passes with it.
#[test]
fn rrd_without_its_footer_is_the_same_recording_and_optimize_adds_one() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = common::repo().join("scenarios/two_rows.toml");
    let run = |name: &str, extra: &[&str]| {
        let rrd = dir.path().join(name);
        let o = common::mjslam()
            .args(["run", scenario.to_str().unwrap(), "--duration", "15"])
            .arg("--rrd")
            .arg(&rrd)
            .args(extra)
            .output()
            .unwrap();
        common::assert_ok(&o);
        rrd
    };
    let (with, without) = (
        run("with.rrd", &[]),
        run("without.rrd", &["--rrd-no-footer"]),
    );
    let rerun = |args: &[&str], files: &[&Path]| {
        Command::new(common::venv("rerun"))
            .args(args)
            .args(files)
            .output()
            .unwrap()
    };
    assert_same_rrd_content(&with, &without);
    common::assert_rrd_verifies(&with, "with its footer");
    let strict = rerun(&["rrd", "verify"], &[&without]);
    assert!(!strict.status.success(), "verify without a footer");
    assert!(
        String::from_utf8_lossy(&strict.stderr).contains("Missing RRD footer"),
        "{}",
        String::from_utf8_lossy(&strict.stderr)
    );
    let loose = rerun(&["rrd", "verify", "--check-footers=false"], &[&without]);
    common::assert_ok(&loose);
    let optimized = dir.path().join("optimized.rrd");
    let o = rerun(
        &["rrd", "optimize", "-o", optimized.to_str().unwrap()],
        &[&without],
    );
    common::assert_ok(&o);
    common::assert_rrd_verifies(&optimized, "optimized");
    // Without a footer the file is smaller by it.
    let size = |p: &Path| std::fs::metadata(p).unwrap().len();
    assert!(
        size(&without) < size(&with),
        "{} against {}",
        size(&without),
        size(&with)
    );
}

/// Bit for bit: f64 equality of every pose and covariance entry, of the map and of every
/// association decision. (The metrics' heading error is left out: it compares with the true
/// heading, which the log keeps as a quaternion.)
/// The steps as the log records them: the map and its σ only every 0.5 s of simulated time
/// (these maps have fewer than 100 features; larger ones are written less often).
fn as_logged(steps: &[StepLog]) -> Vec<StepLog> {
    let mut last: Option<u64> = None;
    steps
        .iter()
        .map(|s| {
            assert!(s.features.len() <= 100);
            let mut s = s.clone();
            if last.is_none_or(|t| s.stamp_ns >= t + 500_000_000) {
                last = Some(s.stamp_ns);
            } else {
                s.features.clear();
                s.metrics.feature_sigma_before.clear();
            }
            s
        })
        .collect()
}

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

fn replay_steps(path: &Path) -> mjslam::replay::mcap::Replay {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    mjslam::replay::mcap::replay(path, Default::default(), &mut mjslam::run::NoSink, &stop)
        .expect("replays")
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
        assert_same_estimates(&r.recorded_steps, &as_logged(&capture.steps));
    }
}

/// `src`'s log with every `/odometry` message passed through `f` and written back, as the JSON
/// `OdometryReading` on a `json` channel (the form of logs before 2026-12-21) if `json`, else
/// in protobuf as today; everything else copied as it is. Returns how many were rewritten.
fn rewrite_odometry(
    src: &Path,
    dst: &Path,
    json: bool,
    mut f: impl FnMut(&mut OdometryReading),
) -> usize {
    rewrite(src, dst, topics::ODOMETRY, json, |data| {
        let mut rec = mjslam::log::proto::decode(data).unwrap();
        f(&mut rec);
        if json {
            serde_json::to_vec(&rec).unwrap()
        } else {
            let mut b = Vec::new();
            mjslam::log::proto::encode(&rec, &mut b);
            b
        }
    })
}

/// `src`'s log with every message on `topic` passed through `f` and written back (on a `json`
/// channel if `json`, else on the channel's own encoding and schema); everything else copied as
/// it is. Returns how many were rewritten.
fn rewrite(
    src: &Path,
    dst: &Path,
    topic_to_rewrite: &str,
    json: bool,
    mut f: impl FnMut(&[u8]) -> Vec<u8>,
) -> usize {
    let bytes = std::fs::read(src).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(dst).unwrap());
    let mut w = mcap::Writer::new(file).unwrap();
    let mut channels = std::collections::BTreeMap::new();
    let mut rewritten = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let topic = m.channel.topic.as_str();
        let odometry = topic == topic_to_rewrite;
        let id = *channels.entry(m.channel.id).or_insert_with(|| {
            let schema = m.channel.schema.as_ref().unwrap();
            let (encoding, schema_id) = if odometry && json {
                let data = br#"{"type":"object"}"#;
                let id = w.add_schema(&schema.name, "jsonschema", data);
                ("json", id.unwrap())
            } else {
                let id = w.add_schema(&schema.name, &schema.encoding, &schema.data);
                (m.channel.message_encoding.as_str(), id.unwrap())
            };
            w.add_channel(schema_id, topic, encoding, &Default::default())
                .unwrap()
        });
        let data = if odometry {
            rewritten += 1;
            f(&m.data)
        } else {
            m.data.to_vec()
        };
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &data).unwrap();
    }
    w.finish().unwrap();
    rewritten
}

/// `/odometry` was JSON until 2026-12-21: a log of that form still replays to the online
/// estimate bit for bit. And protobuf, unlike JSON, can carry a NaN: replay refuses it in one
/// line that names the file, the message and the field.
#[test]
fn a_log_with_json_odometry_from_before_the_protobuf_replays_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let (capture, _) = run_logged("two_rows.toml", 30.0, &path, None);
    let old = dir.path().join("json_odometry.mcap");
    let n = rewrite_odometry(&path, &old, true, |_| {});
    assert_eq!(n, capture.odometry.len());
    let r = replay_steps(&old);
    assert!(r.warning.is_none() && r.notes.is_empty(), "{:?}", r.notes);
    assert_same_estimates(&r.steps, &capture.steps);

    let nan = dir.path().join("nan.mcap");
    let mut k = 0;
    rewrite_odometry(&path, &nan, false, |rec| {
        k += 1;
        if k == 1000 {
            rec.delta.as_mut().unwrap().dy = f64::NAN;
        }
    });
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let e = mjslam::replay::mcap::replay(&nan, Default::default(), &mut mjslam::run::NoSink, &stop)
        .err()
        .expect("refused");
    let msg = format!("{e:#}");
    let t = capture.odometry[999].stamp_ns;
    assert_eq!(
        msg,
        format!(
            "{}: a /odometry message at t = {t} ns: delta.dy is NaN, expected a finite number",
            nan.display()
        )
    );
    // The log as a source: its records up to the bad one, which is a typed error naming the
    // file, the topic and the time.
    let mut odometry = 0;
    let mut error = None;
    for r in mjslam::source::mcap::open(&nan).unwrap() {
        match r {
            Ok(mjslam::run::Event::Odometry(_)) => odometry += 1,
            Ok(_) => {}
            Err(e) => error = Some(e),
        }
    }
    assert_eq!(odometry, 999);
    let e = error.expect("the bad record is an error");
    assert_eq!(e.file, nan);
    assert_eq!(
        e.place,
        mjslam::source::Place::Message {
            topic: topics::ODOMETRY.into(),
            index: None,
            log_time_ns: t
        }
    );
    assert!(
        matches!(&*e.problem, mjslam::source::Problem::Format(s) if s.contains("delta.dy is NaN")),
        "{e}"
    );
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
    let alt = mjslam::replay::mcap::replay(
        &path,
        mjslam::replay::mcap::With::slam(Some(&slam)),
        &mut mjslam::run::NoSink,
        &stop,
    )
    .unwrap();
    let same = replay_steps(&path);
    let lines =
        |r: &mjslam::replay::mcap::Replay| r.summary.slam.as_ref().unwrap().final_map().len();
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
    let e = mjslam::replay::mcap::replay(
        &garbage,
        Default::default(),
        &mut mjslam::run::NoSink,
        &stop,
    )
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
    assert_same_estimates(&as_logged(&replayed.steps), &replayed.recorded_steps);
    common::assert_rrd_verifies(&rrd, "after SIGINT");
}

#[test]
fn mcap_scene_keeps_the_world_on_its_own_topic_and_tf_without_slam() {
    let dir = tempfile::tempdir().unwrap();
    // Two rows of poles, without [slam]: /tf must still place the lidar.
    let path = dir.path().join("noslam.mcap");
    let mut s = common::scenario("two_rows.toml");
    s.scenario.duration = 12.0;
    s.scenario.slam = None;
    let mut sink = McapSink::create(&path).unwrap();
    let summary = Mission::new(s).unwrap().run(&mut sink).unwrap();
    sink.finish(Some(&summary.end)).unwrap();
    let scans = sink.counts()[topics::LIDAR_SCAN];
    let r = python("read_scene.py", &path);
    // The world at t = 0 and again every 5 s, so a seek that restores only the latest message
    // of each topic keeps it.
    let times: Vec<u64> = r["world_times"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_u64().unwrap())
        .collect();
    assert_eq!(times.first(), Some(&0), "{r}");
    assert_eq!(times.len(), 3, "t = 0, 5, 10 s: {times:?}");
    assert!(
        times
            .windows(2)
            .all(|w| w[1] - w[0] <= 5_000_000_000 + 10_000_000)
    );
    // The eight poles stand on the floor.
    let cylinders = r["cylinders"].as_array().unwrap();
    assert_eq!(cylinders.len(), 8, "{r}");
    for c in cylinders {
        assert!(c[0].as_f64().unwrap().abs() < 1e-9, "base at z = {}", c[0]);
        assert!(c[1].as_f64().unwrap() > 0.5, "height {}", c[1]);
    }
    assert_eq!(r["map_messages"], 0, "no SLAM, no map");
    assert_eq!(r["tf_messages"].as_u64(), Some(scans), "a /tf per scan");
    assert_eq!(
        r["tf_frames"],
        serde_json::json!([["base_link", "lidar"], ["world", "base_link"]])
    );
    // With SLAM, the walls of the office come on /scene/world and the map on /scene/map.
    let office = dir.path().join("office.mcap");
    let (capture, _) = run_logged("office.toml", 6.0, &office, None);
    let r = python("read_scene.py", &office);
    assert!(r["world_lines"].as_u64().unwrap() >= 4, "{r}");
    let steps = capture.steps.len() as u64;
    assert_eq!(r["map_messages"].as_u64(), Some(steps));
    // The robot's ellipse at every step, the map every 0.5 s (13 times in 6 s).
    assert_eq!(r["map_entities"]["slam_robot"].as_u64(), Some(steps), "{r}");
    assert_eq!(r["map_entities"]["slam"].as_u64(), Some(13), "{r}");
}

/// A port nothing listens on (bound and released).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Waits for `child` at most `secs` s; kills it and fails if it is still running.
fn wait_at_most(
    child: &mut std::process::Child,
    secs: u64,
    what: &str,
) -> std::process::ExitStatus {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(secs);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            panic!("{what}: still running after {secs} s");
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

#[test]
fn connect_streams_the_run_to_a_rerun_server_and_fails_fast_without_one() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = common::repo().join("scenarios/two_rows.toml");
    let mjslam = |url: &str| {
        common::mjslam()
            .args(["run", scenario.to_str().unwrap(), "--duration", "10"])
            .args(["--connect", url])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    // Nothing listening: a clear one-line error, exit 1, at once.
    let url = format!("rerun+http://127.0.0.1:{}/proxy", free_port());
    let mut child = mjslam(&url);
    let status = wait_at_most(&mut child, 20, "--connect to nothing");
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    assert_eq!(status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&url) && stderr.contains("no rerun viewer is listening"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    // A rerun gRPC server (the rerun CLI saving what it receives) gets the run's entities. The
    // CLI keeps its settings in a folder of the test's own, its usage analytics off (nothing of
    // the test's leaves the machine, nothing is written to the user's settings). SIGINT is set
    // back to its default in it: a test run started in the background by a shell without job
    // control inherits SIGINT ignored, and the CLI's Python wrapper then ignores the Ctrl-C
    // below (seen: the server still running after 20 s, on every such run).
    let config = dir.path().join("rerun-config");
    let rerun = || {
        use std::os::unix::process::CommandExt;
        let mut c = Command::new(common::venv("rerun"));
        c.env("XDG_CONFIG_HOME", &config)
            .env("XDG_DATA_HOME", &config)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null());
        // SAFETY: between fork and exec only `signal`, which is async-signal-safe, is called.
        unsafe {
            c.pre_exec(|| {
                libc::signal(libc::SIGINT, libc::SIG_DFL);
                Ok(())
            });
        }
        c
    };
    assert!(
        rerun()
            .args(["analytics", "disable"])
            .status()
            .unwrap()
            .success()
    );
    let port = free_port();
    let received = dir.path().join("received.rrd");
    let mut server = rerun()
        .args(["--port", &port.to_string(), "--save"])
        .arg(&received)
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            std::time::Instant::now() < deadline,
            "the rerun server did not start"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let mut child = mjslam(&format!("rerun+http://127.0.0.1:{port}/proxy"));
    let status = wait_at_most(&mut child, 60, "--connect to a server");
    assert!(status.success());
    // Let the server write what it got, then stop it as Ctrl-C would.
    std::thread::sleep(std::time::Duration::from_secs(1));
    unsafe_sigint(server.id());
    wait_at_most(&mut server, 20, "the rerun server");
    let r = python("read_rrd.py", &received);
    assert_eq!(
        r["/world/slam/robot"]["times"].as_u64(),
        Some(101),
        "scans at 0, 0.1, …, 10 s: {r}"
    );
    assert_eq!(r["/world/truth/marks"]["static"], true, "{r}");
}

/// Sends SIGINT to `pid` (the `kill` command: no libc binding needed).
fn unsafe_sigint(pid: u32) {
    let ok = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -INT {pid}");
}

#[test]
fn rrd_grows_linearly_with_the_mission() {
    // The paths are sent in per-second pieces, never re-sent whole: twice the mission, at most
    // 2.2 times the file (it was 4.07× when the paths were re-logged every second).
    let dir = tempfile::tempdir().unwrap();
    let scenario = common::repo().join("scenarios/loop.toml");
    let size = |secs: &str| {
        let rrd = dir.path().join(format!("loop_{secs}.rrd"));
        let o = common::mjslam()
            .args(["run", scenario.to_str().unwrap(), "--duration", secs])
            .arg("--rrd")
            .arg(&rrd)
            .output()
            .unwrap();
        common::assert_ok(&o);
        std::fs::metadata(&rrd).unwrap().len() as f64
    };
    let (t, t2) = (size("60"), size("120"));
    assert!(t2 <= 2.2 * t, "60 s: {t} B, 120 s: {t2} B ({:.2}×)", t2 / t);
    assert!(
        t2 > 1.2 * t,
        "the longer run must hold more: {t} B vs {t2} B"
    );
}

/// `src`'s log with its `/run/start` record passed through `f` (as JSON) and written back.
fn rewrite_start(src: &Path, dst: &Path, mut f: impl FnMut(&mut Value)) {
    let n = rewrite(src, dst, topics::RUN_START, false, |data| {
        let mut v: Value = serde_json::from_slice(data).unwrap();
        f(&mut v);
        serde_json::to_vec(&v).unwrap()
    });
    assert_eq!(n, 1);
}

/// `mjslam ARGS…` with `dir` as the working directory.
fn mjslam_in(dir: &Path, args: &[&std::ffi::OsStr]) -> std::process::Output {
    common::mjslam()
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

/// A log is data: a log whose recorded scenario names a process estimator (here crafted to
/// `sh -c 'touch MARKER'`) is not replayed by running that command. Without a flag the replay
/// exits 1 with one line that shows the command and names the flag; with `--estimator-cmd` the
/// given command runs instead, and with `--estimator ekf` the built-in one, which (the log's
/// steps being the EKF's) is the recorded estimate bit for bit. The marker never appears.
#[test]
fn a_replay_runs_no_command_named_by_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    run_logged("two_rows.toml", 10.0, &path, None);
    let marker = dir.path().join("MARKER");
    let crafted = dir.path().join("crafted.mcap");
    let touch = format!("touch {}", marker.display());
    rewrite_start(&path, &crafted, |start| {
        let mut scenario: toml::Table =
            toml::from_str(start["scenario_toml"].as_str().unwrap()).unwrap();
        let mut estimator = toml::Table::new();
        estimator.insert("kind".into(), "process".into());
        estimator.insert(
            "command".into(),
            toml::Value::Array(vec!["sh".into(), "-c".into(), touch.clone().into()]),
        );
        scenario.insert("estimator".into(), toml::Value::Table(estimator));
        start["scenario_toml"] = Value::String(toml::to_string(&scenario).unwrap());
    });
    let repo = common::repo();
    let o = mjslam_in(&repo, &["replay".as_ref(), crafted.as_os_str()]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert_eq!(
        stderr,
        format!(
            "error: {}: the run's estimator was the process `sh -c 'touch {}'`; a replay runs no \
             command named by a log: give the command to run with --estimator-cmd COMMAND (or a \
             built-in estimator with --estimator)\n",
            crafted.display(),
            marker.display()
        )
    );
    assert!(!marker.exists(), "the log's command ran");

    let python = common::venv("python");
    let odometry = format!(
        "{} {}",
        python.display(),
        repo.join("examples/estimators/odometry.py").display()
    );
    let o = mjslam_in(
        &repo,
        &[
            "replay".as_ref(),
            crafted.as_os_str(),
            "--estimator-cmd".as_ref(),
            odometry.as_ref(),
        ],
    );
    let out = common::assert_ok(&o);
    assert!(out.contains("estimator            odometry.py"), "{out}");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains(&format!(
            "replay: the estimator is the process `{odometry}` (from --estimator-cmd)"
        )),
        "{stderr}"
    );
    let o = mjslam_in(
        &repo,
        &[
            "replay".as_ref(),
            crafted.as_os_str(),
            "--estimator".as_ref(),
            "ekf".as_ref(),
        ],
    );
    let out = common::assert_ok(&o);
    assert!(
        out.contains("the estimate is the recorded one, bit for bit"),
        "{out}"
    );
    assert!(!marker.exists(), "the log's command ran");
}

/// A log holds what its replay needs: logs of two_rows (the EKF), slippery (the EKF fusing the
/// gyro, told the IMU and the robot's track), two_rows with FastSLAM and with a process
/// estimator, each copied alone into an empty folder and replayed with that folder as the
/// working directory, are the recorded estimate bit for bit. A log written before the
/// description was recorded (its `/run/start` without it) still replays where its URDF is
/// found, saying so in one line, and elsewhere fails in one line naming the URDF. A recorded
/// robot outside a URDF's ranges is refused in one line.
#[test]
fn a_log_copied_alone_replays_bit_for_bit_from_any_folder() {
    let repo = common::repo();
    let python = common::venv("python");
    let odometry = format!(
        "{} {}",
        python.display(),
        repo.join("examples/estimators/odometry.py").display()
    );
    let runs: [(&str, &[&str], &[&str]); 4] = [
        ("scenarios/two_rows.toml", &[], &[]),
        ("scenarios/slippery.toml", &[], &[]),
        ("scenarios/two_rows.toml", &["--estimator", "fastslam"], &[]),
        (
            "scenarios/two_rows.toml",
            &["--estimator-cmd", &odometry],
            &["--estimator-cmd", &odometry],
        ),
    ];
    let made = tempfile::tempdir().unwrap();
    for (k, (scenario, run_args, replay_args)) in runs.iter().enumerate() {
        let log = made.path().join(format!("run{k}.mcap"));
        common::assert_ok(
            &common::mjslam()
                .args(["run", scenario, "--duration", "15", "--mcap"])
                .arg(&log)
                .args(*run_args)
                .current_dir(&repo)
                .output()
                .unwrap(),
        );
        let alone = tempfile::tempdir().unwrap();
        std::fs::copy(&log, alone.path().join("copy.mcap")).unwrap();
        let o = common::mjslam()
            .args(["replay", "copy.mcap"])
            .args(*replay_args)
            .current_dir(alone.path())
            .output()
            .unwrap();
        let out = common::assert_ok(&o);
        assert!(
            out.contains("the estimate is the recorded one, bit for bit"),
            "{scenario} {run_args:?}: {out}"
        );
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!stderr.contains("warning"), "{scenario}: {stderr}");
    }

    // slippery's log as it was written before 2026-12-25: no description in its start.
    let old = made.path().join("old.mcap");
    rewrite_start(&made.path().join("run1.mcap"), &old, |start| {
        start
            .as_object_mut()
            .unwrap()
            .remove("description")
            .unwrap();
    });
    let o = mjslam_in(&repo, &["replay".as_ref(), old.as_os_str()]);
    let out = common::assert_ok(&o);
    assert!(
        out.contains("the estimate is the recorded one, bit for bit"),
        "{out}"
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    let notes: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("warning"))
        .collect();
    assert_eq!(
        notes,
        [format!(
            "warning: {}: a log written before logs recorded the robot's description \
             (2026-12-25): the robot read from scenarios/../models/diffbot.urdf",
            old.display()
        )]
    );
    let elsewhere = tempfile::tempdir().unwrap();
    let o = mjslam_in(elsewhere.path(), &["replay".as_ref(), old.as_os_str()]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("a log written before logs recorded the robot's description")
            && stderr.contains("scenarios/../models/diffbot.urdf"),
        "{stderr}"
    );

    // The recorded robot is checked as a URDF's would be: a crafted track is one line.
    let crafted = made.path().join("crafted.mcap");
    rewrite_start(&made.path().join("run1.mcap"), &crafted, |start| {
        start["description"]["robot"]["track"] = serde_json::json!(1e308);
    });
    let o = mjslam_in(elsewhere.path(), &["replay".as_ref(), crafted.as_os_str()]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(
        String::from_utf8_lossy(&o.stderr),
        format!(
            "error: {}: the /run/start record's description: robot.track: expected a number in \
             [0.02, 5] m, found 1e308\n",
            crafted.display()
        )
    );
}
