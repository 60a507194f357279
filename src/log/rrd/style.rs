//! The recording's timelines, cuts, colours, draw orders and layout (the blueprint).

use super::rerun::blueprint::components::PanelState;
use super::rerun::blueprint::{Blueprint, Horizontal, Spatial2DView, TimePanel};
use super::rerun::blueprint::{BlueprintPanel, SelectionPanel, TimeSeriesView, Vertical};

use crate::geometry::ellipse95_with;

use super::rerun;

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
pub(super) const ELLIPSE_SEGMENTS: usize = 24;

pub(super) fn ellipse(centre: [f64; 2], c: [[f64; 2]; 2]) -> Vec<(f64, f64)> {
    ellipse95_with(centre, c, ELLIPSE_SEGMENTS)
}

/// A path's tail is sent this often (ns of sim time), its piece every [`SECOND_NS`].
pub(super) const PATH_SEND_NS: u64 = 100_000_000;
pub(super) const SECOND_NS: u64 = 1_000_000_000;

/// Colours (RGBA): `slam.png`'s, lightened for a dark background.
pub(super) const TRUTH: u32 = 0xF0F0F0FF;
pub(super) const WALLS: u32 = 0x9A9A9AFF;
pub(super) const ODOMETRY: u32 = 0xF58C28FF;
pub(super) const SLAM: u32 = 0x4A90FFFF;
pub(super) const MAP: u32 = 0xFF4D6AFF;
pub(super) const SCAN: u32 = 0x3CC83CFF;
pub(super) const PERCEPTION: u32 = 0xB48CFFFF;
/// The walkers (moving people, boxes): translucent gold discs.
pub(super) const WALKER: u32 = 0xE6C84CA0;

/// Draw orders: truth below, estimates above.
pub(super) mod order {
    pub(crate) const WALLS: f32 = 10.0;
    pub(crate) const TRUE_MARKS: f32 = 11.0;
    pub(crate) const TRUTH_PATH: f32 = 12.0;
    pub(crate) const TRUTH_ROBOT: f32 = 13.0;
    pub(crate) const SCAN: f32 = 20.0;
    pub(crate) const ODOMETRY_PATH: f32 = 22.0;
    pub(crate) const ODOMETRY_ROBOT: f32 = 23.0;
    pub(crate) const PERCEPTION: f32 = 25.0;
    pub(crate) const MAP_LINES: f32 = 30.0;
    pub(crate) const MAP_ELLIPSES: f32 = 31.0;
    pub(crate) const MAP_MARKS: f32 = 32.0;
    pub(crate) const SLAM_PATH: f32 = 40.0;
    pub(crate) const SLAM_ELLIPSE: f32 = 41.0;
    pub(crate) const SLAM_ROBOT: f32 = 42.0;
}

pub(super) fn pt(x: f64, y: f64) -> (f32, f32) {
    (x as f32, y as f32)
}

pub(super) fn polyline(v: Vec<(f64, f64)>) -> Vec<(f32, f32)> {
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
