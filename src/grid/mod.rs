//! Occupancy grids: the map a lidar robot navigates on, in `nav_msgs/OccupancyGrid`'s terms
//! ([`OccupancyGrid`]: a resolution, an origin, a width and a height, and a cell each, −1
//! unknown or 0–100 the probability of being occupied, in percent).
//!
//! - [`map`]: the grid itself, its checks (what an estimator may send) and the files people
//!   open (`map_server`'s PGM and YAML).
//! - [`mapper`]: the log-odds mapper that turns any estimator's poses and the raw scans into a
//!   grid (the map its trajectory implies).
//! - [`score`](mod@score): a grid scored against the world's true grid (`sim`'s rasterization of the
//!   geometry): occupied precision, recall and F1 within a tolerance, the mean distance to the
//!   nearest true obstacle, the false-free share and the coverage of the reachable free space.

pub mod map;
pub mod mapper;
pub mod score;

pub use map::{GridError, OccupancyGrid, TrueGrid};
pub use mapper::{GridSettings, Mapper};
pub use score::{GridScores, Verdict, score, verdicts};
