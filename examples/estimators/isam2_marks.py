#!/usr/bin/env python3
"""GTSAM's iSAM2 over identified marks: a smoother in the testbed's closed loop.

    mjslam run scenarios/two_rows.toml \
        --estimator-cmd ".venv/bin/python examples/estimators/isam2_marks.py"

(GTSAM from PyPI, `gtsam==4.3.0` with `numpy==2.4.6`: scripts/requirements-test.txt.)

The factor graph: a prior on the start pose (known: the map frame is anchored there), a
`BetweenFactorPose2` per scan from the odometry increments since the last one (compounded,
their covariance propagated: `P <- J1 P J1^T + J2 Q J2^T`), and a `BearingRangeFactor2D` per
mark seen. The lidar sits at a mount off the robot's origin, which a bearing-range factor does
not know: each observation is moved to the robot frame first (the point, exactly; its 2x2
covariance through the transform's Jacobian, to first order). After each scan iSAM2 updates;
the estimate reported is the newest pose (the smoother's estimate now, given everything so
far), its covariance iSAM2's marginal (GTSAM's Pose2 tangent is in the body frame: rotated into
the world's x, y), and the map with each mark's marginal. At the end, the smoothed poses of
every scan are its final trajectory (`provides.trajectory`): the testbed maps the raw scans
again from them, so its occupancy grid is the smoother's, not the filter-like newest poses'. No decisions: with ids the
association is the testbed's to score, and iSAM2 has no per-observation innovation test.
"""

import math
import os
import sys

import gtsam
import numpy as np
from gtsam.symbol_shorthand import L, X

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))
from mjslam_estimator import Estimator, compose, pose, run  # noqa: E402

# Variance floor of an odometry factor, m² and rad²: a straight drive's sideways variance is
# ~1e-16, which GTSAM's Cholesky of the information matrix does not survive.
FLOOR = 1e-12


class Isam2Marks(Estimator):
    name = "isam2_marks.py"
    version = "1"
    provides = {"covariance": True, "map": True, "decisions": False, "trajectory": True}

    def start(self, description):
        if not description["known_correspondence"]:
            raise SystemExit("isam2_marks.py needs known correspondence (marks with ids)")
        s = description["start"]
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(0.01)
        params.relinearizeSkip = 1
        self.isam = gtsam.ISAM2(params)
        self.graph = gtsam.NonlinearFactorGraph()
        self.values = gtsam.Values()
        start = gtsam.Pose2(s["x"], s["y"], s["theta"])
        prior = gtsam.noiseModel.Diagonal.Sigmas(np.array([1e-6, 1e-6, 1e-6]))
        self.graph.add(gtsam.PriorFactorPose2(X(0), start, prior))
        self.values.insert(X(0), start)
        self.k = 0
        self.stamps = [0]                         # the stamp of each pose X(k)
        self.pose = (s["x"], s["y"], s["theta"])  # the newest pose's estimate
        self.delta = (0.0, 0.0, 0.0)              # odometry since it, compounded
        self.q = np.zeros((3, 3))
        self.moved = False
        self.marks = {}                           # id -> landmark index
        self.cov = np.zeros((3, 3))
        self.map = []

    def odometry(self, delta):
        u = (delta["dx"], delta["dy"], delta["dtheta"])
        s, c = math.sin(self.delta[2]), math.cos(self.delta[2])
        j1 = np.array([[1.0, 0.0, -s * u[0] - c * u[1]], [0.0, 1.0, c * u[0] - s * u[1]], [0.0, 0.0, 1.0]])
        j2 = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self.q = j1 @ self.q @ j1.T + j2 @ np.array(delta["covariance"]) @ j2.T
        self.delta = compose(self.delta, u)
        self.moved = True

    def scan(self, stamp_ns, marks, lines):
        here = self.pose
        if self.moved:
            # A new pose, tied to the last by the odometry since.
            # The increment's covariance is in the frame of its start; GTSAM's between factor
            # takes it in the tangent space at its end: rotated by the increment's heading.
            c, s = math.cos(self.delta[2]), math.sin(self.delta[2])
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            q = rot.T @ self.q @ rot
            noise = gtsam.noiseModel.Gaussian.Covariance(0.5 * (q + q.T) + FLOOR * np.eye(3))
            d = gtsam.Pose2(*self.delta)
            self.graph.add(gtsam.BetweenFactorPose2(X(self.k), X(self.k + 1), d, noise))
            self.k += 1
            self.stamps.append(stamp_ns)
            here = compose(self.pose, self.delta)
            self.values.insert(X(self.k), gtsam.Pose2(*here))
            self.delta, self.q, self.moved = (0.0, 0.0, 0.0), np.zeros((3, 3)), False
        if marks:
            m = marks["sensor"]
            mount = (m["x"], m["y"], m["theta"])
            for obs in marks["marks"]:
                r, b = obs["range"], obs["bearing"]
                # The point in the sensor frame, then in the robot's.
                ps = (r * math.cos(b), r * math.sin(b))
                cm, sm = math.cos(mount[2]), math.sin(mount[2])
                pr = (mount[0] + cm * ps[0] - sm * ps[1], mount[1] + sm * ps[0] + cm * ps[1])
                rr = math.hypot(pr[0], pr[1])
                br = math.atan2(pr[1], pr[0])
                # d(ps)/d(r, b), d(pr)/d(ps) = Rot(mount), d(rr, br)/d(pr).
                a = np.array([[math.cos(b), -r * math.sin(b)], [math.sin(b), r * math.cos(b)]])
                rot = np.array([[cm, -sm], [sm, cm]])
                h = np.array([[pr[0] / rr, pr[1] / rr], [-pr[1] / rr**2, pr[0] / rr**2]])
                jac = h @ rot @ a
                cov = jac @ np.array(obs["covariance"]) @ jac.T
                key = obs.get("id")
                if key is None:
                    raise SystemExit("isam2_marks.py needs known correspondence (marks with ids)")
                if key not in self.marks:
                    self.marks[key] = len(self.marks)
                    c, s = math.cos(here[2]), math.sin(here[2])
                    self.values.insert(
                        L(self.marks[key]),
                        np.array([here[0] + c * pr[0] - s * pr[1], here[1] + s * pr[0] + c * pr[1]]),
                    )
                noise = gtsam.noiseModel.Gaussian.Covariance(cov)
                self.graph.add(
                    gtsam.BearingRangeFactor2D(X(self.k), L(self.marks[key]), gtsam.Rot2(br), rr, noise)
                )
        self.isam.update(self.graph, self.values)
        self.graph = gtsam.NonlinearFactorGraph()
        self.values = gtsam.Values()
        estimate = self.isam.calculateEstimate()
        p = estimate.atPose2(X(self.k))
        self.pose = (p.x(), p.y(), p.theta())
        # The marginal in the body frame, rotated into the world's x, y.
        c, s = math.cos(p.theta()), math.sin(p.theta())
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        local = self.isam.marginalCovariance(X(self.k))
        cov = rot @ local @ rot.T
        cov = 0.5 * (cov + cov.T)
        features = []
        for key, j in self.marks.items():
            mean = estimate.atPoint2(L(j))
            mc = self.isam.marginalCovariance(L(j))
            features.append({"id": j, "kind": "point", "mean": [float(mean[0]), float(mean[1])],
                             "covariance": (0.5 * (mc + mc.T)).tolist(), "label": key})
        return {"pose": pose(*self.pose), "covariance": cov.tolist(), "map": features}

    def end(self):
        estimate = self.isam.calculateEstimate()
        poses = [estimate.atPose2(X(k)) for k in range(self.k + 1)]
        return {"trajectory": [{"stamp_ns": t, "pose": pose(p.x(), p.y(), p.theta())}
                               for t, p in zip(self.stamps, poses)]}


if __name__ == "__main__":
    run(Isam2Marks())
