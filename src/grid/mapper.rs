//! The log-odds grid mapper: the map an estimator's poses imply, from the raw scans.
//!
//! Every cell holds the log-odds `l = ln(p / (1 − p))` that it is occupied, 0 (p = ½) before
//! anything is known. Each beam of a scan, taken from the lidar's pose at that beam's time, is
//! traced through the cells it crosses (Amanatides and Woo's exact traversal, every cell the
//! segment passes through) and updates them by the inverse sensor model:
//!
//! ```text
//! a return at range r:   the cell holding the end point      l += ln(p_hit / (1 − p_hit))
//!                        every cell crossed before it        l += ln(p_miss / (1 − p_miss))
//! no return (+inf):      every cell up to clear_range        l += ln(p_miss / (1 − p_miss))
//! a lost return (NaN), a range below range_min:              nothing
//! ```
//!
//! clamped to |l| ≤ 4.6 (p from 1% to 99%), so that a cell stays able to change its mind. A
//! cell is −1 (unknown) until a beam touches it, then `round(100 p)`.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::map::{OccupancyGrid, UNKNOWN};
use crate::geometry::Pose2;
use crate::msg::LaserScan;

/// `[grid]`: the occupancy grid every run's estimate is mapped into, and how it is scored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct GridSettings {
    /// The side of a cell, m (default 0.05), for the true map and the mapped one alike.
    pub resolution: f64,
    /// How far a mapped wall may be from a true one and still count, m (default 0.1): the
    /// scores' tolerance.
    pub tolerance: f64,
    /// The inverse sensor model's probability that the cell a beam ends in is occupied
    /// (default 0.7).
    pub hit_probability: f64,
    /// Its probability that a cell a beam crosses is occupied (default 0.4).
    pub miss_probability: f64,
    /// How far a beam with no return clears the cells it crosses, m (default: the lidar's
    /// believed `max_range`; 0 clears nothing).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clear_range: Option<f64>,
}

impl Default for GridSettings {
    fn default() -> Self {
        Self {
            resolution: 0.05,
            tolerance: 0.1,
            hit_probability: 0.7,
            miss_probability: 0.4,
            clear_range: None,
        }
    }
}

/// The largest log-odds a cell holds (p = 99%), and the smallest its negative.
pub const LOG_ODDS_LIMIT: f32 = 4.6;

fn logit(p: f64) -> f32 {
    (p / (1.0 - p)).ln() as f32
}

/// The log-odds mapper ([module docs](self)): a grid on a fixed lattice (cell corners at
/// `anchor + k · resolution`) that grows to hold what the beams reach.
#[derive(Debug, Clone)]
pub struct Mapper {
    resolution: f64,
    anchor: [f64; 2],
    hit: f32,
    miss: f32,
    clear_range: f64,
    /// The window's lowest cell, in cells from the anchor.
    low: [i64; 2],
    size: [usize; 2],
    log_odds: Vec<f32>,
    seen: Vec<bool>,
    scans: u64,
}

impl Mapper {
    /// An empty map with `settings`' cells and sensor model on the lattice through `anchor`,
    /// clearing no-return beams up to `clear_range` m.
    pub fn new(settings: &GridSettings, anchor: [f64; 2], clear_range: f64) -> Self {
        Self {
            resolution: settings.resolution,
            anchor,
            hit: logit(settings.hit_probability),
            miss: logit(settings.miss_probability),
            clear_range,
            low: [0, 0],
            size: [0, 0],
            log_odds: Vec::new(),
            seen: Vec::new(),
            scans: 0,
        }
    }

    /// [`Self::new`] on the lattice and window of `like` (the true grid), so that their cells
    /// coincide.
    pub fn like(settings: &GridSettings, like: &OccupancyGrid, clear_range: f64) -> Self {
        let mut m = Self::new(
            &GridSettings {
                resolution: like.resolution,
                ..settings.clone()
            },
            like.origin,
            clear_range,
        );
        m.grow(
            [0, 0],
            [i64::from(like.width) - 1, i64::from(like.height) - 1],
        );
        m
    }

    /// Scans mapped so far.
    pub fn scans(&self) -> u64 {
        self.scans
    }

    /// Maps one scan: beam `i` taken from the lidar at `mount` on the robot at
    /// `robot_at(scan.beam_time_ns(i))` (the estimate, moved along the odometry for a rotating
    /// lidar's later beams).
    pub fn insert(&mut self, scan: &LaserScan, mount: &Pose2, robot_at: impl Fn(u64) -> Pose2) {
        self.scans += 1;
        let instant = scan.time_increment == 0.0;
        let mut lidar = robot_at(scan.stamp_ns).oplus(mount);
        for (i, &r) in scan.ranges.iter().enumerate() {
            let (end, hit) = if r.is_nan() || r < scan.range_min {
                continue;
            } else if r.is_finite() && r <= scan.range_max {
                (r, true)
            } else if self.clear_range > 0.0 {
                (self.clear_range, false)
            } else {
                continue;
            };
            if !instant {
                lidar = robot_at(scan.beam_time_ns(i)).oplus(mount);
            }
            let a = scan.angle(i);
            let from = [lidar.x, lidar.y];
            let to = lidar.transform_point([end * a.cos(), end * a.sin()]);
            self.beam(from, to, hit);
        }
    }

    /// Cell coordinates (in cells from the anchor) of map-frame point `p`.
    fn cell(&self, p: [f64; 2]) -> [i64; 2] {
        [0, 1].map(|k| ((p[k] - self.anchor[k]) / self.resolution).floor() as i64)
    }

    /// Traces the segment `from`–`to` through the cells: every cell before the last one free,
    /// the last one occupied if `hit`, free otherwise.
    fn beam(&mut self, from: [f64; 2], to: [f64; 2], hit: bool) {
        let (a, b) = (self.cell(from), self.cell(to));
        self.grow(
            [a[0].min(b[0]), a[1].min(b[1])],
            [a[0].max(b[0]), a[1].max(b[1])],
        );
        // Amanatides & Woo: step to whichever cell boundary the segment meets first.
        let u = [0, 1].map(|k| (from[k] - self.anchor[k]) / self.resolution);
        let d = [0, 1].map(|k| (to[k] - from[k]) / self.resolution);
        let step = d.map(|v| if v > 0.0 { 1 } else { -1 });
        let mut t_max = [0, 1].map(|k| {
            if d[k] == 0.0 {
                f64::INFINITY
            } else {
                let next = if d[k] > 0.0 {
                    a[k] as f64 + 1.0
                } else {
                    a[k] as f64
                };
                (next - u[k]) / d[k]
            }
        });
        let t_delta = d.map(|v| {
            if v == 0.0 {
                f64::INFINITY
            } else {
                1.0 / v.abs()
            }
        });
        let mut c = a;
        let steps = (b[0] - a[0]).unsigned_abs() + (b[1] - a[1]).unsigned_abs();
        for _ in 0..steps {
            self.update(c, self.miss);
            let k = usize::from(t_max[1] < t_max[0]);
            c[k] += step[k];
            t_max[k] += t_delta[k];
        }
        // Rounding can end the walk a cell off the end point's own: the end point decides.
        self.update(b, if hit { self.hit } else { self.miss });
    }

    fn update(&mut self, c: [i64; 2], by: f32) {
        let (i, j) = ((c[0] - self.low[0]) as usize, (c[1] - self.low[1]) as usize);
        if i >= self.size[0] || j >= self.size[1] {
            return;
        }
        let k = j * self.size[0] + i;
        self.log_odds[k] = (self.log_odds[k] + by).clamp(-LOG_ODDS_LIMIT, LOG_ODDS_LIMIT);
        self.seen[k] = true;
    }

    /// Makes the window hold cells `lo` to `hi` (inclusive), growing it by at least a quarter
    /// in each direction it grows, so that a run grows it a few times only.
    fn grow(&mut self, lo: [i64; 2], hi: [i64; 2]) {
        let high = [0, 1].map(|k| self.low[k] + self.size[k] as i64 - 1);
        let empty = self.size[0] == 0;
        if !empty && (0..2).all(|k| lo[k] >= self.low[k] && hi[k] <= high[k]) {
            return;
        }
        let (mut new_low, mut new_high) = if empty { (lo, hi) } else { (self.low, high) };
        for k in 0..2 {
            let margin = if empty {
                0
            } else {
                (self.size[k] as i64 / 4).max(32)
            };
            if lo[k] < new_low[k] {
                new_low[k] = lo[k] - margin;
            }
            if hi[k] > new_high[k] {
                new_high[k] = hi[k] + margin;
            }
        }
        let size = [0, 1].map(|k| (new_high[k] - new_low[k] + 1) as usize);
        let mut log_odds = vec![0.0; size[0] * size[1]];
        let mut seen = vec![false; size[0] * size[1]];
        for j in 0..self.size[1] {
            for i in 0..self.size[0] {
                let (ni, nj) = (
                    (self.low[0] + i as i64 - new_low[0]) as usize,
                    (self.low[1] + j as i64 - new_low[1]) as usize,
                );
                log_odds[nj * size[0] + ni] = self.log_odds[j * self.size[0] + i];
                seen[nj * size[0] + ni] = self.seen[j * self.size[0] + i];
            }
        }
        (self.low, self.size, self.log_odds, self.seen) = (new_low, size, log_odds, seen);
    }

    /// The map as a grid: −1 where no beam has been, `round(100 p)` elsewhere.
    pub fn grid(&self) -> OccupancyGrid {
        OccupancyGrid {
            resolution: self.resolution,
            origin: [0, 1].map(|k| self.anchor[k] + self.low[k] as f64 * self.resolution),
            width: self.size[0] as u32,
            height: self.size[1] as u32,
            data: self
                .log_odds
                .iter()
                .zip(&self.seen)
                .map(|(&l, &seen)| {
                    if seen {
                        (100.0 / (1.0 + (-f64::from(l)).exp())).round() as i8
                    } else {
                        UNKNOWN
                    }
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::map::Cell;

    fn scan(ranges: Vec<f64>, angle_min: f64, step: f64) -> LaserScan {
        LaserScan::instant(0, angle_min, step, 0.05, 8.0, ranges)
    }

    #[test]
    fn a_beam_frees_the_cells_it_crosses_and_occupies_the_one_it_ends_in() {
        let s = GridSettings::default();
        let mut m = Mapper::new(&s, [0.0, 0.0], 8.0);
        // From (0.025, 0.025) along +x to 1.025: cells 0..=19 crossed, cell 20 hit.
        let robot = Pose2::new(0.025, 0.025, 0.0);
        m.insert(&scan(vec![1.0], 0.0, 0.0), &Pose2::default(), |_| robot);
        let g = m.grid();
        assert_eq!((g.width, g.height), (21, 1));
        let p_miss = (100.0f64 * 0.4).round() as i8;
        assert!((0..20).all(|i| g.value(i, 0) == p_miss), "{:?}", g.data);
        assert_eq!(g.value(20, 0), 70);
        assert_eq!(g.cell(20, 0), Cell::Occupied);
        // Repeated, the free cells go under the free threshold; a NaN beam changes nothing.
        for _ in 0..3 {
            m.insert(
                &scan(vec![1.0, f64::NAN], 0.0, 1.0),
                &Pose2::default(),
                |_| robot,
            );
        }
        let g = m.grid();
        assert_eq!(g.cell(5, 0), Cell::Free);
        assert_eq!(g.value(20, 0), 97); // four hits: 100 / (1 + e^(−4 · ln(7/3))) = 96.7
    }

    #[test]
    fn a_diagonal_beam_visits_every_cell_it_passes_through_once() {
        let s = GridSettings::default();
        let mut m = Mapper::new(&s, [0.0, 0.0], 8.0);
        // From the centre of cell (0, 0) at 30° for 0.5 m: the cells a segment crosses, by hand.
        let robot = Pose2::new(0.025, 0.025, 30f64.to_radians());
        m.insert(&scan(vec![0.5], 0.0, 0.0), &Pose2::default(), |_| robot);
        let g = m.grid();
        let end = [0.025 + 0.5 * 30f64.to_radians().cos(), 0.025 + 0.25];
        let touched: Vec<(usize, usize)> = (0..g.height as usize)
            .flat_map(|j| (0..g.width as usize).map(move |i| (i, j)))
            .filter(|&(i, j)| g.value(i, j) != UNKNOWN)
            .collect();
        // Every touched cell meets the segment; the segment's cells number |Δi| + |Δj| + 1.
        let (ei, ej) = (
            (end[0] / 0.05).floor() as usize,
            (end[1] / 0.05).floor() as usize,
        );
        assert_eq!(touched.len(), ei + ej + 1, "{touched:?}");
        for &(i, j) in &touched {
            let c = g.center(i, j);
            // Distance from the cell's centre to the segment's line ≤ half its diagonal.
            let (s, co) = 30f64.to_radians().sin_cos();
            let off = ((c[0] - 0.025) * s - (c[1] - 0.025) * co).abs();
            assert!(
                off <= 0.05 * std::f64::consts::SQRT_2 / 2.0 + 1e-12,
                "{i},{j}: {off}"
            );
        }
        assert_eq!(g.value(ei, ej), 70);
    }

    #[test]
    fn a_beam_without_return_clears_to_the_clear_range_and_the_grid_grows_to_hold_it() {
        let s = GridSettings::default();
        let mut m = Mapper::new(&s, [0.0, 0.0], 2.0);
        let robot = Pose2::new(0.025, 0.025, 0.0);
        m.insert(
            &scan(vec![f64::INFINITY], 0.0, 0.0),
            &Pose2::default(),
            |_| robot,
        );
        m.insert(
            &scan(vec![1.0], std::f64::consts::PI, 0.0),
            &Pose2::default(),
            |_| robot,
        );
        let g = m.grid();
        // −x: 1 m (a hit at cell −20); +x: 2 m cleared (cell 40 the last, free).
        assert!(g.origin[0] <= -1.0 + 1e-9 && g.origin[0] + g.width as f64 * 0.05 >= 2.05);
        let at = |x: f64| g.value(g.cell_of([x, 0.025]).unwrap().0, 0);
        assert_eq!(at(2.03), 40);
        assert_eq!(at(-0.99), 70);
        // Nothing beyond the clear range: outside the grid, or unknown in it.
        assert!(
            g.cell_of([2.1, 0.025])
                .is_none_or(|(i, j)| g.value(i, j) == UNKNOWN)
        );
    }
}
