//! Graph SLAM over raw scans: each scan matched against a local map of the last keyframes'
//! scans ([`super::matcher`]) with the odometry since the last keyframe as its prior;
//! keyframes at a distance or a turn, joined by the match's relative pose; loop closures
//! against old keyframes, searched over a wider window and accepted by their response and a
//! χ² test against the graph; the graph ([`super::pose_graph`]) optimized at each closure.
//!
//! The pose now is the last keyframe's ⊕ the scan's match since; its covariance the
//! keyframe's marginal carried through the composition, plus the match's relative covariance.

use nalgebra::{Matrix2, Matrix3, SymmetricEigen};

use super::matcher::{LocalMap, Match, MatchSettings, Returns, match_scan};
use super::pose_graph::{Edge, PoseGraph};
use crate::geometry::{Pose2, between_residual, wrap_angle};
use crate::msg::{LaserScan, OdometryDelta};

/// How the graph SLAM keys, maps and closes.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphSettings {
    /// The matcher's search and noise.
    pub matcher: MatchSettings,
    /// A keyframe after this distance from the last, m (default 0.3).
    pub keyframe_distance: f64,
    /// A keyframe after this turn from the last, rad (default 15°).
    pub keyframe_angle: f64,
    /// The keyframes the local map is made of (default 10).
    pub local_keyframes: usize,
    /// A match is taken when at least this share of the returns has a map point (default 0.5).
    pub min_hits: f64,
    /// Loop closures: candidates at least this many keyframes back (default 30) …
    pub closure_gap: usize,
    /// … within this distance of the new keyframe, m (default 2) …
    pub closure_distance: f64,
    /// … accepted with this share of the returns on the old map (default 0.8) …
    pub closure_hits: f64,
    /// … and the relative pose within the χ²₃ gate at this probability of the graph's
    /// (default 0.999).
    pub closure_confidence: f64,
}

impl Default for GraphSettings {
    fn default() -> Self {
        Self {
            matcher: MatchSettings::default(),
            keyframe_distance: 0.3,
            keyframe_angle: 15f64.to_radians(),
            local_keyframes: 10,
            min_hits: 0.5,
            closure_gap: 30,
            closure_distance: 2.0,
            closure_hits: 0.8,
            closure_confidence: 0.999,
        }
    }
}

/// A loop closure the graph took: the two keyframes' stamps and the relative pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Closure {
    /// The old keyframe's stamp, ns.
    pub from_ns: u64,
    /// The new keyframe's stamp, ns.
    pub to_ns: u64,
    /// The new keyframe in the old one's frame.
    pub relative: Pose2,
    /// Its covariance.
    pub covariance: Matrix3<f64>,
}

/// A keyframe: its stamp, its scan's returns (robot frame), and those with a normal for the
/// maps.
#[derive(Debug, Clone)]
struct Keyframe {
    stamp_ns: u64,
    returns: Returns,
    points: Vec<[f64; 2]>,
    normals: Vec<[f64; 2]>,
}

/// The graph SLAM's state.
#[derive(Debug, Clone)]
pub struct GraphSlam {
    settings: GraphSettings,
    mount: Pose2,
    graph: PoseGraph,
    keyframes: Vec<Keyframe>,
    /// The last keyframe's marginal covariance.
    keyframe_cov: Matrix3<f64>,
    /// The odometry since the last keyframe (its frame) and its covariance.
    odo: Pose2,
    odo_cov: Matrix3<f64>,
    /// The scan waiting for its step.
    pending: Option<(u64, Returns)>,
    /// The local map of the last keyframes, rebuilt when they change.
    local: Option<LocalMap>,
    /// The pose now (the last keyframe's ⊕ the last match since) and its covariance.
    pose: Pose2,
    cov: Matrix3<f64>,
    closures: Vec<Closure>,
    /// Every step's pose as its keyframe's ⊕ the relative pose: (stamp, keyframe, relative).
    steps: Vec<(u64, usize, Pose2)>,
}

impl GraphSlam {
    /// The SLAM from `start`, its lidar at `mount` on the robot.
    pub fn new(start: Pose2, mount: Pose2, settings: GraphSettings) -> Self {
        Self {
            settings,
            mount,
            graph: PoseGraph::new(start),
            keyframes: Vec::new(),
            keyframe_cov: Matrix3::zeros(),
            odo: Pose2::default(),
            odo_cov: Matrix3::zeros(),
            pending: None,
            local: None,
            pose: start,
            cov: Matrix3::zeros(),
            closures: Vec::new(),
            steps: Vec::new(),
        }
    }

    /// An odometry increment: the pose moved by it, its covariance grown.
    pub fn odometry(&mut self, delta: &OdometryDelta) {
        let q = crate::geometry::mat3(&delta.covariance);
        let u = Pose2::new(delta.dx, delta.dy, delta.dtheta);
        let (odo, j1, j2) = self.odo.compose(&u);
        self.odo_cov = j1 * self.odo_cov * j1.transpose() + j2 * q * j2.transpose();
        self.odo = odo;
        let (pose, j1, j2) = self.pose.compose(&u);
        self.cov = j1 * self.cov * j1.transpose() + j2 * q * j2.transpose();
        self.pose = pose;
    }

    /// A raw scan: its returns, matched at the next step.
    pub fn laser(&mut self, scan: &LaserScan) {
        let points: Vec<[f64; 2]> = scan
            .ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_finite() && **r >= scan.range_min && **r <= scan.range_max)
            .map(|(i, &r)| {
                let a = scan
                    .angles
                    .as_ref()
                    .and_then(|a| a.get(i).copied())
                    .unwrap_or(scan.angle_min + i as f64 * scan.angle_increment);
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        self.pending = Some((scan.stamp_ns, Returns::from_sensor(&points, &self.mount)));
    }

    /// The step of the scan at `stamp_ns`: the waiting scan matched, a keyframe made when due.
    pub fn step(&mut self, stamp_ns: u64) {
        let Some((_, returns)) = self.pending.take() else {
            return;
        };
        if self.keyframes.is_empty() {
            self.add_keyframe(stamp_ns, &returns, None);
            self.steps.push((stamp_ns, 0, Pose2::default()));
            return;
        }
        let last = *self.graph.poses.last().expect("a keyframe");
        let prior = last.oplus(&self.odo);
        // The odometry's relative covariance in world-frame increments of the new pose.
        let (s, c) = last.theta.sin_cos();
        let rot = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        let prior_cov = rot * self.odo_cov * rot.transpose();
        let settings = self.settings.matcher.clone();
        let min_hits = self.settings.min_hits;
        let matched = self
            .local_map()
            .and_then(|map| match_scan(map, &returns, prior, &prior_cov, &settings))
            .filter(|m| m.hits >= min_hits);
        let (pose, rel_cov) = match &matched {
            Some(m) => (m.pose, m.covariance),
            None => (prior, prior_cov),
        };
        let relative = last.inverse().0.oplus(&pose);
        // The pose now, and its covariance: the keyframe's carried through, the match's added.
        let (_, j1, _) = last.compose(&relative);
        self.pose = pose;
        self.cov = j1 * self.keyframe_cov * j1.transpose() + rel_cov;
        if relative.x.hypot(relative.y) >= self.settings.keyframe_distance
            || relative.theta.abs() >= self.settings.keyframe_angle
        {
            self.add_keyframe(stamp_ns, &returns, Some((relative, rel_cov)));
            self.steps.push((stamp_ns, self.keyframes.len() - 1, Pose2::default()));
        } else {
            self.steps.push((stamp_ns, self.keyframes.len() - 1, relative));
        }
    }

    /// A keyframe at the pose now, joined to the last by `edge` (the relative pose and its
    /// covariance, world-frame increments); loop closures tried from it.
    fn add_keyframe(&mut self, stamp_ns: u64, returns: &Returns, edge: Option<(Pose2, Matrix3<f64>)>) {
        let (points, normals) = with_normals(&returns.points);
        self.keyframes.push(Keyframe {
            stamp_ns,
            returns: returns.clone(),
            points,
            normals,
        });
        if let Some((relative, cov)) = edge {
            let from = self.graph.poses.len() - 1;
            let to = self.graph.add_pose(self.pose);
            let information = tangent_information(&self.graph.poses[from], &self.pose, &relative, &cov);
            self.graph.edges.push(Edge {
                from,
                to,
                measured: relative,
                information,
                robust: false,
            });
            let closed = self.close_loops(to);
            if closed {
                let _ = self.graph.optimize(20);
            }
            self.keyframe_cov = self.graph.marginal(to).unwrap_or(self.cov);
            self.pose = self.graph.poses[to];
        }
        self.cov = self.keyframe_cov;
        self.odo = Pose2::default();
        self.odo_cov = Matrix3::zeros();
        self.local = None;
    }

    /// A loop closure from keyframe `to`: the three old keyframes nearest it, matched in turn
    /// over a wide window; the first accepted one a robust edge. Returns whether one was.
    fn close_loops(&mut self, to: usize) -> bool {
        let here = self.graph.poses[to];
        let Some(newest) = to.checked_sub(self.settings.closure_gap) else {
            return false;
        };
        let mut candidates: Vec<(f64, usize)> = (0..newest)
            .map(|k| (self.graph.poses[k].distance(&here), k))
            .filter(|&(d, _)| d <= self.settings.closure_distance)
            .collect();
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
        let returns = self.keyframes[to].returns.clone();
        let mut wide = self.settings.matcher.clone();
        wide.window = wide.window.max(3.0 * self.cov[(0, 0)].max(self.cov[(1, 1)]).sqrt()).min(1.5);
        wide.window_theta = wide.window_theta.max(3.0 * self.cov[(2, 2)].sqrt()).min(0.6);
        let gate = statrs::distribution::ContinuousCDF::inverse_cdf(
            &statrs::distribution::ChiSquared::new(3.0).expect("3 dof"),
            self.settings.closure_confidence,
        );
        let mut closed = false;
        for &(_, k) in candidates.iter().take(3) {
            let map = self.map_of(k.saturating_sub(2)..(k + 3).min(newest));
            let flat = Matrix3::from_diagonal(&nalgebra::Vector3::new(1e4, 1e4, 1e4));
            let Some(m) = match_scan(&map, &returns, here, &flat, &wide) else {
                continue;
            };
            if m.hits < self.settings.closure_hits {
                continue;
            }
            let Some(cov) = scan_covariance(&m) else { continue };
            // The χ² test: the match's pose against the graph's, with both uncertainties.
            let d = nalgebra::Vector3::new(m.pose.x - here.x, m.pose.y - here.y, wrap_angle(m.pose.theta - here.theta));
            let s = cov + self.cov;
            let Some(inv) = s.try_inverse() else { continue };
            if (d.transpose() * inv * d)[(0, 0)] > gate {
                continue;
            }
            let old = self.graph.poses[k];
            let relative = old.inverse().0.oplus(&m.pose);
            let information = tangent_information(&old, &m.pose, &relative, &cov);
            self.graph.edges.push(Edge {
                from: k,
                to,
                measured: relative,
                information,
                robust: true,
            });
            self.closures.push(Closure {
                from_ns: self.keyframes[k].stamp_ns,
                to_ns: self.keyframes[to].stamp_ns,
                relative,
                covariance: cov,
            });
            // One closure a keyframe: a second from the same scan to the old keyframe's
            // neighbour would count the same returns twice.
            closed = true;
            break;
        }
        closed
    }

    /// The local map of the last keyframes (built once per keyframe).
    fn local_map(&mut self) -> Option<&LocalMap> {
        if self.local.is_none() {
            let n = self.keyframes.len();
            let from = n.saturating_sub(self.settings.local_keyframes);
            self.local = Some(self.map_of(from..n));
        }
        self.local.as_ref()
    }

    /// The map of keyframes `range` at their graph poses.
    fn map_of(&self, range: std::ops::Range<usize>) -> LocalMap {
        let (mut points, mut normals) = (Vec::new(), Vec::new());
        for k in range {
            let pose = self.graph.poses[k];
            let (s, c) = pose.theta.sin_cos();
            let kf = &self.keyframes[k];
            for (p, n) in kf.points.iter().zip(&kf.normals) {
                points.push(pose.transform_point(*p));
                normals.push([c * n[0] - s * n[1], s * n[0] + c * n[1]]);
            }
        }
        let reach = self.settings.matcher.window + 1.0;
        LocalMap::new(points, normals, &self.settings.matcher, reach)
    }

    /// The pose now.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }

    /// Its covariance (x, y, θ).
    pub fn covariance(&self) -> Matrix3<f64> {
        self.cov
    }

    /// Every step's pose as the graph has its keyframe now (the keyframe's pose ⊕ the step's
    /// match from it), with its stamp.
    pub fn trajectory(&self) -> Vec<(u64, Pose2)> {
        self.steps
            .iter()
            .map(|&(t, k, rel)| (t, self.graph.poses[k].oplus(&rel)))
            .collect()
    }

    /// The loop closures taken.
    pub fn closures(&self) -> &[Closure] {
        &self.closures
    }
}

/// The scan's own covariance of a match (its information inverted), when it constrains all
/// three directions.
fn scan_covariance(m: &Match) -> Option<Matrix3<f64>> {
    let e = SymmetricEigen::new(m.information);
    (e.eigenvalues.min() > 1e-6 * e.eigenvalues.max().max(1e-300))
        .then(|| m.information.try_inverse())
        .flatten()
}

/// The information of a relative-pose edge from `a` to `b` measuring `relative`, given the
/// covariance `cov` of b's world-frame increments with a fixed: mapped into the residual's
/// tangent space by its Jacobian, `Ω = J⁻ᵀ cov⁻¹ J⁻¹`.
fn tangent_information(a: &Pose2, b: &Pose2, relative: &Pose2, cov: &Matrix3<f64>) -> Matrix3<f64> {
    let (_, _, jb) = between_residual(a, b, relative);
    let floored = cov + Matrix3::from_diagonal(&nalgebra::Vector3::new(1e-12, 1e-12, 1e-12));
    match (jb.try_inverse(), floored.try_inverse()) {
        (Some(ji), Some(info)) => ji.transpose() * info * ji,
        _ => Matrix3::zeros(),
    }
}

/// Each point with the normal of the points around it (±2 beams within 0.1 m; principal
/// axes of their scatter); points without enough neighbours are left out.
fn with_normals(points: &[[f64; 2]]) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let (mut out, mut normals) = (Vec::new(), Vec::new());
    for (i, p) in points.iter().enumerate() {
        let near: Vec<[f64; 2]> = points[i.saturating_sub(2)..(i + 3).min(points.len())]
            .iter()
            .filter(|q| (q[0] - p[0]).hypot(q[1] - p[1]) <= 0.1)
            .copied()
            .collect();
        if near.len() < 3 {
            continue;
        }
        let n = near.len() as f64;
        let mean = near.iter().fold([0.0; 2], |m, q| [m[0] + q[0] / n, m[1] + q[1] / n]);
        let mut c = Matrix2::zeros();
        for q in &near {
            let d = nalgebra::Vector2::new(q[0] - mean[0], q[1] - mean[1]);
            c += d * d.transpose();
        }
        let e = SymmetricEigen::new(c);
        let k = if e.eigenvalues[0] <= e.eigenvalues[1] { 0 } else { 1 };
        let v = e.eigenvectors.column(k);
        out.push(*p);
        normals.push([v[0], v[1]]);
    }
    (out, normals)
}
