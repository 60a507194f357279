//! Property tests of the three parsers of outside input: the scenario reader, the URDF reader
//! and the MCAP replay reader. Every mutated input ends in a value that is in range, or in an
//! error of one line; never a panic, an abort or NaN.
//!
//! The suite runs a few hundred cases of each (seeded, so a failure reproduces). `scripts/dev
//! fuzz` runs the same properties with `MJSLAM_FUZZ_CASES` cases each, in the release build.

use crate::common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use mjslam::log::mcap::McapSink;
use mjslam::mission::Mission;
use mjslam::robot::RobotDescription;
use mjslam::run::{NoSink, Sink};
use mjslam::scenario::LoadedScenario;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// Cases of a parser property: `MJSLAM_FUZZ_CASES`, or `quick` in the suite.
fn cases(quick: u32) -> u32 {
    from_env("MJSLAM_FUZZ_CASES", quick)
}

fn from_env(var: &str, default: u32) -> u32 {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A seeded runner of `cases` cases: the same cases on every run.
fn runner(cases: u32) -> TestRunner {
    let config = Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    };
    TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha))
}

/// Values that broke parsers before: out of range, of the wrong type, huge, tiny, not a number.
const HOSTILE: &[&str] = &[
    "0",
    "-1",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "-inf",
    "1e-320",
    "4294967295",
    "18446744073709551615",
    "-9223372036854775808",
    "\"x\"",
    "true",
    "[]",
    "[1, 2]",
    "{}",
    "[nan, inf, 0]",
    "{ probability = 1.5 }",
    "{ d2 = -1 }",
    "\"\u{1b}[31m\"",
    "0.5",
];

/// A mutation of a text: a value replaced, a line deleted or repeated, bytes inserted.
#[derive(Debug, Clone)]
enum Edit {
    Value(usize, usize),
    Delete(usize),
    Repeat(usize),
    Insert(usize, String),
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    let edit = prop_oneof![
        4 => (any::<usize>(), 0..HOSTILE.len()).prop_map(|(l, v)| Edit::Value(l, v)),
        1 => any::<usize>().prop_map(Edit::Delete),
        1 => any::<usize>().prop_map(Edit::Repeat),
        1 => (any::<usize>(), "\\PC{0,8}|[=\\[\\]{}\"'#\n.]{1,4}").prop_map(|(p, s)| Edit::Insert(p, s)),
    ];
    prop::collection::vec(edit, 1..4)
}

/// Applies TOML-style edits (`key = value` lines); for XML the value is an attribute's.
fn apply(text: &str, edits: &[Edit], xml: bool) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    for e in edits {
        let n = lines.len().max(1);
        match e {
            Edit::Value(l, v) => {
                let line = &mut lines[l % n];
                let hostile = HOSTILE[*v].trim_matches('"');
                if xml {
                    // The first attribute value of the line.
                    if let Some(a) = line.find("=\"")
                        && let Some(b) = line[a + 2..].find('"')
                    {
                        line.replace_range(a + 2..a + 2 + b, hostile);
                    }
                } else if let Some(eq) = line.find('=') {
                    line.replace_range(eq + 1.., &format!(" {}", HOSTILE[*v]));
                }
            }
            Edit::Delete(l) => {
                if !lines.is_empty() {
                    lines.remove(l % n);
                }
            }
            Edit::Repeat(l) => {
                let line = lines[l % n].clone();
                lines.insert(l % n, line);
            }
            Edit::Insert(p, s) => {
                let line = &mut lines[p % n];
                let at = line
                    .char_indices()
                    .map(|(i, _)| i)
                    .nth(p % (line.chars().count() + 1))
                    .unwrap_or(line.len());
                line.insert_str(at, s);
            }
        }
    }
    lines.join("\n")
}

/// The shipped scenarios with absolute model paths.
fn scenarios() -> &'static Vec<(PathBuf, String)> {
    static S: OnceLock<Vec<(PathBuf, String)>> = OnceLock::new();
    S.get_or_init(|| {
        let models = format!("{}/models/", common::repo().display());
        ["two_rows.toml", "office.toml", "loop.toml", "mixed.toml"]
            .iter()
            .map(|name| {
                let path = common::repo().join("scenarios").join(name);
                let text = std::fs::read_to_string(&path)
                    .unwrap()
                    .replace("../models/", &models);
                (path, text)
            })
            .collect()
    })
}

/// One error line that names the file.
fn assert_one_line(e: &dyn std::fmt::Display, file: &Path) {
    let msg = e.to_string();
    assert!(!msg.contains('\n'), "more than one line: {msg}");
    assert!(
        msg.contains(&file.display().to_string()),
        "the file is not named: {msg}"
    );
    assert!(msg.len() < 2000, "{} characters", msg.len());
}

#[test]
fn mutated_scenarios_parse_to_values_in_range_or_one_line_errors() {
    let mut runner = runner(cases(400));
    runner
        .run(&(0..4usize, edits()), |(k, edits)| {
            let (path, text) = &scenarios()[k];
            let mutated = apply(text, &edits, false);
            match LoadedScenario::parse(&mutated, path) {
                Ok(s) => {
                    // What is accepted builds the estimator's parameters, all finite.
                    if let Some(slam) = &s.scenario.slam {
                        let p = mjslam::harness::params(slam);
                        for g in [p.points, p.lines] {
                            prop_assert!(g.accept.is_finite() && g.new.is_finite(), "{p:?}");
                        }
                    }
                    let toml = s.resolved_toml().expect("an accepted scenario serializes");
                    let again = LoadedScenario::parse(&toml, path).expect("and parses again");
                    prop_assert_eq!(again.scenario, s.scenario);
                }
                Err(e) => assert_one_line(&e, path),
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn accepted_mutated_scenarios_run_to_a_finite_summary() {
    // Fewer cases (`MJSLAM_FUZZ_RUNS`): each loads a world and runs a simulated second.
    let runs = from_env("MJSLAM_FUZZ_RUNS", 24);
    let mut runner = runner(runs);
    let ran = std::cell::Cell::new(0);
    runner
        .run(&(0..4usize, edits()), |(k, edits)| {
            let (path, text) = &scenarios()[k];
            let Ok(mut s) = LoadedScenario::parse(&apply(text, &edits, false), path) else {
                return Ok(());
            };
            s.scenario.duration = s.scenario.duration.min(1.0);
            match Mission::new(s).and_then(|mut m| m.run(&mut NoSink)) {
                Ok(summary) => {
                    ran.set(ran.get() + 1);
                    let text = format!("{summary}");
                    prop_assert!(!text.contains("NaN") && !text.contains("inf"), "{}", text);
                }
                Err(e) => prop_assert!(!format!("{e:#}").contains('\n'), "{e:#}"),
            }
            Ok(())
        })
        .unwrap();
    assert!(ran.get() > 0 || runs < 24, "no mutated scenario ran");
}

#[test]
fn mutated_urdfs_parse_to_robots_in_range_or_one_line_errors() {
    let path = common::repo().join("models/diffbot.urdf");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut runner = runner(cases(400));
    runner
        .run(&edits(), |edits| {
            match RobotDescription::parse(&apply(&text, &edits, true), &path) {
                Ok(r) => {
                    prop_assert!(r.wheel_radius() > 0.0 && r.wheel_radius() <= 10.0);
                    prop_assert!(r.track().is_finite() && r.chassis_inertial.mass > 0.0);
                }
                Err(e) => assert_one_line(&e, &path),
            }
            Ok(())
        })
        .unwrap();
}

/// A small log: half a second of two_rows (five scans).
fn small_log() -> &'static Vec<u8> {
    static LOG: OnceLock<Vec<u8>> = OnceLock::new();
    LOG.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("small.mcap");
        let mut s = common::scenario("two_rows.toml");
        s.scenario.duration = 0.5;
        let mut sink = McapSink::create(&path).unwrap();
        let summary = Mission::new(s).unwrap().run(&mut sink).unwrap();
        sink.finish(Some(&summary.end)).unwrap();
        std::fs::read(&path).unwrap()
    })
}

/// A corruption of a log: cut, a bit flipped, a span dropped or repeated, a hostile length.
#[derive(Debug, Clone)]
enum Damage {
    Truncate(usize),
    Flip(usize, u8),
    Drop(usize, usize),
    Repeat(usize, usize),
    Length(usize, u64),
}

fn damage() -> impl Strategy<Value = Vec<Damage>> {
    let d = prop_oneof![
        1 => any::<usize>().prop_map(Damage::Truncate),
        3 => (any::<usize>(), 0..8u8).prop_map(|(p, b)| Damage::Flip(p, b)),
        1 => (any::<usize>(), 1..4096usize).prop_map(|(p, n)| Damage::Drop(p, n)),
        1 => (any::<usize>(), 1..4096usize).prop_map(|(p, n)| Damage::Repeat(p, n)),
        1 => (any::<usize>(), prop_oneof![Just(u64::MAX), Just(1u64 << 40), any::<u64>()])
            .prop_map(|(p, v)| Damage::Length(p, v)),
    ];
    prop::collection::vec(d, 1..3)
}

fn corrupt(bytes: &[u8], damage: &[Damage]) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for d in damage {
        let n = b.len().max(1);
        match *d {
            Damage::Truncate(p) => b.truncate(p % n),
            Damage::Flip(p, bit) => {
                if !b.is_empty() {
                    b[p % n] ^= 1 << bit;
                }
            }
            Damage::Drop(p, len) => {
                let a = p % n;
                b.drain(a..(a + len).min(b.len()));
            }
            Damage::Repeat(p, len) => {
                let a = p % n;
                let span = b[a..(a + len).min(b.len())].to_vec();
                b.splice(a..a, span);
            }
            Damage::Length(p, v) => {
                let a = p % n;
                if a + 8 <= b.len() {
                    b[a..a + 8].copy_from_slice(&v.to_le_bytes());
                }
            }
        }
    }
    b
}

#[test]
fn corrupt_logs_replay_to_finite_estimates_or_one_line_errors() {
    let bytes = small_log();
    let path = Path::new("fuzzed.mcap");
    let mut runner = runner(cases(300));
    runner
        .run(&damage(), |damage| {
            let data = corrupt(bytes, &damage);
            let mut sink = NoSink;
            match mjslam::replay::mcap::replay_bytes(&data, path, Default::default(), &mut sink) {
                Ok(r) => {
                    for s in &r.steps {
                        prop_assert!(s.pose.x.is_finite() && s.pose.y.is_finite());
                        prop_assert!(s.pose_covariance.iter().flatten().all(|v| v.is_finite()));
                    }
                    prop_assert!(r.summary.end.sim_time.is_finite());
                }
                Err(e) => {
                    let msg = format!("{e:#}");
                    prop_assert!(
                        !msg.contains('\n') && msg.contains("fuzzed.mcap"),
                        "{}",
                        msg
                    );
                }
            }
            let _ = sink.finish(None);
            Ok(())
        })
        .unwrap();
}

/// The address space a fuzzed run may take (`ulimit -v`, KiB): 2 GiB. An allocation the
/// input talks the program into beyond it fails, and the run must still end in exit 0 or 1.
const ADDRESS_SPACE_KIB: u64 = 2 << 20;

/// Runs `mjslam` with `args` under [`ADDRESS_SPACE_KIB`], killing it after `limit` (a hang
/// fails the property).
fn run_bounded(args: &[&std::ffi::OsStr], limit: std::time::Duration) -> std::process::Output {
    let child = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v {ADDRESS_SPACE_KIB} && exec \"$0\" \"$@\""
        ))
        .arg(env!("CARGO_BIN_EXE_mjslam"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the binary runs");
    let id = child.id();
    let t0 = std::time::Instant::now();
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = done.clone();
    let watchdog = std::thread::spawn(move || {
        while !flag.load(std::sync::atomic::Ordering::Relaxed) {
            if t0.elapsed() > limit {
                let _ = std::process::Command::new("kill")
                    .args(["-KILL", &id.to_string()])
                    .status();
                return true;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        false
    });
    let out = child.wait_with_output().expect("waits");
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    assert!(!watchdog.join().unwrap(), "hung: killed after {limit:?}");
    out
}

#[test]
fn mutated_worlds_run_or_fail_with_one_line() {
    // Each case is a process (MuJoCo may end one on a model it cannot hold): fewer cases.
    let runs = from_env("MJSLAM_FUZZ_RUNS", 24);
    let dir = tempfile::tempdir().unwrap();
    let worlds: Vec<String> = ["two_rows.xml", "office.xml"]
        .iter()
        .map(|w| std::fs::read_to_string(common::repo().join("models/worlds").join(w)).unwrap())
        .collect();
    let robot = common::repo().join("models/diffbot.urdf");
    let mut runner = runner(runs);
    runner
        .run(&(0..2usize, edits()), |(k, edits)| {
            let world = dir.path().join("w.xml");
            std::fs::write(&world, apply(&worlds[k], &edits, true)).unwrap();
            let scenario = dir.path().join("w.toml");
            std::fs::write(
                &scenario,
                format!(
                    "world = \"{}\"\nrobot = \"{}\"\nduration = 0.5\n\n[route]\nwaypoints = [[1.0, 0.0]]\n",
                    world.display(),
                    robot.display()
                ),
            )
            .unwrap();
            let out = run_bounded(
                &["run".as_ref(), scenario.as_os_str()],
                std::time::Duration::from_secs(60),
            );
            let (stdout, stderr) = (
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr),
            );
            match out.status.code() {
                Some(0) => prop_assert!(!stdout.contains("NaN"), "{}", stdout),
                Some(1) => {
                    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
                    prop_assert!(lines.len() == 1 && lines[0].starts_with("error: "), "{}", stderr);
                    prop_assert!(!stderr.contains("panicked"), "{}", stderr);
                }
                other => prop_assert!(false, "exit {:?} (a signal?): {}", other, stderr),
            }
            Ok(())
        })
        .unwrap();
}

/// What a property's run of the binary must end in: a summary without `inf` or `NaN` (exit 0)
/// or one error line (exit 1); never a signal (an abort on an allocation, a kill).
fn assert_clean_end(out: &std::process::Output) -> Result<(), TestCaseError> {
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    prop_assert!(!stderr.contains("panicked"), "{}", stderr);
    match out.status.code() {
        Some(0) => prop_assert!(
            !stdout.contains("NaN") && !stdout.contains("inf"),
            "{}",
            stdout
        ),
        Some(1) => {
            let errors: Vec<&str> = stderr
                .lines()
                .filter(|l| !l.starts_with("warning: "))
                .collect();
            prop_assert!(
                errors.len() == 1 && errors[0].starts_with("error: "),
                "{}",
                stderr
            );
        }
        other => prop_assert!(false, "exit {:?} (a signal?): {}", other, stderr),
    }
    Ok(())
}

/// Corrupt logs and mutated scenarios through the binary, under the address-space limit:
/// `replay` of a damaged log and `run` of a mutated scenario end cleanly.
#[test]
fn corrupt_logs_and_mutated_scenarios_end_cleanly_under_a_memory_limit() {
    let runs = from_env("MJSLAM_FUZZ_RUNS", 24);
    let dir = tempfile::tempdir().unwrap();
    let bytes = small_log();
    let mut runner = runner(runs);
    let (replayed, ran) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
    runner
        .run(&(damage(), 0..4usize, edits()), |(damage, k, edits)| {
            let log = dir.path().join("damaged.mcap");
            std::fs::write(&log, corrupt(bytes, &damage)).unwrap();
            let limit = std::time::Duration::from_secs(60);
            let out = run_bounded(&["replay".as_ref(), log.as_os_str()], limit);
            replayed.set(replayed.get() + usize::from(out.status.success()));
            assert_clean_end(&out)?;
            let (path, text) = &scenarios()[k];
            let mutated = apply(text, &edits, false).replace("duration = ", "duration = 0.5 #");
            let scenario = path.with_file_name(format!("fuzzed_{}.toml", std::process::id()));
            let scenario = dir.path().join(scenario.file_name().unwrap());
            std::fs::write(&scenario, mutated).unwrap();
            let out = dir.path().join("out");
            let args = [
                "run".as_ref(),
                scenario.as_os_str(),
                "--out".as_ref(),
                out.as_os_str(),
            ];
            let out = run_bounded(&args, limit);
            ran.set(ran.get() + usize::from(out.status.success()));
            assert_clean_end(&out)
        })
        .unwrap();
    // Some damage leaves a log that still replays, some mutations a scenario that still runs.
    eprintln!(
        "{runs} cases: {} damaged logs replayed, {} mutated scenarios ran",
        replayed.get(),
        ran.get()
    );
    assert!(
        runs < 24 || (replayed.get() > 0 && ran.get() > 0),
        "nothing ran to a summary"
    );
}

/// One combination of the settings that change the estimator's state or the robot's path.
#[derive(Debug, Clone)]
struct Combination {
    mode: mjslam::scenario::SlamMode,
    motion: mjslam::scenario::MotionMode,
    linearization: mjslam::scenario::Linearization,
    features: Vec<mjslam::geometry::FeatureKind>,
    association: mjslam::scenario::AssociationMethod,
    kind: mjslam::scenario::EstimatorKind,
    correspondence: mjslam::scenario::Correspondence,
    imu: bool,
    rotating: bool,
}

/// What became of a combination: it ran (a finite summary), or it was refused in one line when
/// the scenario was checked (`validate`) or when the mission was built from it.
enum Outcome {
    Ran,
    Refused(String),
    RefusedAtBuild(String),
}

/// The settings of `c` on `base`, checked, built and run for one simulated second.
fn run_combination(
    base: &LoadedScenario,
    c: &Combination,
    python: &Path,
) -> Result<Outcome, String> {
    use mjslam::scenario::{EstimatorKind, EstimatorSettings};
    let mut s = base.clone();
    s.scenario.duration = 1.0;
    s.scenario.lidar.skew = c.rotating;
    s.scenario.imu = c.imu.then(Default::default);
    let slam = s.scenario.slam.as_mut().expect("mixed.toml has [slam]");
    slam.mode = c.mode;
    slam.motion = c.motion;
    slam.linearization = c.linearization;
    slam.features = c.features.clone();
    slam.association = c.association;
    slam.correspondence = c.correspondence;
    let mut settings = EstimatorSettings::of(c.kind);
    if c.kind == EstimatorKind::Process {
        let script = common::repo().join("examples/estimators/odometry.py");
        settings.command = Some(vec![
            python.display().to_string(),
            script.display().to_string(),
        ]);
    }
    s.scenario.estimator = Some(settings);
    let one_line = |e: String| {
        if e.contains('\n') || e.len() >= 2000 {
            Err(format!("not one line: {e}"))
        } else {
            Ok(e)
        }
    };
    if let Err(e) = s.validate() {
        return one_line(e.to_string()).map(Outcome::Refused);
    }
    let mut mission = match Mission::new(s) {
        Ok(m) => m,
        Err(e) => return one_line(format!("{e:#}")).map(Outcome::RefusedAtBuild),
    };
    let summary = mission
        .run(&mut NoSink)
        .map_err(|e| format!("accepted, then the run failed: {e:#}"))?;
    let text = summary.to_string();
    if text.contains("NaN") || text.contains("inf") {
        return Err(format!("a non-finite summary: {text}"));
    }
    Ok(Outcome::Ran)
}

/// Every combination of the settings that change the estimator's state or the robot's path —
/// `[slam]` mode, motion, linearization, features, association and correspondence, the
/// estimator's kind, an IMU or none, a rotating lidar or not — either runs a short mission to a
/// finite summary or is refused in one line before it starts; never a panic. (Found by mutating
/// the shipped scenarios: `slippery.toml` with `mode = "localization"` panicked in the EKF, its
/// gyro's states put in after the map's lines.) A process estimator is told none of the EKF's
/// own settings (linearization, association), nor does the graph SLAM use them, so each runs
/// with their defaults only: 96 of its combinations, not 768. 2 496 combinations on
/// `mixed.toml` (marks and lines), one simulated second each.
#[test]
fn every_combination_of_the_estimators_settings_runs_or_is_refused_in_one_line() {
    use mjslam::geometry::FeatureKind::{Line, Point};
    use mjslam::scenario::{
        AssociationMethod, Correspondence, EstimatorKind, Linearization, MotionMode, SlamMode,
    };
    use rayon::prelude::*;
    let base = common::scenario("mixed.toml");
    let python = common::venv("python");
    let mut all = Vec::new();
    for mode in [SlamMode::Slam, SlamMode::Localization] {
        for motion in [MotionMode::Encoders, MotionMode::EncodersGyro] {
            for linearization in [
                Linearization::Standard,
                Linearization::Fej,
                Linearization::Oc,
                Linearization::Ideal,
            ] {
                for features in [vec![Point], vec![Line], vec![Point, Line]] {
                    for association in
                        [AssociationMethod::NearestNeighbour, AssociationMethod::Jcbb]
                    {
                        for kind in [
                            EstimatorKind::Ekf,
                            EstimatorKind::Odometry,
                            EstimatorKind::Fastslam,
                            EstimatorKind::Process,
                            EstimatorKind::Graph,
                        ] {
                            for correspondence in [Correspondence::Known, Correspondence::Unknown] {
                                for imu in [false, true] {
                                    for rotating in [false, true] {
                                        all.push(Combination {
                                            mode,
                                            motion,
                                            linearization,
                                            features: features.clone(),
                                            association,
                                            kind,
                                            correspondence,
                                            imu,
                                            rotating,
                                        });
                                    }
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    let combinations: Vec<Combination> = all
        .into_iter()
        .filter(|c| {
            !matches!(c.kind, EstimatorKind::Process | EstimatorKind::Graph)
                || (c.linearization == Linearization::Standard
                    && c.association == AssociationMethod::NearestNeighbour)
        })
        .collect();
    assert_eq!(combinations.len(), 2496);
    let outcomes: Vec<(Combination, Result<Outcome, String>)> = combinations
        .into_par_iter()
        .map(|c| {
            let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                run_combination(&base, &c, &python)
            }))
            .unwrap_or_else(|panic| {
                let what = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                    .unwrap_or_default();
                Err(format!("panicked: {what}"))
            });
            (c, outcome)
        })
        .collect();
    let mut failed = Vec::new();
    let (mut ran, mut refused, mut at_build) = (0, 0, 0);
    let mut reasons = std::collections::BTreeMap::<String, usize>::new();
    for (c, o) in &outcomes {
        match o {
            Ok(Outcome::Ran) => ran += 1,
            Ok(Outcome::Refused(e)) => {
                refused += 1;
                *reasons.entry(e.clone()).or_default() += 1;
            }
            Ok(Outcome::RefusedAtBuild(e)) => {
                at_build += 1;
                *reasons.entry(format!("at build: {e}")).or_default() += 1;
            }
            Err(e) => failed.push(format!("{c:?}: {e}")),
        }
    }
    eprintln!("{ran} ran, {refused} refused when checked, {at_build} refused when built");
    for (r, n) in &reasons {
        eprintln!("  {n:5} × {r}");
    }
    assert!(
        failed.is_empty(),
        "{} of {} combinations failed:\n{}",
        failed.len(),
        outcomes.len(),
        failed.join("\n")
    );
    assert!(
        ran > outcomes.len() / 4,
        "only {ran} of {} ran",
        outcomes.len()
    );
}
