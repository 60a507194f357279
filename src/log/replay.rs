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

use super::OdometryRecord;
use super::mcap as topics;
use crate::estimate::Step;
use crate::estimator::Estimator;
use crate::geometry::{Pose2, wrap_angle};
use crate::msg::{LaserScan, LineScan, PointScan, WheelTicks};
use crate::run::{RunEnd, RunStart, Sink, Summary};
use crate::scenario::{Scenario, SlamSettings};
use crate::truth::ObservationTruth;

/// What a replay produced.
pub struct Replay {
    pub summary: Summary,
    /// The replayed estimate, one per SLAM step.
    pub steps: Vec<Step>,
    /// The estimate the log recorded, one per SLAM step.
    pub recorded_steps: Vec<Step>,
    /// Set when the log ended early: what was recovered.
    pub warning: Option<String>,
    /// The run's resolved scenario as the log recorded it.
    pub scenario: Scenario,
}

/// Replays `path` through the estimator with the recorded SLAM settings, or `slam` instead;
/// everything replayed is also handed to `sink`. `stop` ends it early (Ctrl-C).
pub fn replay(
    path: &Path,
    slam: Option<&SlamSettings>,
    sink: &mut dyn Sink,
    stop: &Arc<AtomicBool>,
) -> Result<Replay> {
    match replay_into(path, slam, sink, stop) {
        Ok(r) => Ok(r),
        Err(e) => {
            // What was replayed so far still reaches the output logs.
            let _ = sink.finish(None);
            Err(e)
        }
    }
}

fn replay_into(
    path: &Path,
    slam: Option<&SlamSettings>,
    sink: &mut dyn Sink,
    stop: &Arc<AtomicBool>,
) -> Result<Replay> {
    let started = Instant::now();
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let mut stream = mcap::MessageStream::new(&bytes)
        .map_err(|e| anyhow::anyhow!("{}: not an MCAP file ({e})", path.display()))?;
    let ctx = |what: &str| format!("{}: {what}", path.display());

    let mut est: Option<Estimator> = None;
    let mut scenario: Option<Scenario> = None;
    let mut truth_pose = Pose2::default();
    let mut last_truth: Option<Pose2> = None;
    let mut last_odometry = Pose2::default();
    let mut distance = 0.0;
    let mut last_ns = 0u64;
    let mut marks: Option<PointScan> = None;
    let mut lines: Option<LineScan> = None;
    let mut steps = Vec::new();
    let mut recorded_steps = Vec::new();
    let mut end: Option<RunEnd> = None;
    let mut count = 0usize;
    let mut warning = None;
    let mut interrupted = false;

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
                warning = Some(format!(
                    "{}: the log ends early ({e}); replayed the {count} messages up to t = {:.1} s",
                    path.display(),
                    last_ns as f64 * 1e-9
                ));
                break;
            }
        };
        count += 1;
        last_ns = last_ns.max(msg.log_time);
        let data: &[u8] = &msg.data;
        let topic = msg.channel.topic.as_str();
        let json_err = |what: &str| ctx(&format!("a {what} message at t = {} ns", msg.log_time));
        match topic {
            topics::RUN_START => {
                let start: RunStart =
                    serde_json::from_slice(data).with_context(|| json_err(topic))?;
                let s: Scenario = toml::from_str(&start.scenario_toml)
                    .with_context(|| ctx("the recorded scenario"))?;
                let cfg = match (slam, &s.slam) {
                    (Some(cfg), _) => cfg.clone(),
                    (None, Some(cfg)) => cfg.clone(),
                    (None, None) => bail!(
                        "{}: the run had no [slam] table, so its log holds no marks or lines to \
                         replay; give SLAM settings (--scenario with a [slam] table) — the \
                         perception is not in the log either",
                        path.display()
                    ),
                };
                est = Some(Estimator::new(start.start, &cfg, &start.truth));
                truth_pose = start.start;
                last_odometry = start.start;
                let scenario_toml = Scenario {
                    slam: Some(cfg),
                    ..s.clone()
                }
                .to_toml(path)?;
                sink.start(&RunStart {
                    scenario_toml,
                    ..start
                });
                scenario = Some(s);
            }
            _ if est.is_none() => {
                bail!(
                    "{}: no {} record before the first message: not an mjslam log",
                    path.display(),
                    topics::RUN_START
                )
            }
            topics::TRUTH_POSE => {
                let p = fg::PoseInFrame::decode(data)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", json_err(topic)))?;
                truth_pose = pose_of(&p);
                if let Some(prev) = last_truth {
                    distance += truth_pose.distance(&prev);
                }
                last_truth = Some(truth_pose);
                sink.true_pose(msg.log_time, &truth_pose);
            }
            topics::WHEEL_TICKS => {
                let t: WheelTicks =
                    serde_json::from_slice(data).with_context(|| json_err(topic))?;
                sink.wheel_ticks(&t);
            }
            topics::ODOMETRY => {
                let o: OdometryRecord =
                    serde_json::from_slice(data).with_context(|| json_err(topic))?;
                let e = est.as_mut().expect("checked above");
                e.on_odometry(o.stamp_ns, o.delta.as_ref(), truth_pose, o.pose);
                last_odometry = o.pose;
                sink.odometry(o.stamp_ns, o.delta.as_ref(), &o.pose);
            }
            topics::LIDAR_SCAN => {
                let s = fg::LaserScan::decode(data)
                    .map_err(|e| anyhow::anyhow!("{}: {e}", json_err(topic)))?;
                let n = s.ranges.len();
                let inc = if n > 1 {
                    (s.end_angle - s.start_angle) / (n - 1) as f64
                } else {
                    0.0
                };
                // Foxglove's LaserScan has no range limits: the recorded scenario's lidar does.
                let lidar = &scenario.as_ref().expect("set with the estimator").lidar;
                sink.scan(
                    &LaserScan {
                        stamp_ns: msg.log_time,
                        angle_min: s.start_angle,
                        angle_increment: inc,
                        range_min: lidar.min_range,
                        range_max: lidar.max_range,
                        ranges: s.ranges,
                    },
                    &[],
                );
            }
            topics::MARKS => {
                marks = Some(serde_json::from_slice(data).with_context(|| json_err(topic))?);
            }
            topics::LINES => {
                lines = Some(serde_json::from_slice(data).with_context(|| json_err(topic))?);
            }
            topics::TRUTH_OBSERVATIONS => {
                let t: ObservationTruth =
                    serde_json::from_slice(data).with_context(|| json_err(topic))?;
                let e = est.as_mut().expect("checked above");
                steps.push(e.on_scan(t.stamp_ns, marks.take(), lines.take(), t, sink));
            }
            topics::SLAM_STEP => {
                recorded_steps.push(serde_json::from_slice(data).with_context(|| json_err(topic))?);
            }
            topics::RUN_END => {
                end = Some(serde_json::from_slice(data).with_context(|| json_err(topic))?);
            }
            _ => {}
        }
    }
    let Some(est) = est else {
        bail!(
            "{}: no {} record: not an mjslam log",
            path.display(),
            topics::RUN_START
        );
    };
    let scenario = scenario.expect("set with the estimator");
    let end = match end {
        Some(mut e) => {
            e.interrupted |= interrupted;
            e
        }
        None => RunEnd {
            distance,
            sim_time: last_ns as f64 * 1e-9,
            steps: (last_ns as f64 * 1e-9 / scenario.physics.timestep).round() as u64,
            waypoints_reached: 0,
            route_done: false,
            final_truth: truth_pose,
            final_odometry: last_odometry,
            max_tilt: 0.0,
            warnings: Vec::new(),
            interrupted: true,
        },
    };
    let record = est.finish();
    sink.finish(Some(&end))?;
    let summary = Summary {
        end,
        wall_time: started.elapsed().as_secs_f64(),
        slam: Some(record),
    };
    Ok(Replay {
        summary,
        steps,
        recorded_steps,
        warning,
        scenario,
    })
}

fn pose_of(p: &fg::PoseInFrame) -> Pose2 {
    let pose = p.pose.unwrap_or_default();
    let pos = pose.position.unwrap_or_default();
    let q = pose.orientation.unwrap_or_default();
    Pose2::new(pos.x, pos.y, wrap_angle(2.0 * q.z.atan2(q.w)))
}
