//! Line extraction: split-and-merge (iterative end-point fit) over a scan's returns, with a
//! total-least-squares refit of every segment and its (ρ, α) covariance.
//!
//! 1. The returns, in beam order, are cut into runs wherever two neighbours are further apart
//!    than `range_gap` (or more than one dropout apart).
//! 2. Each run is split recursively at the point furthest from the chord between its ends while
//!    that distance exceeds `split_distance`.
//! 3. Neighbouring segments of a run are merged while their joint fit stays within
//!    `split_distance` of every point.
//! 4. End points more than 2σ of the range noise (at least 1 cm) off their segment's fit are trimmed (returns from
//!    round a corner); segments with fewer than `min_points` returns or shorter than
//!    `min_length` are dropped; the rest are refitted by total least squares.
//!
//! The covariance is the first-order propagation of independent range noise σ on every return
//! through the total-least-squares fit, `C = σ² Σᵢ Jᵢ Jᵢᵀ`, `Jᵢ = ∂(ρ, α)/∂rᵢ` (Arras & Siegwart,
//! "Feature extraction and scene interpretation for map-based navigation and map building",
//! SPIE 1997, eq. 8–11; Pfister, Roumeliotis & Burdick, ICRA 2003). With `q = p − c` (c the
//! centroid), `n = (cos α, sin α)`, `t = (−sin α, cos α)`, `sᵢ = t·qᵢ`, `eᵢ = n·qᵢ`:
//!
//! ```text
//! ∂α/∂pᵢ = −(sᵢ n + eᵢ t)ᵀ / Σⱼ (sⱼ² − eⱼ²),   ∂ρ/∂pᵢ = nᵀ/N + (t·c) ∂α/∂pᵢ,   ∂pᵢ/∂rᵢ = uᵢ
//! ```
//!
//! (uᵢ the beam's direction), derived from the fit's optimality condition Σ eᵢ sᵢ = 0 by the
//! implicit function theorem.

use nalgebra::{Matrix2, Vector2};

use super::{clusters, point};
use crate::geometry::{arr2, normalize_line};
use crate::msg::{LaserScan, LineObs};
use crate::scenario;

/// A line found in one scan.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub obs: LineObs,
    /// The beams of the segment.
    pub beams: Vec<usize>,
}

pub struct LineExtractor {
    cfg: scenario::Lines,
    lidar: scenario::Lidar,
}

impl LineExtractor {
    pub fn new(cfg: &scenario::Lines, lidar: &scenario::Lidar) -> Self {
        Self {
            cfg: cfg.clone(),
            lidar: lidar.clone(),
        }
    }

    pub fn extract(&self, scan: &LaserScan) -> Vec<Segment> {
        let mut out = Vec::new();
        for run in clusters(scan, self.cfg.range_gap) {
            if run.len() < self.cfg.min_points as usize {
                continue;
            }
            let run_pts: Vec<Vector2<f64>> = run.iter().map(|&i| point(scan, i)).collect();
            let mut cuts = vec![0, run_pts.len()];
            self.split(&run_pts, 0, run_pts.len(), &mut cuts);
            cuts.sort_unstable();
            cuts.dedup();
            let mut segs: Vec<(usize, usize)> = cuts.windows(2).map(|w| (w[0], w[1])).collect();
            // Merge neighbours whose joint fit is still good.
            let mut k = 0;
            while k + 1 < segs.len() {
                let (a, _) = segs[k];
                let (_, b) = segs[k + 1];
                if max_residual(&run_pts[a..b]) <= self.cfg.split_distance {
                    segs[k] = (a, b);
                    segs.remove(k + 1);
                } else {
                    k += 1;
                }
            }
            for (a, b) in segs {
                let (a, b) = self.trim(&run_pts, a, b);
                let seg = &run_pts[a..b];
                if seg.len() < self.cfg.min_points as usize {
                    continue;
                }
                let Some(obs) = self.fit(seg) else { continue };
                let length = (Vector2::from(obs.end) - Vector2::from(obs.start)).norm();
                if length < self.cfg.min_length {
                    continue;
                }
                out.push(Segment {
                    obs,
                    beams: run[a..b].to_vec(),
                });
            }
        }
        out
    }

    /// Drops end points that sit off the segment's own fit by more than 2σ of the range noise
    /// (at least 1 cm): returns from the neighbouring wall round a corner, which the split
    /// threshold is too coarse to cut off.
    fn trim(&self, pts: &[Vector2<f64>], mut a: usize, mut b: usize) -> (usize, usize) {
        let limit = |p: &Vector2<f64>| (2.0 * self.lidar.range_sigma(p.norm())).max(0.01);
        while b - a > self.cfg.min_points as usize {
            let Some((alpha, rho, _)) = tls(&pts[a..b]) else {
                break;
            };
            let res = |p: &Vector2<f64>| (p.x * alpha.cos() + p.y * alpha.sin() - rho).abs();
            let (ra, rb) = (
                res(&pts[a]) / limit(&pts[a]),
                res(&pts[b - 1]) / limit(&pts[b - 1]),
            );
            if ra.max(rb) <= 1.0 {
                break;
            }
            if ra >= rb {
                a += 1;
            } else {
                b -= 1;
            }
        }
        (a, b)
    }

    /// Recursive iterative end-point fit over `pts[a..b]`, recording split indices in `cuts`.
    fn split(&self, pts: &[Vector2<f64>], a: usize, b: usize, cuts: &mut Vec<usize>) {
        if b - a < 3 {
            return;
        }
        let (p, q) = (pts[a], pts[b - 1]);
        let d = q - p;
        let len = d.norm();
        let (far, dist) = (a + 1..b - 1)
            .map(|k| {
                let r = pts[k] - p;
                let dist = if len < 1e-12 {
                    r.norm()
                } else {
                    (d.x * r.y - d.y * r.x).abs() / len
                };
                (k, dist)
            })
            .max_by(|x, y| x.1.total_cmp(&y.1))
            .expect("at least one interior point");
        if dist > self.cfg.split_distance {
            cuts.push(far);
            self.split(pts, a, far, cuts);
            self.split(pts, far, b, cuts);
        }
    }

    /// Total-least-squares fit of a segment with its first-order covariance.
    fn fit(&self, pts: &[Vector2<f64>]) -> Option<LineObs> {
        let (alpha, rho, c) = tls(pts)?;
        let nrm = Vector2::new(alpha.cos(), alpha.sin());
        let t = Vector2::new(-alpha.sin(), alpha.cos());
        let (mut sum_s2_e2, mut jac) = (0.0, Vec::with_capacity(pts.len()));
        for p in pts {
            let q = p - c;
            let (s, e) = (t.dot(&q), nrm.dot(&q));
            sum_s2_e2 += s * s - e * e;
            jac.push((s, e, *p));
        }
        if sum_s2_e2 <= 1e-12 {
            return None;
        }
        let npts = pts.len() as f64;
        let tc = t.dot(&c);
        let mut cov = Matrix2::zeros();
        for (s, e, p) in jac {
            let u = p.normalize();
            let dalpha_dp = -(s * nrm + e * t) / sum_s2_e2;
            let da = dalpha_dp.dot(&u);
            let dr = nrm.dot(&u) / npts + tc * da;
            let j = Vector2::new(dr, da);
            cov += self.lidar.range_sigma(p.norm()).powi(2) * j * j.transpose();
        }
        // A straight wall's residuals are the range noise seen along the normal: their
        // normalized sum of squares is χ²(N − 2). A segment bent round a corner or a door edge
        // fails the test (`residual_confidence`; 0 turns it off).
        if self.cfg.residual_confidence > 0.0 && pts.len() > 2 {
            let chi2: f64 = pts
                .iter()
                .map(|p| {
                    let sigma = self.lidar.range_sigma(p.norm()).max(1e-9);
                    let e = nrm.dot(p) - rho;
                    let along = nrm.dot(&p.normalize()).abs().max(0.05);
                    (e / (sigma * along)).powi(2)
                })
                .sum();
            use statrs::distribution::{ChiSquared, ContinuousCDF};
            let limit = ChiSquared::new((pts.len() - 2) as f64)
                .expect("positive degrees of freedom")
                .inverse_cdf(self.cfg.residual_confidence);
            if chi2 > limit {
                return None;
            }
        }
        let floor = Matrix2::new(
            self.cfg.rho_std.powi(2),
            0.0,
            0.0,
            self.cfg.alpha_std.powi(2),
        );
        let cov = cov + floor;
        // End points: the first and last returns projected on the line.
        let project = |p: &Vector2<f64>| p - (nrm.dot(p) - rho) * nrm;
        let (start, end) = (project(&pts[0]), project(&pts[pts.len() - 1]));
        Some(LineObs {
            rho,
            alpha,
            covariance: arr2(&cov),
            start: [start.x, start.y],
            end: [end.x, end.y],
            shared: None,
        })
    }
}

/// Total least squares: the normal direction α, the distance ρ ≥ 0 and the centroid.
fn tls(pts: &[Vector2<f64>]) -> Option<(f64, f64, Vector2<f64>)> {
    if pts.len() < 2 {
        return None;
    }
    let c = pts.iter().sum::<Vector2<f64>>() / pts.len() as f64;
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in pts {
        let q = p - c;
        sxx += q.x * q.x;
        syy += q.y * q.y;
        sxy += q.x * q.y;
    }
    // The normal is the direction of least spread: α = ½ atan2(−2 sxy, syy − sxx).
    let alpha = 0.5 * (-2.0 * sxy).atan2(syy - sxx);
    let rho = c.x * alpha.cos() + c.y * alpha.sin();
    let (rho, alpha, _) = normalize_line(rho, alpha);
    rho.is_finite().then_some((alpha, rho, c))
}

/// The largest distance of a point from the segment's total-least-squares line.
fn max_residual(pts: &[Vector2<f64>]) -> f64 {
    match tls(pts) {
        Some((alpha, rho, _)) => pts
            .iter()
            .map(|p| (p.x * alpha.cos() + p.y * alpha.sin() - rho).abs())
            .fold(0.0, f64::max),
        None => 0.0,
    }
}
