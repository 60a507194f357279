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
//! | `world/truth/grid` | Transform3D + Image (static) | the world's true occupancy grid, under everything: true obstacles grey, the rest transparent; pixel (i, j) is cell (i, j), the transform placing it at the grid's origin with the cell size as scale |
//! | `world/slam/grid` | Transform3D + Image | the occupancy grid the estimate implies, above the truth's and under the paths: occupied light blue, free dark, unknown transparent; every 5 s of simulated time (less often for grids of over 250 000 cells) and at the end |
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
    pub use re_sdk_types::archetypes::{
        Image, LineStrips2D, Points2D, Scalars, SeriesLines, Transform3D,
    };
    pub use re_sdk_types::components::Radius;
    pub use re_sdk_types::datatypes::{Angle, RotationAxisAngle};
}

mod path;
mod sink;
mod style;
mod target;
#[cfg(test)]
mod tests;

use path::*;
pub use sink::*;
pub use style::*;
pub use target::*;
