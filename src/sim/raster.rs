//! The true occupancy grid: the compiled world's geometry cut by the lidar's scan plane and
//! rasterized, computed from the geoms themselves (not by casting the lidar).
//!
//! Every geom is in but the robot's, the planes (the floor) and the walkers' (moving bodies:
//! a map holds what stays); glass is in (it is there, where the lidar sees through it). A
//! geom's cut by the horizontal plane at the lidar's height is exact for a box (a convex
//! polygon, at any orientation), a sphere, and an upright cylinder or capsule (a circle);
//! an upright ellipsoid's ellipse is a 64-gon on it. Any other geom (a tilted cylinder, a
//! mesh, a height field) is left out and named ([`TrueGrid::left_out`]). A cell is occupied
//! when a cut overlaps it with positive area (more than 10⁻⁷ m in each direction), free
//! otherwise: a thin pane marks every cell it crosses.

use mujoco_rs::prelude::*;

use super::World;
use super::mjcf::ROBOT_GEOM_GROUP;
use crate::grid::map::{FREE, MAX_CELLS, OCCUPIED, OccupancyGrid, TrueGrid};

/// A geom's cut by the scan plane.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Cut {
    /// A convex polygon, counter-clockwise.
    Polygon(Vec<[f64; 2]>),
    /// A disc: centre and radius.
    Disc([f64; 2], f64),
}

const SLACK: f64 = 1e-7;

impl Cut {
    fn bounds(&self) -> [f64; 4] {
        match self {
            Cut::Polygon(p) => p.iter().fold(
                [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY],
                |b, v| [b[0].min(v[0]), b[1].min(v[1]), b[2].max(v[0]), b[3].max(v[1])],
            ),
            Cut::Disc(c, r) => [c[0] - r, c[1] - r, c[0] + r, c[1] + r],
        }
    }

    /// Whether the cut overlaps the square `[x0, x0 + s] × [y0, y0 + s]` with positive area.
    fn overlaps(&self, x0: f64, y0: f64, s: f64) -> bool {
        match self {
            Cut::Disc(c, r) => {
                let dx = (x0 - c[0]).max(0.0).max(c[0] - (x0 + s));
                let dy = (y0 - c[1]).max(0.0).max(c[1] - (y0 + s));
                dx.hypot(dy) < r - SLACK
            }
            Cut::Polygon(p) => {
                // Separating axes: the square's two, and each edge's normal.
                let square = [[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]];
                let separated = |n: [f64; 2]| {
                    let span = |pts: &mut dyn Iterator<Item = [f64; 2]>| {
                        pts.map(|v| v[0] * n[0] + v[1] * n[1])
                            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), d| {
                                (lo.min(d), hi.max(d))
                            })
                    };
                    let (a0, a1) = span(&mut p.iter().copied());
                    let (b0, b1) = span(&mut square.iter().copied());
                    a1 <= b0 + SLACK || b1 <= a0 + SLACK
                };
                let edges = p.iter().zip(p.iter().cycle().skip(1)).map(|(a, b)| {
                    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                    let n = dx.hypot(dy);
                    [-dy / n, dx / n]
                });
                ![[1.0, 0.0], [0.0, 1.0]]
                    .into_iter()
                    .chain(edges)
                    .any(separated)
            }
        }
    }
}

/// The convex hull of `points`, counter-clockwise (Andrew's monotone chain); fewer than three
/// distinct points give no polygon.
fn hull(mut points: Vec<[f64; 2]>) -> Option<Vec<[f64; 2]>> {
    points.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    points.dedup_by(|a, b| (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
    if points.len() < 3 {
        return None;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut h: Vec<[f64; 2]> = Vec::with_capacity(2 * points.len());
    for pass in 0..2 {
        let start = h.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for &p in iter {
            while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], p) <= 1e-15 {
                h.pop();
            }
            h.push(p);
        }
        h.pop();
    }
    (h.len() >= 3).then_some(h)
}

/// The cut of a box (centre `pos`, rotation `m` row-major, half-sizes `size`) by the plane
/// z = `z`: the hull of where its edges cross the plane.
pub(crate) fn box_cut(pos: [f64; 3], m: [f64; 9], size: [f64; 3], z: f64) -> Option<Cut> {
    let corner = |k: usize| {
        let s = [0, 1, 2].map(|a| if k >> a & 1 == 1 { size[a] } else { -size[a] });
        [0, 1, 2].map(|r| pos[r] + m[3 * r] * s[0] + m[3 * r + 1] * s[1] + m[3 * r + 2] * s[2])
    };
    let corners: Vec<[f64; 3]> = (0..8).map(corner).collect();
    let mut points = Vec::new();
    for a in 0..8 {
        for axis in 0..3 {
            let b = a | (1 << axis);
            if b == a {
                continue;
            }
            let (p, q) = (corners[a], corners[b]);
            let (da, db) = (p[2] - z, q[2] - z);
            if da == 0.0 {
                points.push([p[0], p[1]]);
            }
            if db == 0.0 {
                points.push([q[0], q[1]]);
            }
            if da * db < 0.0 {
                let t = da / (da - db);
                points.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
            }
        }
    }
    hull(points).map(Cut::Polygon)
}

impl World {
    /// The world's true occupancy grid at the lidar's scan plane (its height at the start),
    /// `resolution` m cells, over the geoms' cuts and the `also` points (the route), 1 m of
    /// free space around them ([module docs](self)).
    pub fn true_grid(&self, resolution: f64, also: &[[f64; 2]]) -> Result<TrueGrid, String> {
        let model = self.model();
        let height = self.lidar_frame().0[2];
        let (xpos, xmat) = self.geom_poses();
        let mut cuts = Vec::new();
        let mut left_out = Vec::new();
        for g in 0..model.geom_type().len() {
            let kind = model.geom_type()[g];
            if kind == MjtGeomBase::mjGEOM_PLANE
                || model.geom_group()[g] as usize == ROBOT_GEOM_GROUP
                || self.moving_geom(g).is_some()
            {
                continue;
            }
            let (p, m, s) = (xpos[g], xmat[g], model.geom_size()[g]);
            let dz = height - p[2];
            // Upright: the geom's own z axis is the world's (the third column of m).
            let upright = m[8].abs() > 1.0 - 1e-9;
            let disc = |r2: f64| (r2 > 0.0).then(|| Cut::Disc([p[0], p[1]], r2.sqrt()));
            let cut = match kind {
                MjtGeomBase::mjGEOM_BOX => Some(box_cut(p, m, s, height)),
                MjtGeomBase::mjGEOM_SPHERE => Some(disc(s[0] * s[0] - dz * dz)),
                MjtGeomBase::mjGEOM_CYLINDER if upright => {
                    Some((dz.abs() < s[1]).then(|| Cut::Disc([p[0], p[1]], s[0])))
                }
                MjtGeomBase::mjGEOM_CAPSULE if upright => {
                    let beyond = (dz.abs() - s[1]).max(0.0);
                    Some(disc(s[0] * s[0] - beyond * beyond))
                }
                MjtGeomBase::mjGEOM_ELLIPSOID if upright => {
                    let k = 1.0 - (dz / s[2]).powi(2);
                    Some((k > 0.0).then(|| {
                        let (a, b) = (s[0] * k.sqrt(), s[1] * k.sqrt());
                        Cut::Polygon(
                            (0..64)
                                .map(|n| {
                                    let t = n as f64 * std::f64::consts::TAU / 64.0;
                                    let (x, y) = (a * t.cos(), b * t.sin());
                                    [p[0] + m[0] * x + m[1] * y, p[1] + m[3] * x + m[4] * y]
                                })
                                .collect(),
                        )
                    }))
                }
                _ => None,
            };
            match cut {
                Some(Some(c)) => cuts.push(c),
                Some(None) => {} // the plane misses it
                None => left_out.push(
                    self.geom_label(g),
                ),
            }
        }
        let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
        for c in &cuts {
            let cb = c.bounds();
            b = [b[0].min(cb[0]), b[1].min(cb[1]), b[2].max(cb[2]), b[3].max(cb[3])];
        }
        for p in also {
            b = [b[0].min(p[0]), b[1].min(p[1]), b[2].max(p[0]), b[3].max(p[1])];
        }
        let origin = [(b[0] - 1.0) / resolution, (b[1] - 1.0) / resolution]
            .map(|v| v.floor() * resolution);
        // (Rounding's last bit does not add a column: 5.5 / 0.1 is 55.000000000000007.)
        let size = [b[2] + 1.0 - origin[0], b[3] + 1.0 - origin[1]]
            .map(|v| (v / resolution - 1e-9).ceil().max(1.0));
        if size[0] * size[1] > MAX_CELLS as f64 {
            return Err(format!(
                "the true map would have {} x {} cells of {resolution} m, expected at most \
                 {MAX_CELLS} (a coarser [grid] resolution)",
                size[0], size[1]
            ));
        }
        let mut grid = OccupancyGrid::filled(
            resolution,
            origin,
            size[0] as u32,
            size[1] as u32,
            FREE,
        );
        let (w, h) = (grid.width as usize, grid.height as usize);
        for c in &cuts {
            let cb = c.bounds();
            let i0 = (((cb[0] - origin[0]) / resolution).floor().max(0.0)) as usize;
            let j0 = (((cb[1] - origin[1]) / resolution).floor().max(0.0)) as usize;
            let i1 = (((cb[2] - origin[0]) / resolution).ceil() as usize).min(w);
            let j1 = (((cb[3] - origin[1]) / resolution).ceil() as usize).min(h);
            for j in j0..j1 {
                for i in i0..i1 {
                    let x0 = origin[0] + i as f64 * resolution;
                    let y0 = origin[1] + j as f64 * resolution;
                    if c.overlaps(x0, y0, resolution) {
                        grid.data[j * w + i] = OCCUPIED;
                    }
                }
            }
        }
        Ok(TrueGrid {
            grid,
            height,
            left_out,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_upright_box_cuts_to_its_rectangle_and_a_tilted_one_to_its_section() {
        let id = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let Some(Cut::Polygon(p)) = box_cut([1.0, 2.0, 0.5], id, [0.3, 0.1, 0.5], 0.2) else {
            panic!("a cut")
        };
        let mut p = p;
        p.sort_by(|a, b| a.partial_cmp(b).unwrap());
        assert_eq!(p, vec![[0.7, 1.9], [0.7, 2.1], [1.3, 1.9], [1.3, 2.1]]);
        assert!(box_cut([1.0, 2.0, 0.5], id, [0.3, 0.1, 0.5], 1.01).is_none());
        // Tilted 60° about x: its y half-extent at the plane through the centre is 0.1 / cos 60°
        // (the 0.1 m face cut obliquely), while z's 0.5 reaches further.
        let (s, c) = 60f64.to_radians().sin_cos();
        let rx = [1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c];
        let Some(Cut::Polygon(p)) = box_cut([0.0, 0.0, 0.0], rx, [0.3, 0.1, 0.5], 0.0) else {
            panic!("a cut")
        };
        let ymax = p.iter().map(|v| v[1]).fold(f64::NEG_INFINITY, f64::max);
        assert!((ymax - 0.1 / c).abs() < 1e-12, "{p:?}");
    }

    #[test]
    fn cells_are_occupied_where_a_cut_overlaps_them_with_area() {
        let disc = Cut::Disc([0.0, 0.0], 0.12);
        assert!(disc.overlaps(0.0, 0.0, 0.1));
        assert!(disc.overlaps(0.1, 0.0, 0.1)); // 0.1 m from the centre: inside the radius
        assert!(!disc.overlaps(0.1, 0.1, 0.1)); // a corner 0.141 m away
        let square = hull(vec![[0.0, 0.0], [0.2, 0.0], [0.2, 0.2], [0.0, 0.2]]).unwrap();
        let square = Cut::Polygon(square);
        assert!(square.overlaps(0.1, 0.1, 0.1));
        assert!(!square.overlaps(0.2, 0.0, 0.1)); // sharing an edge only
        assert!(!square.overlaps(-0.1, -0.1, 0.1)); // sharing a corner only
    }
}
