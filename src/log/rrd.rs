//! The rerun recording (.rrd, rerun 0.36): the lecture's figure playing out on the `sim_time`
//! timeline, with a default layout (blueprint) so the file makes sense when opened.
//!
//! **Orientation.** Rerun's 2D views put +y down. Everything of the world is logged in world
//! coordinates (x, y as in `slam.png`, values as the simulator has them) under the entity `world`,
//! whose static transform mirrors y (`scale = (1, −1, 1)`), and the 2D view's origin is the root:
//! the view shows the world as `slam.png` does, +x right, +y up.
//!
//! **Drawing.** Colours are `slam.png`'s, made light enough for rerun's dark background (the
//! truth, black on `slam.png`, is near-white here). Estimates are drawn above the truth (draw
//! order), and everything but the true marks has its size in screen points, so a 5 mm ellipse
//! stays visible when zoomed in and a dot never covers its ellipse when zoomed out.
//!
//! | entity | archetype | what |
//! |---|---|---|
//! | `world` | Transform3D (static) | the y mirror |
//! | `world/truth/walls`, `world/truth/marks` | LineStrips2D, Points2D (static) | the true world |
//! | `world/truth/walkers/NAME` | Points2D | each walker (a moving person or box) where it is, a disc of its footprint, at the lidar's rate |
//! | `world/{truth,odometry,slam}/path/NN`, `…/path/block/NNNNN`, `…/path/tail` | LineStrips2D | the paths, every pose sample: pieces of [`PIECE_S`] simulated seconds on [`SLOTS`] entities taken in turn (NN), a row each second; every [`BLOCK_S`] seconds the block's samples in one row of an entity of its own (NNNNN counts blocks); the points since the last whole second in `tail`, a row every 0.1 s; each row carries its colour, width and draw order |
//! | `world/{truth,odometry,slam}/robot` | Points2D | where each thinks the robot is |
//! | `world/slam/robot_ellipse` | LineStrips2D | the robot's 95% position ellipse |
//! | `world/slam/map/marks`, `…/mark_ellipses` | Points2D, LineStrips2D | the mapped marks and their 95% ellipses (the map: every 0.5 s of sim time, less often beyond 100 features: `log::MapSchedule`) |
//! | `world/slam/map/lines`, `…/line_bands` | LineStrips2D | mapped lines over their seen extent, and the lines at ρ ± 2σ_ρ |
//! | `world/scan` | Transform3D + Points2D | the scan's returns in the lidar frame, the lidar placed by the SLAM pose (by the true pose without SLAM) |
//! | `world/perception` | Transform3D | the lidar placed by the SLAM pose |
//! | `world/perception/marks`, `world/perception/lines` | Points2D, LineStrips2D | the scan's detections, in the lidar frame |
//! | `metrics/position` | Scalars, two series | SLAM position error and 2σ (major axis) |
//! | `metrics/robot_sigma`, `metrics/map_size` | Scalars | per step |
//! | `metrics/yaw_rate/gyro`, `metrics/yaw_rate/odometry` | Scalars | the gyro's z reading at every IMU reading and the wheel odometry's yaw rate over the last 0.1 s (Σ Δθ / Σ Δt) at every encoder reading, in one plot: a slip shows as their disagreement (a robot with an `[imu]` only) |
//! | `metrics/nis` | Scalars, three series | the step's mean NIS and the 95% χ² band (low, high) of a mean of that many 2-dof values |
//!
//! **Timelines.** `sim_time` (simulated time) and `scan` (how many scans so far: step through a
//! run scan by scan). Rerun's wall-clock `log_time` is off.
//!
//! **Cost.** Rows are not logged one by one: every [`CUT_S`] simulated seconds
//! ([`STREAM_CUT_S`] to a viewer), each entity's
//! rows are sent as one chunk (`send_columns`; an entity's rows of two archetypes at the same
//! times, as the scan's, as one), and every lasting entity's style (colour, radius, draw order)
//! is static, logged once; so the logging calls and chunks are per entity and cut, not per step
//! (the SDK's work per chunk, encoding and the file's manifest, was most of what logging cost).
//! Entities that are chunks for nothing are avoided: the series of one plot are one entity, and
//! a path piece carries its style in its rows rather than in a static chunk of its own. The map
//! is logged on `log::MapSchedule` (every 0.5 s up to 100 features); ellipses have 24 segments.
//!
//! **Determinism.** The recording id is derived from the resolved scenario (seed included) and
//! the sink's role (`run`, `replay`), both timelines come from the simulation, and a file is
//! cut into chunks every [`CUT_S`] simulated seconds rather than on a wall-clock timer; so two
//! runs of a scenario with one seed write the same content (`rerun rrd compare --unordered`),
//! and a crash (not an interrupt, which finishes the file) loses at most the last [`CUT_S`]
//! simulated seconds of it.

use std::net::ToSocketAddrs;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};

/// Rerun's SDK under the names of the `rerun` facade crate, which is not a dependency: the
/// facade's other parts (the client of rerun's data platform with its authentication, the chunk
/// store, the entity database: ~70 crates) are nothing a writer of recordings uses. The SDK is
/// the facade's `sdk` feature, the same crates at the same version (0.36.3).
mod rerun {
    pub use re_sdk::{
        AsComponents, RecordingStream, RecordingStreamBuilder, RecordingStreamError,
        RecordingStreamResult, SerializedComponentBatch, SerializedComponentColumn, SpawnOptions,
        blueprint, external, log, sink, spawn,
    };
    pub use re_sdk_types::archetypes::{LineStrips2D, Points2D, Scalars, SeriesLines, Transform3D};
    pub use re_sdk_types::components::Radius;
    pub use re_sdk_types::datatypes::{Angle, RotationAxisAngle};
}

use rerun::blueprint::components::PanelState;
use rerun::blueprint::{Blueprint, BlueprintActivation, Horizontal, Spatial2DView, TimePanel};
use rerun::blueprint::{BlueprintPanel, SelectionPanel, TimeSeriesView, Vertical};
use rerun::{
    LineStrips2D, Points2D, Radius, RecordingStream, RecordingStreamBuilder, RecordingStreamResult,
    Scalars,
};

use crate::estimate::{FeatureEstimate, Step};
use crate::geometry::{FeatureKind, Pose2, ellipse95_with, line_segment, position_block};
use crate::msg::{LaserScan, LineScan, OdometryDelta, PointScan};
use crate::run::{self, Event, RunEnd, RunStart, Sink};
use crate::truth::{BeamTruth, TrueMap};

/// The timeline of simulated time (seconds since the run started).
pub const TIMELINE: &str = "sim_time";
/// A second timeline: how many scans the run has had (step through a run scan by scan).
pub const SCAN_TIMELINE: &str = "scan";

/// A file is cut into chunks (and written out) every this many simulated seconds: rerun's SDK
/// works per chunk (encoding, and the file's footer, which keeps a row per chunk in memory until
/// the file is finished), and a cut makes one chunk per entity.
pub const CUT_S: u64 = 30;
/// A stream to a viewer (`--connect`, `--spawn`) is cut this often, so that it moves.
pub const STREAM_CUT_S: u64 = 10;
/// A path is drawn in pieces of this many simulated seconds (a file's cut: a cut carries a
/// path's piece in one chunk)...
pub const PIECE_S: u64 = 30;
/// ...on this many entities, taken in turn...
pub const SLOTS: u64 = 10;
/// ...and every this many simulated seconds (the slots' round) the round's samples are logged
/// once more, as one strip on an entity of its own, so the slots can be reused: a path's
/// entities are the slots, the tail and one per [`BLOCK_S`] (a recording's memory while it is
/// written, and the viewer's, grow with the number of entities; see `PathPieces`).
pub const BLOCK_S: u64 = PIECE_S * SLOTS;

/// Ellipses are drawn with this many segments (on screen they are small).
const ELLIPSE_SEGMENTS: usize = 24;

fn ellipse(centre: [f64; 2], c: [[f64; 2]; 2]) -> Vec<(f64, f64)> {
    ellipse95_with(centre, c, ELLIPSE_SEGMENTS)
}

/// A path's tail is sent this often (ns of sim time), its piece every [`SECOND_NS`].
const PATH_SEND_NS: u64 = 100_000_000;
const SECOND_NS: u64 = 1_000_000_000;

/// Colours (RGBA): `slam.png`'s, lightened for a dark background.
const TRUTH: u32 = 0xF0F0F0FF;
const WALLS: u32 = 0x9A9A9AFF;
const ODOMETRY: u32 = 0xF58C28FF;
const SLAM: u32 = 0x4A90FFFF;
const MAP: u32 = 0xFF4D6AFF;
const SCAN: u32 = 0x3CC83CFF;
const PERCEPTION: u32 = 0xB48CFFFF;
/// The walkers (moving people, boxes): translucent gold discs.
const WALKER: u32 = 0xE6C84CA0;

/// Draw orders: truth below, estimates above.
mod order {
    pub(super) const WALLS: f32 = 10.0;
    pub(super) const TRUE_MARKS: f32 = 11.0;
    pub(super) const TRUTH_PATH: f32 = 12.0;
    pub(super) const TRUTH_ROBOT: f32 = 13.0;
    pub(super) const SCAN: f32 = 20.0;
    pub(super) const ODOMETRY_PATH: f32 = 22.0;
    pub(super) const ODOMETRY_ROBOT: f32 = 23.0;
    pub(super) const PERCEPTION: f32 = 25.0;
    pub(super) const MAP_LINES: f32 = 30.0;
    pub(super) const MAP_ELLIPSES: f32 = 31.0;
    pub(super) const MAP_MARKS: f32 = 32.0;
    pub(super) const SLAM_PATH: f32 = 40.0;
    pub(super) const SLAM_ELLIPSE: f32 = 41.0;
    pub(super) const SLAM_ROBOT: f32 = 42.0;
}

/// Where the recording goes.
#[derive(Debug, Clone)]
pub enum Target {
    /// An .rrd file.
    File(PathBuf),
    /// A running viewer (or gRPC server) at this URL, e.g. `rerun+http://127.0.0.1:9876/proxy`.
    Connect(String),
    /// A `rerun` viewer started from PATH.
    Spawn,
}

/// Rerun's default gRPC address (what `rerun` listens on).
pub const DEFAULT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

impl Target {
    fn describe(&self) -> String {
        match self {
            Target::File(p) => p.display().to_string(),
            Target::Connect(url) => format!("the rerun viewer at {url}"),
            Target::Spawn => "the spawned rerun viewer".into(),
        }
    }
}

/// The `host:port` of a `rerun+http://host:port/proxy` URL.
fn address_of(url: &str) -> Result<String> {
    let rest = url
        .strip_prefix("rerun+http://")
        .or_else(|| url.strip_prefix("rerun+https://"))
        .or_else(|| url.strip_prefix("rerun://"));
    match rest
        .and_then(|r| r.split('/').next())
        .filter(|a| !a.is_empty())
    {
        Some(a) => Ok(a.to_owned()),
        None => bail!("--connect: expected a rerun gRPC URL like {DEFAULT_URL}, found `{url}`"),
    }
}

/// Fails, naming the URL, unless something accepts a TCP connection at its address within 2 s.
fn check_listening(url: &str) -> Result<()> {
    let address = address_of(url)?;
    let addrs: Vec<_> = address
        .to_socket_addrs()
        .with_context(|| format!("--connect {url}: cannot resolve {address}"))?
        .collect();
    for a in &addrs {
        if std::net::TcpStream::connect_timeout(a, Duration::from_secs(2)).is_ok() {
            return Ok(());
        }
    }
    bail!(
        "--connect {url}: no rerun viewer is listening at {address} (start one with `rerun`, or use --spawn)"
    )
}

/// One path, sent in pieces of [`PIECE_S`] simulated seconds on [`SLOTS`] entities taken in
/// turn (`…/path/NN`), and in blocks of [`BLOCK_S`] seconds (`…/path/block/NNNNN`, N counting
/// blocks), so that what is drawn once stays on screen, the file grows linearly with the run
/// and the number of entities grows by three (the three paths) every [`BLOCK_S`] seconds.
/// Within a piece its slot gets a row at every whole second (the piece so far), and the path's
/// `…/path/tail` entity one every 0.1 s (the points since that second). When a block is
/// complete, its samples go in one row on its block entity (each sample is sent once more, not
/// the path again); the slots then take the next block's pieces, a slot drawing its last
/// block's piece (under that block's strip, the same points) until its new piece begins. At
/// any time the blocks, slots and tail draw the whole path up to then.
///
/// It was one entity per piece (every 5 s): 720 more every 20 minutes, and rerun's file sink
/// keeps a schema column per entity and component for the footer until the file is finished,
/// ~28 KB an entity: an office run with --rrd took 54.8 MB at 20 minutes and 75.3 at 40.
struct PathPieces {
    entity: &'static str,
    tail: String,
    /// The slots' entity names.
    slots: Vec<String>,
    /// Carried in every row (a static style of its own would be a chunk of its own).
    style: PathStyle,
    piece: u64,
    second: u64,
    points: Vec<(f32, f32)>,
    /// Where the tail starts in `points`: at the sample before the last whole second.
    tail_from: usize,
    /// Samples not yet in a tail row, and not yet in a row of the piece.
    tail_unsent: bool,
    piece_unsent: bool,
    /// The block the samples are in, and its samples so far (from the last sample of the
    /// block before).
    block: u64,
    block_points: Vec<(f32, f32)>,
}

impl PathPieces {
    fn new(entity: &'static str, color: u32, order: f32) -> Self {
        Self {
            entity,
            tail: format!("{entity}/tail"),
            slots: (0..SLOTS).map(|i| format!("{entity}/{i:02}")).collect(),
            style: PathStyle {
                color,
                radius: 1.25,
                order,
            },
            piece: 0,
            second: 0,
            points: Vec::new(),
            tail_from: 0,
            tail_unsent: false,
            piece_unsent: false,
            block: 0,
            block_points: Vec::new(),
        }
    }

    /// Adds a pose sample at `stamp_ns`. A new second sends the piece so far and restarts the
    /// tail; a new piece (every [`PIECE_S`] s) begins where the last one ended, a new block
    /// (every [`BLOCK_S`] s) sends the one before.
    fn push(&mut self, batch: &mut Batch, stamp_ns: u64, p: (f32, f32)) {
        let second = stamp_ns / SECOND_NS;
        if second != self.second {
            self.send_piece(batch);
            let piece = second / PIECE_S;
            if piece != self.piece {
                self.end_block_before(batch, piece);
                self.points = self.points.last().copied().into_iter().collect();
                self.piece = piece;
            }
            self.tail_from = self.points.len().saturating_sub(1);
            self.second = second;
        }
        self.points.push(p);
        self.block_points.push(p);
        self.tail_unsent = true;
        self.piece_unsent = true;
    }

    /// The points since the last whole second, as a row of the tail.
    fn send(&mut self, batch: &mut Batch) {
        if !self.tail_unsent {
            return;
        }
        self.tail_unsent = false;
        let strip = self.points[self.tail_from..].to_vec();
        batch.path(&self.tail, strip, self.style);
    }

    /// The piece so far, as a row of its slot.
    fn send_piece(&mut self, batch: &mut Batch) {
        if !self.piece_unsent {
            return;
        }
        self.piece_unsent = false;
        let slot = &self.slots[(self.piece % SLOTS) as usize];
        batch.path(slot, self.points.clone(), self.style);
    }

    /// Sends the block's samples as a row of its own entity if `piece` is in a later block,
    /// and begins the next block at the last sample.
    fn end_block_before(&mut self, batch: &mut Batch, piece: u64) {
        let block = piece / SLOTS;
        if block == self.block {
            return;
        }
        let last = self.block_points.last().copied();
        let strip = std::mem::replace(&mut self.block_points, last.into_iter().collect());
        if !strip.is_empty() {
            let entity = format!("{}/block/{:05}", self.entity, self.block);
            batch.path(&entity, strip, self.style);
        }
        self.block = block;
    }

    /// Sends the piece so far (and the block, if complete) if the sample at `stamp_ns` would
    /// begin a new piece: at a cut, a piece's last row then goes with the piece's other rows
    /// instead of a chunk of its own, and a block's row before the cut.
    fn end_piece_before(&mut self, batch: &mut Batch, stamp_ns: u64) {
        let piece = (stamp_ns / SECOND_NS) / PIECE_S;
        if piece != self.piece {
            self.send_piece(batch);
            self.end_block_before(batch, piece);
        }
    }
}

/// A path row's colour, width (ui points) and draw order.
#[derive(Clone, Copy)]
struct PathStyle {
    color: u32,
    radius: f32,
    order: f32,
}

/// What a row holds, by archetype.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    Points,
    Strips,
    Scalar,
    Pose,
}

/// One entity's rows since the last cut.
#[derive(Default)]
struct Rows {
    times: Vec<f64>,
    scans: Vec<i64>,
    /// Instances per row (points, strips; 1 for scalars and poses).
    lengths: Vec<usize>,
    points: Vec<(f32, f32)>,
    strips: Vec<Vec<(f32, f32)>>,
    values: Vec<f64>,
    poses: Vec<Pose2>,
    /// Each row's style, for rows of one strip that carry it (paths).
    styles: Vec<PathStyle>,
}

/// The rows since the last cut, every entity's sent as one chunk at the next
/// (`send_columns`): one call per entity and cut instead of one per entity and step. Each
/// entity's style (colour, radius, draw order) is static, logged once.
#[derive(Default)]
struct Batch {
    now_s: f64,
    scan: i64,
    rows: std::collections::BTreeMap<(String, Kind), Rows>,
    styled: std::collections::BTreeSet<String>,
    /// Static logs waiting to be written (they go first, at the next send).
    statics: Vec<(String, Vec<rerun::SerializedComponentBatch>)>,
}

impl Batch {
    fn row(&mut self, entity: &str, kind: Kind, len: usize) -> &mut Rows {
        let rows = self.rows.entry((entity.to_owned(), kind)).or_default();
        rows.times.push(self.now_s);
        rows.scans.push(self.scan);
        rows.lengths.push(len);
        rows
    }

    fn points(&mut self, entity: &str, points: Vec<(f32, f32)>) {
        self.row(entity, Kind::Points, points.len())
            .points
            .extend(points);
    }

    fn strips(&mut self, entity: &str, strips: Vec<Vec<(f32, f32)>>) {
        self.row(entity, Kind::Strips, strips.len())
            .strips
            .extend(strips);
    }

    /// A path's row: one strip, with its style.
    fn path(&mut self, entity: &str, strip: Vec<(f32, f32)>, style: PathStyle) {
        let rows = self.row(entity, Kind::Strips, 1);
        rows.strips.push(strip);
        rows.styles.push(style);
    }

    /// A row of one value per series of `entity`.
    fn scalars(&mut self, entity: &str, values: &[f64]) {
        self.row(entity, Kind::Scalar, values.len())
            .values
            .extend_from_slice(values);
    }

    fn pose(&mut self, entity: &str, p: Pose2) {
        self.row(entity, Kind::Pose, 1).poses.push(p);
    }

    /// Logs what `style` builds as `entity`'s static components, the first time only (rerun's
    /// archetype builders serialize as they go: building a style at every step and dropping
    /// it cost the writer ~20 M instructions a two_rows run).
    fn style<A: rerun::AsComponents>(&mut self, entity: &str, style: impl FnOnce() -> A) {
        if !self.styled.contains(entity) {
            self.styled.insert(entity.to_owned());
            self.statics
                .push((entity.to_owned(), style().as_serialized_batches()));
        }
    }

    /// Sends everything batched: the static styles, then each entity's rows as one chunk.
    fn send(&mut self, rec: &RecordingStream) -> RecordingStreamResult<()> {
        for (entity, batches) in std::mem::take(&mut self.statics) {
            rec.log_serialized_batches(entity, true, batches)?;
        }
        // An entity's rows of several kinds at the same times (the scan: its transform and its
        // points) go as one chunk.
        let mut pending: Option<Chunk> = None;
        for ((entity, kind), mut r) in std::mem::take(&mut self.rows) {
            let (times, scans) = (std::mem::take(&mut r.times), std::mem::take(&mut r.scans));
            let columns = Self::columns(kind, r)?;
            match &mut pending {
                Some(c) if c.entity == entity && c.times == times && c.scans == scans => {
                    c.columns.extend(columns)
                }
                _ => {
                    let next = Chunk {
                        entity,
                        times,
                        scans,
                        columns,
                    };
                    if let Some(done) = pending.replace(next) {
                        done.send(rec)?;
                    }
                }
            }
        }
        if let Some(done) = pending {
            done.send(rec)?;
        }
        Ok(())
    }

    /// One entity's rows of one kind as columns.
    fn columns(
        kind: Kind,
        r: Rows,
    ) -> RecordingStreamResult<Vec<rerun::SerializedComponentColumn>> {
        Ok(match kind {
            Kind::Points => Points2D::update_fields()
                .with_positions(r.points)
                .columns(r.lengths)?
                .collect(),
            Kind::Strips if !r.styles.is_empty() => {
                // Path rows: one strip and one style each.
                debug_assert!(r.lengths.iter().all(|&n| n == 1));
                let mut a = LineStrips2D::update_fields()
                    .with_colors(r.styles.iter().map(|s| s.color))
                    .with_radii(r.styles.iter().map(|s| Radius::new_ui_points(s.radius)))
                    .with_many_draw_order(r.styles.iter().map(|s| s.order));
                a.strips = Some(strips_batch(&r.strips));
                a.columns(r.lengths)?.collect()
            }
            Kind::Strips => {
                let mut a = LineStrips2D::update_fields();
                a.strips = Some(strips_batch(&r.strips));
                a.columns(r.lengths)?.collect()
            }
            Kind::Scalar => Scalars::update_fields()
                .with_scalars(r.values)
                .columns(r.lengths)?
                .collect(),
            Kind::Pose => rerun::Transform3D::update_fields()
                .with_many_translation(r.poses.iter().map(|p| [p.x as f32, p.y as f32, 0.0]))
                .with_many_rotation_axis_angle(r.poses.iter().map(|p| {
                    rerun::RotationAxisAngle::new(
                        [0.0, 0.0, 1.0],
                        rerun::Angle::from_radians(p.theta as f32),
                    )
                }))
                .columns_of_unit_batches()?
                .collect(),
        })
    }
}

/// `strips` as the `LineStrips2D:strips` component, built straight into arrow: what rerun's
/// own serialization of them makes (`LineStrip2D::to_arrow`, a `Vec` a strip and an `Option` a
/// point on the way), for a fifth of the instructions (3.7 M instead of 17.8 M a two_rows run,
/// most of them the paths' rows).
fn strips_batch(strips: &[Vec<(f32, f32)>]) -> rerun::SerializedComponentBatch {
    use rerun::external::arrow::array::{Array as _, FixedSizeListArray, Float32Array, ListArray};
    use rerun::external::arrow::buffer::OffsetBuffer;
    use rerun::external::arrow::datatypes::{DataType, Field};
    use std::sync::Arc;
    let mut values = vec![0.0f32; 2 * strips.iter().map(Vec::len).sum::<usize>()];
    let mut rest = values.as_mut_slice();
    for strip in strips {
        let (head, tail) = rest.split_at_mut(2 * strip.len());
        for (v, &(x, y)) in head.chunks_exact_mut(2).zip(strip) {
            v[0] = x;
            v[1] = y;
        }
        rest = tail;
    }
    let points = FixedSizeListArray::new(
        Arc::new(Field::new("item", DataType::Float32, false)),
        2,
        Arc::new(Float32Array::from(values)),
        None,
    );
    let list = ListArray::new(
        Arc::new(Field::new("item", points.data_type().clone(), false)),
        OffsetBuffer::<i32>::from_lengths(strips.iter().map(Vec::len)),
        Arc::new(points),
        None,
    );
    rerun::SerializedComponentBatch::new(Arc::new(list), LineStrips2D::descriptor_strips())
}

/// One entity's rows since the last cut, as columns: one chunk.
struct Chunk {
    entity: String,
    times: Vec<f64>,
    scans: Vec<i64>,
    columns: Vec<rerun::SerializedComponentColumn>,
}

impl Chunk {
    fn send(self, rec: &RecordingStream) -> RecordingStreamResult<()> {
        let index = [
            rerun::log::TimeColumn::new_duration_secs(TIMELINE, self.times),
            rerun::log::TimeColumn::new_sequence(SCAN_TIMELINE, self.scans),
        ];
        rec.send_columns(self.entity, index, self.columns)
    }
}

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
    map: super::MapSchedule,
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

fn pt(x: f64, y: f64) -> (f32, f32) {
    (x as f32, y as f32)
}

fn polyline(v: Vec<(f64, f64)>) -> Vec<(f32, f32)> {
    v.into_iter().map(|(x, y)| pt(x, y)).collect()
}

/// The recording's layout: the world large on the left, a column of time series on the right,
/// the `sim_time` timeline following the data (a finished file opens at its end).
/// With `imu`, a plot of the yaw rates below the others.
pub fn blueprint(imu: bool) -> Blueprint {
    let series = |name: &str, origin: &str| TimeSeriesView::new(name).with_origin(origin);
    let mut plots = vec![
        series("position error and its 2σ (m)", "/metrics/position").into(),
        series("robot σ (m)", "/metrics/robot_sigma").into(),
        series("mean NIS and its 95% χ² band", "/metrics/nis").into(),
        series("map size", "/metrics/map_size").into(),
    ];
    if imu {
        plots.push(
            series(
                "yaw rate: gyro z and wheel odometry (rad/s)",
                "/metrics/yaw_rate",
            )
            .into(),
        );
    }
    Blueprint::new(
        Horizontal::new([
            Spatial2DView::new("world (+x right, +y up)")
                .with_origin("/")
                .with_contents(["+ /world/**"])
                .into(),
            Vertical::new(plots).into(),
        ])
        .with_column_shares([3.0, 1.0]),
    )
    .with_auto_views(false)
    .with_auto_layout(false)
    .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
    .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed))
    .with_time_panel(
        TimePanel::new()
            .with_timeline(TIMELINE)
            .with_play_state(rerun::blueprint::components::PlayState::Following),
    )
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
            map: super::MapSchedule::default(),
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
                let r = Self::log_world(&rec, &start.truth, self.has_imu);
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

#[cfg(test)]
mod tests {
    use super::*;

    type Strip = Vec<(f32, f32)>;
    /// A row sent: entity, time (s), strip.
    type Row = (String, f64, Strip);
    /// A sample: its time (s) and point.
    type Sample = (f64, (f32, f32));

    /// Drives one path as the sink does (20 Hz samples, a tail row every 0.1 s, a cut every
    /// [`CUT_S`] s) and returns every row sent: (entity, time s, strip), and each sample's time.
    fn drive(seconds: u64) -> (Vec<Row>, Vec<Sample>) {
        let mut path = PathPieces::new("world/truth/path", TRUTH, order::TRUTH_PATH);
        let mut batch = Batch::default();
        let mut rows = Vec::new();
        let drain = |batch: &mut Batch, rows: &mut Vec<_>| {
            for ((entity, _), r) in std::mem::take(&mut batch.rows) {
                assert!(
                    r.lengths.iter().all(|&n| n == 1),
                    "{entity}: one strip a row"
                );
                for (t, s) in r.times.into_iter().zip(r.strips) {
                    rows.push((entity.clone(), t, s));
                }
            }
        };
        let (mut last_cut, mut last_tail) = (0, None);
        let mut samples = Vec::new();
        for k in 0..seconds * 20 {
            let ns = k * 50_000_000;
            if ns / SECOND_NS >= last_cut + CUT_S {
                last_cut = ns / SECOND_NS;
                path.end_piece_before(&mut batch, ns);
                drain(&mut batch, &mut rows);
            }
            batch.now_s = ns as f64 * 1e-9;
            // Distinct points, exact in f32.
            let p = (k as f32, (k % 7) as f32);
            path.push(&mut batch, ns, p);
            samples.push((batch.now_s, p));
            if last_tail.is_none_or(|t| ns >= t + PATH_SEND_NS) {
                last_tail = Some(ns);
                path.send(&mut batch);
            }
        }
        path.send(&mut batch);
        path.send_piece(&mut batch);
        drain(&mut batch, &mut rows);
        (rows, samples)
    }

    /// What a viewer draws at `t`: each entity's latest row at or before `t`.
    fn drawn(rows: &[Row], t: f64) -> std::collections::HashSet<(u32, u32)> {
        let mut latest: std::collections::BTreeMap<&str, (f64, &Strip)> = Default::default();
        for (e, rt, s) in rows {
            if *rt <= t && latest.get(e.as_str()).is_none_or(|(lt, _)| *rt >= *lt) {
                latest.insert(e, (*rt, s));
            }
        }
        latest
            .values()
            .flat_map(|(_, s)| s.iter().map(|p| (p.0.to_bits(), p.1.to_bits())))
            .collect()
    }

    #[test]
    fn strips_built_straight_into_arrow_are_what_rerun_serializes() {
        let strips = vec![
            vec![(0.0, 1.0), (2.5, -3.0), (f32::MIN_POSITIVE, 1e30)],
            vec![],
            vec![(-0.0, f32::NAN)],
            (0..1000).map(|k| (k as f32 * 0.1, -(k as f32))).collect(),
        ];
        let ours = strips_batch(&strips);
        let theirs = LineStrips2D::update_fields()
            .with_strips(strips.clone())
            .strips
            .unwrap();
        assert_eq!(ours.descriptor, theirs.descriptor);
        assert_eq!(ours.array.data_type(), theirs.array.data_type());
        // Bit for bit (NaN included): the arrays' buffers are equal.
        assert_eq!(ours.array.to_data(), theirs.array.to_data());
        assert_eq!(strips_batch(&[]).array.to_data(), {
            let none: Vec<Vec<(f32, f32)>> = Vec::new();
            LineStrips2D::update_fields()
                .with_strips(none)
                .strips
                .unwrap()
                .array
                .to_data()
        });
    }

    #[test]
    fn a_path_scrubbed_to_any_time_is_drawn_whole_on_a_bounded_set_of_entities() {
        // Two and a half blocks: the slots are reused twice.
        let seconds = 2 * BLOCK_S + BLOCK_S / 2;
        let (rows, samples) = drive(seconds);
        let entities: std::collections::BTreeSet<&str> =
            rows.iter().map(|(e, _, _)| e.as_str()).collect();
        let blocks = entities.iter().filter(|e| e.contains("/block/")).count();
        assert_eq!(blocks, 2, "{entities:?}");
        assert_eq!(entities.len(), SLOTS as usize + 1 + 2, "{entities:?}");
        // Every time around each piece's and block's boundaries, and a grid: everything up to
        // 0.1 s before (the tail's period) is on screen.
        let mut times: Vec<f64> = (0..seconds).map(|q| q as f64 + 0.13).collect();
        for b in (0..seconds).step_by(PIECE_S as usize) {
            for d in [-0.015, -0.005, 0.0, 0.005, 0.015, 0.995, 1.005] {
                times.push(b as f64 + d);
            }
        }
        for t in times {
            let on = drawn(&rows, t);
            let missing = samples
                .iter()
                .filter(|(ts, p)| {
                    *ts <= t - 0.1 - 1e-9 && !on.contains(&(p.0.to_bits(), p.1.to_bits()))
                })
                .count();
            assert_eq!(missing, 0, "t = {t}: {missing} samples not drawn");
        }
        // Nothing from the future is drawn.
        for t in [0.5, BLOCK_S as f64 - 0.5, BLOCK_S as f64 + 3.5] {
            let on = drawn(&rows, t);
            let ahead = samples
                .iter()
                .filter(|(ts, p)| *ts > t + 1e-9 && on.contains(&(p.0.to_bits(), p.1.to_bits())))
                .count();
            assert_eq!(ahead, 0, "t = {t}: {ahead} samples from later drawn");
        }
        // A block is its samples in order, from the last of the block before.
        let block1 = &rows
            .iter()
            .find(|(e, _, _)| e.ends_with("/block/00001"))
            .unwrap()
            .2;
        let k0 = (BLOCK_S * 20 - 1) as usize;
        let expect: Vec<(f32, f32)> = samples[k0..k0 + block1.len()].iter().map(|s| s.1).collect();
        assert_eq!(block1.len() as u64, BLOCK_S * 20 + 1);
        assert_eq!(block1, &expect);
        // Each sample is sent at most once in a block row: blocks hold the run's samples once
        // (plus the one each shares with the one before).
        let in_blocks: usize = rows
            .iter()
            .filter(|(e, _, _)| e.contains("/block/"))
            .map(|(_, _, s)| s.len())
            .sum();
        assert_eq!(in_blocks as u64, 2 * BLOCK_S * 20 + 1);
    }
}
