//! Replay: the estimator re-run from an MCAP log's sensor channels alone (no MuJoCo).
//!
//! The log is read front to back, message by message, in the order it was written: odometry
//! increments are predicted with, and each scan's marks and lines are observed when that scan's
//! `/truth/observations` record (written after them) arrives, exactly as online. With the
//! recorded settings the estimate is the online one bit for bit; with other settings it is the
//! alternative run. A log cut short (a killed run) is replayed up to its last complete record,
//! with a warning.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use foxglove::Decode;
use foxglove::messages as fg;

use crate::estimate::Step;
use crate::estimator::Estimator;
use crate::geometry::{FeatureKind, Pose2, wrap_angle};
use crate::log::OdometryRecord;
use crate::log::mcap as topics;
use crate::msg::{Invalid, LaserScan, LineScan, PointScan, WheelTicks, check_pose};
use crate::run::{RunEnd, RunStart, Sink, Summary};
use crate::scenario::{Scenario, SlamSettings};
use crate::truth::ObservationTruth;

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

/// Replays `path` through the estimator with the recorded SLAM settings, or `slam` instead;
/// everything replayed is also handed to `sink`. `stop` ends it early (Ctrl-C). Keeps every
/// step, replayed and recorded ([`replay_with`] without them).
pub fn replay(
    path: &Path,
    slam: Option<&SlamSettings>,
    sink: &mut dyn Sink,
    stop: &Arc<AtomicBool>,
) -> Result<Replay> {
    replay_with(path, slam, sink, stop, true)
}

/// [`replay`], keeping the steps, and the record's history ([`crate::run::Record::history`]),
/// only with `keep_steps`: without them a replay's memory does not grow with the log's length
/// (each step holds the whole map), and the comparison with the recorded estimate is made as
/// the steps come.
pub fn replay_with(
    path: &Path,
    slam: Option<&SlamSettings>,
    sink: &mut dyn Sink,
    stop: &Arc<AtomicBool>,
    keep_steps: bool,
) -> Result<Replay> {
    match std::fs::File::open(path) {
        Ok(file) => replay_file(file, path, slam, sink, stop, keep_steps),
        Err(e) => {
            let _ = sink.finish(None);
            Err(anyhow::Error::new(e).context(format!("reading {}", path.display())))
        }
    }
}

/// [`replay_with`] from the log already open as `file` (read from its start; `path` names it
/// in errors), so that a caller that looked at the file first opens it once.
pub fn replay_file(
    mut file: std::fs::File,
    path: &Path,
    slam: Option<&SlamSettings>,
    sink: &mut dyn Sink,
    stop: &Arc<AtomicBool>,
    keep_steps: bool,
) -> Result<Replay> {
    use std::io::Seek;
    let opened = file
        .rewind()
        .and_then(|()| Ok((file.metadata()?.len(), file)));
    let result = match opened {
        Ok((size, file)) => {
            let source = std::io::BufReader::new(file);
            replay_into(source, size, path, slam, sink, stop, keep_steps)
        }
        Err(e) => Err(anyhow::Error::new(e).context(format!("reading {}", path.display()))),
    };
    match result {
        Ok(r) => Ok(r),
        Err(e) => {
            // What was replayed so far still reaches the output logs.
            let _ = sink.finish(None);
            Err(e)
        }
    }
}

/// A message reader that checks every chunk's CRC before its records are used and lets no
/// record or chunk claim more bytes than [`record_limit`] of the file's `size`: a corrupt
/// length cannot make it allocate beyond that.
fn checked_reader<R: std::io::Read>(source: R, size: u64) -> mcap::io::MessageReader<R> {
    let limit = record_limit(size);
    let options = mcap::sans_io::LinearReaderOptions::default()
        .with_prevalidate_chunk_crcs(true)
        .with_record_length_limit(limit);
    mcap::io::MessageReader::new_with_options(source, options)
}

/// The most bytes one record or one chunk's records may take in a log of `size` bytes: eight
/// times the file, between 4 MiB and 256 MiB. mjslam cuts a chunk at 256 KiB of records (one
/// message may take it past: a scan of 100 000 beams is ~0.8 MB), and LZ4 packs them about
/// threefold, so a real chunk is far inside this; a claim beyond it is corruption.
pub fn record_limit(size: u64) -> usize {
    size.saturating_mul(8).clamp(4 << 20, 256 << 20) as usize
}

/// The true path a log recorded on `/truth/pose`, in time order: the reference `score` compares
/// a trajectory with. A log cut short gives the path up to its last good chunk.
pub fn true_path(path: &Path) -> Result<Vec<(u64, Pose2)>> {
    let file = std::fs::File::open(path).with_context(|| format!("reading {}", path.display()))?;
    let size = file
        .metadata()
        .with_context(|| format!("reading {}", path.display()))?
        .len();
    let mut out: Vec<(u64, Pose2)> = Vec::new();
    for msg in checked_reader(std::io::BufReader::new(file), size) {
        let msg = match msg {
            Ok(m) => m,
            Err(e) if out.is_empty() => bail!("{}: not a readable MCAP file ({e})", path.display()),
            Err(_) => break,
        };
        if msg.channel.topic == topics::TRUTH_POSE {
            let p = fg::PoseInFrame::decode(&msg.data[..]).map_err(|e| {
                anyhow::anyhow!(
                    "{}: a {} message at t = {} ns: {e}",
                    path.display(),
                    topics::TRUTH_POSE,
                    msg.log_time
                )
            })?;
            if out.last().is_none_or(|(t, _)| *t < msg.log_time) {
                out.push((msg.log_time, pose_of(&p)));
            }
        }
    }
    if out.is_empty() {
        bail!(
            "{}: no {} messages: not the log of an mjslam run",
            path.display(),
            topics::TRUTH_POSE
        );
    }
    Ok(out)
}

/// The replay's state between messages.
struct Replayer<'a> {
    path: &'a Path,
    /// SLAM settings that replace the recorded ones.
    slam: Option<&'a SlamSettings>,
    est: Option<Estimator>,
    scenario: Option<Scenario>,
    truth_pose: Pose2,
    last_truth: Option<Pose2>,
    last_odometry: Pose2,
    distance: f64,
    last_ns: u64,
    /// The current scan's observations, until its `/truth/observations` record arrives.
    marks: Option<PointScan>,
    lines: Option<LineScan>,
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
}

impl Replayer<'_> {
    fn ctx(&self, what: &str) -> String {
        format!("{}: {what}", self.path.display())
    }

    /// Where a message is, for its errors: the file, the topic and the time.
    fn at(&self, topic: &str, ns: u64) -> String {
        self.ctx(&format!("a {topic} message at t = {ns} ns"))
    }

    fn json<T: serde::de::DeserializeOwned>(&self, topic: &str, ns: u64, data: &[u8]) -> Result<T> {
        serde_json::from_slice(data).with_context(|| self.at(topic, ns))
    }

    fn proto<T: Decode>(&self, topic: &str, ns: u64, data: &[u8]) -> Result<T> {
        T::decode(data).map_err(|e| anyhow::anyhow!("{}: {e}", self.at(topic, ns)))
    }

    /// The run's start: the recorded scenario, and the estimator built from it (or from the
    /// replacement settings).
    fn start(&mut self, start: RunStart, sink: &mut dyn Sink) -> Result<()> {
        let recorded = std::path::PathBuf::from(format!(
            "{}: the scenario recorded in {}",
            self.path.display(),
            topics::RUN_START
        ));
        let s = Scenario::from_toml(&start.scenario_toml, &recorded)?;
        check_start(&start)
            .map_err(|e| anyhow::anyhow!("{}: {e}", self.at(topics::RUN_START, 0)))?;
        let cfg = match (self.slam, &s.slam) {
            (Some(cfg), _) => cfg.clone(),
            (None, Some(cfg)) => cfg.clone(),
            (None, None) => bail!(
                "{}: the run had no [slam] table, so its log holds no marks or lines to \
                 replay; give SLAM settings (--scenario with a [slam] table) — the \
                 perception is not in the log either",
                self.path.display()
            ),
        };
        let mut est = Estimator::new(start.start, &cfg, &start.truth);
        // The record's history (every step's associations and truth, every path sample) is
        // kept with the steps only: without, the replay's memory does not grow with the log.
        est.keep_history(self.keep_steps);
        self.est = Some(est);
        self.truth_pose = start.start;
        self.last_odometry = start.start;
        let scenario_toml = Scenario {
            slam: Some(cfg),
            ..s.clone()
        }
        .to_toml(self.path)?;
        sink.start(&RunStart {
            scenario_toml,
            ..start
        });
        self.scenario = Some(s);
        Ok(())
    }

    /// One message after the start, in the order it was written.
    fn message(
        &mut self,
        topic: &str,
        encoding: &str,
        ns: u64,
        data: &[u8],
        sink: &mut dyn Sink,
    ) -> Result<()> {
        let Some(scenario) = &self.scenario else {
            bail!(
                "{}: no {} record before the first message: not an mjslam log",
                self.path.display(),
                topics::RUN_START
            );
        };
        match topic {
            topics::TRUTH_POSE => {
                let p: fg::PoseInFrame = self.proto(topic, ns, data)?;
                let pose = pose_of(&p);
                check_pose("pose", &pose)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", self.at(topic, ns)))?;
                self.truth_pose = pose;
                if let Some(prev) = self.last_truth {
                    self.distance += self.truth_pose.distance(&prev);
                }
                self.last_truth = Some(self.truth_pose);
                sink.true_pose(ns, &self.truth_pose);
            }
            topics::TRUTH_WALKERS => {
                let w: Vec<crate::truth::WalkerTruth> = self.json(topic, ns, data)?;
                let max = crate::msg::limits::MAX_COORDINATE;
                if let Some((i, w)) = w.iter().enumerate().find(|(_, w)| {
                    ![w.position[0], w.position[1], w.radius, w.height]
                        .iter()
                        .all(|v| v.is_finite() && v.abs() <= max)
                }) {
                    bail!(
                        "{}: walkers[{i}]: expected a position and a size within ±{max:?} m, found {:?}",
                        self.at(topic, ns),
                        [w.position[0], w.position[1], w.radius, w.height]
                    );
                }
                sink.walkers(ns, &w);
            }
            topics::WHEEL_TICKS => {
                let t: WheelTicks = self.json(topic, ns, data)?;
                sink.wheel_ticks(&t);
            }
            topics::ODOMETRY => {
                // protobuf since 2026-12-21; JSON in older logs.
                let o: OdometryRecord = if encoding == "json" {
                    self.json(topic, ns, data)?
                } else {
                    crate::log::proto::decode(data)
                        .map_err(|e| anyhow::anyhow!("{}: {e}", self.at(topic, ns)))?
                };
                // JSON had no NaN or infinity; protobuf has them, and the estimate must not.
                if let Some((field, v)) = crate::log::proto::non_finite(&o) {
                    bail!(
                        "{}: {field} is {v}, expected a finite number",
                        self.at(topic, ns)
                    );
                }
                check_pose("pose", &o.pose)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", self.at(topic, ns)))?;
                let at = self.at(topic, ns);
                let est = self.est.as_mut().expect("built at the start");
                est.odometry(o.stamp_ns, o.delta.as_ref(), self.truth_pose, o.pose, sink)
                    .map_err(|e| anyhow::anyhow!("{at}: delta.{e}"))?;
                self.last_odometry = o.pose;
            }
            topics::LIDAR_SCAN => {
                let s: fg::LaserScan = self.proto(topic, ns, data)?;
                let n = s.ranges.len();
                let increment = if n > 1 {
                    (s.end_angle - s.start_angle) / (n - 1) as f64
                } else {
                    0.0
                };
                // Foxglove's LaserScan has no range limits: the recorded scenario's lidar does.
                let scan = LaserScan {
                    stamp_ns: ns,
                    angle_min: s.start_angle,
                    angle_increment: increment,
                    range_min: scenario.lidar.min_range,
                    range_max: scenario.lidar.max_range,
                    ranges: s.ranges,
                    // Foxglove's LaserScan has no beam timing: the recorded lidar's.
                    time_increment: if scenario.lidar.skew {
                        1.0 / (scenario.lidar.rate * n.max(1) as f64)
                    } else {
                        0.0
                    },
                    scan_time: 1.0 / scenario.lidar.rate,
                    angles: None,
                };
                scan.check()
                    .map_err(|e| anyhow::anyhow!("{}: {e}", self.at(topic, ns)))?;
                sink.scan(&scan, &[]);
            }
            topics::MARKS => {
                let m: PointScan = self.json(topic, ns, data)?;
                m.check()
                    .map_err(|e| anyhow::anyhow!("{}: {e}", self.at(topic, ns)))?;
                self.marks = Some(m);
                self.mark_scans += 1;
            }
            topics::LINES => {
                let l: LineScan = self.json(topic, ns, data)?;
                l.check()
                    .map_err(|e| anyhow::anyhow!("{}: {e}", self.at(topic, ns)))?;
                self.lines = Some(l);
                self.line_scans += 1;
            }
            topics::TRUTH_OBSERVATIONS => {
                let t: ObservationTruth = self.json(topic, ns, data)?;
                let (marks, lines) = (self.marks.take(), self.lines.take());
                let at = self.at(topic, ns);
                let est = self.est.as_mut().expect("built at the start");
                let step = est
                    .on_scan(t.stamp_ns, marks, lines, t, sink)
                    .map_err(|e| anyhow::anyhow!("{at}: the scan's observations: {e}"))?;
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
            topics::SLAM_STEP => {
                let step = self.json(topic, ns, data)?;
                self.comparison.recorded += 1;
                match self.pending.pop_front() {
                    Some(a) if same_estimate(&a, &step) => {}
                    _ => self.comparison.different += 1,
                }
                if self.keep_steps {
                    self.recorded_steps.push(step);
                }
            }
            topics::RUN_END => {
                let end: RunEnd = self.json(topic, ns, data)?;
                check_end(&end).map_err(|e| anyhow::anyhow!("{}: {e}", self.at(topic, ns)))?;
                self.end = Some(end);
            }
            _ => {}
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
    fn run_end(&self, interrupted: bool) -> RunEnd {
        match &self.end {
            Some(e) => RunEnd {
                interrupted: e.interrupted || interrupted,
                ..e.clone()
            },
            None => RunEnd {
                distance: self.distance,
                sim_time: self.last_ns as f64 * 1e-9,
                steps: self.scenario.as_ref().map_or(0, |s| {
                    (self.last_ns as f64 * 1e-9 / s.physics.timestep).round() as u64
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

/// [`replay`] of a log held in memory; `path` names it in messages (for the fuzz harness).
pub fn replay_bytes(
    bytes: &[u8],
    path: &Path,
    slam: Option<&SlamSettings>,
    sink: &mut dyn Sink,
) -> Result<Replay> {
    let stop = Arc::new(AtomicBool::new(false));
    replay_into(bytes, bytes.len() as u64, path, slam, sink, &stop, true)
}

fn replay_into(
    source: impl std::io::Read,
    size: u64,
    path: &Path,
    slam: Option<&SlamSettings>,
    sink: &mut dyn Sink,
    stop: &Arc<AtomicBool>,
    keep_steps: bool,
) -> Result<Replay> {
    let started = Instant::now();
    let mut stream = checked_reader(source, size);
    let mut gaps = Gaps::default();
    let mut r = Replayer {
        path,
        slam,
        est: None,
        scenario: None,
        truth_pose: Pose2::default(),
        last_truth: None,
        last_odometry: Pose2::default(),
        distance: 0.0,
        last_ns: 0,
        marks: None,
        lines: None,
        steps: Vec::new(),
        recorded_steps: Vec::new(),
        keep_steps,
        pending: Default::default(),
        comparison: Comparison::default(),
        end: None,
        mark_scans: 0,
        line_scans: 0,
    };
    let (mut count, mut warning, mut interrupted) = (0usize, None, false);
    loop {
        if stop.load(Ordering::Relaxed) {
            interrupted = true;
            break;
        }
        let msg = match stream.next() {
            None => break,
            Some(Ok(m)) => m,
            Some(Err(e)) => {
                if count == 0 {
                    bail!("{}: not a readable MCAP file ({e})", path.display());
                }
                // The reader's own words for a chunk whose compressed bytes are damaged (the
                // LZ4 or zstd decoder fails before the chunk's CRC can be checked).
                let e = match e {
                    mcap::McapError::Io(_) | mcap::McapError::DecompressionError(_) => {
                        "a chunk's compressed data is corrupt and does not decompress".to_owned()
                    }
                    e => e.to_string(),
                };
                warning = Some(format!(
                    "{}: the log ends early (cut short, or corrupt from there on: {e}); \
                     replayed the {count} messages up to t = {:.1} s",
                    path.display(),
                    r.last_ns as f64 * 1e-9
                ));
                break;
            }
        };
        if !gaps.take(msg.sequence, msg.log_time) {
            continue;
        }
        count += 1;
        r.last_ns = r.last_ns.max(msg.log_time);
        let topic = msg.channel.topic.as_str();
        if topic == topics::RUN_START {
            let start: RunStart = r.json(topic, msg.log_time, &msg.data)?;
            r.start(start, sink)?;
        } else {
            r.message(
                topic,
                &msg.channel.message_encoding,
                msg.log_time,
                &msg.data,
                sink,
            )?;
        }
    }
    let end = r.run_end(interrupted);
    let mut notes = gaps.report(path);
    notes.extend(r.unused_features());
    let (Some(est), Some(scenario)) = (r.est.take(), r.scenario.take()) else {
        bail!(
            "{}: no {} record: not an mjslam log",
            path.display(),
            topics::RUN_START
        );
    };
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
        warning,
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

/// Gaps named one by one in the notes; the others are counted in one more.
const SHOWN_GAPS: usize = 3;

/// Messages missing or repeated, found by their sequence numbers (the writer numbers every
/// message from 1 on, in order).
#[derive(Default)]
struct Gaps {
    last: u32,
    /// (count, first and last log time around the gap) of each run of missing messages.
    missing: Vec<(u64, u64, u64)>,
    last_ns: u64,
    repeated: u64,
}

impl Gaps {
    /// True if the message is the next one (or comes after missing ones); false for a repeat.
    fn take(&mut self, sequence: u32, log_time: u64) -> bool {
        if sequence <= self.last {
            self.repeated += 1;
            return false;
        }
        if sequence > self.last + 1 {
            self.missing
                .push((u64::from(sequence - self.last - 1), self.last_ns, log_time));
        }
        self.last = sequence;
        self.last_ns = log_time;
        true
    }

    /// One note per gap for the first [`SHOWN_GAPS`], then one for all the others.
    fn report(&self, path: &Path) -> Vec<String> {
        let mut out: Vec<String> = self
            .missing
            .iter()
            .take(SHOWN_GAPS)
            .map(|&(n, from, to)| {
                format!(
                    "{}: {n} messages are missing between t = {:.3} s and t = {:.3} s (a dropped \
                     chunk?): the replay skipped over them",
                    path.display(),
                    from as f64 * 1e-9,
                    to as f64 * 1e-9
                )
            })
            .collect();
        if let Some(rest) = self.missing.get(SHOWN_GAPS..).filter(|r| !r.is_empty()) {
            let messages: u64 = rest.iter().map(|g| g.0).sum();
            out.push(format!(
                "{}: … and {} more gaps ({messages} messages in all) up to t = {:.3} s",
                path.display(),
                rest.len(),
                rest.last().map_or(0, |g| g.2) as f64 * 1e-9
            ));
        }
        if self.repeated > 0 {
            out.push(format!(
                "{}: {} messages appear twice (a duplicated chunk?): each was replayed once",
                path.display(),
                self.repeated
            ));
        }
        out
    }
}

fn pose_of(p: &fg::PoseInFrame) -> Pose2 {
    let pose = p.pose.unwrap_or_default();
    let pos = pose.position.unwrap_or_default();
    let q = pose.orientation.unwrap_or_default();
    Pose2::new(pos.x, pos.y, wrap_angle(2.0 * q.z.atan2(q.w)))
}

/// That the run's start is a place in a world ([`crate::msg::limits`]): the start pose, the
/// lidar's mount, and the true map's marks and lines that the estimate is scored against.
fn check_start(start: &RunStart) -> Result<(), Invalid> {
    let bad = |field: String, expected: &str, found: String| Invalid {
        field,
        expected: expected.to_owned(),
        found,
    };
    check_pose("start", &start.start)?;
    check_pose("sensor", &start.sensor)?;
    let max = crate::msg::limits::MAX_COORDINATE;
    let within = |v: &[f64]| v.iter().all(|v| v.is_finite() && v.abs() <= max);
    let expected = format!("coordinates within ±{max:?} m");
    for (name, m) in &start.truth.marks {
        if !within(m) {
            return Err(bad(
                format!("truth.marks.{}", crate::scenario::clip(name)),
                &expected,
                format!("{m:?}"),
            ));
        }
    }
    for (i, l) in start.truth.lines.iter().enumerate() {
        if !within(&[l.rho, l.phi]) {
            return Err(bad(
                format!("truth.lines[{i}]"),
                &expected,
                format!("{:?}", [l.rho, l.phi]),
            ));
        }
        for (k, f) in l.faces.iter().enumerate() {
            if !within(&[
                f.start[0],
                f.start[1],
                f.end[0],
                f.end[1],
                f.normal[0],
                f.normal[1],
            ]) {
                return Err(bad(
                    format!("truth.lines[{i}].faces[{k}]"),
                    &expected,
                    format!("{f:?}"),
                ));
            }
        }
    }
    Ok(())
}

/// That a run's recorded end holds numbers a run can have: what the summary prints.
fn check_end(end: &RunEnd) -> Result<(), Invalid> {
    let bad = |field: &str, expected: String, v: f64| Invalid {
        field: field.to_owned(),
        expected,
        found: format!("{v:?}"),
    };
    let max_distance = 100.0 * crate::scenario::MAX_DURATION;
    if !(end.distance.is_finite() && (0.0..=max_distance).contains(&end.distance)) {
        return Err(bad(
            "distance",
            format!("a number in [0, {max_distance:?}] m"),
            end.distance,
        ));
    }
    let max_time = crate::scenario::MAX_DURATION;
    if !(end.sim_time.is_finite() && (0.0..=max_time).contains(&end.sim_time)) {
        return Err(bad(
            "sim_time",
            format!("a number in [0, {max_time:?}] s"),
            end.sim_time,
        ));
    }
    if !(end.max_tilt.is_finite() && (0.0..=std::f64::consts::PI).contains(&end.max_tilt)) {
        return Err(bad(
            "max_tilt",
            "an angle in [0, π] rad".into(),
            end.max_tilt,
        ));
    }
    check_pose("final_truth", &end.final_truth)?;
    check_pose("final_odometry", &end.final_odometry)
}
