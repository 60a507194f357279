//! Mark (pole) detection: clusters of lidar returns of about a pole's size → range and bearing
//! of each pole's centre, with a covariance.
//!
//! A cluster is a run of returns, in beam order, each within `cluster_gap` of the previous one
//! (a single dropout inside a run does not split it). A cluster no wider than `max_width` is a
//! pole if the beams beside it return from further away (a pole stands in front of its
//! background) and its returns fit a circle of the pole's radius to within `max_fit_residual`
//! (plus twice the range noise); its centre is the least-squares fit of a circle of the known `radius` to its points
//! (Gauss–Newton on Σ(|pᵢ − c| − radius)²), and the fit's covariance `σ² (JᵀJ)⁻¹`, turned to
//! range/bearing and floored by `range_std`, `bearing_std`, is the observation's.
//!
//! Poles of varied radius (`radius_max` set: tree trunks) fit the radius too: Gauss–Newton on
//! Σ(|pᵢ − c| − r)² over (c, r), r kept in [`radius`, `radius_max`], the centre's covariance
//! the (c, c) block of `σ² (JᵀJ)⁻¹` of the three-parameter fit (so it carries the radius'
//! uncertainty); clusters of fewer than 4 returns fit the mid radius, and their range variance
//! gets the radius' spread, `(radius_max − radius)² / 12`.
//!
//! Poles whose radii spread about `radius` (`radius_std` set, the fit's radius kept fixed):
//! each detection also carries its range gain, how far the fitted centre moves per m of the
//! pole's radius (`msg::RadiusGain`), for the SLAM to keep each pole's radius offset in its
//! state.

use nalgebra::{Matrix2, Vector2};

use super::{clusters, point};
use crate::geometry::arr2;
use crate::msg::{LaserScan, PointObs};
use crate::scenario;

/// A pole found in one scan.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Range and bearing of the centre in the sensor frame, with covariance; `id` is unset.
    pub obs: PointObs,
    /// The beams of the cluster.
    pub beams: Vec<usize>,
}

pub struct MarkDetector {
    cfg: scenario::Marks,
    /// The lidar, whose range noise (the datasheet figure, at the mark's range) the fit's
    /// covariance scales with.
    lidar: scenario::Lidar,
}

impl MarkDetector {
    pub fn new(cfg: &scenario::Marks, lidar: &scenario::Lidar) -> Self {
        Self {
            cfg: cfg.clone(),
            lidar: lidar.clone(),
        }
    }

    pub fn detect(&self, scan: &LaserScan) -> Vec<Detection> {
        let n = scan.ranges.len();
        let point = |i: usize| point(scan, i);
        clusters(scan, self.cfg.cluster_gap)
            .into_iter()
            .filter_map(|beams| {
                let pts: Vec<Vector2<f64>> = beams.iter().map(|&i| point(i)).collect();
                let width = (pts[0] - pts[pts.len() - 1]).norm();
                if width > self.cfg.max_width || pts.len() < self.cfg.min_points as usize {
                    return None;
                }
                // A pole stands in front of what is beside it: the beams just outside the
                // cluster return from further away, or not at all (a wall's end does not).
                let nearest = pts.iter().map(|p| p.norm()).fold(f64::INFINITY, f64::min);
                let beside = |i: usize| {
                    let r = scan.ranges[i];
                    r.is_nan() || r > nearest + self.cfg.cluster_gap
                };
                let (first, last) = (beams[0], beams[beams.len() - 1]);
                if !beside((first + n - 1) % n) || !beside((last + 1) % n) {
                    return None;
                }
                let (obs, radius) = self.fit(&pts, scan.angle_increment)?;
                // And its returns lie on a circle of the pole's radius.
                let c = Vector2::new(obs.range * obs.bearing.cos(), obs.range * obs.bearing.sin());
                let rms = (pts
                    .iter()
                    .map(|p| ((p - c).norm() - radius).powi(2))
                    .sum::<f64>()
                    / pts.len() as f64)
                    .sqrt();
                if rms > 2.0 * self.lidar.range_sigma(obs.range) + self.cfg.max_fit_residual {
                    return None;
                }
                (obs.range <= self.cfg.max_range).then_some(Detection { obs, beams })
            })
            .collect()
    }

    /// Fits a circle of the known radius to `pts` (sensor frame), each point's range noise
    /// weighted by how much it moves the point off the circle: a residual `|pᵢ − c| − radius`
    /// changes with the range by `|jᵢ · uᵢ|`, `jᵢ` the circle's normal and `uᵢ` the beam,
    /// kept above `min_incidence` (grazing beams would otherwise get unbounded weight).
    fn fit(&self, pts: &[Vector2<f64>], increment: f64) -> Option<(PointObs, f64)> {
        let (lo, hi) = (
            self.cfg.radius,
            self.cfg.radius_max.unwrap_or(self.cfg.radius),
        );
        let free = hi > lo && pts.len() >= 4;
        let mut radius = 0.5 * (lo + hi);
        let radius_var = (hi - lo).powi(2) / 12.0;
        let mean = pts.iter().sum::<Vector2<f64>>() / pts.len() as f64;
        let sigma2 = self.lidar.range_sigma(mean.norm()).powi(2);
        // Start behind the returns' mean, seen from the sensor.
        let mut c = mean + radius * mean.normalize();
        // Jᵀ W J with W in units of 1/σ² (σ applied below); over (c, r) when the radius is
        // free, of which the (c, c) block's inverse is the centre's.
        let mut jtwj = Matrix2::zeros();
        // Σ wᵢ jᵢ at the last iterate: with JᵀWJ, how the centre moves with the radius.
        let mut wj = Vector2::zeros();
        if pts.len() >= 2 {
            for _ in 0..10 {
                let mut a = nalgebra::Matrix3::zeros();
                let mut b = nalgebra::Vector3::zeros();
                for p in pts {
                    let d = c - p;
                    let dist = d.norm();
                    if dist < 1e-9 {
                        continue;
                    }
                    let j = d / dist; // ∂|p − c|/∂c
                    let cos = j.dot(&p.normalize()).abs().max(self.cfg.min_incidence);
                    let w = 1.0 / (cos * cos);
                    let jj = nalgebra::Vector3::new(j.x, j.y, -1.0); // ∂(|p − c| − r)/∂(c, r)
                    a += w * jj * jj.transpose();
                    b += w * jj * (dist - radius);
                }
                let step = if free {
                    // The radius' prior, uniform over [lo, hi] taken as a Gaussian of its
                    // mean and variance (in units of the range noise, as `a` and `b`).
                    let prior = sigma2 / radius_var;
                    a[(2, 2)] += prior;
                    b.z += prior * (radius - 0.5 * (lo + hi));
                    let Some(inv) = a.try_inverse() else { break };
                    jtwj = inv
                        .fixed_view::<2, 2>(0, 0)
                        .into_owned()
                        .try_inverse()
                        .unwrap_or_else(Matrix2::zeros);
                    inv * b
                } else {
                    jtwj = a.fixed_view::<2, 2>(0, 0).into_owned();
                    wj = -a.fixed_view::<2, 1>(0, 2).into_owned();
                    let Some(inv) = jtwj.try_inverse() else { break };
                    let s = inv * b.fixed_rows::<2>(0);
                    nalgebra::Vector3::new(s.x, s.y, 0.0)
                };
                c -= step.fixed_rows::<2>(0);
                radius = (radius - step.z).clamp(lo, hi);
                if step.norm() < 1e-9 {
                    break;
                }
            }
        }
        let jtj = jtwj;
        let range = c.norm();
        if !range.is_finite() || range < radius {
            return None;
        }
        let bearing = c.y.atan2(c.x);
        // The fit's covariance in the sensor's Cartesian frame, turned to (range, bearing).
        let polar = Matrix2::new(
            c.x / range,
            c.y / range,
            -c.y / (range * range),
            c.x / (range * range),
        );
        let fit_cov = match jtj.try_inverse() {
            Some(inv) if pts.len() >= 3 => polar * (sigma2 * inv) * polar.transpose(),
            // Too few points to fit both directions: the range is one return's, the bearing
            // is known to a beam's width.
            _ => Matrix2::new(
                sigma2 / pts.len() as f64,
                0.0,
                0.0,
                increment * increment / 12.0,
            ),
        };
        // Too few returns to fit a varied radius: the mid radius was assumed, and the centre's
        // range carries the radius' own spread (uniform over [lo, hi]).
        let radius_var = if free { 0.0 } else { radius_var };
        let cov = fit_cov
            + Matrix2::new(
                self.cfg.range_std.powi(2) + radius_var,
                0.0,
                0.0,
                self.cfg.bearing_std.powi(2),
            );
        let cov = 0.5 * (cov + cov.transpose());
        // The fixed-radius fit's centre solves Σ wᵢ jᵢ (|pᵢ − c| − r) = 0, so ∂c/∂r =
        // (JᵀWJ)⁻¹ Σ wᵢ jᵢ: about the beam's direction, times the mean 1/|cos| of the
        // incidences (too few returns to fit both directions: straight along the ray). Its
        // range part is the gain; its bearing part is left at 0: on noisy returns a pole's
        // radius moves the bearing by which beams hit it, not by a derivative (measured in
        // the tests below: no mean shift, and the derivative follows it poorly), so that part
        // is noise, which the fit's covariance carries, not a bias of the pole.
        let radius_gain = self.cfg.radius_std.filter(|_| !free).map(|prior_std| {
            let dc = match jtj.try_inverse() {
                Some(inv) if pts.len() >= 3 => inv * wj,
                _ => c / range,
            };
            crate::msg::RadiusGain {
                gain: [(polar * dc).x, 0.0],
                prior_std,
            }
        });
        Some((
            PointObs {
                range,
                bearing,
                covariance: arr2(&cov),
                id: None,
                shared: None,
                radius_gain,
            },
            radius,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::wrap_angle;
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};

    /// NIS of the detected centre against the true one, over `n` scans of one pole of radius
    /// `radius` at a random range in [1, 2.5] m and bearing, seen by 360 beams with 1 cm of
    /// range noise (exact ray–circle hits), with the fit's weights kept above `min_incidence`.
    /// Returns the fraction of NIS above χ²₂'s 99.9% quantile and the mean NIS.
    fn fit_nis(radius: f64, min_incidence: f64, n: usize) -> (f64, f64) {
        let cfg = scenario::Marks {
            radius,
            min_incidence,
            bearing_std: 1e-6,
            range_std: 1e-6,
            ..Default::default()
        };
        let lidar = scenario::Lidar {
            range_noise_std: 0.01,
            dropout_probability: 0.0,
            ..Default::default()
        };
        let detector = MarkDetector::new(&cfg, &lidar);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 0.01).unwrap();
        let (mut tail, mut sum, mut count) = (0usize, 0.0, 0usize);
        for _ in 0..n {
            let (r, b) = (rng.random_range(1.0..2.5), rng.random_range(-3.0..3.0));
            let c = Vector2::new(r * f64::cos(b), r * f64::sin(b));
            let mut scan = pole_scan(c, radius);
            for x in scan.ranges.iter_mut().filter(|x| x.is_finite()) {
                *x += noise.sample(&mut rng);
            }
            for d in detector.detect(&scan) {
                let e = Vector2::new(
                    d.obs.range - r,
                    crate::geometry::wrap_angle(d.obs.bearing - b),
                );
                let cov = Matrix2::from_fn(|i, j| d.obs.covariance[i][j]);
                let nis = (e.transpose() * cov.try_inverse().unwrap() * e)[(0, 0)];
                tail += usize::from(nis > 13.816);
                sum += nis;
                count += 1;
            }
        }
        (tail as f64 / count as f64, sum / count as f64)
    }

    /// A noise-free scan (360 beams) of one pole of `radius` with its centre at `c`.
    fn pole_scan(c: Vector2<f64>, radius: f64) -> LaserScan {
        let beams = 360;
        let inc = std::f64::consts::TAU / beams as f64;
        let ranges = (0..beams)
            .map(|i| {
                let u = Vector2::new(f64::cos(i as f64 * inc), f64::sin(i as f64 * inc));
                let along = u.dot(&c);
                let off2 = c.norm_squared() - along * along;
                if off2 < radius * radius && along > 0.0 {
                    along - (radius * radius - off2).sqrt()
                } else {
                    f64::NAN
                }
            })
            .collect();
        LaserScan {
            stamp_ns: 0,
            angle_min: 0.0,
            angle_increment: inc,
            range_min: 0.05,
            range_max: 8.0,
            ranges,
            time_increment: 0.0,
            scan_time: 0.0,
            angles: None,
        }
    }

    /// A detection's (range, bearing) shift: as moved, as the radius gain predicts.
    type Shift = ([f64; 2], [f64; 2]);

    /// Range and bearing shifts of the detection when `n` poles of `radius` at 1–2.5 m (random
    /// bearing) are δ thicker, every beam with the same noise (σ `noise`) in both scans: for
    /// each pole (moved, predicted by the radius gain). Poles not detected in both are skipped.
    fn radius_shifts(radius: f64, delta: f64, noise: f64, n: usize) -> Vec<Shift> {
        let cfg = scenario::Marks {
            radius,
            radius_std: Some(0.003),
            max_range: 8.0,
            ..Default::default()
        };
        let lidar = scenario::Lidar {
            range_noise_std: noise.max(1e-3),
            ..Default::default()
        };
        let detector = MarkDetector::new(&cfg, &lidar);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let normal = Normal::new(0.0, noise.max(1e-12)).unwrap();
        let mut out = Vec::new();
        for _ in 0..n {
            let (r, b) = (rng.random_range(1.0..2.5), rng.random_range(-3.1..3.1));
            let c = Vector2::new(r * f64::cos(b), r * f64::sin(b));
            let e: Vec<f64> = (0..360)
                .map(|_| normal.sample(&mut rng) * f64::from(noise > 0.0))
                .collect();
            let at = |radius: f64| {
                let mut scan = pole_scan(c, radius);
                for (x, e) in scan.ranges.iter_mut().zip(&e) {
                    *x += e;
                }
                let d = detector.detect(&scan);
                assert!(d.len() <= 1);
                d.first().map(|d| d.obs.clone())
            };
            let (Some(base), Some(o)) = (at(radius), at(radius + delta)) else {
                continue;
            };
            let g = base.radius_gain.expect("radius_std set: a gain").gain;
            out.push((
                [o.range - base.range, wrap_angle(o.bearing - base.bearing)],
                [-g[0] * delta, -g[1] * delta],
            ));
        }
        out
    }

    #[test]
    fn the_radius_gain_predicts_how_a_thicker_pole_moves_its_detection() {
        // 10 cm poles 3 mm thicker, noise-free returns: the range moves by the gain's −κ δ,
        // κ 1.14–1.85 (the incidence weights: a mean 1/|cos|), so a radius error moves the
        // centre by more than itself and by how much depends on the view. Measured: mean
        // signed error of the predicted move −0.9% of it; which beams hit the pole changes
        // with its radius, so single poles can be far off (33 of 300 beyond 10%).
        let shifts = radius_shifts(0.1, 0.003, 0.0, 300);
        assert!(shifts.len() > 200, "{} poles detected", shifts.len());
        let kappa: Vec<f64> = shifts.iter().map(|(_, p)| -p[0] / 0.003).collect();
        let (lo, hi) = kappa
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &k| (l.min(k), h.max(k)));
        let bias: f64 = shifts.iter().map(|(m, p)| m[0] - p[0]).sum::<f64>()
            / shifts.iter().map(|(_, p)| p[0].abs()).sum::<f64>();
        let off = shifts
            .iter()
            .filter(|(m, p)| (m[0] - p[0]).abs() > 0.1 * p[0].abs())
            .count();
        eprintln!(
            "κ {lo:.3}–{hi:.3}, mean relative error {bias:+.4}, {off} of {} beyond 10%",
            shifts.len()
        );
        assert!(lo > 1.0 && hi < 3.0, "κ {lo}–{hi}");
        assert!(bias.abs() < 0.02, "mean relative range error {bias}");
        assert!(off * 5 < shifts.len(), "{off} of {} off", shifts.len());
        // With the lidar's 1 cm of noise on 8 cm poles (two_rows): the gain still predicts the
        // mean range shift, and the bearing has no mean shift, only jitter: rms 1.3 mrad for
        // 3 mm, so the gain's bearing part is 0 (a derivative at noisy returns followed the
        // jitter with a correlation of 0.2, and in the closed loop of two_rows it took the ATE
        // from 0.026 m to 0.107 m).
        let noisy = radius_shifts(0.08, 0.003, 0.01, 2000);
        let n = noisy.len() as f64;
        let mean = |f: &dyn Fn(&Shift) -> f64| noisy.iter().map(f).sum::<f64>() / n;
        let (moved_r, pred_r) = (mean(&|s| s.0[0]), mean(&|s| s.1[0]));
        let (moved_b, rms_b) = (mean(&|s| s.0[1]), mean(&|s| s.0[1] * s.0[1]).sqrt());
        eprintln!(
            "noisy: range moved {moved_r:.5} m, predicted {pred_r:.5}; bearing mean {moved_b:.2e}, rms {rms_b:.2e} rad"
        );
        assert!(n > 1500.0);
        assert!(
            (moved_r - pred_r).abs() < 0.03 * pred_r.abs(),
            "{moved_r} vs {pred_r}"
        );
        assert!(
            moved_b.abs() < 0.1 * rms_b,
            "bearing mean shift {moved_b} (rms {rms_b})"
        );
        assert!(noisy.iter().all(|s| s.1[1] == 0.0));
    }

    #[test]
    fn thin_poles_need_a_higher_incidence_floor_for_an_honest_fit_covariance() {
        // Measured (4000 scans each; no floors): 5 cm poles, min_incidence 0.3: 2.2% of the fits
        // beyond χ²₂'s 99.9% quantile (expected 0.1%), mean NIS 2.70; 0.5: 0.58%, 2.06; 0.6:
        // 0.23%, 1.85; 8 cm poles at the default 0.3: 0.73%, 2.12. The linear model's tail stays
        // heavier than χ²₂'s at any floor; 0.5 brings the thin poles' mean to 2.
        let (tail3, mean3) = fit_nis(0.05, 0.3, 4000);
        let (tail5, mean5) = fit_nis(0.05, 0.5, 4000);
        eprintln!("5 cm poles: 0.3: tail {tail3:.4}, mean {mean3:.3}; 0.5: {tail5:.4}, {mean5:.3}");
        assert!(
            tail3 > 0.01 && mean3 > 2.4,
            "the default floor on thin poles: tail {tail3}, mean {mean3}"
        );
        assert!(
            tail5 < 0.01 && tail5 * 3.0 < tail3,
            "0.5 should cut the tail: {tail5} vs {tail3}"
        );
        assert!(
            (1.9..=2.2).contains(&mean5),
            "0.5: mean NIS {mean5} not about 2"
        );
    }
}
