//! A grid scored against the true grid (the world's geometry rasterized: occupied or free,
//! nothing unknown). Cells are what `map_server`'s thresholds make of them
//! ([`super::map::Cell`]); distances are between cell centres, measured on the true grid's
//! lattice (exact when the two grids share it, as the testbed's mapper does; within half a
//! cell's diagonal otherwise). With `O` the map's occupied cells, `F` its free cells, `T` the
//! true obstacles' cells, `d(c, S)` the distance from c's centre to the nearest centre of S,
//! and τ the tolerance:
//!
//! ```text
//! precision     = |{c ∈ O : d(c, T) ≤ τ}| / |O|
//! seen walls  W = {t ∈ T : a 4-neighbour of t is truly free and the map calls it free}
//! recall        = |{t ∈ W : d(t, O) ≤ τ}| / |W|
//! F1            = 2 · precision · recall / (precision + recall)
//! mean distance = mean of d(c, T) over c ∈ O
//! false free    = |{c ∈ F : c's centre lies in a true obstacle's cell t, d(t, O) > τ}| / |F|
//! coverage      = |{r ∈ R : the map calls r free}| / |R|,   R the truly free cells reachable
//!                 from the robot's start (4-connected)
//! ```
//!
//! A free cell in an obstacle counts as false free only where no mapped wall is within the
//! tolerance: a wall mapped a cell off leaves its edge cells free, and the planner that
//! inflates the map's walls by τ is safe there; a glass pane mapped free along its length,
//! with nothing mapped near it, is where it would drive into the glass.
//!
//! An empty set scores 0 (a map without walls has precision 0, a run that saw no wall recall
//! 0), never NaN. The seen walls are the faces the robot's map reached: a wall behind another,
//! never seen, does not count against recall.

use serde::{Deserialize, Serialize};

use super::map::{Cell, OccupancyGrid};

/// A grid's scores against the true grid ([module docs](self) for the formulas).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
pub struct GridScores {
    /// Occupied cells within the tolerance of a true obstacle, over all occupied cells.
    pub precision: f64,
    /// Seen true walls with an occupied cell within the tolerance, over the seen true walls.
    pub recall: f64,
    /// The harmonic mean of precision and recall.
    pub f1: f64,
    /// Mean distance from an occupied cell to the nearest true obstacle, m.
    pub mean_distance: f64,
    /// Free cells inside a true obstacle with no mapped wall within the tolerance, over all
    /// free cells: where a planner would drive into a wall.
    pub false_free: f64,
    /// Truly free cells reachable from the start that the map calls free, over all of them.
    pub coverage: f64,
    /// The map's occupied cells.
    pub occupied: u64,
    /// The map's free cells.
    pub free: u64,
    /// The true walls seen (the recall's denominator).
    pub seen_walls: u64,
    /// The truly free cells reachable from the start (the coverage's denominator).
    pub reachable: u64,
    /// The tolerance the scores used, m.
    pub tolerance: f64,
}

/// Squared Euclidean distance transform (Felzenszwalb and Huttenlocher, 2012) of a 1-D
/// function `f` (0 at the sites, ∞ elsewhere), in place.
fn edt_1d(f: &mut [f64], v: &mut Vec<usize>, z: &mut Vec<f64>) {
    let n = f.len();
    if n == 0 {
        return;
    }
    v.clear();
    z.clear();
    let d: Vec<f64> = f.to_vec();
    // The lower envelope of the parabolas rooted at the finite sites.
    for q in 0..n {
        if !d[q].is_finite() {
            continue;
        }
        loop {
            let Some(&p) = v.last() else {
                v.push(q);
                z.push(f64::NEG_INFINITY);
                break;
            };
            let s = ((d[q] + (q * q) as f64) - (d[p] + (p * p) as f64)) / (2.0 * (q - p) as f64);
            if s <= *z.last().expect("z follows v") {
                v.pop();
                z.pop();
            } else {
                v.push(q);
                z.push(s);
                break;
            }
        }
    }
    if v.is_empty() {
        return;
    }
    let mut k = 0;
    for (q, out) in f.iter_mut().enumerate() {
        while k + 1 < v.len() && z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let dq = q as f64 - p as f64;
        *out = dq * dq + d[p];
    }
}

/// For every cell of a `width` × `height` lattice, the distance (in cells) from its centre to
/// the nearest cell of `sites` (∞ when there is none).
pub fn distance_transform(sites: &[bool], width: usize, height: usize) -> Vec<f64> {
    let mut g: Vec<f64> = sites
        .iter()
        .map(|&s| if s { 0.0 } else { f64::INFINITY })
        .collect();
    let (mut v, mut z) = (Vec::new(), Vec::new());
    let mut col = vec![0.0; height];
    for i in 0..width {
        for j in 0..height {
            col[j] = g[j * width + i];
        }
        edt_1d(&mut col, &mut v, &mut z);
        for j in 0..height {
            g[j * width + i] = col[j];
        }
    }
    for row in g.chunks_mut(width.max(1)) {
        edt_1d(row, &mut v, &mut z);
    }
    g.iter_mut().for_each(|d| *d = d.sqrt());
    g
}

/// What a map and the true grid say of each true cell, and the distances the scores need.
struct Comparison<'a> {
    truth: &'a OccupancyGrid,
    w: usize,
    h: usize,
    /// The true obstacles' cells.
    obstacle: Vec<bool>,
    /// Each true cell's distance to the nearest true obstacle, in cells.
    to_obstacle: Vec<f64>,
    /// Each true cell's distance to the nearest cell holding a mapped wall's centre, in cells.
    to_mapped: Vec<f64>,
    /// What the map says at each true cell's centre.
    called: Vec<Cell>,
}

impl<'a> Comparison<'a> {
    fn new(map: &OccupancyGrid, truth: &'a OccupancyGrid) -> Self {
        let (w, h) = (truth.width as usize, truth.height as usize);
        let obstacle: Vec<bool> = truth
            .data
            .iter()
            .map(|&v| v >= super::map::OCCUPIED_THRESHOLD)
            .collect();
        let to_obstacle = distance_transform(&obstacle, w, h);
        // The map's occupied cells on the true lattice (a finer map's several in one cell).
        let mut mapped = vec![false; w * h];
        for j in 0..map.height as usize {
            for i in 0..map.width as usize {
                if map.cell(i, j) == Cell::Occupied
                    && let Some((ti, tj)) = truth.cell_of(map.center(i, j))
                {
                    mapped[tj * w + ti] = true;
                }
            }
        }
        let to_mapped = distance_transform(&mapped, w, h);
        let called = (0..w * h)
            .map(|k| map.cell_at(truth.center(k % w, k / w)))
            .collect();
        Self {
            truth,
            w,
            h,
            obstacle,
            to_obstacle,
            to_mapped,
            called,
        }
    }

    /// The distance (m) from map-frame point p to the nearest true obstacle, through the true
    /// cell nearest p (outside the true grid: that cell's distance plus the way to it).
    fn distance(&self, p: [f64; 2]) -> f64 {
        let t = self.truth;
        let res = t.resolution;
        let i = ((p[0] - t.origin[0]) / res)
            .floor()
            .clamp(0.0, self.w as f64 - 1.0) as usize;
        let j = ((p[1] - t.origin[1]) / res)
            .floor()
            .clamp(0.0, self.h as f64 - 1.0) as usize;
        let c = t.center(i, j);
        let outside = if t.cell_of(p).is_some() {
            0.0
        } else {
            (p[0] - c[0]).hypot(p[1] - c[1])
        };
        self.to_obstacle[j * self.w + i] * res + outside
    }

    /// Whether true cell k is a wall the map reached: a true obstacle with a 4-neighbour that
    /// is truly free and that the map calls free.
    fn seen_wall(&self, k: usize) -> bool {
        let (w, h) = (self.w as i64, self.h as i64);
        let (i, j) = ((k % self.w) as i64, (k / self.w) as i64);
        self.obstacle[k]
            && [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
                .iter()
                .any(|&(di, dj)| {
                    let (ni, nj) = (i + di, j + dj);
                    let n = (nj * w + ni) as usize;
                    (0..w).contains(&ni)
                        && (0..h).contains(&nj)
                        && !self.obstacle[n]
                        && self.called[n] == Cell::Free
                })
    }

    fn within(&self, cells: f64, tolerance: f64) -> bool {
        cells * self.truth.resolution <= tolerance + 1e-9 * self.truth.resolution
    }
}

/// `map` scored against `truth` within `tolerance` m, the reachable free space grown from
/// map-frame point `start` ([module docs](self)).
pub fn score(
    map: &OccupancyGrid,
    truth: &OccupancyGrid,
    tolerance: f64,
    start: [f64; 2],
) -> GridScores {
    let cmp = Comparison::new(map, truth);
    let w = cmp.w;
    let (mut occupied, mut near, mut free, mut false_free, mut sum) = (0u64, 0u64, 0u64, 0u64, 0.0);
    for j in 0..map.height as usize {
        for i in 0..map.width as usize {
            let c = map.center(i, j);
            match map.cell(i, j) {
                Cell::Occupied => {
                    occupied += 1;
                    let d = cmp.distance(c);
                    sum += d;
                    near += u64::from(d <= tolerance + 1e-9 * truth.resolution);
                }
                Cell::Free => {
                    free += 1;
                    if let Some((ti, tj)) = truth.cell_of(c) {
                        let k = tj * w + ti;
                        false_free +=
                            u64::from(cmp.obstacle[k] && !cmp.within(cmp.to_mapped[k], tolerance));
                    }
                }
                Cell::Unknown => {}
            }
        }
    }
    let (mut seen, mut found) = (0u64, 0u64);
    for k in 0..cmp.w * cmp.h {
        if cmp.seen_wall(k) {
            seen += 1;
            found += u64::from(cmp.within(cmp.to_mapped[k], tolerance));
        }
    }
    let reachable = reachable(&cmp.obstacle, cmp.w, cmp.h, truth.cell_of(start));
    let reached = reachable
        .iter()
        .filter(|&&k| cmp.called[k] == Cell::Free)
        .count() as u64;
    let ratio = |a: u64, b: u64| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    let (precision, recall) = (ratio(near, occupied), ratio(found, seen));
    GridScores {
        precision,
        recall,
        f1: if precision + recall > 0.0 {
            2.0 * precision * recall / (precision + recall)
        } else {
            0.0
        },
        mean_distance: if occupied == 0 {
            0.0
        } else {
            sum / occupied as f64
        },
        false_free: ratio(false_free, free),
        coverage: ratio(reached, reachable.len() as u64),
        occupied,
        free,
        seen_walls: seen,
        reachable: reachable.len() as u64,
        tolerance,
    }
}

/// What a map says of a true cell, against the truth, as the grid figure colours it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Truly free, called free.
    Free,
    /// A true obstacle mapped (or a mapped wall within the tolerance of one).
    Wall,
    /// Called occupied, beyond the tolerance of any true obstacle.
    FalseWall,
    /// A seen true wall with no mapped wall within the tolerance.
    MissedWall,
    /// A true obstacle called free, no mapped wall within the tolerance: where a planner
    /// would drive into it.
    FalseFree,
    /// A true obstacle the map never reached.
    UnseenWall,
    /// Truly free, unknown to the map.
    Unknown,
}

/// Each true cell's [`Verdict`] (row by row, as the true grid's data).
pub fn verdicts(map: &OccupancyGrid, truth: &OccupancyGrid, tolerance: f64) -> Vec<Verdict> {
    let cmp = Comparison::new(map, truth);
    (0..cmp.w * cmp.h)
        .map(|k| match (cmp.obstacle[k], cmp.called[k]) {
            (true, _) if cmp.within(cmp.to_mapped[k], tolerance) => Verdict::Wall,
            (true, Cell::Free) => Verdict::FalseFree,
            (true, _) if cmp.seen_wall(k) => Verdict::MissedWall,
            (true, _) => Verdict::UnseenWall,
            (false, Cell::Occupied) if cmp.within(cmp.to_obstacle[k], tolerance) => Verdict::Wall,
            (false, Cell::Occupied) => Verdict::FalseWall,
            (false, Cell::Free) => Verdict::Free,
            (false, Cell::Unknown) => Verdict::Unknown,
        })
        .collect()
}

/// The free cells (indices) reachable from `start` through free 4-neighbours; none when the
/// start is outside the grid or in an obstacle.
fn reachable(obstacle: &[bool], w: usize, h: usize, start: Option<(usize, usize)>) -> Vec<usize> {
    let Some((si, sj)) = start else {
        return Vec::new();
    };
    if obstacle[sj * w + si] {
        return Vec::new();
    }
    let mut visited = vec![false; w * h];
    let mut queue = vec![sj * w + si];
    visited[sj * w + si] = true;
    let mut k = 0;
    while k < queue.len() {
        let c = queue[k];
        k += 1;
        let (i, j) = (c % w, c / w);
        let neighbours = [
            (i > 0).then(|| c - 1),
            (i + 1 < w).then(|| c + 1),
            (j > 0).then(|| c - w),
            (j + 1 < h).then(|| c + w),
        ];
        for n in neighbours.into_iter().flatten() {
            if !visited[n] && !obstacle[n] {
                visited[n] = true;
                queue.push(n);
            }
        }
    }
    queue
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_distance_transform_is_the_brute_force_distance() {
        let (w, h) = (23, 17);
        let sites: Vec<bool> = (0..w * h).map(|k| (k * 7919) % 53 == 0).collect();
        let d = distance_transform(&sites, w, h);
        for j in 0..h {
            for i in 0..w {
                let brute = (0..w * h)
                    .filter(|&k| sites[k])
                    .map(|k| ((k % w) as f64 - i as f64).hypot((k / w) as f64 - j as f64))
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    (d[j * w + i] - brute).abs() < 1e-12,
                    "{i},{j}: {} vs {brute}",
                    d[j * w + i]
                );
            }
        }
        assert!(
            distance_transform(&[false; 6], 3, 2)
                .iter()
                .all(|d| d.is_infinite())
        );
    }

    /// A 1 m × 1 m room of 0.1 m cells, its walls the border ring, the inside free.
    fn room() -> OccupancyGrid {
        let mut g = OccupancyGrid::filled(0.1, [0.0, 0.0], 10, 10, 0);
        for j in 0..10 {
            for i in 0..10 {
                if i == 0 || j == 0 || i == 9 || j == 9 {
                    g.data[j * 10 + i] = 100;
                }
            }
        }
        g
    }

    #[test]
    fn the_truth_scores_perfectly_against_itself() {
        let t = room();
        let s = score(&t, &t, 0.1, [0.5, 0.5]);
        assert_eq!(
            (s.precision, s.recall, s.f1, s.mean_distance),
            (1.0, 1.0, 1.0, 0.0)
        );
        assert_eq!((s.false_free, s.coverage), (0.0, 1.0));
        // 36 wall cells, the 4 corners face no free cell; 64 free cells, all reachable.
        assert_eq!(
            (s.occupied, s.free, s.seen_walls, s.reachable),
            (36, 64, 32, 64)
        );
    }

    #[test]
    fn a_map_missing_a_wall_and_driving_through_another_scores_what_the_formulas_say() {
        let t = room();
        let mut m = t.clone();
        // The east wall (i = 9) unseen; a false wall inside at i = 4, j = 1..=8; the west wall
        // called free (a glass wall the lidar saw through): 8 false-free cells.
        for j in 0..10 {
            m.data[j * 10 + 9] = -1;
            m.data[j * 10] = 0;
        }
        for j in 1..9 {
            m.data[j * 10 + 4] = 100;
        }
        let s = score(&m, &t, 0.1, [0.5, 0.5]);
        // Occupied: 8 south + 8 north (i = 1..=8) + 8 inside = 24. Within 0.1 m of a true
        // wall: the 16 of the south and north walls, and the inside wall's ends at j = 1, 8.
        assert_eq!(s.occupied, 24);
        assert!((s.precision - 18.0 / 24.0).abs() < 1e-12, "{s:?}");
        // Seen walls: true wall cells with a 4-neighbour truly free and called free. South and
        // north, i = 1..=8 but 4 (its neighbour (4, 1) or (4, 8) is the false wall): 7 + 7; west
        // and east, j = 1..=8 (facing the inside): 8 + 8; no corner faces a free cell.
        assert_eq!(s.seen_walls, 7 + 7 + 8 + 8);
        // Found (a mapped wall within 0.1 m: the cell itself or a 4-neighbour): south and
        // north, 7 + 7; west (called free) and east (unknown) have only free or unknown cells
        // within a cell, the nearest mapped wall a diagonal (0.14 m) away: 0.
        assert!((s.recall - 14.0 / 30.0).abs() < 1e-12, "{s:?}");
        let (p, r) = (0.75, 14.0 / 30.0);
        assert!((s.f1 - 2.0 * p * r / (p + r)).abs() < 1e-12);
        // Free: 64 − 8 (the false wall) + 10 (the west column) = 66, of them 10 in the wall;
        // the corners (0, 0) and (0, 9) have a mapped wall beside them ((1, 0), (1, 9)): 8.
        assert_eq!(s.free, 66);
        assert!((s.false_free - 8.0 / 66.0).abs() < 1e-12, "{s:?}");
        // Coverage: of the 64 reachable free cells, 56 are called free.
        assert!((s.coverage - 56.0 / 64.0).abs() < 1e-12, "{s:?}");
        // Mean distance: 16 cells at 0, the inside wall's 8 at 0.4 m (i = 4 to the west wall's
        // i = 0) or closer to the south and north walls (j = 1, 8: 0.1; 2, 7: 0.2; 3, 6: 0.3;
        // 4, 5: 0.4).
        let mean = (0.1 + 0.2 + 0.3 + 0.4) * 2.0 / 24.0;
        assert!(
            (s.mean_distance - mean).abs() < 1e-9,
            "{} vs {mean}",
            s.mean_distance
        );
    }
}
