//! An estimator in a child process (`--estimator-cmd`, src/process.rs): in the closed loop like
//! the built-ins, and every way it can fail reported as its failure — one line naming the
//! estimator, the step and the field — with the run's logs finished and the child gone.

use crate::common;

use std::path::{Path, PathBuf};

const MISBEHAVE: &str = "tests/estimators/misbehave.py";

/// `mjslam run two_rows` with a process estimator, an MCAP log and the child's pid file.
fn run_with(command: &str, extra: &[&str], dir: &Path) -> (std::process::Output, PathBuf) {
    let mcap = dir.join("run.mcap");
    let o = common::mjslam()
        .args(["run", "scenarios/two_rows.toml", "--duration", "20"])
        .args(["--estimator-cmd", command, "--mcap"])
        .arg(&mcap)
        .args(extra)
        .current_dir(common::repo())
        .output()
        .unwrap();
    (o, mcap)
}

/// A failure: exit status 1, one error line with each of `expected`, the log readable to its
/// end, the child no longer running.
fn fails(mode: &str, expected: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let pidfile = dir.path().join("pid");
    let command = format!("python3 {MISBEHAVE} {mode} {}", pidfile.display());
    let (o, mcap) = run_with(&command, &["--estimator-timeout", "1"], dir.path());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{mode}: {stderr}");
    let errors: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(errors.len(), 1, "{mode}: {stderr}");
    for e in expected {
        assert!(
            errors[0].contains(e),
            "{mode}: expected `{e}` in: {}",
            errors[0]
        );
    }
    // The log is finished: it reads to its end, with the run's start and the odometry so far.
    let log = mjslam::source::mcap::open(&mcap).unwrap_or_else(|e| panic!("{mode}: {e}"));
    let mut odometry = 0;
    let mut warning = None;
    let mut log = log;
    for r in log.by_ref() {
        let r = r.unwrap_or_else(|e| panic!("{mode}: {e}"));
        if matches!(r, mjslam::run::Event::Odometry(_)) {
            odometry += 1;
        }
    }
    if let Some(w) = log.warning() {
        warning = Some(w.to_owned());
    }
    assert!(warning.is_none(), "{mode}: {warning:?}");
    assert!(odometry > 0, "{mode}: no odometry in the log");
    // The child is gone (killed if it hung, reaped by the testbed).
    let pid = std::fs::read_to_string(&pidfile).unwrap();
    assert!(
        !Path::new(&format!("/proc/{}", pid.trim())).exists(),
        "{mode}: the estimator (pid {pid}) is still there"
    );
}

#[test]
fn an_estimator_that_cannot_start_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let (o, _) = run_with("no-such-estimator-anywhere --x", &[], dir.path());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    // The command the run starts, said before it starts it; then the error, in one line.
    let lines: Vec<&str> = stderr.trim().lines().collect();
    assert_eq!(
        lines[0],
        "run: the estimator is the process `no-such-estimator-anywhere --x` (from --estimator-cmd)",
        "{stderr}"
    );
    assert_eq!(lines.len(), 2, "{stderr}");
    assert!(
        lines[1].starts_with("error: ")
            && lines[1].contains("estimator `no-such-estimator-anywhere --x`: could not start it"),
        "{stderr}"
    );
}

#[test]
fn an_estimator_that_exits_is_reported_with_its_status() {
    fails(
        "exit",
        &[
            "estimator `misbehaving`",
            "scan 1 (t = ",
            "exited",
            "exit status: 3",
        ],
    );
}

#[test]
fn an_estimator_killed_by_a_signal_is_reported_with_it() {
    fails(
        "signal",
        &["estimator `misbehaving`", "scan 1", "killed by signal 9"],
    );
}

#[test]
fn an_estimator_that_hangs_is_killed_after_its_timeout() {
    fails(
        "hang",
        &[
            "estimator `misbehaving`",
            "scan 1",
            "no answer within 1.0 s",
            "killed",
        ],
    );
}

#[test]
fn an_estimator_that_hangs_at_the_start_ends_with_a_signal_to_the_testbed() {
    let dir = tempfile::tempdir().unwrap();
    let pidfile = dir.path().join("pid");
    // The start has its own, longer timeout (interpreters import their libraries, 60 s): a
    // signal to the testbed ends the wait at once.
    let child = common::mjslam()
        .args([
            "run",
            "scenarios/two_rows.toml",
            "--duration",
            "20",
            "--estimator-cmd",
        ])
        .arg(format!(
            "python3 {MISBEHAVE} hang-at-start {}",
            pidfile.display()
        ))
        .current_dir(common::repo())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t = std::time::Instant::now();
    while !pidfile.exists() && t.elapsed().as_secs() < 20 {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    let pid = std::fs::read_to_string(&pidfile).unwrap();
    // SIGTERM to the testbed: it ends, and takes the estimator with it.
    unsafe_kill(child.id(), 15);
    let killed = std::time::Instant::now();
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{stderr}");
    assert!(
        killed.elapsed().as_secs_f64() < 5.0,
        "{:?} after SIGTERM",
        killed.elapsed()
    );
    assert!(stderr.contains("the start: interrupted"), "{stderr}");
    std::thread::sleep(std::time::Duration::from_millis(200));
    assert!(
        !Path::new(&format!("/proc/{}", pid.trim())).exists(),
        "the estimator (pid {pid}) outlived the testbed"
    );
}

/// `kill PID SIGNAL` through the system's `kill` (no unsafe code in the tests).
fn unsafe_kill(pid: u32, signal: i32) {
    let ok = std::process::Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(pid.to_string())
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{signal} {pid}");
}

#[test]
fn an_estimator_that_writes_no_json_is_quoted() {
    fails(
        "malformed",
        &[
            "estimator `misbehaving`",
            "scan 1",
            "not JSON",
            "this is not json",
        ],
    );
}

#[test]
fn an_estimator_that_answers_with_the_wrong_message_is_told_which() {
    fails(
        "wrong-type",
        &["scan 1", "expected an `estimate` message, found `hello`"],
    );
}

#[test]
fn an_estimator_that_writes_a_nan_is_refused() {
    fails("nan", &["scan 1", "not finite"]);
}

#[test]
fn a_covariance_that_is_not_positive_semi_definite_is_refused_naming_the_field() {
    fails(
        "not-psd",
        &["scan 1", "estimate.covariance: not positive semi-definite"],
    );
    fails(
        "not-symmetric",
        &["scan 1", "estimate.covariance: not symmetric"],
    );
}

#[test]
fn a_decision_on_an_observation_that_does_not_exist_is_refused() {
    fails(
        "bad-index",
        &["estimate.decisions[0].index: 99 names no point"],
    );
}

#[test]
fn an_output_the_hello_promised_must_come() {
    fails(
        "no-covariance",
        &["estimate.covariance: missing, and hello said it provides it"],
    );
}

#[test]
fn an_estimators_grid_is_checked_like_every_message() {
    fails(
        "bad-grid",
        &[
            "scan 1",
            "estimate.grid: occupancy grid: data is 3 values, expected width x height = 4 values",
        ],
    );
    fails(
        "huge-grid",
        &[
            "scan 1",
            "estimate.grid: occupancy grid: width x height is 100000 x 100000, expected 1 to 25000000 cells",
        ],
    );
    fails(
        "no-grid",
        &[
            "the end",
            "estimate.grid: none sent, and hello said it provides one",
        ],
    );
    fails(
        "final-out-of-order",
        &[
            "the end",
            "final.trajectory[1].stamp_ns: 1 is before the pose before it (2)",
        ],
    );
}

/// A signal to the testbed during a run, with the estimator misbehaving as `mode` says; returns
/// the testbed's output, whether its estimator had stopped running 1 s after the testbed ended,
/// and the log.
fn stopped_by(signal: i32, mode: &str) -> (std::process::Output, bool, PathBuf, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let pidfile = dir.path().join("pid");
    let mcap = dir.path().join("run.mcap");
    let child = common::mjslam()
        .args(["run", "scenarios/two_rows.toml", "--estimator-cmd"])
        .arg(format!("python3 {MISBEHAVE} {mode} {}", pidfile.display()))
        .arg("--mcap")
        .arg(&mcap)
        .current_dir(common::repo())
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let pid = std::fs::read_to_string(&pidfile).expect("the estimator started");
    unsafe_kill(child.id(), signal);
    let o = child.wait_with_output().unwrap();
    let t = std::time::Instant::now();
    while running(pid.trim()) && t.elapsed().as_secs_f64() < 1.0 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    (o, !running(pid.trim()), mcap, dir)
}

/// Whether the process is there and not a zombie (a child orphaned and killed is reaped by
/// pid 1, which in some containers never reaps).
fn running(pid: &str) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .map(|s| {
            s.rsplit(") ")
                .next()
                .is_some_and(|rest| !rest.starts_with('Z'))
        })
        .unwrap_or(false)
}

/// SIGTERM or SIGINT (Ctrl-C) to the testbed during a run: it ends the run, finishes the log
/// and reaps the child.
#[test]
fn the_testbed_stopped_by_sigterm_or_sigint_takes_its_estimator_with_it() {
    for (signal, name) in [(15, "SIGTERM"), (2, "SIGINT")] {
        let (o, gone, mcap, _dir) = stopped_by(signal, "slow");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{name}: {stderr}");
        assert!(stderr.contains("interrupted"), "{name}: {stderr}");
        assert!(gone, "{name}: the estimator outlived the testbed");
        let records = mjslam::source::mcap::open(&mcap)
            .unwrap()
            .filter(|r| r.is_ok())
            .count();
        assert!(records > 100, "{name}: {records} records");
    }
}

/// SIGKILL to the testbed runs none of its code: the kernel kills the estimator
/// (PR_SET_PDEATHSIG), so an estimator hung in a scan (which would never read its stdin's end)
/// is not left running.
#[test]
#[cfg(target_os = "linux")]
fn the_testbed_killed_outright_leaves_no_orphan_estimator() {
    let (o, gone, _mcap, _dir) = stopped_by(9, "hang");
    assert_eq!(
        std::os::unix::process::ExitStatusExt::signal(&o.status),
        Some(9)
    );
    assert!(gone, "the estimator outlived the testbed killed by SIGKILL");
}

/// The smallest estimator (examples/estimators/odometry.py) in the loop: dead reckoning in
/// Python gives the built-in odometry estimator's path (its compose is the testbed's, to the
/// bit), and two runs give byte-identical logs.
#[test]
fn odometry_py_is_the_built_in_dead_reckoning_and_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str, estimator: &[&str]| {
        let mcap = dir.path().join(name);
        let out = common::assert_ok(
            &common::mjslam()
                .args(["run", "scenarios/two_rows.toml", "--duration", "30"])
                .args(estimator)
                .arg("--mcap")
                .arg(&mcap)
                .current_dir(common::repo())
                .output()
                .unwrap(),
        );
        (out, std::fs::read(&mcap).unwrap())
    };
    let py = ["--estimator-cmd", "python3 examples/estimators/odometry.py"];
    let (a, log_a) = run("a.mcap", &py);
    let (_, log_b) = run("b.mcap", &py);
    assert!(
        log_a == log_b,
        "two runs of a deterministic estimator differ"
    );
    let (builtin, _) = run("c.mcap", &["--estimator", "odometry"]);
    let ate = |text: &str| -> String {
        text.lines()
            .find(|l| l.starts_with("ATE RMSE"))
            .unwrap_or_default()
            .to_owned()
    };
    assert!(a.contains("estimator            odometry.py"), "{a}");
    assert_eq!(ate(&a), ate(&builtin), "{a}\n{builtin}");
    let nees = |text: &str| -> String {
        text.lines()
            .find(|l| l.starts_with("mean pose NEES"))
            .unwrap_or_default()
            .to_owned()
    };
    assert_eq!(nees(&a), nees(&builtin), "{a}\n{builtin}");
}

/// examples/estimators/ekf_marks.py, an EKF over marks in numpy written from the lecture's
/// equations, in the loop on two_rows beside the built-in EKF, 20 runs on the same seeds: its
/// ATE within 25% of the built-in's, and its pose ANEES inside the 95% band at 80% of the steps
/// or more (the same model, so it must be as honest).
#[test]
fn ekf_marks_py_in_the_loop_is_as_good_and_as_honest_as_the_built_in_ekf() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let python = common::venv("python");
    let cmd = format!("{} examples/estimators/ekf_marks.py", python.display());
    let o = common::mjslam()
        .args([
            "eval",
            "scenarios/two_rows.toml",
            "--runs",
            "20",
            "--estimator",
            "ekf",
        ])
        .args(["--estimator-cmd", &cmd, "--out"])
        .arg(&out)
        .current_dir(common::repo())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    let reports: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("report.json"))
            .unwrap_or_else(|e| panic!("{e}: {stderr}")),
    )
    .unwrap();
    assert_eq!(reports[1]["estimator"], "ekf_marks.py", "{stderr}");
    let ate = |k: usize| reports[k]["metrics"]["ate"]["mean"].as_f64().unwrap();
    let (builtin, python) = (ate(0), ate(1));
    assert!(
        (python - builtin).abs() <= 0.25 * builtin,
        "ATE: ekf_marks.py {python:.4} m, the built-in EKF {builtin:.4} m"
    );
    let in_band = reports[1]["anees_in_band"].as_f64().unwrap();
    assert!(
        in_band >= 0.8,
        "ekf_marks.py's ANEES in band at {in_band} of the steps"
    );
    let wrong = reports[1]["metrics"]["wrong_associations"]["max"]
        .as_f64()
        .unwrap();
    assert_eq!(wrong, 0.0);
}

/// GTSAM's iSAM2 in the loop (examples/estimators/isam2_marks.py), in one `mjslam eval` beside
/// the EKF and dead reckoning, 20 runs of two_rows on the same seeds: the smoother's ATE is no
/// worse than the EKF's — the paired comparison does not find it higher (each estimator steers
/// its own robot, so the routes and the means differ run by run: measured, iSAM2 0.0285 m and
/// the EKF 0.0262 m, the difference's interval around 0) — and its ANEES is reported beside the
/// others', inside the band at most steps. (The report with FastSLAM and the numpy EKF beside
/// them is the "Five estimators" study of docs/src/results/estimators.md, not a test.)
#[test]
fn isam2_in_the_loop_is_no_worse_than_the_ekf_over_twenty_paired_seeds() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("eval");
    let python = common::venv("python");
    let cmd = |script: &str| format!("{} examples/estimators/{script}", python.display());
    let o = common::mjslam()
        .args(["eval", "scenarios/two_rows.toml", "--runs", "20"])
        .args(["--estimator", "ekf,odometry"])
        .args(["--estimator-cmd", &cmd("isam2_marks.py")])
        .arg("--out")
        .arg(&out)
        .current_dir(common::repo())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    let md =
        std::fs::read_to_string(out.join("report.md")).unwrap_or_else(|e| panic!("{e}: {stderr}"));
    assert!(
        md.contains("| metric | ekf | odometry | isam2_marks.py |"),
        "{md}"
    );
    let reports: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let comparisons: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("comparisons.json")).unwrap())
            .unwrap();
    let c = comparisons
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["a"] == "ekf" && c["b"] == "isam2_marks.py" && c["metric"] == "ate")
        .expect("the EKF against iSAM2 on ATE");
    let upper = c["interval"][1].as_f64().unwrap();
    assert!(
        upper >= 0.0,
        "the EKF's ATE is lower than iSAM2's: {}",
        c["verdict"]
    );
    let anees = reports[2]["anees"].as_array().unwrap();
    assert!(anees.len() > 500, "iSAM2's ANEES has {} steps", anees.len());
    let in_band = reports[2]["anees_in_band"].as_f64().unwrap();
    assert!(
        in_band >= 0.8,
        "iSAM2's ANEES in band at {in_band} of the steps"
    );
    assert!(
        md.contains("odometry higher ATE than isam2_marks.py"),
        "{md}"
    );
}

/// `replay LOG` of a run with a process estimator runs no command the log names: it fails in
/// one line that shows the recorded command. `run` said which command it started, and `replay
/// LOG --estimator-cmd` with the same command gives the closed-loop run's estimate bit for bit
/// (the estimator is deterministic); with another command, that one's estimate on the recorded
/// run.
#[test]
fn a_process_estimators_run_replays_to_the_bit_and_takes_another_estimator() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("run.mcap");
    let python = common::venv("python");
    let cmd = format!("{} examples/estimators/ekf_marks.py", python.display());
    let run = common::mjslam()
        .args(["run", "scenarios/two_rows.toml", "--duration", "30"])
        .args(["--estimator-cmd", &cmd, "--mcap"])
        .arg(&log)
        .current_dir(common::repo())
        .output()
        .unwrap();
    common::assert_ok(&run);
    let said = String::from_utf8_lossy(&run.stderr);
    assert!(
        said.contains(&format!(
            "run: the estimator is the process `{cmd}` (from --estimator-cmd)"
        )),
        "{said}"
    );
    let refused = common::mjslam()
        .arg("replay")
        .arg(&log)
        .current_dir(common::repo())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(1), "{stderr}");
    assert_eq!(
        stderr,
        format!(
            "error: {}: the run's estimator was the process `{cmd}`; a replay runs no command \
             named by a log: give the command to run with --estimator-cmd COMMAND (or a \
             built-in estimator with --estimator)\n",
            log.display()
        )
    );
    let replay = |extra: &[&str]| common::replay(&log, extra);
    let same = replay(&["--estimator-cmd", &cmd]);
    assert!(
        same.contains("the estimate is the recorded one, bit for bit"),
        "{same}"
    );
    assert!(same.contains("estimator            ekf_marks.py"), "{same}");
    let other = replay(&["--estimator-cmd", "python3 examples/estimators/odometry.py"]);
    assert!(
        other.contains("estimator            odometry.py"),
        "{other}"
    );
    assert!(!other.contains("bit for bit"), "{other}");
}
