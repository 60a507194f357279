//! EKF SLAM: the filter ([`ekf`]), the feature models ([`point`], [`line`]) and data
//! association.
//!
//! The estimator sees only messages ([`crate::msg`]): odometry increments to predict with, and
//! observations of features to associate, update with and grow the map from.

pub mod ekf;
pub mod line;
pub mod point;

use nalgebra::{Matrix2, Matrix3, Vector2};
use statrs::distribution::{ChiSquared, ContinuousCDF};

use crate::geometry::{Pose2, wrap_angle};
use crate::msg::{LineScan, OdometryDelta, PointScan};
use crate::scenario::{self, Correspondence, SlamMode};
pub use ekf::{Ekf, Feature, FeatureKind, Initialization, Innovation, NewFeature};

/// What became of one observation. `feature` is the feature's uid ([`Feature::uid`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// Associated with the feature and used in an update with this NIS.
    Updated { feature: u64, nis: f64 },
    /// Associated with a feature not yet confirmed (`min_observations`): counted, not used.
    Counted { feature: u64 },
    /// Started a new feature.
    New { feature: u64 },
    /// Points: between the association gate and the new-feature gate, or lost a contest for a
    /// feature to a closer observation of the same scan. Localization: matched no map line.
    /// Dropped.
    Ambiguous,
}

impl Outcome {
    /// The uid of the feature the observation went to, if any.
    pub fn feature(&self) -> Option<u64> {
        match *self {
            Outcome::Updated { feature, .. }
            | Outcome::Counted { feature }
            | Outcome::New { feature } => Some(feature),
            Outcome::Ambiguous => None,
        }
    }
}

/// A known line of the true map, for EKF localization.
#[derive(Debug, Clone, PartialEq)]
pub struct MapLine {
    /// `(ρ, φ)` in the world frame.
    pub line: Vector2<f64>,
    pub label: Option<String>,
    /// Span along the line, for display.
    pub extent: [f64; 2],
}

/// The SLAM front and back end together: association policy around an [`Ekf`].
#[derive(Debug, Clone)]
pub struct Slam {
    ekf: Ekf,
    cfg: scenario::Slam,
    /// χ²₂ quantile at `association_confidence`: accept the nearest point below this.
    gate_accept: f64,
    /// χ²₂ quantile at `new_feature_confidence`: start a new point above this.
    gate_new: f64,
    /// The line gate on D².
    line_gate: f64,
    /// Above this D² an unmatched line is new; between the gates it is dropped.
    line_new_gate: f64,
    /// Uids of unconfirmed features dropped since the last [`Self::take_removed`].
    removed: Vec<u64>,
    /// `(fused, into)` uid pairs since the last [`Self::take_fused`].
    fused: Vec<(u64, u64)>,
    /// Per observation of the last `observe_*` call: D² to the feature it was associated with,
    /// or to the nearest one when it was not.
    last_d2: Vec<Option<f64>>,
}

impl Slam {
    /// A filter at `start`, known exactly (the map's frame is the start's frame).
    pub fn new(start: Pose2, cfg: &scenario::Slam) -> Self {
        let chi2 = ChiSquared::new(2.0).expect("2 degrees of freedom is a valid χ²");
        Self {
            ekf: Ekf::new(start, Matrix3::zeros()),
            gate_accept: chi2.inverse_cdf(cfg.association_confidence),
            gate_new: chi2.inverse_cdf(cfg.new_feature_confidence),
            line_gate: cfg.line_gate.d2(),
            line_new_gate: cfg.line_new_gate.unwrap_or(cfg.line_gate).d2(),
            cfg: cfg.clone(),
            removed: Vec::new(),
            fused: Vec::new(),
            last_d2: Vec::new(),
        }
    }

    /// EKF localization: the same filter with the map fixed to `map` (zero covariance, never
    /// grown).
    pub fn localization(start: Pose2, cfg: &scenario::Slam, map: &[MapLine]) -> Self {
        let mut slam = Self::new(start, cfg);
        slam.cfg.mode = SlamMode::Localization;
        for l in map {
            let i = slam.ekf.augment(
                NewFeature {
                    kind: FeatureKind::Line,
                    label: l.label.clone(),
                    value: l.line,
                    gx: nalgebra::Matrix2x3::zeros(),
                    gz: Matrix2::zeros(),
                    r: Matrix2::zeros(),
                },
                Initialization::Fixed,
            );
            slam.ekf.set_observations(i, u32::MAX);
            slam.ekf.touch(i, 0, Some(l.extent));
        }
        slam
    }

    pub fn ekf(&self) -> &Ekf {
        &self.ekf
    }

    pub fn pose(&self) -> Pose2 {
        self.ekf.pose()
    }

    pub fn predict(&mut self, delta: &OdometryDelta) {
        self.ekf.predict(delta);
    }

    /// The uids of unconfirmed features dropped since the last call.
    pub fn take_removed(&mut self) -> Vec<u64> {
        std::mem::take(&mut self.removed)
    }

    /// Per observation of the last `observe_points` / `observe_lines`: D² = νᵀS⁻¹ν at
    /// association time to the feature it went to, or to the nearest when it was dropped or
    /// started a new one (none: no feature to compare with).
    pub fn last_d2(&self) -> &[Option<f64>] {
        &self.last_d2
    }

    /// `(fused, into)` uid pairs of duplicate features fused since the last call.
    pub fn take_fused(&mut self) -> Vec<(u64, u64)> {
        std::mem::take(&mut self.fused)
    }

    /// Associates the marks of one scan against the estimate before it, updates with the
    /// matched ones (sequentially, each relinearized at the current estimate) and adds the new
    /// ones. One outcome per mark.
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

        let mut choice: Vec<Choice> = Vec::with_capacity(obs.len());
        self.last_d2.clear();
        for (k, (z, r)) in obs.iter().enumerate() {
            let c = match self.cfg.correspondence {
                Correspondence::Known => {
                    let id = scan.marks[k].id.as_deref();
                    match self.ekf.features().iter().position(|f| {
                        f.kind == FeatureKind::Point && id.is_some() && f.label.as_deref() == id
                    }) {
                        Some(i) => {
                            let inn = self.linearize(i, &scan.sensor, z, r);
                            self.last_d2.push(self.ekf.mahalanobis2(i, &inn));
                            Choice::Match(i, 0.0)
                        }
                        None => {
                            self.last_d2.push(None);
                            Choice::New
                        }
                    }
                }
                Correspondence::Unknown => {
                    let best = self.nearest(FeatureKind::Point, &scan.sensor, z, r);
                    self.last_d2.push(best.map(|b| b.1));
                    match best {
                        Some((i, d2)) if d2 < self.gate_accept => Choice::Match(i, d2),
                        Some((_, d2)) if d2 <= self.gate_new => Choice::Ambiguous,
                        _ => Choice::New,
                    }
                }
            };
            choice.push(c);
        }
        // One observation per mark per scan: the closest keeps it.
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
        // Indices are stable until the first augmentation or removal, which come last.
        let uids: Vec<Option<u64>> = choice
            .iter()
            .map(|c| match *c {
                Choice::Match(i, _) => Some(self.ekf.features()[i].uid),
                _ => None,
            })
            .collect();
        let mut out = vec![Outcome::Ambiguous; obs.len()];
        for (k, (z, r)) in obs.iter().enumerate() {
            if let Some(uid) = uids[k] {
                out[k] = self.use_match(
                    uid,
                    &Obs {
                        kind: FeatureKind::Point,
                        stamp_ns: scan.stamp_ns,
                        sensor: &scan.sensor,
                        z: *z,
                        r: *r,
                        ends: None,
                    },
                );
            }
        }
        for (k, (z, r)) in obs.iter().enumerate() {
            if choice[k] == Choice::New {
                let label = match self.cfg.correspondence {
                    Correspondence::Known => scan.marks[k].id.clone(),
                    Correspondence::Unknown => None,
                };
                out[k] = self.add(
                    label,
                    &Obs {
                        kind: FeatureKind::Point,
                        stamp_ns: scan.stamp_ns,
                        sensor: &scan.sensor,
                        z: *z,
                        r: *r,
                        ends: None,
                    },
                );
            }
        }
        self.drop_unconfirmed(FeatureKind::Point, scan.stamp_ns);
        out
    }

    /// The lab's line step, one line at a time: the map line of least D² (`lineDist`) is
    /// associated when D² is under the gate, and the filter updated; an unmatched line becomes
    /// a new feature (SLAM) or is dropped (localization).
    pub fn observe_lines(&mut self, scan: &LineScan) -> Vec<Outcome> {
        self.last_d2.clear();
        let mut out = Vec::with_capacity(scan.lines.len());
        for l in &scan.lines {
            let z = Vector2::new(l.rho, l.alpha);
            let r = Matrix2::from_fn(|a, b| l.covariance[a][b]);
            let obs = Obs {
                kind: FeatureKind::Line,
                stamp_ns: scan.stamp_ns,
                sensor: &scan.sensor,
                z,
                r,
                ends: Some([l.start, l.end]),
            };
            let best = self.nearest(FeatureKind::Line, &scan.sensor, &z, &r);
            self.last_d2.push(best.map(|b| b.1));
            let o = match best {
                Some((i, d2)) if d2 < self.line_gate => {
                    let uid = self.ekf.features()[i].uid;
                    self.use_match(uid, &obs)
                }
                _ if self.cfg.mode == SlamMode::Localization => Outcome::Ambiguous,
                Some((_, d2)) if d2 <= self.line_new_gate => Outcome::Ambiguous,
                _ => self.add(None, &obs),
            };
            out.push(o);
        }
        self.fuse_duplicates(FeatureKind::Line, scan.stamp_ns);
        self.drop_unconfirmed(FeatureKind::Line, scan.stamp_ns);
        out
    }

    /// Fuses every pair of features of `kind`, one of them seen at `stamp_ns`, whose difference
    /// is inside the association gate: two estimates of one landmark, which would otherwise
    /// share its observations and double their weight. The older keeps its uid.
    fn fuse_duplicates(&mut self, kind: FeatureKind, stamp_ns: u64) {
        if self.cfg.mode == SlamMode::Localization {
            return;
        }
        let gate = match kind {
            FeatureKind::Point => self.gate_accept,
            FeatureKind::Line => self.line_gate,
        };
        loop {
            let fs = self.ekf.features();
            let pair = (0..fs.len())
                .filter(|&j| fs[j].kind == kind && fs[j].last_seen_ns == stamp_ns)
                .flat_map(|j| (0..fs.len()).map(move |i| (i, j)))
                .find(|&(i, j)| {
                    i != j
                        && fs[i].kind == kind
                        && self.ekf.feature_distance2(i, j).is_some_and(|d2| d2 < gate)
                });
            let Some((i, j)) = pair else { break };
            let (keep, gone) = if fs[i].uid < fs[j].uid {
                (i, j)
            } else {
                (j, i)
            };
            let (keep_uid, gone_uid) = (fs[keep].uid, fs[gone].uid);
            if !self.ekf.fuse(keep, gone) {
                break;
            }
            self.fused.push((gone_uid, keep_uid));
        }
    }

    fn min_observations(&self, kind: FeatureKind) -> u32 {
        match kind {
            FeatureKind::Point => self.cfg.min_observations,
            FeatureKind::Line => self.cfg.line_min_observations,
        }
    }

    /// Counts the association, and updates if the feature is confirmed.
    fn use_match(&mut self, uid: u64, o: &Obs) -> Outcome {
        let i = self.ekf.index_of(uid).expect("matched features exist");
        let seen = self.ekf.features()[i].observations;
        self.ekf.count_observation(i);
        let out = if seen >= self.min_observations(o.kind) {
            let inn = self.linearize(i, o.sensor, &o.z, &o.r);
            match self.ekf.update(i, &inn) {
                Some(nis) => Outcome::Updated { feature: uid, nis },
                None => Outcome::Ambiguous,
            }
        } else {
            Outcome::Counted { feature: uid }
        };
        let span = o.ends.map(|e| self.span(i, o.sensor, e));
        self.ekf.touch(i, o.stamp_ns, span);
        out
    }

    /// Augments the state with a new feature from the observation.
    fn add(&mut self, label: Option<String>, o: &Obs) -> Outcome {
        let (kind, sensor, z) = (o.kind, o.sensor, &o.z);
        let x = self.ekf.pose();
        let (value, gx, gz) = match kind {
            FeatureKind::Point => point::invert(&x, sensor, z),
            FeatureKind::Line => line::invert(&x, sensor, z),
        };
        let init = match self.cfg.initialization {
            scenario::InitializationMode::Jacobian => Initialization::Jacobian,
            scenario::InitializationMode::LargeVariance => {
                Initialization::LargeVariance(self.cfg.large_variance)
            }
        };
        let new = NewFeature {
            kind,
            label,
            value,
            gx,
            gz,
            r: o.r,
        };
        let i = self.ekf.augment(new, init);
        let span = o.ends.map(|e| self.span(i, sensor, e));
        self.ekf.touch(i, o.stamp_ns, span);
        Outcome::New {
            feature: self.ekf.features()[i].uid,
        }
    }

    /// Drops features of `kind` that never got confirmed and have not been seen for
    /// `unconfirmed_timeout`.
    fn drop_unconfirmed(&mut self, kind: FeatureKind, now_ns: u64) {
        let min = self.min_observations(kind);
        if min <= 1 {
            return;
        }
        let timeout = (self.cfg.unconfirmed_timeout * 1e9) as u64;
        while let Some(i) = self.ekf.features().iter().position(|f| {
            f.kind == kind
                && f.observations < min
                && now_ns.saturating_sub(f.last_seen_ns) > timeout
        }) {
            self.removed.push(self.ekf.features()[i].uid);
            self.ekf.remove(i);
        }
    }

    /// The feature of `kind` with the least D² to observation `z`, and that D².
    fn nearest(
        &self,
        kind: FeatureKind,
        sensor: &Pose2,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Option<(usize, f64)> {
        (0..self.ekf.features().len())
            .filter(|&i| self.ekf.features()[i].kind == kind)
            .filter_map(|i| {
                let inn = self.linearize(i, sensor, z, r);
                self.ekf.mahalanobis2(i, &inn).map(|d2| (i, d2))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// The linearized measurement `z` of feature `i` at the current estimate.
    fn linearize(
        &self,
        i: usize,
        sensor: &Pose2,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Innovation {
        let x = self.ekf.pose();
        let f = self.ekf.feature(i);
        match self.ekf.features()[i].kind {
            FeatureKind::Point => {
                let (h, hx, hm) = point::observe(&x, sensor, &f);
                Innovation {
                    nu: Vector2::new(z.x - h.x, wrap_angle(z.y - h.y)),
                    hx,
                    hm,
                    r: *r,
                }
            }
            FeatureKind::Line => {
                let (h, mut hx, mut hm) = line::observe(&x, sensor, &f);
                let (nu, flip) = line::innovation(z, &h);
                if flip {
                    hx.row_mut(0).neg_mut();
                    hm.row_mut(0).neg_mut();
                }
                Innovation { nu, hx, hm, r: *r }
            }
        }
    }

    /// Where an observed segment's end points fall along line feature `i`, from the current
    /// pose estimate.
    fn span(&self, i: usize, sensor: &Pose2, ends: [[f64; 2]; 2]) -> [f64; 2] {
        let s = self.ekf.pose().oplus(sensor);
        let phi = self.ekf.feature(i).y;
        let dir = [-phi.sin(), phi.cos()];
        ends.map(|e| {
            let w = s.transform_point(e);
            w[0] * dir[0] + w[1] * dir[1]
        })
    }
}

/// One observation as the association steps use it.
struct Obs<'a> {
    kind: FeatureKind,
    stamp_ns: u64,
    sensor: &'a Pose2,
    z: Vector2<f64>,
    r: Matrix2<f64>,
    /// Lines: the segment's end points in the sensor frame.
    ends: Option<[[f64; 2]; 2]>,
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
