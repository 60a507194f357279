//! An mjslam MCAP log (`mjslam run --mcap`) read back as the run's [`Event`]s, in the order they
//! were written: the run's start (the recorded scenario), the truth, the sensor messages and
//! the perception's outputs, the recorded estimate, the run's end. Every message is decoded and
//! checked against [`crate::msg::limits`] before it is handed on; a message that fails is an
//! [`Error`] naming the file, the topic and the time.
//!
//! A log cut short (a killed run) or corrupt from some chunk on is read up to its last good
//! chunk: the iterator ends there and [`Log::warning`] says what was recovered. Messages missing
//! or repeated inside the log (a dropped or duplicated chunk) are found by their sequence
//! numbers: repeats are skipped, and [`Log::notes`] names the gaps. No record or chunk may claim
//! more bytes than [`record_limit`] of the file's size, so a corrupt length cannot make the
//! reader allocate beyond that.

use std::io::Read;
use std::path::{Path, PathBuf};

use foxglove::Decode;
use foxglove::messages as fg;

use super::{Error, Place, Problem};
use crate::geometry::{Pose2, wrap_angle};
use crate::log::mcap as topics;
use crate::msg::{Invalid, LaserScan, LineScan, PointScan, check_pose};
use crate::run::OdometryReading;
use crate::run::{Event, RunEnd, RunStart};
use crate::scenario::{Lidar, Scenario};
use crate::truth::WalkerTruth;

/// A log being read: an iterator of its events ([`Event`]s), decoded and checked.
pub struct Log<R: Read> {
    path: PathBuf,
    stream: ::mcap::io::MessageReader<R>,
    /// Topics decoded (all when none).
    only: Option<&'static [&'static str]>,
    gaps: Gaps,
    /// Messages read (repeats not counted), and the latest log time among them.
    count: usize,
    last_ns: u64,
    /// The last message's topic and log time, for [`Log::place`].
    topic: String,
    ns: u64,
    /// The recorded lidar (from the start): a scan's range limits and beam timing.
    lidar: Option<Lidar>,
    /// The scenario the start records, validated.
    scenario: Option<Scenario>,
    started: bool,
    warning: Option<String>,
    ended: bool,
}

/// Opens the log at `path`.
pub fn open(path: &Path) -> Result<Log<std::io::BufReader<std::fs::File>>, Error> {
    let file = std::fs::File::open(path).map_err(|e| Error::file(path, e))?;
    from_file(file, path)
}

/// The log already open as `file`, read from its start (`path` names it in errors).
pub fn from_file(
    mut file: std::fs::File,
    path: &Path,
) -> Result<Log<std::io::BufReader<std::fs::File>>, Error> {
    use std::io::Seek;
    file.rewind().map_err(|e| Error::file(path, e))?;
    let size = file.metadata().map_err(|e| Error::file(path, e))?.len();
    Ok(Log::new(std::io::BufReader::new(file), size, path))
}

impl<R: Read> Log<R> {
    /// The log read from `source`, `size` bytes long (for [`record_limit`]); `path` names it.
    pub fn new(source: R, size: u64, path: &Path) -> Self {
        let options = ::mcap::sans_io::LinearReaderOptions::default()
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(record_limit(size));
        Log {
            path: path.to_owned(),
            stream: ::mcap::io::MessageReader::new_with_options(source, options),
            only: None,
            gaps: Gaps::default(),
            count: 0,
            last_ns: 0,
            topic: String::new(),
            ns: 0,
            lidar: None,
            scenario: None,
            started: false,
            warning: None,
            ended: false,
        }
    }

    /// Only the records of `topics` (the others are skipped undecoded, and the log need not
    /// start with `/run/start`).
    pub fn only(mut self, topics: &'static [&'static str]) -> Self {
        self.only = Some(topics);
        self
    }

    /// Where the last record came from (its topic and log time), for an error about it.
    pub fn place(&self) -> Place {
        Place::Message {
            topic: self.topic.clone(),
            index: None,
            log_time_ns: self.ns,
        }
    }

    /// The scenario the log's start records, validated (once the start is read).
    pub fn scenario(&self) -> Option<&Scenario> {
        self.scenario.as_ref()
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Messages read so far (repeats not counted).
    pub fn count(&self) -> usize {
        self.count
    }

    /// The latest log time read so far, ns.
    pub fn last_ns(&self) -> u64 {
        self.last_ns
    }

    /// Set when the log ended early (cut short, or corrupt from some chunk on): what was read.
    pub fn warning(&self) -> Option<&str> {
        self.warning.as_deref()
    }

    /// Messages missing or repeated inside the log: one note per gap for the first three, then
    /// one for all the others, and one for the repeats.
    pub fn notes(&self) -> Vec<String> {
        self.gaps.report(&self.path)
    }

    fn error(&self, problem: impl Into<Problem>) -> Error {
        Error::new(&self.path, self.place(), problem)
    }

    fn json<T: serde::de::DeserializeOwned>(&self, schema: &str, data: &[u8]) -> Result<T, Error> {
        serde_json::from_slice(data).map_err(|e| {
            self.error(Problem::Decode {
                schema: schema.to_owned(),
                reason: e.to_string(),
            })
        })
    }

    fn proto<T: Decode>(&self, schema: &str, data: &[u8]) -> Result<T, Error> {
        T::decode(data).map_err(|e| {
            self.error(Problem::Decode {
                schema: schema.to_owned(),
                reason: e.to_string(),
            })
        })
    }

    /// One message as its record (none for topics the replay does not read).
    fn record(
        &mut self,
        topic: &str,
        schema: &str,
        encoding: &str,
        data: &[u8],
    ) -> Result<Option<Event>, Error> {
        let ns = self.ns;
        if topic == topics::RUN_START {
            let run: RunStart = self.json(schema, data)?;
            let recorded = PathBuf::from("the scenario it records");
            let scenario = Scenario::from_toml(&run.scenario_toml, &recorded)
                .map_err(|e| self.error(e.to_string()))?;
            check_start(&run).map_err(|e| self.error(e))?;
            self.lidar = Some(scenario.lidar.clone());
            self.scenario = Some(scenario);
            self.started = true;
            return Ok(Some(Event::Start(Box::new(run))));
        }
        if !self.started && self.only.is_none() {
            return Err(Error::file(
                &self.path,
                format!(
                    "no {} record before the first message: not an mjslam log",
                    topics::RUN_START
                ),
            ));
        }
        Ok(Some(match topic {
            topics::TRUTH_POSE => {
                let p: fg::PoseInFrame = self.proto(schema, data)?;
                let pose = pose_of(&p);
                check_pose("pose", &pose).map_err(|e| self.error(e))?;
                Event::TruePose { stamp_ns: ns, pose }
            }
            topics::TRUTH_WALKERS => {
                let walkers: Vec<WalkerTruth> = self.json(schema, data)?;
                let max = crate::msg::limits::MAX_COORDINATE;
                if let Some((i, w)) = walkers.iter().enumerate().find(|(_, w)| {
                    ![w.position[0], w.position[1], w.radius, w.height]
                        .iter()
                        .all(|v| v.is_finite() && v.abs() <= max)
                }) {
                    return Err(self.error(format!(
                        "walkers[{i}]: expected a position and a size within ±{max:?} m, found {:?}",
                        [w.position[0], w.position[1], w.radius, w.height]
                    )));
                }
                Event::Walkers {
                    stamp_ns: ns,
                    walkers,
                }
            }
            topics::WHEEL_TICKS => Event::WheelTicks(self.json(schema, data)?),
            topics::IMU => {
                let r: crate::msg::Imu = self.json(schema, data)?;
                r.check().map_err(|e| self.error(e))?;
                Event::Imu(r)
            }
            topics::ODOMETRY => {
                // protobuf since 2026-12-21; JSON in older logs.
                let o: OdometryReading = if encoding == "json" {
                    self.json(schema, data)?
                } else {
                    crate::log::proto::decode(data).map_err(|e| self.error(format!("{e:#}")))?
                };
                // JSON had no NaN or infinity; protobuf has them, and the estimate must not.
                if let Some((field, v)) = crate::log::proto::non_finite(&o) {
                    return Err(self.error(format!("{field} is {v}, expected a finite number")));
                }
                check_pose("pose", &o.pose).map_err(|e| self.error(e))?;
                Event::Odometry(o)
            }
            topics::LIDAR_SCAN => {
                let s: fg::LaserScan = self.proto(schema, data)?;
                let lidar = self.lidar.as_ref().ok_or_else(|| {
                    self.error(format!("a scan before the {} record", topics::RUN_START))
                })?;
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
                    range_min: lidar.min_range,
                    range_max: lidar.max_range,
                    ranges: s.ranges,
                    // Foxglove's LaserScan has no beam timing: the recorded lidar's.
                    time_increment: if lidar.skew {
                        1.0 / (lidar.rate * n.max(1) as f64)
                    } else {
                        0.0
                    },
                    scan_time: 1.0 / lidar.rate,
                    angles: None,
                };
                scan.check().map_err(|e| self.error(e))?;
                Event::Scan(Box::new(crate::run::Scan {
                    scan,
                    truth: Vec::new(),
                }))
            }
            topics::MARKS => {
                let m: PointScan = self.json(schema, data)?;
                m.check().map_err(|e| self.error(e))?;
                Event::Marks(Box::new(m))
            }
            topics::LINES => {
                let l: LineScan = self.json(schema, data)?;
                l.check().map_err(|e| self.error(e))?;
                Event::Lines(Box::new(l))
            }
            topics::TRUTH_OBSERVATIONS => {
                Event::ObservationTruth(Box::new(self.json(schema, data)?))
            }
            topics::SLAM_STEP => Event::SlamStep(Box::new(self.json(schema, data)?)),
            topics::RUN_END => {
                let end: RunEnd = self.json(schema, data)?;
                check_end(&end).map_err(|e| self.error(e))?;
                Event::End(Box::new(end))
            }
            _ => return Ok(None),
        }))
    }
}

impl<R: Read> Iterator for Log<R> {
    type Item = Result<Event, Error>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.ended {
            let msg = match self.stream.next() {
                None => {
                    self.ended = true;
                    return None;
                }
                Some(Ok(m)) => m,
                Some(Err(e)) => {
                    self.ended = true;
                    if self.count == 0 {
                        return Some(Err(Error::file(&self.path, e)));
                    }
                    // The reader's own words for a chunk whose compressed bytes are damaged
                    // (the LZ4 or zstd decoder fails before the chunk's CRC can be checked).
                    let e = match e {
                        ::mcap::McapError::Io(_) | ::mcap::McapError::DecompressionError(_) => {
                            "a chunk's compressed data is corrupt and does not decompress"
                                .to_owned()
                        }
                        e => e.to_string(),
                    };
                    self.warning = Some(format!(
                        "{}: the log ends early (cut short, or corrupt from there on: {e}); \
                         replayed the {} messages up to t = {:.1} s",
                        self.path.display(),
                        self.count,
                        self.last_ns as f64 * 1e-9
                    ));
                    return None;
                }
            };
            if !self.gaps.take(msg.sequence, msg.log_time) {
                continue;
            }
            self.count += 1;
            self.last_ns = self.last_ns.max(msg.log_time);
            let topic = msg.channel.topic.as_str();
            if self.only.is_some_and(|only| !only.contains(&topic)) {
                continue;
            }
            self.topic.clear();
            self.topic.push_str(topic);
            self.ns = msg.log_time;
            let schema = msg.channel.schema.as_ref().map_or("", |s| s.name.as_str());
            match self.record(topic, schema, &msg.channel.message_encoding, &msg.data) {
                Ok(Some(r)) => return Some(Ok(r)),
                Ok(None) => {}
                Err(e) => {
                    self.ended = true;
                    return Some(Err(e));
                }
            }
        }
        None
    }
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
pub fn true_path(path: &Path) -> Result<Vec<(u64, Pose2)>, Error> {
    let mut out: Vec<(u64, Pose2)> = Vec::new();
    for r in open(path)?.only(&[topics::TRUTH_POSE]) {
        if let Event::TruePose { stamp_ns, pose } = r?
            && out.last().is_none_or(|(t, _)| *t < stamp_ns)
        {
            out.push((stamp_ns, pose));
        }
    }
    if out.is_empty() {
        return Err(Error::file(
            path,
            format!(
                "no {} messages: not the log of an mjslam run",
                topics::TRUTH_POSE
            ),
        ));
    }
    Ok(out)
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
