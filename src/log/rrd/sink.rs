//! The rerun recording of a run: the sink that draws each event.

use std::path::Path;
use std::time::Duration;

use anyhow::{Context, Result};

use super::rerun::blueprint::BlueprintActivation;
use super::rerun::{
    LineStrips2D, Points2D, Radius, RecordingStream, RecordingStreamBuilder, RecordingStreamResult,
};

use crate::estimate::{FeatureEstimate, Step};
use crate::geometry::{FeatureKind, Pose2, line_segment, position_block};
use crate::msg::{LaserScan, LineScan, OdometryDelta, PointScan};
use crate::run::{self, Event, RunEnd, RunStart, Sink};
use crate::truth::{BeamTruth, TrueMap};

use super::rerun;
use super::*;

/// The rerun recording of a run (`--rrd`, `--connect`, `--spawn`): a [`Sink`] that draws
/// the world, the truth, the odometry, the scans, the perception and the estimate, with their
/// plots, on the timelines [`TIMELINE`] and [`SCAN_TIMELINE`].
pub struct RrdSink {
    target: Target,
    role: &'static str,
    /// Whether a file ends with rerun's footer ([`RrdSink::without_footer`]).
    footer: bool,
    rec: Option<RecordingStream>,
    sensor: Pose2,
    paths: [PathPieces; 3],
    batch: Batch,
    /// When the map is logged.
    map: crate::log::MapSchedule,
    last_sent_ns: Option<u64>,
    last_flush_s: u64,
    scans: u64,
    truth: Pose2,
    odometry: Pose2,
    scan: Option<LaserScan>,
    marks: Option<PointScan>,
    lines: Option<LineScan>,
    error: Option<anyhow::Error>,
    has_slam: bool,
    /// Whether the run's robot has an IMU (its yaw rate plotted).
    has_imu: bool,
    /// The wheel odometry's last 0.1 s of increments: (Δθ, Δt), for its yaw rate.
    wheel_turns: std::collections::VecDeque<(f64, f64)>,
    /// Entities last logged empty (not logged again until they have something).
    empty: std::collections::BTreeSet<&'static str>,
    /// The NIS band of a mean of k values, by k (computed once each: the inverse χ² CDF
    /// was a fifth of what a step's rows cost).
    nis_bands: std::collections::BTreeMap<usize, (f64, f64)>,
}

impl RrdSink {
    /// A sink writing the .rrd file `path` (created now, so a bad path fails before the run).
    pub fn create(path: &Path) -> Result<Self> {
        Self::new(Target::File(path.to_owned()), "run")
    }

    /// A sink for `target`; `role` (`run`, `replay`) goes into the recording id, so a run and
    /// its replay open side by side in one viewer. A file is created now, a viewer to connect to
    /// must be listening now: either fails before the run.
    pub fn new(target: Target, role: &'static str) -> Result<Self> {
        match &target {
            Target::File(path) => {
                std::fs::File::create(path)
                    .with_context(|| format!("creating the rerun recording {}", path.display()))?;
            }
            Target::Connect(url) => check_listening(url)?,
            Target::Spawn => {
                // Start the viewer now (so a missing `rerun` fails before the run), then stream
                // to it like --connect.
                let info = rerun::spawn(&rerun::SpawnOptions::default()).map_err(|e| {
                    let first = e.to_string();
                    let first = first.lines().next().unwrap_or_default().to_owned();
                    anyhow::anyhow!(
                        "--spawn: could not start the rerun viewer: {first} (install it with `pip install rerun-sdk==0.36.3`)"
                    )
                })?;
                let url = format!("rerun+http://127.0.0.1:{}/proxy", info.port);
                // The viewer takes a moment to listen.
                let deadline = std::time::Instant::now() + Duration::from_secs(20);
                while check_listening(&url).is_err() && std::time::Instant::now() < deadline {
                    std::thread::sleep(Duration::from_millis(200));
                }
                return Self::new(Target::Connect(url), role);
            }
        }
        Ok(Self {
            target,
            role,
            footer: true,
            rec: None,
            sensor: Pose2::default(),
            paths: [
                PathPieces::new("world/truth/path", TRUTH, order::TRUTH_PATH),
                PathPieces::new("world/odometry/path", ODOMETRY, order::ODOMETRY_PATH),
                PathPieces::new("world/slam/path", SLAM, order::SLAM_PATH),
            ],
            batch: Batch::default(),
            map: crate::log::MapSchedule::default(),
            last_sent_ns: None,
            last_flush_s: 0,
            scans: 0,
            truth: Pose2::default(),
            odometry: Pose2::default(),
            scan: None,
            marks: None,
            lines: None,
            error: None,
            has_slam: false,
            has_imu: false,
            wheel_turns: Default::default(),
            empty: Default::default(),
            nis_bands: Default::default(),
        })
    }

    /// A file without rerun's footer (`run --rrd-no-footer`): the footer is rerun's index of
    /// the file's chunks (for random access), and rerun's file writer keeps its rows in memory
    /// until the end (~4 MB a simulated hour of an office run, and its encoding at the end);
    /// without it the writer's memory stays flat over hours. The file is still a whole
    /// recording for the viewer and `rerun rrd verify --check-footers=false`, but has no end
    /// record (a finished file and one cut at a chunk's end read alike); `rerun rrd optimize`
    /// writes a copy with a footer. No effect on a stream to a viewer.
    pub fn without_footer(mut self) -> Self {
        self.footer = false;
        self
    }

    /// Opens the stream: the id from the scenario and role, no wall-clock timeline, chunks cut
    /// every [`CUT_S`] simulated seconds (see the module's doc).
    fn open(&mut self, start: &RunStart) -> Result<RecordingStream> {
        let id = uuid::Uuid::new_v5(
            &uuid::Uuid::NAMESPACE_OID,
            format!("mjslam {}\n{}", self.role, start.scenario_toml).as_bytes(),
        );
        let builder = RecordingStreamBuilder::new("mjslam")
            .recording_id(id.to_string())
            .batcher_config(rerun::log::ChunkBatcherConfig {
                // No wall-clock cut: `time` cuts every CUT_S simulated seconds.
                flush_tick: Duration::from_secs(365 * 24 * 3600),
                ..rerun::log::ChunkBatcherConfig::DEFAULT
            });
        let what = self.target.describe();
        let rec = match &self.target {
            Target::File(path) if self.footer => builder.save(path),
            Target::File(path) => rerun::sink::FileSink::with_options(
                path,
                rerun::sink::FileSinkOptions {
                    write_footer: false,
                },
            )
            .map_err(rerun::RecordingStreamError::from)
            .and_then(|sink| builder.set_sinks((sink,))),
            Target::Connect(url) => builder.connect_grpc_opts(url.clone()),
            Target::Spawn => builder.spawn(),
        }
        .with_context(|| format!("opening {what}"))?;
        rec.set_log_time_enabled(false);
        let stem = Path::new(&start.scenario_path)
            .file_stem()
            .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
        rec.send_recording_name(format!("{stem} ({})", self.role))?;
        // The recorded scenario says whether the robot has an IMU (whose rates get a plot).
        self.has_imu = crate::scenario::Scenario::from_toml(
            &start.scenario_toml,
            Path::new(&start.scenario_path),
        )
        .is_ok_and(|s| s.imu.is_some());
        blueprint(self.has_imu).send(&rec, BlueprintActivation::default())?;
        Ok(rec)
    }

    /// Keeps the first error for `finish` (a sink cannot fail mid-step).
    fn try_(&mut self, r: RecordingStreamResult<()>) {
        if self.error.is_none()
            && let Err(e) = r
        {
            self.error =
                Some(anyhow::Error::new(e).context(format!("writing {}", self.target.describe())));
        }
    }

    /// Writes out what is batched (a viewer gets `timeout` to take it); keeps the first error.
    fn flush(&mut self, timeout: Duration) {
        let Some(rec) = self.rec.clone() else { return };
        let r = self.batch.send(&rec);
        self.try_(r);
        let r = match self.target {
            Target::File(_) => rec.flush_blocking(),
            _ => rec.flush_with_timeout(timeout),
        };
        if let Err(e) = r
            && self.error.is_none()
        {
            self.error = Some(anyhow::anyhow!("writing {}: {e}", self.target.describe()));
        }
    }

    /// Sets the time; every [`CUT_S`] simulated seconds ([`STREAM_CUT_S`] to a viewer), cuts the
    /// chunks and writes them out.
    fn time(&mut self, ns: u64) {
        if self.rec.is_none() {
            return;
        }
        let second = ns / 1_000_000_000;
        let cut = match self.target {
            Target::File(_) => CUT_S,
            _ => STREAM_CUT_S,
        };
        if second >= self.last_flush_s + cut {
            self.last_flush_s = second;
            for path in &mut self.paths {
                path.end_piece_before(&mut self.batch, ns);
            }
            self.flush(Duration::from_secs(5));
        }
        self.batch.now_s = ns as f64 * 1e-9;
        self.batch.scan = self.scans as i64;
    }

    /// Whether to log `entity` with `count` instances: not when it is empty and was already
    /// logged empty (an entity emptied once stays clear without being logged every step).
    fn still_empty(&mut self, entity: &'static str, count: usize) -> bool {
        if count == 0 {
            return !self.empty.insert(entity);
        }
        self.empty.remove(entity);
        false
    }

    /// The mirror and the true walls and marks, static.
    fn log_world(rec: &RecordingStream, truth: &TrueMap, imu: bool) -> RecordingStreamResult<()> {
        rec.log_static("world", &rerun::Transform3D::from_scale([1.0, -1.0, 1.0]))?;
        // The time series' names, colours and widths.
        // (Series of one plot are one entity, a value each per row: an entity is a chunk at
        // every cut.)
        type Series<'a> = &'a [(&'a str, u32, f32)];
        let series: [(&str, Series); 6] = [
            (
                "metrics/position",
                &[
                    ("SLAM position error", SLAM, 2.0),
                    ("2σ (major axis)", WALLS, 1.5),
                ],
            ),
            ("metrics/robot_sigma", &[("robot σ", SLAM, 2.0)]),
            (
                "metrics/nis",
                &[
                    ("mean NIS of the step", PERCEPTION, 1.0),
                    ("95% band, low", WALLS, 1.5),
                    ("95% band, high", WALLS, 1.5),
                ],
            ),
            ("metrics/map_size", &[("features", MAP, 2.0)]),
            ("metrics/yaw_rate/gyro", &[("gyro z", SLAM, 1.0)]),
            (
                "metrics/yaw_rate/odometry",
                &[("wheel odometry Δθ/Δt over 0.1 s", ODOMETRY, 1.5)],
            ),
        ];
        for (entity, lines) in series {
            if !imu && entity.starts_with("metrics/yaw_rate") {
                continue;
            }
            rec.log_static(
                entity,
                &rerun::SeriesLines::new()
                    .with_names(lines.iter().map(|l| l.0))
                    .with_colors(lines.iter().map(|l| l.1))
                    .with_widths(lines.iter().map(|l| l.2)),
            )?;
        }
        let walls: Vec<Vec<(f32, f32)>> = truth
            .lines
            .iter()
            .flat_map(|l| &l.faces)
            .map(|f| vec![pt(f.start[0], f.start[1]), pt(f.end[0], f.end[1])])
            .collect();
        if !walls.is_empty() {
            rec.log_static(
                "world/truth/walls",
                &LineStrips2D::new(walls)
                    .with_colors([WALLS])
                    .with_radii([Radius::new_ui_points(1.0)])
                    .with_draw_order(order::WALLS),
            )?;
        }
        if !truth.marks.is_empty() {
            rec.log_static(
                "world/truth/marks",
                &Points2D::new(truth.marks.values().map(|m| pt(m[0], m[1])))
                    .with_radii([Radius::new_scene_units(0.04)])
                    .with_colors([0xF0F0F060])
                    .with_labels(truth.marks.keys().cloned())
                    .with_draw_order(order::TRUE_MARKS),
            )?;
        }
        Ok(())
    }

    fn send_paths(&mut self) {
        for i in 0..3 {
            self.paths[i].send(&mut self.batch);
        }
    }

    /// The scan's returns in the lidar frame, under the lidar's transform from `robot`.
    fn log_scan(&mut self, scan: &LaserScan, robot: &Pose2) {
        let points = (0..scan.ranges.len())
            .filter(|&i| scan.ranges[i].is_finite())
            .map(|i| {
                let (r, a) = (scan.ranges[i], scan.angle(i));
                pt(r * a.cos(), r * a.sin())
            })
            .collect();
        let b = &mut self.batch;
        b.pose("world/scan", robot.oplus(&self.sensor));
        b.style("world/scan", || {
            Points2D::update_fields()
                .with_radii([Radius::new_ui_points(1.5)])
                .with_colors([SCAN])
                .with_draw_order(order::SCAN)
        });
        b.points("world/scan", points);
    }

    /// Where each of truth, odometry and SLAM believes the robot is, with SLAM's 95% ellipse.
    fn log_robots(&mut self, step: &Step) {
        let b = &mut self.batch;
        for (entity, p, c, o) in [
            ("world/truth/robot", self.truth, TRUTH, order::TRUTH_ROBOT),
            (
                "world/odometry/robot",
                self.odometry,
                ODOMETRY,
                order::ODOMETRY_ROBOT,
            ),
            ("world/slam/robot", step.pose, SLAM, order::SLAM_ROBOT),
        ] {
            b.style(entity, || {
                Points2D::update_fields()
                    .with_radii([Radius::new_ui_points(3.0)])
                    .with_colors([c])
                    .with_draw_order(o)
            });
            b.points(entity, vec![pt(p.x, p.y)]);
        }
        let ellipse = ellipse(
            [step.pose.x, step.pose.y],
            position_block(&step.pose_covariance),
        );
        b.style("world/slam/robot_ellipse", || {
            LineStrips2D::update_fields()
                .with_colors([SLAM])
                .with_radii([Radius::new_ui_points(1.0)])
                .with_draw_order(order::SLAM_ELLIPSE)
        });
        b.strips("world/slam/robot_ellipse", vec![polyline(ellipse)]);
    }

    /// The map: marks with their 95% ellipses, lines over their seen extent with their ρ ± 2σ.
    fn log_map(&mut self, features: &[FeatureEstimate]) {
        let (mut marks, mut ellipses, mut lines, mut bands) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for f in features {
            match f.kind {
                FeatureKind::Line => {
                    let extent = f.extent.unwrap_or([-1.0, 1.0]);
                    let [a, b] = line_segment(f.mean[0], f.mean[1], extent);
                    lines.push(vec![pt(a[0], a[1]), pt(b[0], b[1])]);
                    let two_sigma = 2.0 * f.covariance[0][0].max(0.0).sqrt();
                    for rho in [f.mean[0] - two_sigma, f.mean[0] + two_sigma] {
                        let [a, b] = line_segment(rho, f.mean[1], extent);
                        bands.push(vec![pt(a[0], a[1]), pt(b[0], b[1])]);
                    }
                }
                FeatureKind::Point => {
                    marks.push(pt(f.mean[0], f.mean[1]));
                    ellipses.push(polyline(ellipse(f.mean, f.covariance)));
                }
            }
        }
        if !self.still_empty("world/slam/map/marks", marks.len()) {
            let b = &mut self.batch;
            b.style("world/slam/map/marks", || {
                Points2D::update_fields()
                    .with_radii([Radius::new_ui_points(2.5)])
                    .with_colors([MAP])
                    .with_draw_order(order::MAP_MARKS)
            });
            b.points("world/slam/map/marks", marks);
            b.style("world/slam/map/mark_ellipses", || {
                LineStrips2D::update_fields()
                    .with_colors([MAP])
                    .with_radii([Radius::new_ui_points(1.0)])
                    .with_draw_order(order::MAP_ELLIPSES)
            });
            b.strips("world/slam/map/mark_ellipses", ellipses);
        }
        if !self.still_empty("world/slam/map/lines", lines.len()) {
            let b = &mut self.batch;
            b.style("world/slam/map/lines", || {
                LineStrips2D::update_fields()
                    .with_colors([MAP])
                    .with_radii([Radius::new_ui_points(2.0)])
                    .with_draw_order(order::MAP_LINES)
            });
            b.strips("world/slam/map/lines", lines);
            b.style("world/slam/map/line_bands", || {
                LineStrips2D::update_fields()
                    .with_colors([0xFF4D6A80])
                    .with_radii([Radius::new_ui_points(0.5)])
                    .with_draw_order(order::MAP_ELLIPSES)
            });
            b.strips("world/slam/map/line_bands", bands);
        }
    }

    /// The scan's detections in the lidar frame, under the lidar's transform from `robot`.
    fn log_perception(
        &mut self,
        marks: Option<&PointScan>,
        lines: Option<&LineScan>,
        robot: &Pose2,
    ) {
        let marks = marks.map_or(&[][..], |m| &m.marks);
        let lines = lines.map_or(&[][..], |l| &l.lines);
        self.batch
            .pose("world/perception", robot.oplus(&self.sensor));
        if !self.still_empty("world/perception/marks", marks.len()) {
            let b = &mut self.batch;
            b.style("world/perception/marks", || {
                Points2D::update_fields()
                    .with_radii([Radius::new_ui_points(4.0)])
                    .with_colors([PERCEPTION])
                    .with_draw_order(order::PERCEPTION)
            });
            b.points(
                "world/perception/marks",
                marks
                    .iter()
                    .map(|o| pt(o.range * o.bearing.cos(), o.range * o.bearing.sin()))
                    .collect(),
            );
        }
        if !self.still_empty("world/perception/lines", lines.len()) {
            let b = &mut self.batch;
            b.style("world/perception/lines", || {
                LineStrips2D::update_fields()
                    .with_colors([PERCEPTION])
                    .with_radii([Radius::new_ui_points(1.5)])
                    .with_draw_order(order::PERCEPTION)
            });
            b.strips(
                "world/perception/lines",
                lines
                    .iter()
                    .map(|o| vec![pt(o.start[0], o.start[1]), pt(o.end[0], o.end[1])])
                    .collect(),
            );
        }
    }

    fn log_metrics(&mut self, step: &Step) {
        let m = &step.metrics;
        let b = &mut self.batch;
        b.scalars("metrics/position", &[m.position_error, 2.0 * m.robot_sigma]);
        b.scalars("metrics/robot_sigma", &[m.robot_sigma]);
        let updates = step
            .associations
            .iter()
            .filter(|a| matches!(a.outcome, crate::msg::Outcome::Updated { .. }))
            .count();
        if let Some(nis) = m.nis {
            // The 95% band of a mean of `updates` 2-dof χ² values (as eval's; log may not
            // import eval): [χ²(0.025, 2k), χ²(0.975, 2k)] / k.
            use statrs::distribution::{ChiSquared, ContinuousCDF};
            let (lo, hi) = *self.nis_bands.entry(updates.max(1)).or_insert_with(|| {
                let k = updates.max(1) as f64;
                let chi2 = ChiSquared::new(2.0 * k).expect("positive degrees of freedom");
                (chi2.inverse_cdf(0.025) / k, chi2.inverse_cdf(0.975) / k)
            });
            b.scalars("metrics/nis", &[nis, lo, hi]);
        }
        b.scalars("metrics/map_size", &[m.map_size as f64]);
    }
}

impl RrdSink {
    fn on_start(&mut self, start: &RunStart) {
        self.sensor = start.sensor;
        match self.open(start) {
            Ok(rec) => {
                let mut r = Self::log_world(&rec, &start.truth, self.has_imu);
                if let (Ok(()), Some(t)) = (&r, &start.true_grid) {
                    r = log_grid(&rec, "world/truth/grid", &t.grid, None, 0.1);
                }
                self.rec = Some(rec);
                self.try_(r);
            }
            Err(e) => {
                if self.error.is_none() {
                    self.error = Some(e);
                }
            }
        }
    }

    /// The estimate's grid at `stamp_ns`, logged as it comes (every few seconds: no batch).
    fn on_grid(&mut self, stamp_ns: u64, grid: &crate::grid::OccupancyGrid) {
        let Some(rec) = &self.rec else {
            return;
        };
        let at = Some((stamp_ns as f64 * 1e-9, self.scans as i64));
        let r = log_grid(rec, "world/slam/grid", grid, at, 0.2);
        self.try_(r);
    }

    fn on_true_pose(&mut self, stamp_ns: u64, pose: &Pose2) {
        self.truth = *pose;
        if self.rec.is_some() {
            self.paths[0].push(&mut self.batch, stamp_ns, pt(pose.x, pose.y));
        }
    }

    fn on_walkers(&mut self, stamp_ns: u64, walkers: &[crate::truth::WalkerTruth]) {
        if self.rec.is_none() {
            return;
        }
        self.time(stamp_ns);
        for w in walkers {
            let entity = format!("world/truth/walkers/{}", w.name);
            self.batch.style(&entity, || {
                Points2D::update_fields()
                    .with_colors([WALKER])
                    .with_radii([Radius::new_scene_units(w.radius as f32)])
                    .with_draw_order(0.5)
            });
            self.batch
                .points(&entity, vec![pt(w.position[0], w.position[1])]);
        }
    }

    fn on_imu(&mut self, reading: &crate::msg::Imu) {
        if self.rec.is_none() || !self.has_imu {
            return;
        }
        self.time(reading.stamp_ns);
        self.batch
            .scalars("metrics/yaw_rate/gyro", &[reading.angular_velocity[2]]);
    }

    fn on_odometry(&mut self, stamp_ns: u64, delta: Option<&OdometryDelta>, pose: &Pose2) {
        self.odometry = *pose;
        if self.rec.is_none() {
            return;
        }
        self.time(stamp_ns);
        if let Some(d) = delta.filter(|d| self.has_imu && d.stamp_ns > d.start_ns) {
            // Over the last 0.1 s: one increment's rate is mostly its ticks' quantization.
            self.wheel_turns
                .push_back((d.dtheta, (d.stamp_ns - d.start_ns) as f64 * 1e-9));
            while self.wheel_turns.iter().map(|t| t.1).sum::<f64>() > 0.1 + 1e-9 {
                self.wheel_turns.pop_front();
            }
            let (turn, dt) = self
                .wheel_turns
                .iter()
                .fold((0.0, 0.0), |a, t| (a.0 + t.0, a.1 + t.1));
            self.batch
                .scalars("metrics/yaw_rate/odometry", &[turn / dt]);
        }
        self.paths[1].push(&mut self.batch, stamp_ns, pt(pose.x, pose.y));
        if self
            .last_sent_ns
            .is_none_or(|t| stamp_ns >= t + PATH_SEND_NS)
        {
            self.last_sent_ns = Some(stamp_ns);
            self.send_paths();
        }
    }

    fn on_scan(&mut self, scan: &LaserScan, _truth: &[BeamTruth]) {
        self.scans += 1;
        if self.has_slam {
            self.scan = Some(scan.clone());
        } else {
            if self.rec.is_some() {
                self.time(scan.stamp_ns);
                let truth = self.truth;
                self.log_scan(scan, &truth);
            }
        }
    }

    fn on_marks(&mut self, marks: &PointScan) {
        self.has_slam = true;
        self.marks = Some(marks.clone());
    }

    fn on_lines(&mut self, lines: &LineScan) {
        self.has_slam = true;
        self.lines = Some(lines.clone());
    }

    fn on_slam_step(&mut self, step: &Step) {
        self.has_slam = true;
        if self.rec.is_none() {
            return;
        }
        self.time(step.stamp_ns);
        self.paths[2].push(&mut self.batch, step.stamp_ns, pt(step.pose.x, step.pose.y));
        let (scan, marks, lines) = (self.scan.take(), self.marks.take(), self.lines.take());
        self.log_robots(step);
        if self.map.due(step.stamp_ns, step.features.len()) {
            self.log_map(&step.features);
        }
        if let Some(scan) = &scan {
            self.log_scan(scan, &step.pose);
        }
        self.log_perception(marks.as_ref(), lines.as_ref(), &step.pose);
        self.log_metrics(step);
    }
}

impl Sink for RrdSink {
    fn event(&mut self, event: &Event) {
        match event {
            Event::Start(s) => self.on_start(s),
            Event::Truth(_) | Event::TruePose { .. } => {
                if let Some((ns, p)) = event.truth_pose() {
                    self.on_true_pose(ns, p);
                }
            }
            Event::Walkers { stamp_ns, walkers } => self.on_walkers(*stamp_ns, walkers),
            Event::Imu(r) => self.on_imu(r),
            Event::Odometry(o) => self.on_odometry(o.stamp_ns, o.delta.as_ref(), &o.pose),
            Event::Scan(s) => self.on_scan(&s.scan, &s.truth),
            Event::Marks(m) => self.on_marks(m),
            Event::Lines(l) => self.on_lines(l),
            Event::SlamStep(s) => self.on_slam_step(s),
            Event::Grid { stamp_ns, grid } => self.on_grid(*stamp_ns, grid),
            _ => {}
        }
    }

    fn wants(&self, kind: run::Kind) -> bool {
        !matches!(
            kind,
            run::Kind::BeamTruth
                | run::Kind::WheelTicks
                | run::Kind::SlamPose
                | run::Kind::ObservationTruth
        )
    }
    fn report(&self) -> Option<String> {
        Some(match &self.target {
            Target::File(p) => format!("wrote {}", p.display()),
            other => format!("streamed the run to {}", other.describe()),
        })
    }
    fn finish(&mut self, _end: Option<&RunEnd>) -> Result<()> {
        self.send_paths();
        for path in &mut self.paths {
            path.send_piece(&mut self.batch);
        }
        self.flush(Duration::from_secs(10));
        // The stream's end (the file's footer, the SDK's threads joined) here, on the
        // writer's thread, beside the other logs' ends, not later where the sink is dropped.
        self.rec = None;
        match self.error.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// `grid` as an image at `entity`, pixel (i, j) cell (i, j), placed by a transform at the
/// grid's origin scaled by its cell size, drawn at `order` (under the paths): static without
/// `at` (the truth: its obstacles grey), else one row at `at` (sim time s, scan) sent as its own
/// chunk (as every row here: no chunk cut by the SDK's wall-clock batcher), the estimate's
/// occupied cells light blue and free ones dark; the rest transparent.
fn log_grid(
    rec: &rerun::RecordingStream,
    entity: &str,
    grid: &crate::grid::OccupancyGrid,
    at: Option<(f64, i64)>,
    order: f32,
) -> rerun::RecordingStreamResult<()> {
    let truth = at.is_none();
    use crate::grid::map::{Cell, classify};
    let pixels: Vec<u8> = grid
        .data
        .iter()
        .flat_map(|&v| match (classify(v), truth) {
            (Cell::Occupied, true) => [150, 150, 150, 255],
            (Cell::Occupied, false) => [110, 180, 255, 255],
            (Cell::Free, false) => [45, 45, 55, 255],
            _ => [0, 0, 0, 0],
        })
        .collect();
    let transform = rerun::Transform3D::from_translation_scale(
        [grid.origin[0] as f32, grid.origin[1] as f32, 0.0],
        [grid.resolution as f32, grid.resolution as f32, 1.0],
    );
    let image = rerun::Image::from_rgba32(pixels, [grid.width, grid.height]).with_draw_order(order);
    match at {
        None => {
            rec.log_static(entity, &transform)?;
            rec.log_static(entity, &image)
        }
        Some((t, scan)) => {
            let mut columns: Vec<_> = transform.columns_of_unit_batches()?.collect();
            columns.extend(image.columns_of_unit_batches()?);
            Chunk {
                entity: entity.to_owned(),
                times: vec![t],
                scans: vec![scan],
                columns,
            }
            .send(rec)
        }
    }
}
