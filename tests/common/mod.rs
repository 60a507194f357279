//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use mjslam::msg::{LaserScan, OdometryDelta, WheelTicks};
use mjslam::robot::RobotDescription;
use mjslam::run::{Event, Sink};
use mjslam::scenario::LoadedScenario;
use mjslam::truth::{BeamTruth, GroundTruth};

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A committed file generated from the code (`path`, from the repository's root) is `text`:
/// with the environment variable `var` set it is written first; otherwise a difference fails,
/// saying how to regenerate it (`var=1 command`).
#[track_caller]
pub fn assert_generated(path: &str, text: &str, var: &str, command: &str) {
    let file = repo().join(path);
    if std::env::var_os(var).is_some() {
        std::fs::create_dir_all(file.parent().unwrap()).unwrap();
        std::fs::write(&file, text).unwrap();
    }
    let committed = std::fs::read_to_string(&file)
        .unwrap_or_else(|e| panic!("{path}: {e} ({var}=1 {command} writes it)"));
    assert!(
        committed == text,
        "{path} is not what the code gives today: regenerate it with {var}=1 {command}"
    );
}

/// The mjslam binary as a command to add arguments to: every test runs the CLI through here.
pub fn mjslam() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_mjslam"))
}

/// Asserts that a run of the binary succeeded, showing its exit status and stderr if not;
/// returns its stdout as text.
#[track_caller]
pub fn assert_ok(o: &std::process::Output) -> String {
    assert!(
        o.status.success(),
        "mjslam failed ({}): {}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// `mjslam replay LOG EXTRA…` from the repository's root, which must succeed: its stdout.
pub fn replay(log: &std::path::Path, extra: &[&str]) -> String {
    assert_ok(
        &mjslam()
            .arg("replay")
            .arg(log)
            .args(extra)
            .current_dir(repo())
            .output()
            .unwrap(),
    )
}

pub fn robot() -> RobotDescription {
    RobotDescription::load(&repo().join("models/diffbot.urdf")).expect("the shipped URDF loads")
}

pub fn scenario(name: &str) -> LoadedScenario {
    LoadedScenario::load(&repo().join("scenarios").join(name)).expect("shipped scenario loads")
}

/// Writes `text` to `name` in a fresh temporary folder; returns the folder (kept alive by the
/// caller) and the file's path.
pub fn temp_file(name: &str, text: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join(name);
    std::fs::write(&path, text).expect("write temp file");
    (dir, path)
}

/// Keeps everything a mission produced.
#[derive(Default)]
pub struct Recorder {
    pub truth: Vec<GroundTruth>,
    pub ticks: Vec<WheelTicks>,
    pub deltas: Vec<OdometryDelta>,
    pub scans: Vec<LaserScan>,
    pub hits: Vec<Vec<BeamTruth>>,
}

impl Recorder {
    fn truth(&mut self, truth: &GroundTruth) {
        self.truth.push(*truth);
    }

    fn wheel_ticks(&mut self, ticks: &WheelTicks) {
        self.ticks.push(*ticks);
    }

    fn odometry(
        &mut self,
        _stamp_ns: u64,
        delta: Option<&OdometryDelta>,
        _pose: &mjslam::geometry::Pose2,
    ) {
        if let Some(d) = delta {
            self.deltas.push(*d);
        }
    }

    fn scan(&mut self, scan: &LaserScan, truth: &[BeamTruth]) {
        self.scans.push(scan.clone());
        self.hits.push(truth.to_vec());
    }
}

impl Sink for Recorder {
    fn event(&mut self, event: &Event) {
        match event {
            Event::Truth(t) => self.truth(t),
            Event::WheelTicks(t) => self.wheel_ticks(t),
            Event::Odometry(o) => self.odometry(o.stamp_ns, o.delta.as_ref(), &o.pose),
            Event::Scan(s) => self.scan(&s.scan, &s.truth),
            _ => {}
        }
    }
}

/// Starts `mjslam run` on the office route for a long time (100 laps) with both logs, in `dir`;
/// returns the MCAP and .rrd paths and the running process.
pub fn long_logged_run(dir: &std::path::Path) -> (PathBuf, PathBuf, std::process::Child) {
    let text = std::fs::read_to_string(repo().join("scenarios/office.toml"))
        .expect("the shipped office scenario")
        .replace("../models/", &format!("{}/models/", repo().display()))
        .replace("duration = 300.0", "duration = 100000.0")
        .replace("[route]\n", "[route]\nlaps = 100\n");
    let scenario = dir.join("long.toml");
    std::fs::write(&scenario, text).expect("write the scenario");
    let (mcap, rrd) = (dir.join("run.mcap"), dir.join("run.rrd"));
    let child = mjslam()
        .arg("run")
        .arg(&scenario)
        .arg("--mcap")
        .arg(&mcap)
        .arg("--rrd")
        .arg(&rrd)
        .current_dir(dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the binary starts");
    (mcap, rrd, child)
}

/// Runs `tests/py/<script>` with `args` in the test venv's Python; what it prints, as JSON.
pub fn python(script: &str, args: &[&std::path::Path]) -> serde_json::Value {
    let out = std::process::Command::new(venv("python"))
        .arg(repo().join("tests/py").join(script))
        .args(args)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "{script} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the script prints JSON")
}

/// A tool of the test venv (`scripts/setup.sh --test`).
pub fn venv(tool: &str) -> PathBuf {
    let p = repo().join(".venv/bin").join(tool);
    assert!(
        p.exists(),
        "{} is missing: the test command (scripts/dev test) installs it with scripts/setup.sh --test",
        p.display()
    );
    p
}

/// Asserts that rerun's own `rerun rrd verify` accepts the recording (`what` names the case).
pub fn assert_rrd_verifies(rrd: &std::path::Path, what: &str) {
    let verify = std::process::Command::new(venv("rerun"))
        .args(["rrd", "verify"])
        .arg(rrd)
        .output()
        .expect("rerun runs");
    assert!(
        verify.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&verify.stderr)
    );
}
