//! Running tallies of a run's scores, kept as the run goes so that its memory does not grow
//! with its length: the trajectory errors ([`PathErrors`], [`RelativeErrors`]), the scoring of
//! data association against the true identities ([`AssociationTally`]), and bounded, evenly
//! thinned samples of what the figures draw ([`Thinned`]).
//!
//! Each gives exactly what the whole history would: ATE and RPE are sums over the samples in
//! order, and an association is scored against what the map held before its step, which is
//! known at that step.

use std::collections::BTreeMap;

use crate::estimate::Association;
use crate::geometry::{FeatureKind, Pose2};
use crate::msg::Outcome;

/// How a run's observations were associated, scored against their true identities.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AssociationScore {
    /// Observations associated with the feature of their own true mark or line.
    pub right: usize,
    /// Observations associated with a feature created from another true mark or line.
    pub wrong: usize,
    /// Observations dropped (ambiguous, or an update refused).
    pub dropped: usize,
    /// Dropped observations whose true mark or line had a confirmed feature at the time.
    pub missed: usize,
    /// Observations that started a new feature although their true mark or line had one.
    pub duplicates: usize,
}

impl AssociationScore {
    /// Of the observations associated with a feature, the fraction associated with their own
    /// (1 when none were): `right / (right + wrong)`.
    pub fn precision(&self) -> f64 {
        let n = self.right + self.wrong;
        if n == 0 {
            1.0
        } else {
            self.right as f64 / n as f64
        }
    }

    /// Of the observations whose true mark or line had a confirmed feature, the fraction
    /// associated with it (1 when none had): `right / (right + wrong + missed)`.
    pub fn recall(&self) -> f64 {
        let n = self.right + self.wrong + self.missed;
        if n == 0 {
            1.0
        } else {
            self.right as f64 / n as f64
        }
    }
}

/// The absolute trajectory error of an estimate against the truth, sampled together: the RMS
/// of the position errors (no alignment: both start in the same frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathErrors {
    sum_sq: f64,
    samples: u64,
}

impl PathErrors {
    /// One sample: the estimate against the truth at the same time.
    pub fn push(&mut self, estimate: &Pose2, truth: &Pose2) {
        self.sum_sq += estimate.distance(truth).powi(2);
        self.samples += 1;
    }

    /// How many pose pairs were compared.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// RMSE of the position, m (0 before any sample).
    pub fn rmse(&self) -> f64 {
        if self.samples == 0 {
            0.0
        } else {
            (self.sum_sq / self.samples as f64).sqrt()
        }
    }
}

/// The relative pose error over `delta` m of true path, as `evo_rpe` computes it (see
/// [`crate::eval::Rpe`] for the definition), one sample at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RelativeErrors {
    delta: f64,
    /// The last kept pose pair (truth, estimate).
    anchor: Option<(Pose2, Pose2)>,
    previous: Pose2,
    path: f64,
    pairs: usize,
    t2: f64,
    r2: f64,
}

impl RelativeErrors {
    /// Relative errors over stretches of `delta` m of the true path.
    pub fn new(delta: f64) -> Self {
        Self {
            delta,
            anchor: None,
            previous: Pose2::default(),
            path: 0.0,
            pairs: 0,
            t2: 0.0,
            r2: 0.0,
        }
    }

    /// One sample: the estimate against the truth at the same time.
    pub fn push(&mut self, estimate: &Pose2, truth: &Pose2) {
        let Some((q, p)) = self.anchor else {
            self.anchor = Some((*truth, *estimate));
            self.previous = *truth;
            return;
        };
        self.path += truth.distance(&self.previous);
        self.previous = *truth;
        if self.path >= self.delta {
            let relative = |a: &Pose2, b: &Pose2| a.inverse().0.oplus(b);
            let e = relative(&relative(&q, truth), &relative(&p, estimate));
            self.t2 += e.x * e.x + e.y * e.y;
            self.r2 += e.theta * e.theta;
            self.pairs += 1;
            self.anchor = Some((*truth, *estimate));
            self.path = 0.0;
        }
    }

    /// The stretch's length, m.
    pub fn delta(&self) -> f64 {
        self.delta
    }

    /// (pairs, translation RMSE m, rotation RMSE rad); none before the first pair.
    pub fn result(&self) -> Option<(usize, f64, f64)> {
        (self.pairs > 0).then(|| {
            let n = self.pairs as f64;
            (self.pairs, (self.t2 / n).sqrt(), (self.r2 / n).sqrt())
        })
    }
}

/// At most about `cap` items of a sequence, evenly spaced: every item while there are fewer,
/// then every second, every fourth… (the stride doubles each time the store fills), so a long
/// run keeps a bounded sample of its whole length. Items may also carry a weight (e.g. a row's
/// number of entries), bounded the same way by `weight_cap`.
#[derive(Debug, Clone, PartialEq)]
pub struct Thinned<T> {
    items: Vec<T>,
    weights: Vec<usize>,
    weight: usize,
    cap: usize,
    weight_cap: usize,
    /// Items offered so far, and the stride of those kept.
    offered: u64,
    stride: u64,
}

impl<T> Thinned<T> {
    /// At most about `cap` items kept, evenly spread over those offered.
    pub fn new(cap: usize) -> Self {
        Self::weighted(cap, usize::MAX)
    }

    /// [`Self::new`], and at most about `weight_cap` in the kept items' summed weights.
    pub fn weighted(cap: usize, weight_cap: usize) -> Self {
        Self {
            items: Vec::new(),
            weights: Vec::new(),
            weight: 0,
            cap: cap.max(2),
            weight_cap,
            offered: 0,
            stride: 1,
        }
    }

    /// Offers the next item of the sequence (with weight 1).
    pub fn push(&mut self, item: T) {
        self.push_weighted(item, 1);
    }

    /// Offers `item` of `weight`: kept if it falls on the stride (which doubles, dropping
    /// every other kept item, when a cap is reached).
    pub fn push_weighted(&mut self, item: T, weight: usize) {
        let k = self.offered;
        self.offered += 1;
        if !k.is_multiple_of(self.stride) {
            return;
        }
        self.items.push(item);
        self.weights.push(weight);
        self.weight += weight;
        while self.items.len() > self.cap || (self.weight > self.weight_cap && self.items.len() > 1)
        {
            // Keep the items at even positions: those offered at multiples of twice the stride.
            let mut i = 0;
            self.items.retain(|_| {
                i += 1;
                (i - 1) % 2 == 0
            });
            let mut i = 0;
            self.weights.retain(|_| {
                i += 1;
                (i - 1) % 2 == 0
            });
            self.weight = self.weights.iter().sum();
            self.stride *= 2;
        }
    }

    /// The items kept, in the order offered.
    pub fn items(&self) -> &[T] {
        &self.items
    }

    /// One item in this many of those offered is kept.
    pub fn stride(&self) -> u64 {
        self.stride
    }

    /// The last item kept.
    pub fn last(&self) -> Option<&T> {
        self.items.last()
    }
}

/// Scores each step's associations as it comes, against the true identities of its
/// observations and the map before it (see [`Self::step`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AssociationTally {
    /// The scores so far.
    pub score: AssociationScore,
    /// The true identity of the observation that created each feature, by uid.
    pub created: BTreeMap<u64, Option<String>>,
    /// The map after the last step, by true identity: whether some feature of it is confirmed.
    before: BTreeMap<String, bool>,
    /// How many observations came from each true line.
    pub line_sightings: BTreeMap<String, usize>,
}

impl AssociationTally {
    /// One step: its associations, the true identity of each observation (marks and lines, in
    /// the scan's order), and the map after the step, `(uid, confirmed)`, with `label` giving a
    /// feature's own true name where it has one (localization's map lines).
    ///
    /// An observation used (or counted) for a feature is right when the feature was created
    /// from an observation of the same true mark or line, wrong when from another; unscorable
    /// when either truth is unknown (a segment across several walls, a feature of unknown
    /// origin). A dropped one is missed when its true mark or line had a confirmed feature
    /// before the step; a new feature is a duplicate when it had one at all.
    pub fn step<'a>(
        &mut self,
        associations: &[Association],
        truth_of_observation: impl Fn(FeatureKind, usize) -> Option<&'a String>,
        map_after: impl Iterator<Item = (u64, bool, Option<&'a String>)>,
    ) {
        let truths: Vec<Option<String>> = associations
            .iter()
            .map(|a| truth_of_observation(a.kind, a.index).cloned())
            .collect();
        for (a, t) in associations.iter().zip(&truths) {
            if a.kind == FeatureKind::Line
                && let Some(t) = t
            {
                *self.line_sightings.entry(t.clone()).or_insert(0) += 1;
            }
            if let Outcome::New { feature } = a.outcome {
                self.created.insert(feature, t.clone());
            }
        }
        for (a, t) in associations.iter().zip(truths) {
            let had = t.as_ref().and_then(|t| self.before.get(t).copied());
            let s = &mut self.score;
            match a.outcome {
                Outcome::Dropped | Outcome::Rejected { .. } if had == Some(true) => s.missed += 1,
                Outcome::New { .. } if had.is_some() => s.duplicates += 1,
                _ => {}
            }
            match a.outcome {
                Outcome::Updated { feature, .. } | Outcome::Counted { feature } => {
                    match (self.created.get(&feature).cloned().flatten(), t) {
                        (Some(e), Some(t)) if e == t => s.right += 1,
                        (Some(_), Some(_)) => s.wrong += 1,
                        _ => {}
                    }
                }
                Outcome::Dropped | Outcome::Rejected { .. } => s.dropped += 1,
                Outcome::New { .. } => {}
            }
        }
        let mut before = BTreeMap::new();
        for (uid, confirmed, label) in map_after {
            let t = label
                .cloned()
                .or_else(|| self.created.get(&uid).cloned().flatten());
            if let Some(t) = t {
                *before.entry(t).or_insert(false) |= confirmed;
            }
        }
        self.before = before;
    }

    /// The true mark or line of a feature: its own label where it has one (localization's map
    /// lines), else the truth of the observation that created it; a mark whose creation the
    /// estimator did not report (it gives no decisions) by its label, the id of known
    /// correspondence it was started with.
    pub fn truth_of(&self, uid: u64, label: Option<&String>, kind: FeatureKind) -> Option<String> {
        match (kind, label) {
            (FeatureKind::Line, Some(l)) => Some(l.clone()),
            _ => match self.created.get(&uid) {
                Some(t) => t.clone(),
                None => label.cloned(),
            },
        }
    }
}

/// Running sums of a statistic's values: count and mean.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Mean {
    /// Values pushed.
    pub count: u64,
    /// Their sum.
    pub sum: f64,
}

impl Mean {
    /// One value.
    pub fn push(&mut self, v: f64) {
        self.count += 1;
        self.sum += v;
    }

    /// The mean (0 before any value).
    pub fn mean(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum / self.count as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinned_keeps_an_even_bounded_sample_of_the_whole_sequence() {
        let mut t = Thinned::new(100);
        for k in 0..1000u64 {
            t.push(k);
        }
        // 1000 items through a store of 100: every 16th (stride 16 leaves 63 items ≤ 100,
        // stride 8 would leave 125).
        assert_eq!(t.stride(), 16);
        assert_eq!(t.items().len(), 63);
        assert!(
            t.items()
                .iter()
                .enumerate()
                .all(|(i, &k)| k == 16 * i as u64)
        );
        // Fewer than the cap: every item.
        let mut short = Thinned::new(100);
        (0..100u64).for_each(|k| short.push(k));
        assert_eq!(short.items().len(), 100);
        assert_eq!(short.stride(), 1);
    }

    #[test]
    fn thinned_bounds_the_total_weight_too() {
        let mut t = Thinned::weighted(1000, 50);
        for k in 0..100u64 {
            t.push_weighted(k, 3);
        }
        let w: usize = t.items().len() * 3;
        assert!(w <= 50, "{w}");
        assert!(w > 25, "{w}: thinned more than needed");
    }

    #[test]
    fn online_rpe_and_ate_match_their_definitions_on_a_stretched_line() {
        // 3 m straight ahead in 0.5 m steps; the estimate stretches every step by 10%: each
        // 1 m pair is 0.1 m too long, and the position error grows 0.05 m a step.
        let mut r = RelativeErrors::new(1.0);
        let mut a = PathErrors::default();
        for i in 0..7 {
            let t = Pose2::new(0.5 * i as f64, 0.0, 0.0);
            let e = Pose2::new(0.55 * i as f64, 0.0, 0.0);
            r.push(&e, &t);
            a.push(&e, &t);
        }
        let (pairs, tr, rot) = r.result().unwrap();
        assert_eq!(pairs, 3);
        assert!((tr - 0.1).abs() < 1e-12 && rot == 0.0, "{tr} {rot}");
        let expected = ((0..7).map(|i| (0.05 * i as f64).powi(2)).sum::<f64>() / 7.0).sqrt();
        assert!((a.rmse() - expected).abs() < 1e-12);
    }
}
