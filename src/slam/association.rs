//! Association: each observation of a scan paired with a feature (known ids, nearest neighbour
//! under χ² gates, or JCBB), then the update, sequential or batched.

use nalgebra::{Matrix2, Vector2};

use super::*;
use crate::geometry::{Pose2, mat2};
use crate::msg::{LineScan, Outcome, PointScan};

impl Slam {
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
        let joint = (self.params.association == AssociationMethod::Jcbb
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

    /// JCBB over a scan's marks: every point feature individually inside the new-feature gate
    /// (not only the accept gate) is a candidate, and the joint test, at the accept gate's
    /// probability, decides: a pose error common to the scan's pairings can put each of them
    /// beyond the individual 99% gate while the set passes χ²(2k) at 99% (README of 18f6fbd "JCBB"). With
    /// [`Params::iterations`] N > 1 the joint test is taken at each set's own estimate after up
    /// to N relinearizations ([`jcbb::joint_d2_iterated`]), as the iterated update is.
    pub(super) fn jcbb_points(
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
    #[cfg_attr(not(feature = "internals"), allow(dead_code))] // for the tests
    pub fn jcbb_nodes(&self) -> u64 {
        self.jcbb_nodes.get()
    }

    /// The feature of `kind` with the least D² to observation `z`, and that D².
    pub(super) fn nearest(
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
}
