//! Replay: the estimator re-run from an MCAP log's sensor channels alone (no MuJoCo).
//!
//! The log is read front to back as the run's events (`source::mcap`), in the order they were
//! written, and fed to the harness as online: odometry increments are predicted with, and each
//! scan's marks and lines are observed when that scan's `/truth/observations` (written after
//! them) arrives. With the
//! recorded settings the estimate is the online one bit for bit; with other settings it is the
//! alternative run. A log cut short (a killed run) is replayed up to its last complete record,
//! with a warning.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Result, bail};

use crate::estimate::Step;
use crate::geometry::{FeatureKind, Pose2};
use crate::harness::{FeedError, Harness};
use crate::log::mcap as topics;
use crate::run::{Event, Kind, RunEnd, RunStart, Sink, Summary};
use crate::scenario::{EstimatorSpec, Scenario, SlamSettings};
use crate::source::mcap::{self as source, Log};
use crate::source::{Error, Problem};

/// What a replay uses instead of what the log recorded (default: nothing, the recorded run's
/// settings and estimator).
#[derive(Debug, Clone, Copy, Default)]
pub struct With<'a> {
    /// `[slam]` settings that replace the recorded ones.
    pub slam: Option<&'a SlamSettings>,
    /// The estimator that replaces the recorded one (`replay --estimator`): any estimator on
    /// a recorded run, open loop (the robot drove by the recorded one).
    pub estimator: Option<&'a EstimatorSpec>,
}

impl<'a> With<'a> {
    /// Only `[slam]` settings replaced (none: the recorded ones).
    pub fn slam(slam: Option<&'a SlamSettings>) -> Self {
        Self {
            slam,
            estimator: None,
        }
    }
}

/// What a replay produced.
pub struct Replay {
    /// The replayed run's summary (against the log's truth).
    pub summary: Summary,
    /// The replayed estimate, one per SLAM step (empty unless kept: [`replay_with`]).
    pub steps: Vec<Step>,
    /// The estimate the log recorded, one per SLAM step (empty unless kept).
    pub recorded_steps: Vec<Step>,
    /// The replayed estimate against the recorded one, step by step.
    pub comparison: Comparison,
    /// Set when the log ended early (cut short, or corrupt from some chunk on): what was
    /// recovered.
    pub warning: Option<String>,
    /// What else the user should know: messages missing or repeated inside the log (a dropped
    /// or duplicated chunk), features the settings use that the log holds no observations of.
    pub notes: Vec<String>,
    /// The run's resolved scenario as the log recorded it.
    pub scenario: Scenario,
}

/// How the replayed estimate compares with the one the log recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Comparison {
    /// SLAM steps replayed, and recorded in the log.
    pub replayed: usize,
    /// SLAM steps the log recorded.
    pub recorded: usize,
    /// Recorded steps whose replayed step differs (pose, covariance, or the map where the log
    /// has it).
    pub different: usize,
}

impl Comparison {
    /// Whether the replay reproduced the recorded estimate bit for bit.
    pub fn same(&self) -> bool {
        self.replayed == self.recorded && self.different == 0
    }
}

/// Replays `path` through the recorded estimator with the recorded SLAM settings, or what `with` gives;
/// everything replayed is also handed to `sink`. `stop` ends it early (Ctrl-C). Keeps every
/// step, replayed and recorded ([`replay_with`] without them).
pub fn replay(
    path: &Path,
    with: With<'_>,
    sink: &mut dyn Sink,
    stop: &Arc<AtomicBool>,
) -> Result<Replay> {
    replay_with(path, with, sink, stop, true)
}

/// [`replay`], keeping the steps, and the record's history ([`crate::run::Record::history`]),
/// only with `keep_steps`: without them a replay's memory does not grow with the log's length
/// (each step holds the whole map), and the comparison with the recorded estimate is made as
/// the steps come.
pub fn replay_with(
    path: &Path,
    with: With<'_>,
    sink: &mut dyn Sink,
    stop: &Arc<AtomicBool>,
    keep_steps: bool,
) -> Result<Replay> {
    match source::open(path) {
        Ok(log) => replay_log(log, with, sink, stop, keep_steps),
        Err(e) => {
            let _ = sink.finish(None);
            Err(e.into())
        }
    }
}

/// [`replay_with`] from the log already open as `file` (read from its start; `path` names it
/// in errors), so that a caller that looked at the file first opens it once.
pub fn replay_file(
    file: std::fs::File,
    path: &Path,
    with: With<'_>,
    sink: &mut dyn Sink,
    stop: &Arc<AtomicBool>,
    keep_steps: bool,
) -> Result<Replay> {
    match source::from_file(file, path) {
        Ok(log) => replay_log(log, with, sink, stop, keep_steps),
        Err(e) => {
            let _ = sink.finish(None);
            Err(e.into())
        }
    }
}

/// [`replay`] of a log held in memory; `path` names it in messages (for the fuzz harness).
pub fn replay_bytes(
    bytes: &[u8],
    path: &Path,
    with: With<'_>,
    sink: &mut dyn Sink,
) -> Result<Replay> {
    let stop = Arc::new(AtomicBool::new(false));
    replay_log(
        Log::new(bytes, bytes.len() as u64, path),
        with,
        sink,
        &stop,
        true,
    )
}

/// [`replay_with`] of a log being read.
pub fn replay_log<R: std::io::Read>(
    log: Log<R>,
    with: With<'_>,
    sink: &mut dyn Sink,
    stop: &Arc<AtomicBool>,
    keep_steps: bool,
) -> Result<Replay> {
    let result = replay_records(log, with, sink, stop, keep_steps);
    if result.is_err() {
        // What was replayed so far still reaches the output logs.
        let _ = sink.finish(None);
    }
    result
}

/// The replay's state between records.
struct Replayer<'a> {
    path: &'a Path,
    /// What replaces the recorded settings.
    with: With<'a>,
    est: Option<Harness>,
    scenario: Option<Scenario>,
    truth_pose: Pose2,
    last_truth: Option<Pose2>,
    last_odometry: Pose2,
    distance: f64,
    steps: Vec<Step>,
    recorded_steps: Vec<Step>,
    keep_steps: bool,
    /// Replayed steps not yet met by their recorded step (the log writes a step after the
    /// scan's observations).
    pending: std::collections::VecDeque<Step>,
    comparison: Comparison,
    end: Option<RunEnd>,
    /// Scans with marks and with lines in the log.
    mark_scans: usize,
    line_scans: usize,
    /// What the user should know about the replay itself (beside the log's own notes).
    notes: Vec<String>,
}

impl Replayer<'_> {
    /// The run's start: the estimator built from the recorded settings (or the replacement
    /// ones).
    fn start(&mut self, run: RunStart, scenario: Scenario, sink: &mut dyn Sink) -> Result<()> {
        // A log is data: a replay runs no program it names (only one the user gives).
        if self.with.estimator.is_none()
            && let Some(e) = &scenario.estimator
            && e.kind == crate::scenario::EstimatorKind::Process
        {
            bail!(
                "{}: the run's estimator was the process {}; a replay runs no command named by \
                 a log: give the command to run with --estimator-cmd COMMAND (or a built-in \
                 estimator with --estimator)",
                self.path.display(),
                e.shown_command()
            );
        }
        let mut s = scenario.clone();
        if let Some(slam) = self.with.slam {
            s.slam = Some(slam.clone());
        }
        if let Some(spec) = self.with.estimator {
            spec.apply(&mut s);
            s.validate_values(self.path)
                .map_err(|e| anyhow::anyhow!("--estimator {}: {e}", spec.name))?;
        }
        let cfg = match &s.slam {
            Some(cfg) => cfg.clone(),
            None => bail!(
                "{}: the run had no [slam] table, so its log holds no marks or lines to \
                 replay; give SLAM settings (--scenario with a [slam] table) — the \
                 perception is not in the log either",
                self.path.display()
            ),
        };
        let settings = s.estimator.clone().unwrap_or_default();
        let description = self.description(&run, &s, &settings, &cfg)?;
        let mut est = Harness::of_kind(
            &settings,
            s.seed,
            run.start,
            &cfg,
            &run.truth,
            description.as_ref(),
        )
        .map_err(|e| anyhow::anyhow!("{}: {e}", self.path.display()))?;
        // The record's history (every step's associations and truth, every path sample) is
        // kept with the steps only: without, the replay's memory does not grow with the log.
        est.keep_history(self.keep_steps);
        // The grid the estimate implies, scored against the recorded true grid (none in a log
        // written before it was recorded), the lidar where the robot believed it mounted.
        let mount = description.as_ref().map_or(run.sensor, |d| d.lidar.mount);
        est.map_grid(&s, run.true_grid.clone(), mount);
        self.truth_pose = run.start;
        self.last_odometry = run.start;
        let scenario_toml = s.to_toml(self.path)?;
        let start = Event::Start(Box::new(RunStart {
            scenario_toml,
            description,
            ..run
        }));
        est.feed(start, sink).map_err(|e| anyhow::anyhow!("{e}"))?;
        self.est = Some(est);
        self.scenario = Some(scenario);
        Ok(())
    }

    /// What the replayed estimator is told: the robot the log's description recorded, the rest
    /// from the recorded scenario (with the replay's settings, when they replace the recorded
    /// ones: its features and grants). A log
    /// written before the description was recorded (2026-12-25) has none: then the robot is read
    /// from the URDF the recorded scenario names, where it is found, when the estimator needs it
    /// (a process, or the EKF fusing the gyro), and a note says so.
    fn description(
        &mut self,
        run: &RunStart,
        s: &Scenario,
        settings: &crate::scenario::EstimatorSettings,
        cfg: &SlamSettings,
    ) -> Result<Option<crate::seam::Description>> {
        if let Some(recorded) = &run.description {
            // Rebuilt from the recorded scenario (checked like any scenario) and the recorded
            // robot (checked against a URDF's ranges here): for the recorded settings the very
            // description the run's estimator was told, and nothing a crafted log could put in
            // beside them.
            crate::robot::check_belief(&recorded.robot).map_err(|e| {
                anyhow::anyhow!(
                    "{}: the {} record's description: {e}",
                    self.path.display(),
                    topics::RUN_START
                )
            })?;
            return Ok(Some(crate::harness::describe(
                s,
                recorded.robot.clone(),
                run.sensor,
            )));
        }
        let told = settings.kind == crate::scenario::EstimatorKind::Process
            || (settings.kind == crate::scenario::EstimatorKind::Ekf
                && cfg.motion == crate::scenario::MotionMode::EncodersGyro);
        if !told {
            return Ok(None);
        }
        let base = Path::new(&run.scenario_path)
            .parent()
            .unwrap_or(Path::new("."));
        let urdf = base.join(&s.robot);
        let robot = crate::robot::RobotDescription::load(&urdf).map_err(|e| {
            anyhow::anyhow!(
                "{}: a log written before logs recorded the robot's description (2026-12-25); \
                 its estimator is told the robot's URDF, and the run's cannot be read: {e}",
                self.path.display()
            )
        })?;
        self.notes.push(format!(
            "{}: a log written before logs recorded the robot's description (2026-12-25): the \
             robot read from {}",
            self.path.display(),
            urdf.display()
        ));
        Ok(Some(crate::harness::describe(
            s,
            robot.belief(),
            run.sensor,
        )))
    }

    /// One event of the log, in the order it was written: the start builds the harness; the
    /// recorded estimate is compared with the replayed one; everything else is fed.
    fn event<R: std::io::Read>(
        &mut self,
        event: Event,
        log: &Log<R>,
        sink: &mut dyn Sink,
    ) -> Result<()> {
        let at = |problem: Problem| Error::new(self.path, log.place(), problem);
        if let Event::Start(run) = event {
            let scenario = log.scenario().expect("read with the start").clone();
            return self.start(*run, scenario, sink);
        }
        match &event {
            Event::TruePose { pose, .. } => {
                if let Some(prev) = self.last_truth {
                    self.distance += pose.distance(&prev);
                }
                self.truth_pose = *pose;
                self.last_truth = Some(*pose);
            }
            Event::Odometry(o) => self.last_odometry = o.pose,
            Event::Marks(_) => self.mark_scans += 1,
            Event::Lines(_) => self.line_scans += 1,
            Event::SlamStep(step) => {
                self.comparison.recorded += 1;
                match self.pending.pop_front() {
                    Some(a) if same_estimate(&a, step) => {}
                    _ => self.comparison.different += 1,
                }
                if self.keep_steps {
                    self.recorded_steps.push((**step).clone());
                }
                return Ok(());
            }
            Event::End(end) => {
                self.end = Some((**end).clone());
                return Ok(());
            }
            _ => {}
        }
        let Some(est) = self.est.as_mut() else {
            bail!(
                "{}: a message before the {} record",
                self.path.display(),
                topics::RUN_START
            );
        };
        let kind = event.kind();
        let step = est.feed(event, sink).map_err(|e| match (kind, e) {
            (Kind::Marks | Kind::Lines | Kind::ObservationTruth, e) => {
                anyhow::Error::from(at(format!("the scan's observations: {e}").into()))
            }
            (_, FeedError::Estimator(f)) => anyhow::anyhow!(f),
            (Kind::Odometry, FeedError::Invalid(mut e)) => {
                e.field = format!("delta.{}", e.field);
                anyhow::Error::from(at(e.into()))
            }
            (_, FeedError::Invalid(e)) => anyhow::Error::from(at(e.into())),
        })?;
        if let Some(step) = step {
            self.comparison.replayed += 1;
            if self.keep_steps {
                self.steps.push(step.clone());
            }
            self.pending.push_back(step);
            if self.pending.len() > MAX_PENDING {
                // No recorded steps come (a log without them): nothing to compare with.
                self.pending.pop_front();
            }
        }
        Ok(())
    }

    /// Feature kinds the settings use that the log has no observations of.
    fn unused_features(&self) -> Vec<String> {
        let Some(est) = &self.est else {
            return Vec::new();
        };
        [
            (FeatureKind::Point, self.mark_scans, topics::MARKS, "marks"),
            (FeatureKind::Line, self.line_scans, topics::LINES, "lines"),
        ]
        .into_iter()
        .filter(|&(kind, n, ..)| est.uses(kind) && n == 0)
        .map(|(_, _, topic, what)| {
            format!(
                "{}: the settings use {what}, but the log has no {topic} messages (the run did \
                 not extract them): the replayed SLAM saw none",
                self.path.display()
            )
        })
        .collect()
    }

    /// How the run ended: the recorded end, or, for a log cut short, what the log shows.
    fn run_end(&self, interrupted: bool, last_ns: u64) -> RunEnd {
        match &self.end {
            Some(e) => RunEnd {
                interrupted: e.interrupted || interrupted,
                ..e.clone()
            },
            None => RunEnd {
                distance: self.distance,
                sim_time: last_ns as f64 * 1e-9,
                steps: self.scenario.as_ref().map_or(0, |s| {
                    (last_ns as f64 * 1e-9 / s.physics.timestep).round() as u64
                }),
                waypoints_reached: 0,
                route_done: false,
                final_truth: self.truth_pose,
                final_odometry: self.last_odometry,
                max_tilt: 0.0,
                warnings: Vec::new(),
                interrupted: true,
            },
        }
    }
}

fn replay_records<R: std::io::Read>(
    mut log: Log<R>,
    with: With<'_>,
    sink: &mut dyn Sink,
    stop: &Arc<AtomicBool>,
    keep_steps: bool,
) -> Result<Replay> {
    let started = Instant::now();
    let path = log.path().to_owned();
    let mut r = Replayer {
        path: &path,
        with,
        est: None,
        scenario: None,
        truth_pose: Pose2::default(),
        last_truth: None,
        last_odometry: Pose2::default(),
        distance: 0.0,
        steps: Vec::new(),
        recorded_steps: Vec::new(),
        keep_steps,
        pending: Default::default(),
        comparison: Comparison::default(),
        end: None,
        mark_scans: 0,
        line_scans: 0,
        notes: Vec::new(),
    };
    let mut interrupted = false;
    loop {
        if stop.load(Ordering::Relaxed) {
            interrupted = true;
            break;
        }
        match log.next() {
            None => break,
            Some(event) => r.event(event?, &log, sink)?,
        }
    }
    let end = r.run_end(interrupted, log.last_ns());
    let mut notes = std::mem::take(&mut r.notes);
    notes.extend(log.notes());
    notes.extend(r.unused_features());
    let (Some(est), Some(scenario)) = (r.est.take(), r.scenario.take()) else {
        bail!(
            "{}: no {} record: not an mjslam log",
            path.display(),
            topics::RUN_START
        );
    };
    let mut est = est;
    est.end(sink).map_err(|e| anyhow::anyhow!("{e}"))?;
    sink.finish(Some(&end))?;
    Ok(Replay {
        notes,
        summary: Summary {
            end,
            wall_time: started.elapsed().as_secs_f64(),
            step_time: est.step_time(),
            slam: Some(est.finish()),
        },
        steps: r.steps,
        recorded_steps: r.recorded_steps,
        comparison: r.comparison,
        warning: log.warning().map(str::to_owned),
        scenario,
    })
}

/// Replayed steps kept for their recorded steps at most (a log writes each step right after
/// its scan's observations, so one is pending at a time).
const MAX_PENDING: usize = 16;

/// Whether a replayed step is the recorded one: the pose and its covariance bit for bit, and the
/// map where the log has it (every 0.5 s and when it changed).
fn same_estimate(replayed: &Step, recorded: &Step) -> bool {
    replayed.pose == recorded.pose
        && replayed.pose_covariance == recorded.pose_covariance
        && (recorded.features.is_empty() || replayed.features == recorded.features)
}
