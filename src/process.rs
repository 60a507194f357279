//! An estimator in a child process, behind the seam: the testbed's side of the process
//! protocol ([`crate::protocol`]).
//!
//! The child is started with its argv, in a process group of its own (a Ctrl-C at the terminal
//! reaches the testbed, which then ends the run and the child, not the child behind its back);
//! its stderr is passed through line by line, prefixed with its command's name. Whatever goes
//! wrong on the child's side — it cannot be started, exits or dies by a signal, does not answer
//! within the step's timeout, writes something that is not JSON, a message of the wrong type,
//! a number that is not finite, or a covariance that is not symmetric positive semi-definite —
//! becomes one error line naming the estimator, the step and the field
//! ([`seam::Estimator::failure`]); the run then ends with its logs finished. The child is
//! killed (if still running) and reaped when the estimator is dropped.

use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nalgebra::Matrix3;

use crate::estimate::{Association, FeatureEstimate};
use crate::geometry::{FeatureKind, Pose2};
use crate::grid::OccupancyGrid;
use crate::msg::{LaserScan, LineScan, OdometryDelta, PointScan};
use crate::protocol::{self, Decision, Estimate, Final, FromEstimator, Provides, ToEstimator};
use crate::seam::{self, Description, ScanReport};

/// How long the child may take to answer `start` (an interpreter importing its libraries).
pub const START_TIMEOUT: Duration = Duration::from_secs(60);

/// The flag a signal handler sets (Ctrl-C, SIGTERM): an estimator waiting for its child's
/// answer gives up when it is set, so a hung child cannot hold the testbed past a signal.
static INTERRUPT: std::sync::Mutex<Option<Arc<AtomicBool>>> = std::sync::Mutex::new(None);

/// Makes every process estimator stop waiting for its child once `flag` is set (the command
/// line's signal handler's flag).
pub fn interrupt_with(flag: Arc<AtomicBool>) {
    *INTERRUPT.lock().unwrap_or_else(|e| e.into_inner()) = Some(flag);
}

fn interrupted() -> bool {
    INTERRUPT
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .as_ref()
        .is_some_and(|f| f.load(Ordering::Relaxed))
}

/// One line of the child's stdout, or how it ended.
enum Line {
    Text(String),
    End,
}

/// An estimator in a child process.
pub struct Process {
    /// What names it in errors: its hello's name, else its command.
    name: String,
    child: Child,
    stdin: Option<std::io::BufWriter<ChildStdin>>,
    lines: Receiver<Line>,
    threads: Vec<JoinHandle<()>>,
    timeout: Duration,
    provides: Provides,
    laser: bool,
    /// Whether it asked for the IMU's readings.
    imu: bool,
    /// The last estimate carried forward with the odometry since.
    pose: Pose2,
    p: Matrix3<f64>,
    map: Vec<FeatureEstimate>,
    /// Its last grid (hello's `provides.grid`).
    grid: Option<OccupancyGrid>,
    /// Scans answered so far.
    scans: u64,
    /// Whether `end` was sent.
    ended: bool,
    failure: Option<String>,
}

impl Process {
    /// Starts `argv` and makes the handshake: the protocol's `start` with `description`, the
    /// estimator's `hello`. `timeout` bounds each later answer; `label` names it until its
    /// hello does.
    pub fn spawn(
        argv: &[String],
        label: &str,
        description: &Description,
        timeout: Duration,
    ) -> Result<Self, String> {
        let command = argv.first().ok_or("an empty command")?;
        let label = label.to_owned();
        let mut cmd = Command::new(command);
        cmd.args(&argv[1..])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        #[cfg(unix)]
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        #[cfg(target_os = "linux")]
        {
            // A testbed killed outright (SIGKILL, the OOM killer) runs no Drop: the kernel then
            // kills the child (PR_SET_PDEATHSIG; it fires when the spawning thread ends, and the
            // thread that spawns a Process owns it until it drops it). The parent's pid is
            // checked after the call, for a testbed that died before it.
            let parent = std::process::id() as libc::pid_t;
            // SAFETY: between fork and exec only async-signal-safe calls (prctl, getppid).
            unsafe {
                std::os::unix::process::CommandExt::pre_exec(&mut cmd, move || {
                    if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0
                        || libc::getppid() != parent
                    {
                        return Err(std::io::Error::other("the testbed is gone"));
                    }
                    Ok(())
                });
            }
        }
        let mut child = cmd
            .spawn()
            .map_err(|e| format!("estimator `{}`: could not start it: {e}", shown(argv)))?;
        let (tx, lines) = mpsc::channel();
        let stdout = child.stdout.take().expect("piped");
        let mut threads = vec![std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                match line {
                    Ok(l) => {
                        if tx.send(Line::Text(l)).is_err() {
                            return;
                        }
                    }
                    Err(_) => break,
                }
            }
            let _ = tx.send(Line::End);
        })];
        let stderr = child.stderr.take().expect("piped");
        let prefix = Arc::new(std::sync::Mutex::new(label.clone()));
        let shown_as = prefix.clone();
        threads.push(std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let name = shown_as.lock().map(|n| n.clone()).unwrap_or_default();
                eprintln!("[{name}] {line}");
            }
        }));
        let mut process = Process {
            name: label,
            stdin: child.stdin.take().map(std::io::BufWriter::new),
            child,
            lines,
            threads,
            timeout,
            provides: Provides::default(),
            laser: false,
            imu: false,
            pose: description.start,
            p: Matrix3::zeros(),
            map: Vec::new(),
            grid: None,
            scans: 0,
            ended: false,
            failure: None,
        };
        process.send(&ToEstimator::Start {
            protocol: protocol::VERSION,
            description: Box::new(description.clone()),
        });
        match process.receive("the start", START_TIMEOUT) {
            Some(FromEstimator::Hello {
                protocol: version,
                name,
                provides,
                laser,
                imu,
                ..
            }) => {
                if version != protocol::VERSION {
                    process.fail(
                        "the start",
                        &format!(
                            "hello.protocol: expected {}, found {version}",
                            protocol::VERSION
                        ),
                    );
                } else {
                    if !name.trim().is_empty() {
                        if let Ok(mut p) = prefix.lock() {
                            p.clone_from(&name);
                        }
                        process.name = name;
                    }
                    process.provides = provides;
                    process.laser = laser;
                    process.imu = imu;
                }
            }
            Some(m @ (FromEstimator::Estimate(_) | FromEstimator::Final(_))) => process.fail(
                "the start",
                &format!("expected a `hello` message, found `{}`", m.name()),
            ),
            None => {}
        }
        match process.failure.take() {
            Some(f) => Err(f),
            None => Ok(process),
        }
    }

    /// Its name (its hello's).
    pub fn name(&self) -> &str {
        &self.name
    }

    fn fail(&mut self, place: &str, problem: &str) {
        if self.failure.is_none() {
            self.failure = Some(format!("estimator `{}`: {place}: {problem}", self.name));
        }
    }

    /// Writes one message (a broken pipe shows when the answer does not come).
    fn send(&mut self, m: &ToEstimator) {
        if self.failure.is_some() {
            return;
        }
        if let Some(w) = &mut self.stdin {
            let text = serde_json::to_string(m).expect("messages serialize");
            let _ = writeln!(w, "{text}");
        }
    }

    /// The child's next message, within `timeout`; None (and the failure set) otherwise.
    fn receive(&mut self, place: &str, timeout: Duration) -> Option<FromEstimator> {
        if self.failure.is_some() {
            return None;
        }
        if let Some(w) = &mut self.stdin {
            let _ = w.flush();
        }
        // In slices, so that a signal ends the wait.
        let started = std::time::Instant::now();
        let slice = Duration::from_millis(50);
        let received = loop {
            let left = timeout.saturating_sub(started.elapsed());
            match self.lines.recv_timeout(left.min(slice)) {
                Err(RecvTimeoutError::Timeout) if !left.is_zero() && !interrupted() => continue,
                Err(RecvTimeoutError::Timeout) if interrupted() => {
                    self.fail(
                        place,
                        "interrupted while waiting for its answer; it was killed",
                    );
                    let _ = self.child.kill();
                    return None;
                }
                r => break r,
            }
        };
        let line = match received {
            Ok(Line::Text(l)) => l,
            Ok(Line::End) | Err(RecvTimeoutError::Disconnected) => {
                let how = self.ended();
                self.fail(place, &how);
                return None;
            }
            Err(RecvTimeoutError::Timeout) => {
                self.fail(
                    place,
                    &format!(
                        "no answer within {:.1} s (a hang?); it was killed",
                        timeout.as_secs_f64()
                    ),
                );
                let _ = self.child.kill();
                return None;
            }
        };
        match serde_json::from_str::<FromEstimator>(&line) {
            Ok(m) => Some(m),
            Err(e) => {
                let problem = if ["NaN", "Infinity"].iter().any(|t| line.contains(t)) {
                    format!(
                        "a number that is not finite (NaN or Infinity) in `{}`",
                        clip(&line)
                    )
                } else if serde_json::from_str::<serde_json::Value>(&line).is_err() {
                    format!("not JSON ({e}): `{}`", clip(&line))
                } else {
                    format!("not a protocol message ({e}): `{}`", clip(&line))
                };
                self.fail(place, &problem);
                None
            }
        }
    }

    /// How the child ended, once its stdout closed.
    fn ended(&mut self) -> String {
        // It may still be closing: give it a moment.
        for _ in 0..50 {
            if let Ok(Some(status)) = self.child.try_wait() {
                #[cfg(unix)]
                if let Some(signal) = std::os::unix::process::ExitStatusExt::signal(&status) {
                    return format!("it was killed by signal {signal}");
                }
                return format!("it exited ({status}) without answering");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        "it closed its stdout without answering".to_owned()
    }

    fn place(&self, stamp_ns: u64) -> String {
        format!(
            "scan {} (t = {:.3} s)",
            self.scans + 1,
            stamp_ns as f64 * 1e-9
        )
    }

    /// Checks an estimate and takes it; the failure set when it does not hold.
    fn take(&mut self, e: Estimate, place: &str, marks: usize, lines: usize) -> Vec<Association> {
        if let Err(problem) = check(&e, self.provides, marks, lines) {
            self.fail(place, &problem);
            return Vec::new();
        }
        self.pose = e.pose;
        self.p = e
            .covariance
            .map_or_else(Matrix3::zeros, |c| crate::geometry::mat3(&c));
        if let Some(map) = &e.map {
            self.map = map.iter().map(protocol::Feature::estimate).collect();
        }
        if e.grid.is_some() {
            self.grid = e.grid;
        }
        e.decisions
            .unwrap_or_default()
            .into_iter()
            .map(
                |Decision {
                     kind,
                     index,
                     outcome,
                 }| Association {
                    kind,
                    index,
                    outcome,
                    d2: None,
                },
            )
            .collect()
    }
}

/// What an estimate must hold: finite numbers, symmetric positive semi-definite covariances,
/// decisions on observations that exist, each once.
fn check(e: &Estimate, provides: Provides, marks: usize, lines: usize) -> Result<(), String> {
    let finite = |what: &str, v: &[f64]| {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(format!("{what}: a number that is not finite"))
        }
    };
    finite("estimate.pose", &[e.pose.x, e.pose.y, e.pose.theta])?;
    for (what, promised, given) in [
        ("covariance", provides.covariance, e.covariance.is_some()),
        ("map", provides.map, e.map.is_some()),
        ("decisions", provides.decisions, e.decisions.is_some()),
    ] {
        if promised && !given {
            return Err(format!(
                "estimate.{what}: missing, and hello said it provides it"
            ));
        }
    }
    if let Some(c) = &e.covariance {
        covariance("estimate.covariance", 3, c.as_flattened())?;
    }
    if let Some(g) = &e.grid {
        g.check().map_err(|e| format!("estimate.grid: {e}"))?;
    }
    for (i, f) in e.map.iter().flatten().enumerate() {
        let what = format!("estimate.map[{i}]");
        finite(&what, &[f.mean[0], f.mean[1]])?;
        covariance(
            &format!("{what}.covariance"),
            2,
            f.covariance.as_flattened(),
        )?;
    }
    let mut seen = std::collections::BTreeSet::new();
    for (i, d) in e.decisions.iter().flatten().enumerate() {
        let count = match d.kind {
            FeatureKind::Point => marks,
            FeatureKind::Line => lines,
        };
        if d.index >= count {
            return Err(format!(
                "estimate.decisions[{i}].index: {} names no {} of the scan (it has {count})",
                d.index,
                d.kind.name()
            ));
        }
        if !seen.insert((d.kind, d.index)) {
            return Err(format!(
                "estimate.decisions[{i}]: a second decision on {} {}",
                d.kind.name(),
                d.index
            ));
        }
        if let crate::msg::Outcome::Updated { nis, .. } = d.outcome {
            finite(&format!("estimate.decisions[{i}].nis"), &[nis])?;
        }
    }
    Ok(())
}

/// What a final answer must hold: a trajectory of at most [`protocol::MAX_TRAJECTORY`] finite
/// poses in time order; a grid that passes its check.
fn check_final(f: &Final) -> Result<(), String> {
    if f.trajectory.len() > protocol::MAX_TRAJECTORY {
        return Err(format!(
            "final.trajectory: {} poses, expected at most {}",
            f.trajectory.len(),
            protocol::MAX_TRAJECTORY
        ));
    }
    for (i, w) in f.trajectory.iter().enumerate() {
        let p = w.pose;
        if ![p.x, p.y, p.theta].iter().all(|v| v.is_finite()) {
            return Err(format!(
                "final.trajectory[{i}].pose: a number that is not finite"
            ));
        }
        if i > 0 && w.stamp_ns < f.trajectory[i - 1].stamp_ns {
            return Err(format!(
                "final.trajectory[{i}].stamp_ns: {} is before the pose before it ({}); expected time order",
                w.stamp_ns,
                f.trajectory[i - 1].stamp_ns
            ));
        }
    }
    if let Some(g) = &f.grid {
        g.check().map_err(|e| format!("final.grid: {e}"))?;
    }
    Ok(())
}

/// A covariance: `n`×`n` (`rows` row-major), finite, symmetric to rounding, and no eigenvalue
/// below zero beyond rounding.
fn covariance(what: &str, n: usize, rows: &[f64]) -> Result<(), String> {
    if !rows.iter().all(|x| x.is_finite()) {
        return Err(format!("{what}: a number that is not finite"));
    }
    let m = nalgebra::DMatrix::from_row_slice(n, n, rows);
    let scale = m.norm().max(1e-300);
    if (&m - m.transpose()).norm() > 1e-9 * scale {
        return Err(format!("{what}: not symmetric"));
    }
    let least = m.symmetric_eigenvalues().min();
    if least < -1e-9 * scale {
        return Err(format!(
            "{what}: not positive semi-definite (an eigenvalue {least:.3e})"
        ));
    }
    Ok(())
}

/// The command as a user would type it.
fn shown(argv: &[String]) -> String {
    shlex::try_join(argv.iter().map(String::as_str)).unwrap_or_else(|_| argv.join(" "))
}

/// A line cut to a readable length.
fn clip(line: &str) -> String {
    let mut s: String = line.chars().take(120).collect();
    if s.len() < line.len() {
        s.push('…');
    }
    s
}

impl seam::Estimator for Process {
    fn odometry(&mut self, delta: &OdometryDelta) {
        self.send(&ToEstimator::Odometry { delta: *delta });
        // Sent at once: the child works on it while the simulation goes on (on another core),
        // instead of on a burst of them while the testbed waits for the scan's answer.
        if let Some(w) = &mut self.stdin {
            let _ = w.flush();
        }
        // Carried forward until the next estimate.
        (self.pose, self.p) = delta.compound(&self.pose, &self.p);
    }

    fn imu(&mut self, reading: &crate::msg::Imu) {
        if self.imu {
            self.send(&ToEstimator::Imu { reading: *reading });
        }
    }

    fn laser(&mut self, scan: &LaserScan) {
        if self.laser {
            self.send(&ToEstimator::Laser { scan: scan.clone() });
        }
    }

    fn scan(
        &mut self,
        stamp_ns: u64,
        marks: Option<&PointScan>,
        lines: Option<&LineScan>,
    ) -> ScanReport {
        let place = self.place(stamp_ns);
        self.send(&ToEstimator::Scan {
            stamp_ns,
            marks: marks.cloned(),
            lines: lines.cloned(),
        });
        let decisions = match self.receive(&place, self.timeout) {
            Some(FromEstimator::Estimate(e)) => {
                let (m, l) = (
                    marks.map_or(0, |m| m.marks.len()),
                    lines.map_or(0, |l| l.lines.len()),
                );
                self.take(e, &place, m, l)
            }
            Some(m @ (FromEstimator::Hello { .. } | FromEstimator::Final(_))) => {
                self.fail(
                    &place,
                    &format!("expected an `estimate` message, found `{}`", m.name()),
                );
                Vec::new()
            }
            None => Vec::new(),
        };
        self.scans += 1;
        ScanReport {
            decisions,
            ..ScanReport::default()
        }
    }

    fn pose(&self) -> Pose2 {
        self.pose
    }

    fn pose_covariance(&self) -> Option<[[f64; 3]; 3]> {
        self.provides
            .covariance
            .then(|| crate::geometry::arr3(&self.p))
    }

    fn map(&self) -> Vec<FeatureEstimate> {
        self.map.clone()
    }

    fn grid(&self) -> Option<&OccupancyGrid> {
        self.grid.as_ref()
    }

    fn smoother(&self) -> bool {
        self.provides.trajectory
    }

    /// `end`; a smoother's `final` answer awaited (within the step timeout) and checked.
    fn end(&mut self) -> Option<Vec<(u64, Pose2)>> {
        if self.ended || self.failure.is_some() {
            return None;
        }
        self.send(&ToEstimator::End);
        self.ended = true;
        if self.provides.grid && self.grid.is_none() && !self.provides.trajectory {
            self.fail(
                "the end",
                "estimate.grid: none sent, and hello said it provides one",
            );
        }
        if !self.provides.trajectory {
            if let Some(w) = &mut self.stdin {
                let _ = w.flush();
            }
            return None;
        }
        let f = match self.receive("the end", self.timeout)? {
            FromEstimator::Final(f) => f,
            m => {
                self.fail(
                    "the end",
                    &format!("expected a `final` message, found `{}`", m.name()),
                );
                return None;
            }
        };
        if let Err(problem) = check_final(&f) {
            self.fail("the end", &problem);
            return None;
        }
        if f.grid.is_some() {
            self.grid = f.grid;
        }
        if self.provides.grid && self.grid.is_none() {
            self.fail(
                "the end",
                "final.grid: none sent, and hello said it provides one",
            );
        }
        Some(
            f.trajectory
                .into_iter()
                .map(|p| (p.stamp_ns, p.pose))
                .collect(),
        )
    }

    fn failure(&self) -> Option<String> {
        self.failure.clone()
    }

    fn as_any(&self) -> &dyn std::any::Any {
        self
    }
}

impl Drop for Process {
    /// `end`, then a moment to exit, then kill; always reaped.
    fn drop(&mut self) {
        if self.failure.is_none() && !self.ended {
            self.send(&ToEstimator::End);
        }
        if let Some(mut w) = self.stdin.take() {
            let _ = w.flush();
        }
        // Its stdout closes when it exits: wait for that (at once, no polling), then reap.
        let deadline = Instant::now() + Duration::from_millis(500);
        while let Ok(line) = self
            .lines
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
        {
            if matches!(line, Line::End) {
                break;
            }
        }
        let mut exited = false;
        while Instant::now() < deadline + Duration::from_millis(50) {
            if let Ok(Some(_)) = self.child.try_wait() {
                exited = true;
                break;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        if !exited {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
