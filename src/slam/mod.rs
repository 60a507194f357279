//! EKF SLAM: the filter ([`ekf`]), the feature models ([`point`]) and data association.
//!
//! The estimator sees only messages ([`crate::msg`]): odometry increments to predict with, and
//! observations of features to associate, update with and grow the map from.

pub mod ekf;
pub mod point;

use nalgebra::{Matrix2, Matrix3, Vector2};
use statrs::distribution::{ChiSquared, ContinuousCDF};

use crate::geometry::Pose2;
use crate::msg::{OdometryDelta, PointScan};
use crate::scenario::{self, Correspondence};
pub use ekf::{Ekf, Feature, FeatureKind, Initialization, Innovation, NewFeature};

/// What became of one observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Associated with feature `feature` and used in an update with this NIS.
    Updated { feature: usize, nis: f64 },
    /// Associated with a feature that has not yet been seen `min_observations` times: counted,
    /// not used.
    Counted { feature: usize },
    /// Started a new feature.
    New { feature: usize },
    /// Between the association gate and the new-feature gate, or lost a contest for a feature
    /// to a closer observation of the same scan: dropped.
    Ambiguous,
}

impl Outcome {
    /// The feature the observation went to, if any.
    pub fn feature(&self) -> Option<usize> {
        match *self {
            Outcome::Updated { feature, .. }
            | Outcome::Counted { feature }
            | Outcome::New { feature } => Some(feature),
            Outcome::Ambiguous => None,
        }
    }
}

/// The SLAM front and back end together: association policy around an [`Ekf`].
#[derive(Debug, Clone)]
pub struct Slam {
    ekf: Ekf,
    cfg: scenario::Slam,
    /// χ²₂ quantile at `association_confidence`: accept the nearest feature below this.
    gate_accept: f64,
    /// χ²₂ quantile at `new_feature_confidence`: start a new feature above this.
    gate_new: f64,
}

impl Slam {
    /// A filter at `start`, known exactly (the map's frame is the start's frame).
    pub fn new(start: Pose2, cfg: &scenario::Slam) -> Self {
        let chi2 = ChiSquared::new(2.0).expect("2 degrees of freedom is a valid χ²");
        Self {
            ekf: Ekf::new(start, Matrix3::zeros()),
            gate_accept: chi2.inverse_cdf(cfg.association_confidence),
            gate_new: chi2.inverse_cdf(cfg.new_feature_confidence),
            cfg: cfg.clone(),
        }
    }

    pub fn ekf(&self) -> &Ekf {
        &self.ekf
    }

    pub fn pose(&self) -> Pose2 {
        self.ekf.pose()
    }

    /// The association gates (accept below, new above), squared Mahalanobis distances.
    pub fn gates(&self) -> (f64, f64) {
        (self.gate_accept, self.gate_new)
    }

    pub fn predict(&mut self, delta: &OdometryDelta) {
        self.ekf.predict(delta);
    }

    /// Associates the marks of one scan, updates with the matched ones (sequentially, each
    /// relinearized at the current estimate) and adds the new ones. One outcome per mark.
    pub fn observe_points(&mut self, scan: &PointScan) -> Vec<Outcome> {
        let obs: Vec<(Vector2<f64>, Matrix2<f64>)> = scan
            .marks
            .iter()
            .map(|m| {
                (
                    Vector2::new(m.range, m.bearing),
                    Matrix2::from_fn(|r, c| m.covariance[r][c]),
                )
            })
            .collect();

        // Association against the estimate before this scan's updates.
        let mut choice: Vec<Choice> = Vec::with_capacity(obs.len());
        for (k, (z, r)) in obs.iter().enumerate() {
            let c = match self.cfg.correspondence {
                Correspondence::Known => {
                    let id = scan.marks[k].id.as_deref();
                    match self.ekf.features().iter().position(|f| {
                        f.kind == FeatureKind::Point && id.is_some() && f.label.as_deref() == id
                    }) {
                        Some(i) => Choice::Match(i, 0.0),
                        None => Choice::New,
                    }
                }
                Correspondence::Unknown => {
                    let best = (0..self.ekf.features().len())
                        .filter(|&i| self.ekf.features()[i].kind == FeatureKind::Point)
                        .filter_map(|i| {
                            let inn = self.point_innovation(i, &scan.sensor, z, r);
                            self.ekf.mahalanobis2(i, &inn).map(|d2| (i, d2))
                        })
                        .min_by(|a, b| a.1.total_cmp(&b.1));
                    match best {
                        Some((i, d2)) if d2 < self.gate_accept => Choice::Match(i, d2),
                        Some((_, d2)) if d2 <= self.gate_new => Choice::Ambiguous,
                        _ => Choice::New,
                    }
                }
            };
            choice.push(c);
        }
        // One observation per feature per scan: the closest keeps it.
        for a in 0..choice.len() {
            for b in 0..choice.len() {
                if let (Choice::Match(fa, da), Choice::Match(fb, db)) = (choice[a], choice[b])
                    && a != b
                    && fa == fb
                    && (db < da || (db == da && b < a))
                {
                    choice[a] = Choice::Ambiguous;
                }
            }
        }

        let mut out = vec![Outcome::Ambiguous; obs.len()];
        for (k, (z, r)) in obs.iter().enumerate() {
            if let Choice::Match(i, _) = choice[k] {
                let seen = self.ekf.features()[i].observations;
                self.ekf.count_observation(i);
                out[k] = if seen >= self.cfg.min_observations {
                    let inn = self.point_innovation(i, &scan.sensor, z, r);
                    match self.ekf.update(i, &inn) {
                        Some(nis) => Outcome::Updated { feature: i, nis },
                        None => Outcome::Ambiguous,
                    }
                } else {
                    Outcome::Counted { feature: i }
                };
            }
        }
        for (k, (z, r)) in obs.iter().enumerate() {
            if choice[k] == Choice::New {
                let (m, gx, gz) = point::invert(&self.ekf.pose(), &scan.sensor, z);
                let init = match self.cfg.initialization {
                    scenario::InitializationMode::Jacobian => Initialization::Jacobian,
                    scenario::InitializationMode::LargeVariance => {
                        Initialization::LargeVariance(self.cfg.large_variance)
                    }
                };
                let label = match self.cfg.correspondence {
                    Correspondence::Known => scan.marks[k].id.clone(),
                    Correspondence::Unknown => None,
                };
                let new = NewFeature {
                    kind: FeatureKind::Point,
                    label,
                    value: m,
                    gx,
                    gz,
                    r: *r,
                };
                let i = self.ekf.augment(new, init);
                out[k] = Outcome::New { feature: i };
            }
        }
        out
    }

    /// The linearized range/bearing measurement `z` of point feature `i`.
    fn point_innovation(
        &self,
        i: usize,
        sensor: &Pose2,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Innovation {
        let (h, hx, hm) = point::observe(&self.ekf.pose(), sensor, &self.ekf.feature(i));
        Innovation {
            nu: Vector2::new(z.x - h.x, crate::geometry::wrap_angle(z.y - h.y)),
            hx,
            hm,
            r: *r,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Choice {
    Match(usize, f64),
    New,
    Ambiguous,
}

/// The 1-σ semi-major axis of a 2×2 covariance: √ of its largest eigenvalue.
pub fn sigma_major(c: &Matrix2<f64>) -> f64 {
    let (a, b, d) = (c[(0, 0)], 0.5 * (c[(0, 1)] + c[(1, 0)]), c[(1, 1)]);
    let mid = 0.5 * (a + d);
    let rad = (0.25 * (a - d).powi(2) + b * b).sqrt();
    (mid + rad).max(0.0).sqrt()
}
