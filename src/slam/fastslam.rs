//! FastSLAM 2.0 over point marks (Montemerlo, Thrun, Koller and Wegbreit, "FastSLAM 2.0: An
//! improved particle filtering algorithm for simultaneous localization and mapping that
//! provably converges", IJCAI 2003): a second SLAM family beside the EKF.
//!
//! `M` particles, each a pose and one small EKF (mean, 2×2 covariance) per mark, the marks of
//! one particle independent of each other given its path. Between scans every particle carries
//! its pose forward with the odometry increments, deterministically, and a Gaussian around it,
//! `N(x̂, Σx)`, whose covariance grows with each increment's (`Σx ← J1 Σx J1ᵀ + J2 Q J2ᵀ`).
//! At a scan, per particle:
//!
//! 1. **The proposal from the latest observation.** Each observation `z` of a mark already in
//!    the particle's map refines the Gaussian as a Kalman update of the pose alone, the mark's
//!    uncertainty taken as measurement noise: `Q = Hm Σm Hmᵀ + R`, `S = Hx Σx Hxᵀ + Q`,
//!    `K = Σx Hxᵀ S⁻¹`, `x̂ ← x̂ + K ν`, `Σx ← (I − K Hx) Σx`, one observation after the other
//!    (the paper's multiple-observation form). With unknown correspondence the mark is the
//!    particle's maximum-likelihood one (the least `D² + ln det S`); an observation whose least
//!    D² is above `new` starts a mark, one between `accept` and `new` is dropped as ambiguous
//!    (the EKF's gates, [`super::Gates`]), and a mark claimed by an earlier observation of the
//!    scan is not taken twice.
//! 2. **The sample**: the particle's pose is drawn from `N(x̂, Σx)`.
//! 3. **The marks' EKFs** update with the sampled pose (`Hm` at it); new marks start from the
//!    inverse model, `Σm = Gz R Gzᵀ`.
//! 4. **The importance weight** is multiplied by the observations' likelihood under the
//!    proposal before it was refined by them, `N(ν; 0, S)` per associated observation (their
//!    product is `p(z | x̂, Σx, map)` of the linearized model); a new or dropped observation of
//!    unknown correspondence counts as the density of an observation at the association gate,
//!    `exp(−accept/2) / (2π √det R)` (the paper's `p0`); a new mark of known correspondence as
//!    1 (every particle meets it at once).
//!
//! After a scan the weights are normalized and, when the effective sample size `1/Σw²` falls
//! below `resample_below · M`, the particles are resampled (systematic resampling: one uniform
//! draw) and their weights reset. Every random number comes from the generator the filter is
//! given: a run is deterministic.
//!
//! What it reports: the pose is the particles' weighted mean (the heading's the circular
//! mean) and its covariance the weighted mixture's, `Σ wᵢ (Σxᵢ + dᵢ dᵢᵀ)`, `dᵢ` the particle's
//! offset from the mean (between scans `Σxᵢ` is the odometry's since the last sample; right after
//! a scan it is zero and the covariance is the particles' spread). The map and the
//! decisions on a scan's observations are those of the **best particle**, the one of highest
//! weight after the scan's update. A mark keeps one uid in every particle that holds it (the
//! uid is the observation's that started it), so the best particle may change without the
//! marks' uids changing. The observations' de-skew correlations (`shared`) and the poles'
//! radius offsets (`radius_gain`) are not modelled; lines are not used.

use std::collections::BTreeMap;

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Vector2, Vector3};
use rand::Rng;

use crate::noise::Stream;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::geometry::{Pose2, wrap_angle};
use crate::msg::{OdometryDelta, Outcome, PointScan};

/// The filter's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    /// Number of particles `M` (≥ 1).
    pub particles: usize,
    /// Resample when the effective sample size is below this fraction of `M` (0: never).
    pub resample_below: f64,
    /// Marks without ids: the maximum-likelihood mark is associated when its D² is below this.
    pub accept: f64,
    /// Marks without ids: an observation whose least D² is above this starts a new mark.
    pub new: f64,
}

/// One mark of one particle: a small EKF.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Mark {
    uid: u64,
    mean: Vector2<f64>,
    cov: Matrix2<f64>,
    observations: u32,
}

/// One particle: its pose, the Gaussian around it since its last sample, its weight, its map.
#[derive(Debug, Clone)]
struct Particle {
    pose: Pose2,
    sigma: Matrix3<f64>,
    /// Normalized weight.
    weight: f64,
    /// The marks in increasing uid (every new mark has a larger uid than the ones before).
    marks: Vec<Mark>,
    /// This scan's log likelihood (the weight's factor), for the tests.
    #[cfg(test)]
    log_likelihood: f64,
    /// This scan's refined proposal before the sample, for the tests.
    #[cfg(test)]
    proposal: (Pose2, Matrix3<f64>),
}

impl Particle {
    fn find(&self, uid: u64) -> Option<usize> {
        self.marks.binary_search_by_key(&uid, |m| m.uid).ok()
    }
}

/// One mark of the reported map (the best particle's).
#[derive(Debug, Clone, PartialEq)]
pub struct MapMark {
    /// The mark's uid.
    pub uid: u64,
    /// Mean (x, y), m.
    pub mean: Vector2<f64>,
    /// Covariance, m².
    pub covariance: Matrix2<f64>,
    /// Observations associated with it (the first included).
    pub observations: u32,
    /// Its id when it was started by an identified observation.
    pub label: Option<String>,
}

/// The observation model of a point mark: `z = h(x, m)` with its Jacobians, the inverse that
/// starts a mark, and the innovation. FastSLAM's only view of the sensor (the tests give it a
/// linear one).
pub(crate) trait Model {
    /// `(h(x, m), ∂h/∂x, ∂h/∂m)`.
    fn observe(&self, x: &Pose2, m: &Vector2<f64>)
    -> (Vector2<f64>, Matrix2x3<f64>, Matrix2<f64>);
    /// `(g(x, z), ∂g/∂x, ∂g/∂z)`: the mark at which `z` was seen from `x`.
    fn invert(&self, x: &Pose2, z: &Vector2<f64>)
    -> (Vector2<f64>, Matrix2x3<f64>, Matrix2<f64>);
    /// `z − ẑ`.
    fn residual(&self, z: &Vector2<f64>, zhat: &Vector2<f64>) -> Vector2<f64>;
}

/// Range and bearing from a lidar mounted at `sensor` ([`super::point`]).
struct RangeBearing(Pose2);

impl Model for RangeBearing {
    fn observe(
        &self,
        x: &Pose2,
        m: &Vector2<f64>,
    ) -> (Vector2<f64>, Matrix2x3<f64>, Matrix2<f64>) {
        super::point::observe(x, &self.0, m)
    }

    fn invert(
        &self,
        x: &Pose2,
        z: &Vector2<f64>,
    ) -> (Vector2<f64>, Matrix2x3<f64>, Matrix2<f64>) {
        super::point::invert(x, &self.0, z)
    }

    fn residual(&self, z: &Vector2<f64>, zhat: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(z.x - zhat.x, wrap_angle(z.y - zhat.y))
    }
}

/// One observation as the filter takes it.
pub(crate) struct Obs<'a> {
    pub z: Vector2<f64>,
    pub r: Matrix2<f64>,
    pub id: Option<&'a str>,
}

/// FastSLAM 2.0 (see the module's doc).
pub struct FastSlam {
    params: Params,
    particles: Vec<Particle>,
    rng: ChaCha8Rng,
    /// Known correspondence: the uid of each id met so far, and back.
    uids: BTreeMap<String, u64>,
    labels: BTreeMap<u64, String>,
    next_uid: u64,
    /// The particle whose map and decisions are reported.
    best: usize,
    /// The last scan's marks that started a mark in some particle: `(uid, observation)`.
    started: Vec<(u64, usize)>,
    resamplings: u64,
}

const LN_2PI: f64 = 1.837_877_066_409_345_3;

impl FastSlam {
    /// `params.particles` particles at `start`, certain of it; every draw comes from `seed`,
    /// on FastSLAM's stream of it ([`Stream::FastSlam`]).
    pub fn new(start: Pose2, params: Params, seed: u64) -> Self {
        let rng = crate::noise::rng(seed, Stream::FastSlam);
        let m = params.particles.max(1);
        let particle = Particle {
            pose: start,
            sigma: Matrix3::zeros(),
            weight: 1.0 / m as f64,
            marks: Vec::new(),
            #[cfg(test)]
            log_likelihood: 0.0,
            #[cfg(test)]
            proposal: (start, Matrix3::zeros()),
        };
        Self {
            params,
            particles: vec![particle; m],
            rng,
            uids: BTreeMap::new(),
            labels: BTreeMap::new(),
            next_uid: 0,
            best: 0,
            started: Vec::new(),
            resamplings: 0,
        }
    }

    /// Carries every particle forward by an odometry increment and its covariance.
    pub fn predict(&mut self, delta: &OdometryDelta) {
        for p in &mut self.particles {
            (p.pose, p.sigma) = delta.compound(&p.pose, &p.sigma);
        }
    }

    /// One scan's marks: the proposal, the sample, the marks' updates, the weights and,
    /// when due, resampling. Returns the best particle's decision on each mark, with its D²
    /// (to the mark it went to, or the nearest when it started one or was dropped).
    pub fn observe_points(&mut self, scan: &PointScan) -> Vec<(Outcome, Option<f64>)> {
        let obs: Vec<Obs> = scan
            .marks
            .iter()
            .map(|m| Obs {
                z: Vector2::new(m.range, m.bearing),
                r: crate::geometry::mat2(&m.covariance),
                id: m.id.as_deref(),
            })
            .collect();
        self.observe_with(&RangeBearing(scan.sensor), &obs)
    }

    /// [`Self::observe_points`] under any observation model.
    pub(crate) fn observe_with(
        &mut self,
        model: &impl Model,
        obs: &[Obs],
    ) -> Vec<(Outcome, Option<f64>)> {
        self.started.clear();
        if obs.is_empty() {
            return Vec::new();
        }
        // The uid a new mark started by observation j gets: the same in every particle.
        let base = self.next_uid;
        self.next_uid += obs.len() as u64;
        let known: Vec<Option<(u64, bool)>> = obs
            .iter()
            .enumerate()
            .map(|(j, o)| {
                o.id.map(|id| match self.uids.get(id) {
                    Some(&uid) => (uid, false),
                    None => (base + j as u64, true),
                })
            })
            .collect();
        for (o, k) in obs.iter().zip(&known) {
            if let (Some(id), Some((uid, true))) = (o.id, k) {
                self.uids.insert(id.to_owned(), *uid);
                self.labels.insert(*uid, id.to_owned());
            }
        }
        let params = self.params.clone();
        let mut decisions = Vec::with_capacity(self.particles.len());
        let mut log_w = Vec::with_capacity(self.particles.len());
        for p in &mut self.particles {
            let (d, ll) = step(p, model, obs, &known, base, &params, &mut self.rng);
            decisions.push(d);
            log_w.push(p.weight.ln() + ll);
        }
        // Normalize (log-sum-exp), pick the best, resample if the ESS is low.
        let top = log_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let w: Vec<f64> = log_w.iter().map(|l| (l - top).exp()).collect();
        let total: f64 = w.iter().sum();
        for (p, w) in self.particles.iter_mut().zip(&w) {
            p.weight = w / total;
        }
        self.best = (0..self.particles.len())
            .max_by(|&a, &b| self.particles[a].weight.total_cmp(&self.particles[b].weight))
            .unwrap_or(0);
        // Every particle's new marks (the best one's among them), each once.
        let mut started: Vec<(u64, usize)> = decisions
            .iter()
            .flat_map(|d| d.iter().enumerate())
            .filter_map(|(j, (o, _))| match o {
                Outcome::New { feature } => Some((*feature, j)),
                _ => None,
            })
            .collect();
        started.sort_unstable();
        started.dedup();
        self.started = started;
        let chosen = std::mem::take(&mut decisions[self.best]);
        if self.effective_sample_size() < self.params.resample_below * self.particles.len() as f64 {
            self.resample();
        }
        chosen
    }

    /// Systematic resampling; the best particle's first copy stays the best.
    fn resample(&mut self) {
        let m = self.particles.len();
        let start: f64 = self.rng.random::<f64>() / m as f64;
        let mut picked = Vec::with_capacity(m);
        let mut cumulative = self.particles[0].weight;
        let mut i = 0;
        for k in 0..m {
            let u = start + k as f64 / m as f64;
            while u > cumulative && i + 1 < m {
                i += 1;
                cumulative += self.particles[i].weight;
            }
            picked.push(i);
        }
        let best = picked.iter().position(|&i| i == self.best).unwrap_or(0);
        self.particles = picked
            .into_iter()
            .map(|i| {
                let mut p = self.particles[i].clone();
                p.weight = 1.0 / m as f64;
                p
            })
            .collect();
        self.best = best;
        self.resamplings += 1;
    }

    /// The particles' weighted mean pose (the heading's circular mean).
    pub fn pose(&self) -> Pose2 {
        let (mut x, mut y, mut s, mut c) = (0.0, 0.0, 0.0, 0.0);
        for p in &self.particles {
            x += p.weight * p.pose.x;
            y += p.weight * p.pose.y;
            s += p.weight * p.pose.theta.sin();
            c += p.weight * p.pose.theta.cos();
        }
        if self.particles.len() == 1 {
            return self.particles[0].pose;
        }
        Pose2::new(x, y, s.atan2(c))
    }

    /// The weighted mixture's covariance about [`Self::pose`] (x, y, θ).
    pub fn pose_covariance(&self) -> Matrix3<f64> {
        let mean = self.pose();
        self.particles
            .iter()
            .map(|p| {
                let d = Vector3::new(
                    p.pose.x - mean.x,
                    p.pose.y - mean.y,
                    wrap_angle(p.pose.theta - mean.theta),
                );
                p.weight * (p.sigma + d * d.transpose())
            })
            .sum()
    }

    /// The best particle's map, in increasing uid.
    pub fn map(&self) -> Vec<MapMark> {
        self.particles[self.best]
            .marks
            .iter()
            .map(|m| MapMark {
                uid: m.uid,
                mean: m.mean,
                covariance: m.cov,
                observations: m.observations,
                label: self.labels.get(&m.uid).cloned(),
            })
            .collect()
    }

    /// The last scan's observations that started a mark in some particle, `(uid, index)`:
    /// the reported (best) particle's among them.
    pub fn started(&self) -> &[(u64, usize)] {
        &self.started
    }

    /// The effective sample size, `1 / Σ wᵢ²`.
    pub fn effective_sample_size(&self) -> f64 {
        1.0 / self.particles.iter().map(|p| p.weight * p.weight).sum::<f64>()
    }

    /// How many times the particles were resampled.
    #[cfg_attr(not(feature = "internals"), allow(dead_code))]
    pub fn resamplings(&self) -> u64 {
        self.resamplings
    }
}

/// `ln N(ν; 0, S)` and `D² = νᵀS⁻¹ν`, with `S⁻¹`; none when S is not positive definite.
fn gaussian(nu: &Vector2<f64>, s: &Matrix2<f64>) -> Option<(f64, f64, Matrix2<f64>)> {
    let chol = s.cholesky()?;
    let inv = chol.inverse();
    let d2 = (nu.transpose() * inv * nu)[(0, 0)];
    let ln_det = 2.0 * (chol.l()[(0, 0)].ln() + chol.l()[(1, 1)].ln());
    Some((-0.5 * (d2 + ln_det) - LN_2PI, d2, inv))
}

/// A draw from `N(mean, sigma)` (sigma positive semi-definite: its eigenvalues' square roots,
/// negative rounding clamped to zero).
fn sample(mean: &Pose2, sigma: &Matrix3<f64>, rng: &mut ChaCha8Rng) -> Pose2 {
    let n = Vector3::new(
        rng.sample::<f64, _>(StandardNormal),
        rng.sample::<f64, _>(StandardNormal),
        rng.sample::<f64, _>(StandardNormal),
    );
    let e = nalgebra::SymmetricEigen::new(0.5 * (sigma + sigma.transpose()));
    let root = e.eigenvalues.map(|l| l.max(0.0).sqrt());
    let d = e.eigenvectors * Vector3::new(root[0] * n[0], root[1] * n[1], root[2] * n[2]);
    Pose2::new(mean.x + d[0], mean.y + d[1], wrap_angle(mean.theta + d[2]))
}

/// One particle's scan (steps 1–4 of the module's doc): its decisions with their D², and the
/// log of its weight's factor.
fn step(
    p: &mut Particle,
    model: &impl Model,
    obs: &[Obs],
    known: &[Option<(u64, bool)>],
    base: u64,
    params: &Params,
    rng: &mut ChaCha8Rng,
) -> (Vec<(Outcome, Option<f64>)>, f64) {
    let mut mu = p.pose;
    let mut sig = p.sigma;
    let mut ll = 0.0;
    let mut decisions = vec![(Outcome::Dropped, None); obs.len()];
    // (observation, mark index) pairs to update, and observations that start marks.
    let mut matched: Vec<(usize, usize)> = Vec::new();
    let mut started: Vec<(usize, u64)> = Vec::new();
    for (j, o) in obs.iter().enumerate() {
        let p0 = || -0.5 * params.accept - LN_2PI - 0.5 * o.r.determinant().ln();
        let candidate = match known[j] {
            Some((uid, _)) => match p.find(uid) {
                Some(i) => Some(i),
                None => {
                    started.push((j, uid));
                    decisions[j] = (Outcome::New { feature: uid }, None);
                    continue;
                }
            },
            None => {
                // The maximum-likelihood mark among those that could be within the new gate.
                let (mz, gx, gz) = model.invert(&mu, &o.z);
                let c0 = (gx * sig * gx.transpose() + gz * o.r * gz.transpose()).trace();
                let mut best: Option<(f64, f64, usize)> = None;
                for (i, m) in p.marks.iter().enumerate() {
                    let far = (mz - m.mean).norm_squared() > params.new * (c0 + m.cov.trace());
                    if far || matched.iter().any(|&(_, k)| k == i) {
                        continue;
                    }
                    let (zhat, hx, hm) = model.observe(&mu, &m.mean);
                    let s = hx * sig * hx.transpose() + hm * m.cov * hm.transpose() + o.r;
                    let nu = model.residual(&o.z, &zhat);
                    if let Some((l, d2, _)) = gaussian(&nu, &s)
                        && best.is_none_or(|(bl, _, _)| l > bl)
                    {
                        best = Some((l, d2, i));
                    }
                }
                match best {
                    Some((_, d2, i)) if d2 <= params.accept => Some(i),
                    Some((_, d2, _)) if d2 < params.new => {
                        decisions[j] = (Outcome::Dropped, Some(d2));
                        ll += p0();
                        continue;
                    }
                    nearest => {
                        let uid = base + j as u64;
                        started.push((j, uid));
                        decisions[j] = (Outcome::New { feature: uid }, nearest.map(|b| b.1));
                        ll += p0();
                        continue;
                    }
                }
            }
        };
        let Some(i) = candidate else { continue };
        let m = p.marks[i];
        let (zhat, hx, hm) = model.observe(&mu, &m.mean);
        let q = hm * m.cov * hm.transpose() + o.r;
        let s = hx * sig * hx.transpose() + q;
        let nu = model.residual(&o.z, &zhat);
        let Some((l, d2, s_inv)) = gaussian(&nu, &s) else {
            decisions[j] = (Outcome::Rejected { feature: m.uid }, None);
            continue;
        };
        ll += l;
        let k = sig * hx.transpose() * s_inv;
        let dx = k * nu;
        mu = Pose2::new(mu.x + dx[0], mu.y + dx[1], wrap_angle(mu.theta + dx[2]));
        let a = Matrix3::identity() - k * hx;
        sig = a * sig * a.transpose() + k * q * k.transpose();
        matched.push((j, i));
        decisions[j] = (
            Outcome::Updated {
                feature: m.uid,
                nis: d2,
            },
            Some(d2),
        );
    }
    #[cfg(test)]
    {
        p.proposal = (mu, sig);
        p.log_likelihood = ll;
    }
    let x = if matched.is_empty() && started.is_empty() {
        // Nothing seen: the particle keeps its Gaussian until something is.
        p.pose = mu;
        p.sigma = sig;
        return (decisions, ll);
    } else {
        sample(&mu, &sig, rng)
    };
    for &(j, i) in &matched {
        let o = &obs[j];
        let m = &mut p.marks[i];
        let (zhat, _, hm) = model.observe(&x, &m.mean);
        let s = hm * m.cov * hm.transpose() + o.r;
        let Some(s_inv) = s.try_inverse() else {
            continue;
        };
        let k = m.cov * hm.transpose() * s_inv;
        m.mean += k * model.residual(&o.z, &zhat);
        let a = Matrix2::identity() - k * hm;
        m.cov = a * m.cov * a.transpose() + k * o.r * k.transpose();
        m.observations += 1;
    }
    for &(j, uid) in &started {
        let (mean, _, gz) = model.invert(&x, &obs[j].z);
        p.marks.push(Mark {
            uid,
            mean,
            cov: gz * obs[j].r * gz.transpose(),
            observations: 1,
        });
    }
    p.pose = x;
    p.sigma = Matrix3::zeros();
    (decisions, ll)
}

#[cfg(test)]
mod tests;
