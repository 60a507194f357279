//! The planar lidar: ray-cast truth → [`LaserScan`] with seeded range noise and dropouts.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::msg::LaserScan;
use crate::scenario;
use crate::truth::BeamTruth;

/// A neighbouring beam's surface this much nearer or farther is a depth discontinuity, where
/// mixed pixels happen (`lidar.mixed_pixels`), m.
pub const MIXED_PIXEL_GAP: f64 = 0.1;

pub struct Lidar {
    cfg: scenario::Lidar,
    angle_min: f64,
    angle_increment: f64,
    bearings: Vec<f64>,
    rng: ChaCha8Rng,
}

impl Lidar {
    pub fn new(cfg: &scenario::Lidar, rng: ChaCha8Rng) -> Self {
        let fov = cfg.fov_deg.to_radians();
        let n = cfg.beams as usize;
        // A full circle has no repeated beam at +π; a partial fan includes both edges.
        let full = (cfg.fov_deg - 360.0).abs() < 1e-9;
        let angle_increment = if full {
            fov / n as f64
        } else {
            fov / (n - 1) as f64
        };
        let angle_min = -fov / 2.0;
        let bearings = (0..n)
            .map(|i| angle_min + i as f64 * angle_increment)
            .collect();
        Self {
            cfg: cfg.clone(),
            angle_min,
            angle_increment,
            bearings,
            rng,
        }
    }

    /// Beam bearings in the lidar frame, rad: where the simulator must cast.
    pub fn bearings(&self) -> &[f64] {
        &self.bearings
    }

    /// Maximum range, m: the ray-cast cut-off.
    pub fn max_range(&self) -> f64 {
        self.cfg.max_range
    }

    /// Whether the beams are spread over the scan period (`lidar.skew`).
    pub fn rotating(&self) -> bool {
        self.cfg.skew
    }

    /// The time from one beam to the next, ns (as f64): the scan period over the beams for a
    /// rotating lidar, 0 for an instant one.
    pub fn beam_interval_ns(&self) -> f64 {
        if self.cfg.skew {
            1e9 / (self.cfg.rate * self.bearings.len() as f64)
        } else {
            0.0
        }
    }

    /// Turns one ray per beam into a scan whose first beam was cast at `stamp_ns`.
    pub fn read(&mut self, stamp_ns: u64, hits: &[BeamTruth]) -> LaserScan {
        debug_assert_eq!(hits.len(), self.bearings.len());
        let (min, max) = (self.cfg.min_range, self.cfg.max_range);
        let n_beams = hits.len();
        let ranges = (0..n_beams)
            .map(|i| {
                let hit = &hits[i];
                // Every draw happens for every beam, so the noise sequence does not depend on
                // what the beams hit (the mixed-pixel draws only when they are on).
                let n: f64 = self.rng.sample(StandardNormal);
                let lost = self.rng.random::<f64>() < self.cfg.dropout_probability;
                let mixed = (self.cfg.mixed_pixels > 0.0).then(|| {
                    let (p, u): (f64, f64) = (self.rng.random(), self.rng.random());
                    (p < self.cfg.mixed_pixels, u)
                });
                if !hit.distance.is_finite() {
                    return f64::INFINITY;
                }
                if lost {
                    return f64::NAN;
                }
                let mut d = hit.distance;
                if let Some((true, u)) = mixed {
                    // The neighbour across a depth discontinuity, if any (the nearer side's
                    // first): the spot falls partly on its surface.
                    let neighbours = [(i + n_beams - 1) % n_beams, (i + 1) % n_beams];
                    if let Some(other) = neighbours
                        .iter()
                        .map(|&j| hits[j].distance)
                        .filter(|o| o.is_finite() && (o - d).abs() > MIXED_PIXEL_GAP)
                        .min_by(|a, b| (a - d).abs().total_cmp(&(b - d).abs()))
                    {
                        d += u * (other - d);
                    }
                }
                let r = d + self.cfg.range_sigma(d) * n;
                if r < min || r > max { f64::INFINITY } else { r }
            })
            .collect();
        LaserScan {
            stamp_ns,
            angle_min: self.angle_min,
            angle_increment: self.angle_increment,
            range_min: min,
            range_max: max,
            ranges,
            time_increment: self.beam_interval_ns() * 1e-9,
            scan_time: 1.0 / self.cfg.rate,
            angles: None,
        }
    }
}
