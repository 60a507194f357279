//! EKF SLAM: the filter ([`ekf`]), the feature models ([`point`], [`line`](mod@line)) and data
//! association.
//!
//! The estimator sees only messages ([`crate::msg`]) and its own [`Params`]: odometry
//! increments to predict with, and observations of features to associate, update with and grow
//! the map from. Correspondence is known exactly when an observation carries an id.

pub mod batch;
pub mod ekf;
pub mod jcbb;
pub mod line;
pub mod point;

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use crate::geometry::{Pose2, line_coordinate, mat2, wrap_angle};
use crate::msg::{LineScan, OdometryDelta, Outcome, PointScan};
pub use ekf::{
    Ekf, Feature, FeatureKind, Initialization, Innovation, Linearization, NewFeature, UpdateError,
};

/// How one kind of feature is associated and confirmed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gates {
    /// The nearest feature is associated when its D² = νᵀS⁻¹ν is below this.
    pub accept: f64,
    /// An unmatched observation starts a new feature only when its least D² is above this;
    /// between the two it is dropped as ambiguous (equal to `accept`: every unmatched
    /// observation is new, the lab's rule).
    pub new: f64,
    /// Observations (the first sighting included) a feature needs before it takes part in
    /// updates (the lab's min_observations; 0 and 1 both mean at once).
    pub min_observations: u32,
}

/// The estimator's settings, in its own terms (built from a scenario's `[slam]` table at the
/// edge, in `estimator.rs`).
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub points: Gates,
    pub lines: Gates,
    /// How a new feature's covariance is initialized.
    pub initialization: Initialization,
    /// Features not yet confirmed that go unseen this long are dropped, ns.
    pub unconfirmed_timeout_ns: u64,
    /// Where the Jacobians are evaluated.
    pub linearization: Linearization,
    /// How marks without ids are associated.
    pub association: Association,
    /// How a scan's accepted observations update the filter.
    pub update: Update,
    /// Identified marks whose D² is above this are dropped as outliers (None: all are used).
    pub identified_gate: Option<f64>,
    /// Two point features whose difference's D² is under this are fused (None: the points'
    /// association gate).
    pub duplicate_gate: Option<f64>,
    /// Iterations of a scan's batch update (1: the EKF; more: the iterated EKF, see
    /// `Slam::run_batch`) and of JCBB's joint test ([`jcbb::joint_d2_iterated`]).
    pub iterations: u32,
}

/// A scan's deferred updates: (the observation's place in the scan, feature index, its
/// linearization, the measurement and the sensor's mounting, for relinearization).
type Pending = Vec<(usize, usize, Innovation, Vector2<f64>, Pose2)>;

/// How the accepted observations of one scan update the filter.
///
/// Association decides per observation in both; in [`Update::Batch`] every decision is taken
/// against the state before the scan's update, then all of them go into one
/// [`Ekf::update_batch`] (stacked H, one pass over P), and new features are added after it.
/// The two differ only through relinearization: the sequential update evaluates each
/// observation's Jacobians (and, for lines, its association) at the state the previous
/// observations of the scan left; for linear models they are equal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Update {
    /// One update per scan (default).
    #[default]
    Batch,
    /// One update per observation, in the scan's order (the lecture's and the lab's loop).
    Sequential,
}

/// How observations without ids are paired with features.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Association {
    /// Each observation with its individually nearest feature under the gates (the lab's rule).
    #[default]
    NearestNeighbour,
    /// Joint compatibility branch and bound over a scan's marks ([`jcbb`]); lines stay nearest
    /// neighbour.
    Jcbb,
}

impl Params {
    /// The gates of one kind of feature.
    pub fn gates(&self, kind: FeatureKind) -> &Gates {
        match kind {
            FeatureKind::Point => &self.points,
            FeatureKind::Line => &self.lines,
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
    params: Params,
    /// EKF localization: the map is fixed, never grown.
    localization: bool,
    /// Uids of unconfirmed features dropped since the last [`Self::take_removed`].
    removed: Vec<u64>,
    /// `(fused, into)` uid pairs since the last [`Self::take_fused`].
    fused: Vec<(u64, u64)>,
    /// Per observation of the last `observe_*` call: D² to the feature it was associated with,
    /// or to the nearest one when it was not.
    last_d2: Vec<Option<f64>>,
    /// JCBB's search nodes so far.
    jcbb_nodes: std::cell::Cell<u64>,
    /// [`Linearization::Ideal`]: the true marks by label (simulation only).
    true_marks: std::collections::BTreeMap<String, Vector2<f64>>,
    /// New features not made because the state would have outgrown [`MAX_STATE`].
    refused_for_size: u64,
}

pub use crate::msg::limits::MAX_STATE;

impl Slam {
    /// A filter at `start`, known exactly (the map's frame is the start's frame).
    pub fn new(start: Pose2, params: Params) -> Self {
        let mut ekf = Ekf::new(start, Matrix3::zeros());
        ekf.set_linearization(params.linearization);
        Self {
            ekf,
            params,
            localization: false,
            removed: Vec::new(),
            fused: Vec::new(),
            last_d2: Vec::new(),
            jcbb_nodes: std::cell::Cell::new(0),
            true_marks: Default::default(),
            refused_for_size: 0,
        }
    }

    /// EKF localization: the same filter with the map fixed to `map` (zero covariance, never
    /// grown).
    pub fn localization(start: Pose2, params: Params, map: &[MapLine]) -> Self {
        let mut slam = Self::new(start, params);
        slam.localization = true;
        for l in map {
            let i = slam.ekf.augment(
                NewFeature {
                    kind: FeatureKind::Line,
                    label: l.label.clone(),
                    value: l.line,
                    gx: nalgebra::Matrix2x3::zeros(),
                    gz: Matrix2::zeros(),
                    r: Matrix2::zeros(),
                    radius: None,
                },
                Initialization::Fixed,
            );
            slam.ekf.set_observations(i, u32::MAX);
            slam.ekf.touch(i, 0, Some(l.extent));
        }
        slam
    }

    /// New features refused so far because the state would have outgrown [`MAX_STATE`].
    pub fn refused_for_size(&self) -> u64 {
        self.refused_for_size
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    /// True if feature `i` has been seen often enough to take part in updates.
    pub fn confirmed(&self, i: usize) -> bool {
        let f = &self.ekf.features()[i];
        f.observations >= self.params.gates(f.kind).min_observations.max(1)
    }

    pub fn ekf(&self) -> &Ekf {
        &self.ekf
    }

    pub fn pose(&self) -> Pose2 {
        self.ekf.pose()
    }

    /// [`Linearization::Ideal`] (simulation only): the true pose at the end of the next
    /// prediction, and the true marks by label; the Jacobians are evaluated there.
    pub fn set_truth(
        &mut self,
        pose: Pose2,
        marks: impl IntoIterator<Item = (String, Vector2<f64>)>,
    ) {
        self.ekf.set_true_pose(pose);
        self.true_marks.extend(marks);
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
            .map(|m| (Vector2::new(m.range, m.bearing), mat2(&m.covariance)))
            .collect();

        let mut choice: Vec<Choice> = Vec::with_capacity(obs.len());
        self.last_d2.clear();
        let gates = self.params.points;
        // (JCBB's joint test does not model radius offsets: marks that carry them are
        // associated by nearest neighbour; scenarios refuse the pair.)
        let joint = (self.params.association == Association::Jcbb
            && scan
                .marks
                .iter()
                .all(|m| m.id.is_none() && m.radius_gain.is_none()))
        .then(|| self.jcbb_points(scan, &obs));
        for (k, (z, r)) in obs.iter().enumerate() {
            let c = match scan.marks[k].id.as_deref() {
                Some(id) => {
                    match self.ekf.features().iter().position(|f| {
                        f.kind == FeatureKind::Point && f.label.as_deref() == Some(id)
                    }) {
                        Some(i) => {
                            let inn = self.linearize(i, &scan.sensor, z, r);
                            let d2 = self.ekf.mahalanobis2(i, &inn);
                            self.last_d2.push(d2);
                            match (self.params.identified_gate, d2) {
                                // An outlier: a wrong id or a gross error.
                                (Some(g), Some(d2)) if d2 > g => Choice::Ambiguous,
                                _ => Choice::Match(i, 0.0),
                            }
                        }
                        // A second sighting of a new id in one scan: one observation per mark
                        // per scan, as for mapped marks (the first starts the feature).
                        None if scan.marks[..k].iter().any(|m| m.id.as_deref() == Some(id)) => {
                            self.last_d2.push(None);
                            Choice::Ambiguous
                        }
                        None => {
                            self.last_d2.push(None);
                            Choice::New
                        }
                    }
                }
                None => {
                    let best = self.nearest(
                        FeatureKind::Point,
                        &scan.sensor,
                        z,
                        r,
                        gain(scan.marks[k].radius_gain),
                    );
                    match (&joint, best) {
                        (Some(h), _) if h.pairs[k].is_some() => {
                            let i = h.pairs[k].expect("checked");
                            let inn = self.linearize(i, &scan.sensor, z, r);
                            let d2 = self.ekf.mahalanobis2(i, &inn).unwrap_or(0.0);
                            self.last_d2.push(Some(d2));
                            Choice::Match(i, d2)
                        }
                        // Compatible alone but not with the rest of the scan: dropped.
                        (Some(_), Some((_, d2))) if d2 <= gates.new => {
                            self.last_d2.push(Some(d2));
                            Choice::Ambiguous
                        }
                        (Some(_), _) => {
                            self.last_d2.push(best.map(|b| b.1));
                            Choice::New
                        }
                        (None, _) => {
                            self.last_d2.push(best.map(|b| b.1));
                            match best {
                                Some((i, d2)) if d2 < gates.accept => Choice::Match(i, d2),
                                Some((_, d2)) if d2 <= gates.new => Choice::Ambiguous,
                                _ => Choice::New,
                            }
                        }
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
        let mut out = vec![Outcome::Dropped; obs.len()];
        let batched = self.params.update == Update::Batch;
        let mut pending = Vec::new();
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
                        shared: scan.marks[k].shared,
                        gain: scan.marks[k].radius_gain,
                    },
                    batched.then_some((&mut pending, k)),
                );
            }
        }
        self.run_batch(&pending, &mut out);
        for (k, (z, r)) in obs.iter().enumerate() {
            if choice[k] == Choice::New {
                out[k] = self.add(
                    scan.marks[k].id.clone(),
                    &Obs {
                        kind: FeatureKind::Point,
                        stamp_ns: scan.stamp_ns,
                        sensor: &scan.sensor,
                        z: *z,
                        r: *r,
                        ends: None,
                        shared: scan.marks[k].shared,
                        gain: scan.marks[k].radius_gain,
                    },
                );
            }
        }
        // Unidentified marks: a mark mapped twice (a sighting beyond the new-feature gate of
        // its own feature) is fused as lines are.
        if scan.marks.iter().all(|m| m.id.is_none()) {
            self.fuse_duplicates(FeatureKind::Point, scan.stamp_ns);
        }
        self.drop_unconfirmed(FeatureKind::Point, scan.stamp_ns);
        out
    }

    /// The lab's line step, one line at a time: the map line of least D² (`lineDist`) is
    /// associated when D² is under the gate, and the filter updated; an unmatched line becomes
    /// a new feature (SLAM) or is dropped (localization).
    pub fn observe_lines(&mut self, scan: &LineScan) -> Vec<Outcome> {
        self.last_d2.clear();
        let batched = self.params.update == Update::Batch;
        let mut pending = Vec::new();
        let mut new = Vec::new();
        let mut out = Vec::with_capacity(scan.lines.len());
        for (slot, l) in scan.lines.iter().enumerate() {
            let z = Vector2::new(l.rho, l.alpha);
            let r = mat2(&l.covariance);
            let obs = Obs {
                kind: FeatureKind::Line,
                stamp_ns: scan.stamp_ns,
                sensor: &scan.sensor,
                z,
                r,
                ends: Some([l.start, l.end]),
                shared: l.shared,
                gain: None,
            };
            let best = self.nearest(FeatureKind::Line, &scan.sensor, &z, &r, None);
            self.last_d2.push(best.map(|b| b.1));
            let gates = self.params.lines;
            let o = match best {
                Some((i, d2)) if d2 < gates.accept => {
                    let uid = self.ekf.features()[i].uid;
                    self.use_match(uid, &obs, batched.then_some((&mut pending, slot)))
                }
                _ if self.localization => Outcome::Dropped,
                Some((_, d2)) if d2 <= gates.new => Outcome::Dropped,
                // Added after the batch, so that feature indices stay put until then.
                _ if batched => {
                    new.push((slot, obs));
                    Outcome::Dropped
                }
                _ => self.add(None, &obs),
            };
            out.push(o);
        }
        self.run_batch(&pending, &mut out);
        for (slot, obs) in new {
            out[slot] = self.add(None, &obs);
        }
        self.fuse_duplicates(FeatureKind::Line, scan.stamp_ns);
        self.drop_unconfirmed(FeatureKind::Line, scan.stamp_ns);
        out
    }

    /// Fuses every pair of features of `kind`, one of them seen at `stamp_ns`, whose difference
    /// is inside the association gate (points: [`Params::duplicate_gate`]): two estimates of
    /// one landmark, which would otherwise share its observations and double their weight. The
    /// older keeps its uid.
    fn fuse_duplicates(&mut self, kind: FeatureKind, stamp_ns: u64) {
        if self.localization {
            return;
        }
        let gate = match kind {
            FeatureKind::Point => self.params.duplicate_gate,
            FeatureKind::Line => None,
        }
        .unwrap_or(self.params.gates(kind).accept);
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

    /// Counts the association, and updates if the feature is confirmed; with `batch`, the
    /// update is deferred: its linearization joins `batch` (with `slot`, the observation's place
    /// in the scan) and the outcome says `Updated` with a NaN NIS until [`Self::run_batch`].
    fn use_match(&mut self, uid: u64, o: &Obs, batch: Option<(&mut Pending, usize)>) -> Outcome {
        let i = self.ekf.index_of(uid).expect("matched features exist");
        let seen = self.ekf.features()[i].observations;
        self.ekf.count_observation(i);
        let out = if seen >= self.params.gates(o.kind).min_observations {
            let inn = Innovation {
                shared: o.shared,
                ..self.linearize_with(i, o.sensor, &o.z, &o.r, gain(o.gain))
            };
            match batch {
                Some((pending, slot)) => {
                    pending.push((slot, i, inn, o.z, *o.sensor));
                    Outcome::Updated {
                        feature: uid,
                        nis: f64::NAN,
                    }
                }
                None => match self.ekf.update(i, &inn) {
                    Ok(nis) => Outcome::Updated { feature: uid, nis },
                    Err(UpdateError::NotPositiveDefinite { .. }) => {
                        Outcome::Rejected { feature: uid }
                    }
                },
            }
        } else {
            Outcome::Counted { feature: uid }
        };
        let span = o.ends.map(|e| self.span(i, o.sensor, e));
        self.ekf.touch(i, o.stamp_ns, span);
        out
    }

    /// The scan's deferred updates in one [`Ekf::update_batch`], their NIS written into `out`;
    /// if S is not positive definite, nothing changes and all of them are `Rejected`.
    ///
    /// With [`Params::iterations`] = N > 1, the iterated EKF (Bell & Cathey, "The iterated
    /// Kalman filter update as a Gauss–Newton method", IEEE T-AC 38(2), 1993): from the
    /// prediction x₀, P₀, each iterate relinearizes every measurement at xᵢ and steps
    ///
    /// ```text
    /// xᵢ₊₁ = x₀ + Kᵢ (z − h(xᵢ) − Hᵢ (x₀ − xᵢ)),   Kᵢ = P₀ Hᵢᵀ (Hᵢ P₀ Hᵢᵀ + R)⁻¹
    /// ```
    ///
    /// (Gauss–Newton on ‖x − x₀‖²_P₀ + ‖z − h(x)‖²_R), and the last one is the update, with
    /// P ← P₀ − Kₙ Hₙ P₀ at its Jacobians. N = 1 is the EKF. It stops early once an iterate
    /// moves the pose by less than 1e-9 (m, rad). Association is not revisited; JCBB's joint
    /// test, before it, is taken the same way ([`jcbb::joint_d2_iterated`]).
    fn run_batch(&mut self, pending: &Pending, out: &mut [Outcome]) {
        if pending.is_empty() {
            return;
        }
        let first: Vec<(usize, Innovation)> =
            pending.iter().map(|&(_, i, inn, ..)| (i, inn)).collect();
        let obs = if self.params.iterations > 1 {
            self.iterate(pending, first)
        } else {
            first
        };
        match self.ekf.update_batch(&obs) {
            Ok(nis) => {
                for (&(slot, ..), v) in pending.iter().zip(nis) {
                    if let Outcome::Updated { nis, .. } = &mut out[slot] {
                        *nis = v;
                    }
                }
            }
            Err(UpdateError::NotPositiveDefinite { .. }) => {
                for &(slot, ..) in pending {
                    if let Outcome::Updated { feature, .. } = out[slot] {
                        out[slot] = Outcome::Rejected { feature };
                    }
                }
            }
        }
    }

    /// The iterated EKF's iterates (see [`Self::run_batch`]): the measurements linearized at
    /// the last iterate, their innovations shifted to x₀, for the final update from x₀. Stops
    /// at the first iterate whose S is not positive definite (the update then reports it).
    fn iterate(
        &mut self,
        pending: &Pending,
        first: Vec<(usize, Innovation)>,
    ) -> Vec<(usize, Innovation)> {
        let x0 = self.ekf.state().clone();
        let mut obs = first;
        for _ in 1..self.params.iterations {
            let Ok(dx) = self.ekf.batch_increment(&obs) else {
                break;
            };
            let mut xi = &x0 + &dx;
            xi[2] = wrap_angle(xi[2]);
            let moved = {
                let st = self.ekf.state();
                let d = Vector3::new(xi[0] - st[0], xi[1] - st[1], wrap_angle(xi[2] - st[2]));
                d.amax()
            };
            self.ekf.set_state(xi);
            obs = pending
                .iter()
                .map(|&(_, i, inn, z, sensor)| {
                    let mut at = Innovation {
                        shared: inn.shared,
                        ..self.linearize_with(i, &sensor, &z, &inn.r, Some(-inn.hd))
                    };
                    // z − h(xᵢ) − Hᵢ (x₀ − xᵢ): the innovation of the step from x₀.
                    let st = self.ekf.state();
                    let f = &self.ekf.features()[i];
                    let j = f.index;
                    let dp = Vector3::new(st[0] - x0[0], st[1] - x0[1], wrap_angle(st[2] - x0[2]));
                    let dm = Vector2::new(st[j] - x0[j], st[j + 1] - x0[j + 1]);
                    at.nu += at.hx * dp + at.hm * dm;
                    if f.radius {
                        at.nu += at.hd * (st[j + 2] - x0[j + 2]);
                    }
                    at.nu.y = wrap_angle(at.nu.y);
                    (i, at)
                })
                .collect();
            if moved < 1e-9 {
                break;
            }
        }
        self.ekf.set_state(x0);
        obs
    }

    /// Augments the state with a new feature from the observation; drops the observation
    /// instead (counted, [`Self::refused_for_size`]) when the state would outgrow
    /// [`MAX_STATE`].
    fn add(&mut self, label: Option<String>, o: &Obs) -> Outcome {
        let d = 2 + usize::from(o.gain.is_some() && o.kind == FeatureKind::Point);
        if self.ekf.state().len() + d > MAX_STATE {
            self.refused_for_size += 1;
            return Outcome::Dropped;
        }
        let (kind, sensor, z) = (o.kind, o.sensor, &o.z);
        let x = self.ekf.pose();
        let (value, mut gx, mut gz) = match kind {
            FeatureKind::Point => point::invert(&x, sensor, z),
            FeatureKind::Line => line::invert(&x, sensor, z),
        };
        // Ideal: the true mark, where it is known, is the feature's linearization point.
        let truth = match (self.ekf.linearization(), &label) {
            (Linearization::Ideal, Some(l)) if kind == FeatureKind::Point => {
                self.true_marks.get(l).copied()
            }
            _ => None,
        };
        if truth.is_some() {
            gz = point::invert(&self.ekf.propagated_pose(), sensor, z).2;
        }
        if self.ekf.linearization() != Linearization::Standard {
            // The pose Jacobian at the propagated position p, so that Gx N_R(p) = N_m(m): the
            // new feature enters with the unobservable directions the rest of the state has.
            let p = self.ekf.propagated_pose();
            let value = truth.unwrap_or(value);
            gx = match kind {
                FeatureKind::Point => {
                    nalgebra::Matrix2x3::new(1.0, 0.0, -(value.y - p.y), 0.0, 1.0, value.x - p.x)
                }
                FeatureKind::Line => {
                    let (sp, cp) = value.y.sin_cos();
                    nalgebra::Matrix2x3::new(cp, sp, p.y * cp - p.x * sp, 0.0, 0.0, 1.0)
                }
            };
        }
        let new = NewFeature {
            kind,
            label,
            value,
            gx,
            gz,
            r: o.r,
            radius: o
                .gain
                .filter(|_| kind == FeatureKind::Point)
                .map(|g| (Vector2::from(g.gain), g.prior_std * g.prior_std)),
        };
        let i = self.ekf.augment(new, self.params.initialization);
        if let Some(m) = truth {
            self.ekf.set_first(i, m);
        }
        let span = o.ends.map(|e| self.span(i, sensor, e));
        self.ekf.touch(i, o.stamp_ns, span);
        Outcome::New {
            feature: self.ekf.features()[i].uid,
        }
    }

    /// Drops features of `kind` that never got confirmed and have not been seen for
    /// `unconfirmed_timeout`.
    fn drop_unconfirmed(&mut self, kind: FeatureKind, now_ns: u64) {
        let min = self.params.gates(kind).min_observations;
        if min <= 1 {
            return;
        }
        let timeout = self.params.unconfirmed_timeout_ns;
        while let Some(i) = self.ekf.features().iter().position(|f| {
            f.kind == kind
                && f.observations < min
                && now_ns.saturating_sub(f.last_seen_ns) > timeout
        }) {
            self.removed.push(self.ekf.features()[i].uid);
            self.ekf.remove(i);
        }
    }

    /// JCBB over a scan's marks: every point feature individually inside the new-feature gate
    /// (not only the accept gate) is a candidate, and the joint test, at the accept gate's
    /// probability, decides: a pose error common to the scan's pairings can put each of them
    /// beyond the individual 99% gate while the set passes χ²(2k) at 99% (README "JCBB"). With
    /// [`Params::iterations`] N > 1 the joint test is taken at each set's own estimate after up
    /// to N relinearizations ([`jcbb::joint_d2_iterated`]), as the iterated update is.
    fn jcbb_points(
        &self,
        scan: &PointScan,
        obs: &[(Vector2<f64>, Matrix2<f64>)],
    ) -> jcbb::Hypothesis {
        let (accept, new) = (self.params.points.accept, self.params.points.new);
        let candidates: Vec<Vec<jcbb::Candidate>> = obs
            .iter()
            .enumerate()
            .map(|(k, (z, r))| {
                let mut c: Vec<(f64, jcbb::Candidate)> = (0..self.ekf.features().len())
                    .filter(|&i| self.ekf.features()[i].kind == FeatureKind::Point)
                    .filter_map(|i| {
                        let inn = self.linearize(i, &scan.sensor, z, r);
                        let d2 = self.ekf.mahalanobis2(i, &inn)?;
                        (d2 < new).then_some((
                            d2,
                            jcbb::Candidate {
                                obs: k,
                                feature: i,
                                inn,
                                z: *z,
                            },
                        ))
                    })
                    .collect();
                // Nearest first: the search finds good sets early and cuts more.
                c.sort_by(|a, b| a.0.total_cmp(&b.0));
                c.into_iter().map(|(_, c)| c).collect()
            })
            .collect();
        use statrs::distribution::{ChiSquared, ContinuousCDF};
        let p = ChiSquared::new(2.0).expect("2 dof").cdf(accept);
        // With the iterated EKF, the joint test is relinearized as the update is.
        let test = jcbb::JointTest {
            iterations: self.params.iterations as usize,
            sensor: scan.sensor,
        };
        let h = jcbb::associate(&self.ekf, &candidates, p, &test);
        self.jcbb_nodes.set(self.jcbb_nodes.get() + h.nodes as u64);
        h
    }

    /// Search nodes JCBB has visited so far (its cost).
    pub fn jcbb_nodes(&self) -> u64 {
        self.jcbb_nodes.get()
    }

    /// The feature of `kind` with the least D² to observation `z`, and that D².
    fn nearest(
        &self,
        kind: FeatureKind,
        sensor: &Pose2,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
        gain: Option<Vector2<f64>>,
    ) -> Option<(usize, f64)> {
        (0..self.ekf.features().len())
            .filter(|&i| self.ekf.features()[i].kind == kind)
            .filter_map(|i| {
                let inn = self.linearize_with(i, sensor, z, r, gain);
                self.ekf.mahalanobis2(i, &inn).map(|d2| (i, d2))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// The linearized measurement `z` of feature `i`: the innovation at the current estimate,
    /// the Jacobians where the filter's [`Linearization`] puts them.
    pub fn linearize(
        &self,
        i: usize,
        sensor: &Pose2,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
    ) -> Innovation {
        self.linearize_with(i, sensor, z, r, None)
    }

    /// [`Self::linearize`] for a detection whose (range, bearing) moves by `gain` per m of
    /// the pole's radius (`∂z/∂r`, [`crate::msg::RadiusGain`]): for a feature with a radius
    /// offset δ ([`crate::slam::ekf::Feature::radius`]) the prediction is `h(x, m) − gain δ`
    /// and `∂h/∂δ = −gain` (None: straight along the ray, (1, 0)).
    pub fn linearize_with(
        &self,
        i: usize,
        sensor: &Pose2,
        z: &Vector2<f64>,
        r: &Matrix2<f64>,
        gain: Option<Vector2<f64>>,
    ) -> Innovation {
        let mut inn = self.linearize_standard(i, sensor, z, r);
        if let Some((delta, _)) = self.ekf.radius_offset(i) {
            let g = gain.unwrap_or_else(|| Vector2::new(1.0, 0.0));
            inn.nu += g * delta;
            inn.nu.y = wrap_angle(inn.nu.y);
            inn.hd = -g;
        }
        match self.ekf.linearization() {
            Linearization::Standard => {}
            Linearization::Fej | Linearization::Ideal => {
                // Jacobians at the propagated pose and the feature's first estimate, in the
                // representation of the current prediction (a line seen from the other side of
                // its normal flips ρ's row).
                let x = self.ekf.propagated_pose();
                let f = &self.ekf.features()[i];
                let (hx, hm, flip) = match f.kind {
                    FeatureKind::Point => {
                        let (_, hx, hm) = point::observe(&x, sensor, &f.first);
                        (hx, hm, false)
                    }
                    FeatureKind::Line => {
                        let (h_first, hx, hm) = line::observe(&x, sensor, &f.first);
                        let (h_now, ..) =
                            line::observe(&self.ekf.pose(), sensor, &self.ekf.feature(i));
                        let (_, flip_now) = line::innovation(z, &h_now);
                        let other_side =
                            wrap_angle(h_first.y - h_now.y).abs() > std::f64::consts::FRAC_PI_2;
                        (hx, hm, flip_now != other_side)
                    }
                };
                inn.hx = hx;
                inn.hm = hm;
                if flip {
                    inn.hx.row_mut(0).neg_mut();
                    inn.hm.row_mut(0).neg_mut();
                }
            }
            Linearization::Oc => {
                // H* = H (I − N (NᵀN)⁻¹ Nᵀ) over the pose and feature blocks.
                let (nr, nm) = self.ekf.null_space(i);
                let mut n = nalgebra::SMatrix::<f64, 5, 3>::zeros();
                n.fixed_view_mut::<3, 3>(0, 0).copy_from(&nr);
                n.fixed_view_mut::<2, 3>(3, 0).copy_from(&nm);
                let mut h = nalgebra::SMatrix::<f64, 2, 5>::zeros();
                h.fixed_view_mut::<2, 3>(0, 0).copy_from(&inn.hx);
                h.fixed_view_mut::<2, 2>(0, 3).copy_from(&inn.hm);
                let ntn = n.transpose() * n;
                if let Some(inv) = ntn.try_inverse() {
                    let h = h - h * n * inv * n.transpose();
                    inn.hx = h.fixed_view::<2, 3>(0, 0).into_owned();
                    inn.hm = h.fixed_view::<2, 2>(0, 3).into_owned();
                }
            }
        }
        inn
    }

    /// The linearized measurement `z` of feature `i` at the current estimate.
    fn linearize_standard(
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
                    hd: Vector2::zeros(),
                    r: *r,
                    shared: None,
                }
            }
            FeatureKind::Line => {
                let (h, mut hx, mut hm) = line::observe(&x, sensor, &f);
                let (nu, flip) = line::innovation(z, &h);
                if flip {
                    hx.row_mut(0).neg_mut();
                    hm.row_mut(0).neg_mut();
                }
                Innovation {
                    nu,
                    hx,
                    hm,
                    hd: Vector2::zeros(),
                    r: *r,
                    shared: None,
                }
            }
        }
    }

    /// Where an observed segment's end points fall along line feature `i`, from the current
    /// pose estimate.
    fn span(&self, i: usize, sensor: &Pose2, ends: [[f64; 2]; 2]) -> [f64; 2] {
        let s = self.ekf.pose().oplus(sensor);
        let phi = self.ekf.feature(i).y;
        ends.map(|e| line_coordinate(phi, s.transform_point(e)))
    }
}

/// A detection's radius gain as the linearization takes it.
fn gain(g: Option<crate::msg::RadiusGain>) -> Option<Vector2<f64>> {
    g.map(|g| Vector2::from(g.gain))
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
    /// The error it shares with the scan's other observations (a de-skewed scan).
    shared: Option<crate::msg::SharedError>,
    /// Poles: how the detection moves with the pole's radius ([`crate::msg::RadiusGain`]).
    gain: Option<crate::msg::RadiusGain>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Choice {
    Match(usize, f64),
    New,
    Ambiguous,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{LineObs, PointObs};

    /// χ²₂ quantiles: the lab's gates as the scenarios use them (0.99 and 0.9999).
    const ACCEPT: f64 = 9.210_340_371_976_182;
    const NEW: f64 = 18.420_680_743_952_367;
    /// Range and bearing noise of the synthetic marks, m and rad.
    const SR: f64 = 0.01;
    const SB: f64 = 0.001;

    fn params(min_observations: u32) -> Params {
        let gates = Gates {
            accept: ACCEPT,
            new: NEW,
            min_observations,
        };
        Params {
            points: gates,
            lines: gates,
            initialization: Initialization::Jacobian,
            unconfirmed_timeout_ns: 1_000_000_000,
            linearization: Linearization::Standard,
            association: Association::NearestNeighbour,
            update: Update::Batch,
            iterations: 1,
            identified_gate: None,
            duplicate_gate: None,
        }
    }

    fn mark(range: f64, bearing: f64) -> PointObs {
        PointObs {
            range,
            bearing,
            covariance: [[SR * SR, 0.0], [0.0, SB * SB]],
            id: None,
            shared: None,
            radius_gain: None,
        }
    }

    fn scan(stamp_ns: u64, marks: Vec<PointObs>) -> PointScan {
        PointScan {
            stamp_ns,
            sensor: Pose2::default(),
            marks,
        }
    }

    /// A filter at the origin (known exactly) that has mapped one mark 2 m ahead.
    fn one_mark(min_observations: u32) -> Slam {
        let mut slam = Slam::new(Pose2::default(), params(min_observations));
        let out = slam.observe_points(&scan(0, vec![mark(2.0, 0.0)]));
        assert_eq!(out, vec![Outcome::New { feature: 0 }]);
        slam
    }

    #[test]
    fn the_closer_of_two_observations_of_one_mark_wins_the_contest() {
        // Both inside the gate: Δr = 3 cm gives D² = 0.03² / (2 · 0.01²) = 4.5 < 9.21.
        for order in [[2.03, 2.0], [2.0, 2.03]] {
            let mut slam = one_mark(1);
            let out = slam.observe_points(&scan(1, order.iter().map(|&r| mark(r, 0.0)).collect()));
            let closer = order.iter().position(|&r| r == 2.0).unwrap();
            assert!(
                matches!(out[closer], Outcome::Updated { feature: 0, .. }),
                "{order:?}: {out:?}"
            );
            assert_eq!(out[1 - closer], Outcome::Dropped, "{order:?}: {out:?}");
            let d2 = slam.last_d2();
            assert!(
                d2[1 - closer].unwrap() > 4.0 && d2[closer].unwrap() < 1e-9,
                "{d2:?}"
            );
        }
    }

    #[test]
    fn the_two_gates_split_update_drop_and_new() {
        // D² = Δr² / (2 σr²): 2 cm → 2 (update), 5 cm → 12.5 (between the gates: dropped),
        // 20 cm → 200 (a new mark).
        for (dr, expected) in [(0.02, "updated"), (0.05, "dropped"), (0.2, "new")] {
            let mut slam = one_mark(1);
            let out = slam.observe_points(&scan(1, vec![mark(2.0 + dr, 0.0)]));
            let got = match out[0] {
                Outcome::Updated { feature: 0, .. } => "updated",
                Outcome::Dropped => "dropped",
                Outcome::New { feature: 1 } => "new",
                other => panic!("Δr {dr}: {other:?}"),
            };
            let d2 = slam.last_d2()[0].unwrap();
            assert_eq!(got, expected, "Δr {dr} m, D² {d2:.2}");
            assert!(
                (d2 - dr * dr / (2.0 * SR * SR)).abs() < 1e-6 * d2.max(1.0),
                "D² {d2}"
            );
        }
    }

    /// Identified marks are updated whatever their D²; with `identified_gate` one beyond it is
    /// dropped as an outlier (D² = Δr² / (2 σr²): 5 cm → 12.5, 20 cm → 200; the gate 18.4 is
    /// χ²₂ at 0.9999).
    #[test]
    fn the_identified_gate_drops_outliers_of_known_marks() {
        let id = |r: f64| PointObs {
            id: Some("m".to_owned()),
            ..mark(r, 0.0)
        };
        for (gate, dr, expected) in [
            (None, 0.2, "updated"),
            (Some(18.42), 0.05, "updated"),
            (Some(18.42), 0.2, "dropped"),
        ] {
            let mut slam = Slam::new(
                Pose2::default(),
                Params {
                    identified_gate: gate,
                    ..params(1)
                },
            );
            assert_eq!(
                slam.observe_points(&scan(0, vec![id(2.0)])),
                vec![Outcome::New { feature: 0 }]
            );
            let out = slam.observe_points(&scan(1, vec![id(2.0 + dr)]));
            let got = match out[0] {
                Outcome::Updated { feature: 0, .. } => "updated",
                Outcome::Dropped => "dropped",
                other => panic!("{other:?}"),
            };
            assert_eq!(got, expected, "gate {gate:?}, Δr {dr}");
        }
    }

    #[test]
    fn unconfirmed_features_are_dropped_after_the_timeout_and_confirmed_ones_kept() {
        // Seen once, needing three sightings: gone once unseen for more than a second.
        let mut slam = one_mark(3);
        slam.observe_points(&scan(500_000_000, vec![]));
        assert_eq!(slam.ekf().features().len(), 1, "kept within the timeout");
        slam.observe_points(&scan(1_500_000_000, vec![]));
        assert!(slam.ekf().features().is_empty());
        assert_eq!(slam.take_removed(), vec![0]);
        // Seen three times (confirmed): kept however long it goes unseen.
        let mut slam = one_mark(3);
        for t in 1..=2 {
            let out = slam.observe_points(&scan(t, vec![mark(2.0, 0.0)]));
            assert_eq!(out, vec![Outcome::Counted { feature: 0 }]);
        }
        assert!(slam.confirmed(0));
        slam.observe_points(&scan(10_000_000_000, vec![]));
        assert_eq!(slam.ekf().features().len(), 1);
        assert!(slam.take_removed().is_empty());
    }

    fn line_obs(rho: f64, alpha: f64) -> LineObs {
        LineObs {
            rho,
            alpha,
            covariance: [[1e-4, 0.0], [0.0, 1e-4]],
            start: [rho, -1.0],
            end: [rho, 1.0],
            shared: None,
        }
    }

    #[test]
    fn duplicate_lines_are_fused_into_the_older_and_distinct_ones_kept() {
        let mut slam = Slam::new(Pose2::default(), params(1));
        let new = |slam: &mut Slam, rho: f64, stamp_ns: u64| {
            let obs = Obs {
                kind: FeatureKind::Line,
                stamp_ns,
                sensor: &Pose2::default(),
                z: Vector2::new(rho, 0.0),
                r: Matrix2::identity() * 1e-4,
                ends: Some([[rho, -1.0], [rho, 1.0]]),
                shared: None,
                gain: None,
            };
            slam.add(None, &obs)
        };
        new(&mut slam, 2.0, 0); // uid 0
        new(&mut slam, 4.0, 0); // uid 1: another wall, 2 m further
        new(&mut slam, 2.01, 5); // uid 2: the first wall again, 1 cm off (D² = 0.5)
        slam.fuse_duplicates(FeatureKind::Line, 5);
        let uids: Vec<u64> = slam.ekf().features().iter().map(|f| f.uid).collect();
        assert_eq!(uids, vec![0, 1]);
        assert_eq!(slam.take_fused(), vec![(2, 0)]);
        // The fused line lies between its two estimates, with a smaller variance than either.
        let (m, c) = (slam.ekf().feature(0), slam.ekf().feature_covariance(0));
        assert!((m.x - 2.005).abs() < 1e-9, "ρ = {}", m.x);
        assert!(c[(0, 0)] < 0.6e-4, "σρ² = {}", c[(0, 0)]);
        assert_eq!(slam.ekf().features()[0].observations, 2);
        // A line observed against the map: the nearest (fused) feature takes it.
        let out = slam.observe_lines(&LineScan {
            stamp_ns: 6,
            sensor: Pose2::default(),
            lines: vec![line_obs(2.004, 0.0)],
        });
        assert!(
            matches!(out[0], Outcome::Updated { feature: 0, .. }),
            "{out:?}"
        );
    }
}
