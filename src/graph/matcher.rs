//! The scan matcher: a scan's points against a local map of points, searched over a window
//! around a prior (the odometry's), as in Olson, "Real-time correlative scan matching" (ICRA
//! 2009), and refined below the search's lattice.
//!
//! 1. **The lookup table** ([`LocalMap`]): each cell of side `resolution` holds the
//!    log-likelihood of a return landing at its centre, `−min(d, d_max)² / (2 σ_s²)`, with d the
//!    distance to the nearest map point (Olson's rasterized cost, σ_s the search's blur, at least
//!    a cell), and that point's index.
//! 2. **The search** (Olson §III-B, the multi-resolution form): the candidate poses are the
//!    prior plus whole cells of translation (`±window`) at every heading step (the farthest
//!    point moves by under a cell between two). A coarse table holds, per cell, the maximum of
//!    the fine cells of the `coarse × coarse` block it starts, so a block of translations scores
//!    at most its coarse score; blocks are expanded best bound first and the search stops when
//!    no block can beat the best pose found (branch and bound: the optimum on the lattice,
//!    exactly). The prior's log density is added to each pose's score (≤ 0, so the bounds hold).
//! 3. **The refinement**: from the lattice's best pose, Gauss–Newton on the point-to-line
//!    residuals `e_i = n_iᵀ (R p_i + t − m_i)` (m_i the nearest map point, n_i its normal,
//!    within the gate) with the prior, to convergence.
//! 4. **The covariance**: the curvature of the response at its peak (Laplace): the scan's
//!    information `H = Σ J_iᵀ J_i / σ_i²`, with `σ_i² = σ² (n_iᵀ b_i)² + σ_m²` the residual's
//!    variance (the range noise σ along the beam's direction b_i, seen along the normal; the
//!    map points' own σ_m), and the posterior
//!    covariance `(H + P⁻¹)⁻¹` with the prior's `P`. Olson reads the covariance from the
//!    response's moments on the search lattice; a lattice of centimetres cannot hold a peak a
//!    millimetre wide (a 360-beam scan's), so the curvature is taken where the peak is. Along a
//!    direction the scan does not constrain (a corridor's axis), `H` is singular and the
//!    posterior keeps the prior's spread there.

use nalgebra::{Matrix3, Vector3};

use crate::geometry::{Pose2, wrap_angle};

/// How the matcher searches and weighs.
#[derive(Debug, Clone, PartialEq)]
pub struct MatchSettings {
    /// The lookup table's cell, m (default 0.03).
    pub resolution: f64,
    /// The search window's half-width in x and y, m (default 0.3).
    pub window: f64,
    /// The search window's half-width in heading, rad (default 0.15).
    pub window_theta: f64,
    /// The coarse table's block, cells (default 8).
    pub coarse: usize,
    /// A return's range noise σ, m.
    pub sigma: f64,
    /// The map points' own noise σ, m (default 0: an exact map).
    pub map_sigma: f64,
}

impl Default for MatchSettings {
    fn default() -> Self {
        Self {
            resolution: 0.03,
            window: 0.3,
            window_theta: 0.15,
            coarse: 8,
            sigma: 0.01,
            map_sigma: 0.0,
        }
    }
}

impl MatchSettings {
    /// The search's blur σ_s: the residual's σ, at least a cell.
    fn blur(&self) -> f64 {
        self.residual_sigma().max(self.resolution)
    }

    /// The point-to-line residual's σ at most (a beam along the normal).
    fn residual_sigma(&self) -> f64 {
        self.sigma.hypot(self.map_sigma)
    }

    /// The distance beyond which a return has no map point: 3 σ_s.
    fn gate(&self) -> f64 {
        3.0 * self.blur()
    }
}

/// A map of points with their normals, rasterized for the matcher: the lookup table of
/// log-likelihoods and nearest points, and its coarse maxima.
#[derive(Debug, Clone)]
pub struct LocalMap {
    points: Vec<[f64; 2]>,
    normals: Vec<[f64; 2]>,
    origin: [f64; 2],
    resolution: f64,
    width: usize,
    height: usize,
    /// Per cell: the log-likelihood at its centre (the floor where no point is within the gate).
    cost: Vec<f32>,
    /// Per cell: the nearest point within the gate, or `u32::MAX`.
    nearest: Vec<u32>,
    /// Per cell: the maximum of `cost` over the `coarse × coarse` block the cell starts.
    coarse_cost: Vec<f32>,
    coarse: usize,
    floor: f32,
}

impl LocalMap {
    /// The map of `points` (map frame, m) with their unit `normals`, rasterized for a search by
    /// `settings` of scans whose poses lie within `reach` m of the points' bounding box.
    pub fn new(points: Vec<[f64; 2]>, normals: Vec<[f64; 2]>, settings: &MatchSettings, reach: f64) -> Self {
        assert_eq!(points.len(), normals.len(), "a normal per point");
        let res = settings.resolution;
        let gate = settings.gate();
        let margin = reach + gate + res;
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in &points {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if points.is_empty() {
            (lo, hi) = ([0.0; 2], [0.0; 2]);
        }
        let origin = [
            (lo[0] - margin).div_euclid(res) * res,
            (lo[1] - margin).div_euclid(res) * res,
        ];
        let width = ((hi[0] + margin - origin[0]) / res).ceil() as usize + 1;
        let height = ((hi[1] + margin - origin[1]) / res).ceil() as usize + 1;
        let blur = settings.blur();
        let floor = (-(gate * gate) / (2.0 * blur * blur)) as f32;
        let mut best = vec![f64::INFINITY; width * height];
        let mut nearest = vec![u32::MAX; width * height];
        let reach_cells = (gate / res).ceil() as i64;
        for (k, p) in points.iter().enumerate() {
            let ci = ((p[0] - origin[0]) / res).floor() as i64;
            let cj = ((p[1] - origin[1]) / res).floor() as i64;
            for j in (cj - reach_cells).max(0)..=(cj + reach_cells).min(height as i64 - 1) {
                for i in (ci - reach_cells).max(0)..=(ci + reach_cells).min(width as i64 - 1) {
                    let cx = origin[0] + (i as f64 + 0.5) * res;
                    let cy = origin[1] + (j as f64 + 0.5) * res;
                    let d2 = (cx - p[0]).powi(2) + (cy - p[1]).powi(2);
                    let at = j as usize * width + i as usize;
                    if d2 < best[at] && d2 <= gate * gate {
                        best[at] = d2;
                        nearest[at] = k as u32;
                    }
                }
            }
        }
        let cost: Vec<f32> = best
            .iter()
            .map(|&d2| {
                if d2.is_finite() {
                    (-d2 / (2.0 * blur * blur)) as f32
                } else {
                    floor
                }
            })
            .collect();
        let coarse = settings.coarse.max(1);
        let coarse_cost = block_max(&cost, width, height, coarse, floor);
        Self {
            points,
            normals,
            origin,
            resolution: res,
            width,
            height,
            cost,
            nearest,
            coarse_cost,
            coarse,
            floor,
        }
    }

    /// The map's points.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.points
    }

    /// The cell holding `p`, if inside the table.
    fn cell(&self, p: [f64; 2]) -> Option<(i64, i64)> {
        let i = ((p[0] - self.origin[0]) / self.resolution).floor() as i64;
        let j = ((p[1] - self.origin[1]) / self.resolution).floor() as i64;
        (i >= 0 && j >= 0 && (i as usize) < self.width && (j as usize) < self.height).then_some((i, j))
    }

    /// The map point nearest `q`'s cell, if it lies within √`gate2` of `q`.
    fn nearest_within(&self, q: [f64; 2], gate2: f64) -> Option<usize> {
        let (i, j) = self.cell(q)?;
        let k = self.nearest[j as usize * self.width + i as usize];
        let m = *self.points.get(k as usize)?;
        ((q[0] - m[0]).powi(2) + (q[1] - m[1]).powi(2) <= gate2).then_some(k as usize)
    }

    fn at(&self, table: &[f32], i: i64, j: i64) -> f32 {
        if i < 0 || j < 0 || i as usize >= self.width || j as usize >= self.height {
            self.floor
        } else {
            table[j as usize * self.width + i as usize]
        }
    }
}

/// Per cell, the maximum of `cost` over the `c × c` block of cells it starts (cells past the
/// edge count as `floor`): a sliding maximum along the rows, then along the columns.
fn block_max(cost: &[f32], width: usize, height: usize, c: usize, floor: f32) -> Vec<f32> {
    // The maximum over `c` cells from each, along lines of `len` cells `step` apart.
    let slide = |src: &[f32], lines: usize, len: usize, at: &dyn Fn(usize, usize) -> usize| {
        let mut out = vec![floor; src.len()];
        for line in 0..lines {
            for k in 0..len {
                out[at(line, k)] = (k..(k + c).min(len))
                    .map(|a| src[at(line, a)])
                    .fold(floor, f32::max);
            }
        }
        out
    };
    let rows = slide(cost, height, width, &|j, i| j * width + i);
    slide(&rows, width, height, &|i, j| j * width + i)
}

/// A scan's returns as the matcher takes them: each point in the robot frame with the unit
/// direction of its beam.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Returns {
    /// The points, robot frame, m.
    pub points: Vec<[f64; 2]>,
    /// Each point's beam direction, robot frame.
    pub beams: Vec<[f64; 2]>,
}

impl Returns {
    /// The returns `points` in the frame of a sensor mounted at `mount` on the robot.
    pub fn from_sensor(points: &[[f64; 2]], mount: &Pose2) -> Self {
        let (s, c) = mount.theta.sin_cos();
        let mut out = Self::default();
        for p in points {
            let r = p[0].hypot(p[1]);
            if r <= 0.0 || !r.is_finite() {
                continue;
            }
            out.points.push(mount.transform_point(*p));
            let b = [p[0] / r, p[1] / r];
            out.beams.push([c * b[0] - s * b[1], s * b[0] + c * b[1]]);
        }
        out
    }
}

/// A scan matched: the pose, what the scan alone says of it, and the posterior with the prior.
#[derive(Debug, Clone, PartialEq)]
pub struct Match {
    /// The refined pose (map frame).
    pub pose: Pose2,
    /// The scan's information about the pose, `Σ J_iᵀ J_i / σ²` (x, y, θ; singular along what
    /// the scan does not constrain).
    pub information: Matrix3<f64>,
    /// The posterior covariance with the prior, `(information + P⁻¹)⁻¹`.
    pub covariance: Matrix3<f64>,
    /// The share of the scan's points with a map point within the gate at the pose.
    pub hits: f64,
    /// The best lattice pose's mean log-likelihood per point (the search's response).
    pub response: f64,
}

/// The prior's information, its covariance with a floor (1 µm², 1 µrad²) so that a noiseless
/// odometry increment still gives one.
fn prior_information(p: &Matrix3<f64>) -> Matrix3<f64> {
    let floored = p + Matrix3::from_diagonal(&Vector3::new(1e-12, 1e-12, 1e-12));
    floored
        .try_inverse()
        .unwrap_or_else(|| Matrix3::from_diagonal(&Vector3::new(1e12, 1e12, 1e12)))
}

/// Matches `returns` against `map`, around the prior pose `prior` with covariance `prior_cov`
/// (m, rad): the search, the refinement and the covariance of the module's doc. None without
/// returns.
pub fn match_scan(
    map: &LocalMap,
    returns: &Returns,
    prior: Pose2,
    prior_cov: &Matrix3<f64>,
    settings: &MatchSettings,
) -> Option<Match> {
    let points = &returns.points;
    if points.is_empty() {
        return None;
    }
    let info = prior_information(prior_cov);
    let (lattice, response) = search(map, points, prior, &info, settings);
    let (pose, information) = refine(map, returns, lattice, prior, &info, settings);
    let covariance = (information + info)
        .try_inverse()
        .unwrap_or_else(|| prior_cov.to_owned());
    let hits = hits(map, points, &pose, settings);
    Some(Match {
        pose,
        information,
        covariance,
        hits,
        response,
    })
}

/// The prior's log density (up to its constant) at offset `d` (x, y, θ) from its mean.
fn prior_term(info: &Matrix3<f64>, d: &Vector3<f64>) -> f64 {
    -0.5 * (d.transpose() * info * d)[(0, 0)]
}

/// The best pose on the search lattice and its mean log-likelihood per point: branch and bound
/// over blocks of `coarse × coarse` translations at every heading step.
fn search(
    map: &LocalMap,
    points: &[[f64; 2]],
    prior: Pose2,
    info: &Matrix3<f64>,
    settings: &MatchSettings,
) -> (Pose2, f64) {
    let res = map.resolution;
    let far = points
        .iter()
        .map(|p| p[0].hypot(p[1]))
        .fold(res, f64::max);
    let dtheta = (res / far).min(settings.window_theta.max(1e-9));
    let nt = (settings.window_theta / dtheta).floor() as i64;
    let n = (settings.window / res).round() as i64;
    let c = map.coarse as i64;
    // Per heading: the points' base cells (the prior's translation, this heading).
    let mut headings = Vec::with_capacity((2 * nt + 1) as usize);
    for k in -nt..=nt {
        let theta = prior.theta + k as f64 * dtheta;
        let (s, co) = theta.sin_cos();
        let cells: Vec<(i64, i64)> = points
            .iter()
            .map(|p| {
                let q = [prior.x + co * p[0] - s * p[1], prior.y + s * p[0] + co * p[1]];
                (
                    ((q[0] - map.origin[0]) / res).floor() as i64,
                    ((q[1] - map.origin[1]) / res).floor() as i64,
                )
            })
            .collect();
        headings.push((k, cells));
    }
    // Every block's bound.
    let mut blocks = Vec::new();
    for (h, (_, cells)) in headings.iter().enumerate() {
        let mut bx = -n;
        while bx <= n {
            let mut by = -n;
            while by <= n {
                let bound: f32 = cells
                    .iter()
                    .map(|&(i, j)| map.at(&map.coarse_cost, i + bx, j + by))
                    .sum();
                blocks.push((bound, h, bx, by));
                by += c;
            }
            bx += c;
        }
    }
    blocks.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut best = (f64::NEG_INFINITY, 0usize, 0i64, 0i64);
    for &(bound, h, bx, by) in &blocks {
        if f64::from(bound) <= best.0 {
            break;
        }
        let (k, cells) = &headings[h];
        for ix in bx..(bx + c).min(n + 1) {
            for iy in by..(by + c).min(n + 1) {
                let score: f32 = cells
                    .iter()
                    .map(|&(i, j)| map.at(&map.cost, i + ix, j + iy))
                    .sum();
                let d = Vector3::new(ix as f64 * res, iy as f64 * res, *k as f64 * dtheta);
                let total = f64::from(score) + prior_term(info, &d);
                if total > best.0 {
                    best = (total, h, ix, iy);
                }
            }
        }
    }
    let (_, h, ix, iy) = best;
    let k = headings[h].0;
    let pose = Pose2::new(
        prior.x + ix as f64 * res,
        prior.y + iy as f64 * res,
        wrap_angle(prior.theta + k as f64 * dtheta),
    );
    let score: f32 = headings[h]
        .1
        .iter()
        .map(|&(i, j)| map.at(&map.cost, i + ix, j + iy))
        .sum();
    (pose, f64::from(score) / points.len() as f64)
}

/// Gauss–Newton on the point-to-line residuals with the prior, from `start`: the pose and the
/// scan's information at it.
fn refine(
    map: &LocalMap,
    returns: &Returns,
    start: Pose2,
    prior: Pose2,
    info: &Matrix3<f64>,
    settings: &MatchSettings,
) -> (Pose2, Matrix3<f64>) {
    let (range2, map2) = (settings.sigma.powi(2), settings.map_sigma.powi(2));
    // A floor under the residual's variance, for beams that graze a wall: (σ/10)².
    let floor = range2 * 1e-2;
    let gate2 = settings.gate().powi(2);
    let mut pose = start;
    let mut information = Matrix3::zeros();
    for iteration in 0..20 {
        // The first steps start up to a cell off: returns within a cell of their line count.
        let loose = if iteration < 3 { map.resolution.powi(2) } else { 0.0 };
        let (s, c) = pose.theta.sin_cos();
        let mut h = Matrix3::zeros();
        let mut g = Vector3::zeros();
        for (p, b) in returns.points.iter().zip(&returns.beams) {
            let q = [pose.x + c * p[0] - s * p[1], pose.y + s * p[0] + c * p[1]];
            let Some(k) = map.nearest_within(q, gate2) else {
                continue;
            };
            let (m, nrm) = (map.points[k], map.normals[k]);
            let e = nrm[0] * (q[0] - m[0]) + nrm[1] * (q[1] - m[1]);
            let along = nrm[0] * (c * b[0] - s * b[1]) + nrm[1] * (s * b[0] + c * b[1]);
            let w = 1.0 / (range2 * along * along + map2 + floor);
            // A residual beyond 3.5 σ_i is a return on another wall than its map point's (near
            // a corner, where the nearest map point to the cell is on the other wall): left out.
            if e * e * w > OUTLIER2 && e * e > loose {
                continue;
            }
            // d q / d θ = R' p.
            let dq = [-s * p[0] - c * p[1], c * p[0] - s * p[1]];
            let jac = Vector3::new(nrm[0], nrm[1], nrm[0] * dq[0] + nrm[1] * dq[1]);
            h += jac * jac.transpose() * w;
            g += jac * (e * w);
        }
        information = h;
        let d = Vector3::new(
            pose.x - prior.x,
            pose.y - prior.y,
            wrap_angle(pose.theta - prior.theta),
        );
        let total_h = h + info;
        let total_g = g + info * d;
        let Some(step) = total_h.try_inverse().map(|inv| -(inv * total_g)) else {
            break;
        };
        pose = Pose2::new(pose.x + step[0], pose.y + step[1], wrap_angle(pose.theta + step[2]));
        if loose == 0.0 && step[0].abs() < 1e-7 && step[1].abs() < 1e-7 && step[2].abs() < 1e-8 {
            break;
        }
    }
    (pose, information)
}

/// The square of the normalized residual beyond which a return is left out of the refinement:
/// 3.5 σ (a true return is beyond it once in 2 000).
const OUTLIER2: f64 = 3.5 * 3.5;

/// The share of `points` with a map point within the gate at `pose`.
fn hits(map: &LocalMap, points: &[[f64; 2]], pose: &Pose2, settings: &MatchSettings) -> f64 {
    let gate2 = settings.gate().powi(2);
    let found = points
        .iter()
        .filter(|p| map.nearest_within(pose.transform_point(**p), gate2).is_some())
        .count();
    found as f64 / points.len() as f64
}
