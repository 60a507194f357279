//! Confirmation and fusion: a matched observation's update, the scan's batched or iterated
//! update, new features, duplicates fused, unconfirmed features dropped.

use nalgebra::{Vector2, Vector3};

use super::*;
use crate::geometry::wrap_angle;
use crate::msg::Outcome;

impl Slam {
    /// Fuses every pair of features of `kind`, one of them seen at `stamp_ns`, whose difference
    /// is inside the association gate (points: [`Params::duplicate_gate`]): two estimates of
    /// one landmark, which would otherwise share its observations and double their weight. The
    /// older keeps its uid.
    pub(super) fn fuse_duplicates(&mut self, kind: FeatureKind, stamp_ns: u64) {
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
    pub(super) fn use_match(
        &mut self,
        uid: u64,
        o: &Obs,
        batch: Option<(&mut Pending, usize)>,
    ) -> Outcome {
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
    pub(super) fn run_batch(&mut self, pending: &Pending, out: &mut [Outcome]) {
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
    pub(super) fn iterate(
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
    pub(super) fn add(&mut self, label: Option<String>, o: &Obs) -> Outcome {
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
    pub(super) fn drop_unconfirmed(&mut self, kind: FeatureKind, now_ns: u64) {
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
}
