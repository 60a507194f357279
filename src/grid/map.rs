//! The occupancy grid ([`OccupancyGrid`], `nav_msgs/OccupancyGrid`'s fields), its checks, and
//! `map_server`'s files: a PGM image and the YAML beside it that Nav2 loads.

use std::path::Path;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The most cells a grid may have (a 250 m square at 5 cm): what an estimator sends and what a
/// world rasterizes to are held to it.
pub const MAX_CELLS: u64 = 25_000_000;

/// A cell's value when nothing is known of it.
pub const UNKNOWN: i8 = -1;
/// A cell's value when it is surely occupied (percent).
pub const OCCUPIED: i8 = 100;
/// A cell's value when it is surely free (percent).
pub const FREE: i8 = 0;

/// The probability (percent) at or above which a cell is occupied: `map_server`'s
/// `occupied_thresh` (0.65), which the YAML written beside a map states.
pub const OCCUPIED_THRESHOLD: i8 = 65;
/// The probability (percent) at or below which a cell is free: `map_server`'s `free_thresh`
/// (0.25).
pub const FREE_THRESHOLD: i8 = 25;

/// A map of cells, each unknown or the probability that it is occupied: `nav_msgs/OccupancyGrid`
/// in its own terms. Cell (i, j) (column i, row j) is the square of side `resolution` whose
/// lower-left corner is `origin + (i, j) · resolution`, in the map frame (the world's, for the
/// testbed: the estimate's frame is the world's); `data` holds the rows one after another,
/// from row 0 (the lowest y), each from column 0 (the lowest x), as `nav_msgs` orders them.
/// The origin has no rotation (the grid's axes are the map frame's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct OccupancyGrid {
    /// The side of a cell, m.
    pub resolution: f64,
    /// The map-frame position of cell (0, 0)'s lower-left corner, `[x, y]` in m.
    pub origin: [f64; 2],
    /// Cells a row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `width · height` cells, row by row: −1 unknown, or 0–100 the probability (percent) that
    /// the cell is occupied.
    pub data: Vec<i8>,
}

/// A world's true occupancy grid (`sim`'s rasterization of its geometry at the lidar's scan
/// plane), and the geoms it could not cut.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrueGrid {
    /// The grid: 100 occupied, 0 free.
    pub grid: OccupancyGrid,
    /// The height of the cut (the lidar's scan plane at the start), m.
    pub height: f64,
    /// The names of the geoms left out (neither a box, a sphere, nor an upright cylinder,
    /// capsule or ellipsoid).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub left_out: Vec<String>,
}

/// The YAML's `free_thresh`: the unknown grey (205) at exactly `(255 − 205)/255` = 0.19608
/// is not below it, so it loads as unknown; the free white (254, 0.0039) loads as free.
pub const LOAD_FREE_THRESHOLD: f64 = 0.196;

/// What a cell is, by `map_server`'s thresholds ([`OCCUPIED_THRESHOLD`], [`FREE_THRESHOLD`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cell {
    /// Never seen (−1), or between the thresholds.
    Unknown,
    /// At or below the free threshold.
    Free,
    /// At or above the occupied threshold.
    Occupied,
}

/// Why a grid was refused: the field, and what was expected of it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// A field outside its bounds.
    #[error("occupancy grid: {field} is {value}, expected {expected}")]
    Field {
        /// The field's name.
        field: &'static str,
        /// Its value, as text.
        value: String,
        /// What it should have been.
        expected: String,
    },
}

fn field(field: &'static str, value: impl ToString, expected: impl ToString) -> GridError {
    GridError::Field {
        field,
        value: value.to_string(),
        expected: expected.to_string(),
    }
}

impl OccupancyGrid {
    /// A grid of `width` × `height` cells of side `resolution` from `origin`, every cell
    /// `value`.
    pub fn filled(resolution: f64, origin: [f64; 2], width: u32, height: u32, value: i8) -> Self {
        Self {
            resolution,
            origin,
            width,
            height,
            data: vec![value; width as usize * height as usize],
        }
    }

    /// Checks the grid as every message is checked before it is used: a resolution of 1 mm to
    /// 10 m, an origin within 10⁶ m, at least one cell and at most [`MAX_CELLS`],
    /// `width · height` values, each −1 or 0–100.
    pub fn check(&self) -> Result<(), GridError> {
        if !(self.resolution.is_finite() && (0.001..=10.0).contains(&self.resolution)) {
            return Err(field("resolution", self.resolution, "0.001 to 10 m"));
        }
        for (name, v) in [("origin[0]", self.origin[0]), ("origin[1]", self.origin[1])] {
            if !(v.is_finite() && v.abs() <= 1e6) {
                return Err(field(name, v, "a finite number within 1e6 m"));
            }
        }
        let cells = u64::from(self.width) * u64::from(self.height);
        if cells == 0 || cells > MAX_CELLS {
            return Err(field(
                "width x height",
                format!("{} x {}", self.width, self.height),
                format!("1 to {MAX_CELLS} cells"),
            ));
        }
        if self.data.len() as u64 != cells {
            return Err(field(
                "data",
                format!("{} values", self.data.len()),
                format!("width x height = {cells} values"),
            ));
        }
        if let Some(k) = self
            .data
            .iter()
            .position(|&v| !(v == UNKNOWN || (0..=100).contains(&v)))
        {
            return Err(field(
                "data",
                format!("{} at index {k}", self.data[k]),
                "-1 (unknown) or 0 to 100",
            ));
        }
        Ok(())
    }

    /// The cell holding map-frame point `p`, if the grid has one there.
    pub fn cell_of(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let i = ((p[0] - self.origin[0]) / self.resolution).floor();
        let j = ((p[1] - self.origin[1]) / self.resolution).floor();
        (i >= 0.0 && j >= 0.0 && i < f64::from(self.width) && j < f64::from(self.height))
            .then_some((i as usize, j as usize))
    }

    /// The centre of cell (i, j), map frame, m.
    pub fn center(&self, i: usize, j: usize) -> [f64; 2] {
        [
            self.origin[0] + (i as f64 + 0.5) * self.resolution,
            self.origin[1] + (j as f64 + 0.5) * self.resolution,
        ]
    }

    /// Cell (i, j)'s value.
    pub fn value(&self, i: usize, j: usize) -> i8 {
        self.data[j * self.width as usize + i]
    }

    /// What cell (i, j) is.
    pub fn cell(&self, i: usize, j: usize) -> Cell {
        classify(self.value(i, j))
    }

    /// What the grid says of map-frame point `p` (unknown outside it).
    pub fn cell_at(&self, p: [f64; 2]) -> Cell {
        self.cell_of(p)
            .map_or(Cell::Unknown, |(i, j)| self.cell(i, j))
    }

    /// How many cells are occupied, free and unknown.
    pub fn counts(&self) -> [usize; 3] {
        let mut n = [0; 3];
        for &v in &self.data {
            n[match classify(v) {
                Cell::Occupied => 0,
                Cell::Free => 1,
                Cell::Unknown => 2,
            }] += 1;
        }
        n
    }

    /// The grid as `map_server` saves it in trinary mode: a binary PGM (P5), the highest row
    /// first, occupied cells 0 (black), free 254 (white), unknown 205 (grey).
    pub fn pgm(&self) -> Vec<u8> {
        let mut out = format!(
            "P5\n# mjslam occupancy grid\n{} {}\n255\n",
            self.width, self.height
        )
        .into_bytes();
        let w = self.width as usize;
        for row in self.data.chunks(w.max(1)).rev() {
            out.extend(row.iter().map(|&v| match classify(v) {
                Cell::Occupied => 0u8,
                Cell::Free => 254,
                Cell::Unknown => 205,
            }));
        }
        out
    }

    /// The YAML `map_server` (Nav2) loads beside the PGM named `image`: every key of its map
    /// format (image, mode, resolution, origin, negate, occupied_thresh, free_thresh). The
    /// thresholds are the loader's, for the trinary image: a pixel `p` reads as occupied when
    /// `(255 − p)/255 > occupied_thresh`, free when below `free_thresh`, unknown between.
    /// `free_thresh` is [`LOAD_FREE_THRESHOLD`] (ROS 1 `map_saver`'s), not Nav2's default 0.25:
    /// at 0.25 the unknown grey (205, 0.196) reads as free, and a planner plans through
    /// unexplored space (slam_toolbox#587).
    pub fn yaml(&self, image: &str) -> String {
        format!(
            "image: {image}\nmode: trinary\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\n\
             occupied_thresh: {}\nfree_thresh: {}\n",
            self.resolution,
            // To the nanometre: a lattice's k · resolution reads as it was meant (−7.1, not
            // −7.1000000000000005).
            (self.origin[0] * 1e9).round() / 1e9,
            (self.origin[1] * 1e9).round() / 1e9,
            f64::from(OCCUPIED_THRESHOLD) / 100.0,
            LOAD_FREE_THRESHOLD,
        )
    }

    /// Writes `STEM.pgm` and `STEM.yaml` into `dir` (what Nav2's `map_server` loads).
    pub fn write(&self, dir: &Path, stem: &str) -> std::io::Result<()> {
        let image = format!("{stem}.pgm");
        std::fs::write(dir.join(&image), self.pgm())?;
        std::fs::write(dir.join(format!("{stem}.yaml")), self.yaml(&image))
    }
}

/// What a cell of value `v` is, by the thresholds.
pub fn classify(v: i8) -> Cell {
    if v < 0 {
        Cell::Unknown
    } else if v >= OCCUPIED_THRESHOLD {
        Cell::Occupied
    } else if v <= FREE_THRESHOLD {
        Cell::Free
    } else {
        Cell::Unknown
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> OccupancyGrid {
        let mut g = OccupancyGrid::filled(0.5, [-1.0, 2.0], 3, 2, UNKNOWN);
        g.data = vec![0, 100, -1, 30, 65, 25];
        g
    }

    #[test]
    fn cells_are_found_by_point_and_placed_by_centre() {
        let g = grid();
        assert_eq!(g.cell_of([-1.0, 2.0]), Some((0, 0)));
        assert_eq!(g.cell_of([-0.01, 2.99]), Some((1, 1)));
        assert_eq!(g.cell_of([0.5, 2.0]), None);
        assert_eq!(g.cell_of([-1.01, 2.0]), None);
        assert_eq!(g.center(2, 1), [0.25, 2.75]);
        assert_eq!(g.cell(1, 0), Cell::Occupied);
        assert_eq!(g.cell(0, 1), Cell::Unknown); // 30: between the thresholds
        assert_eq!(g.cell(1, 1), Cell::Occupied); // 65: at the occupied threshold
        assert_eq!(g.cell(2, 1), Cell::Free); // 25: at the free threshold
        assert_eq!(g.counts(), [2, 2, 2]);
    }

    #[test]
    fn the_pgm_is_map_servers_trinary_image_top_row_first() {
        let pgm = grid().pgm();
        let header = b"P5\n# mjslam occupancy grid\n3 2\n255\n";
        assert_eq!(&pgm[..header.len()], header);
        // Row 1 (y from 2.5 to 3) first: 30 unknown, 65 occupied, 25 free; then row 0.
        assert_eq!(&pgm[header.len()..], &[205, 0, 254, 254, 0, 205]);
        let yaml = grid().yaml("m.pgm");
        assert!(yaml.contains("origin: [-1, 2, 0.0]\n"), "{yaml}");
        assert!(
            yaml.contains("occupied_thresh: 0.65\nfree_thresh: 0.196\n"),
            "{yaml}"
        );
    }

    #[test]
    fn a_grid_out_of_bounds_is_refused_naming_the_field() {
        let err = |f: fn(&mut OccupancyGrid)| {
            let mut g = grid();
            f(&mut g);
            g.check().unwrap_err().to_string()
        };
        assert!(grid().check().is_ok());
        assert_eq!(
            err(|g| g.resolution = 0.0),
            "occupancy grid: resolution is 0, expected 0.001 to 10 m"
        );
        assert_eq!(
            err(|g| g.origin[1] = f64::NAN),
            "occupancy grid: origin[1] is NaN, expected a finite number within 1e6 m"
        );
        assert_eq!(
            err(|g| g.data.pop().map(drop).unwrap_or(())),
            "occupancy grid: data is 5 values, expected width x height = 6 values"
        );
        assert_eq!(
            err(|g| g.data[4] = 101),
            "occupancy grid: data is 101 at index 4, expected -1 (unknown) or 0 to 100"
        );
        assert_eq!(
            err(|g| {
                g.width = 10_000;
                g.height = 10_000;
            }),
            "occupancy grid: width x height is 10000 x 10000, expected 1 to 25000000 cells"
        );
    }
}
