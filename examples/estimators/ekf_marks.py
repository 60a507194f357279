#!/usr/bin/env python3
"""EKF SLAM over distinguishable marks seen by range and bearing, in numpy: the filter of the
lecture mjslam comes from ("EKF SLAM over distinguishable marks"), written from its equations
(not from the testbed's Rust), as a process estimator for the testbed.

    mjslam run scenarios/two_rows.toml --estimator-cmd "python3 examples/estimators/ekf_marks.py"

State: the robot's pose (x, y, theta) and every mark's position, one Gaussian N(mu, P).

Prediction with an odometry increment u = (dx, dy, dtheta) in the robot frame, covariance Q:
    x' = x (+) u,   F = d(x (+) u)/dx,   G = d(x (+) u)/du
    P_rr' = F P_rr F^T + G Q G^T,   P_rm' = F P_rm           (marks do not move)

Observation of mark m = (mx, my) from the sensor at s = x (+) mount, z = (range, bearing):
    d = m - s_xy,  q = d^T d
    h = (sqrt(q), atan2(d_y, d_x) - s_theta)
    H_s = [[-dx/r, -dy/r, 0], [dy/q, -dx/q, -1]] (w.r.t. the sensor pose), H_m = [[dx/r, dy/r], [-dy/q, dx/q]]
    H_x = H_s . d(x (+) mount)/dx
Update (one observation at a time):  S = H P H^T + R,  K = P H^T S^-1,  mu += K nu,
    P = (I - K H) P (I - K H)^T + K R K^T   (Joseph form)
A mark seen for the first time joins the state from the inverse model
    m = s_xy + r (cos(s_theta + b), sin(s_theta + b)),
    P_mm = Gx P_rr Gx^T + Gz R Gz^T,  P_mx = Gx P_r.
Marks are identified by their ids (the scenario must grant known correspondence).
"""

import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))
from mjslam_estimator import Estimator, new, pose, run, updated, wrap  # noqa: E402


def oplus(a, b):
    """a (+) b and its Jacobians with respect to a and to b."""
    s, c = math.sin(a[2]), math.cos(a[2])
    out = np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap(a[2] + b[2])])
    ja = np.array([[1.0, 0.0, -s * b[0] - c * b[1]], [0.0, 1.0, c * b[0] - s * b[1]], [0.0, 0.0, 1.0]])
    jb = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return out, ja, jb


class EkfMarks(Estimator):
    name = "ekf_marks.py"
    version = "1"
    provides = {"covariance": True, "map": True, "decisions": True}

    def start(self, description):
        if not description["known_correspondence"]:
            raise SystemExit("ekf_marks.py needs known correspondence (marks with ids)")
        s = description["start"]
        self.mu = np.array([s["x"], s["y"], s["theta"]])
        self.P = np.zeros((3, 3))
        self.index = {}   # mark id -> position of its x in the state
        self.uid = {}     # mark id -> feature id reported

    def odometry(self, delta):
        u = (delta["dx"], delta["dy"], delta["dtheta"])
        x, F, G = oplus(self.mu[:3], u)
        Q = np.array(delta["covariance"])
        self.mu[:3] = x
        P = self.P
        P[:3, :3] = F @ P[:3, :3] @ F.T + G @ Q @ G.T
        P[:3, 3:] = F @ P[:3, 3:]
        P[3:, :3] = P[:3, 3:].T

    def scan(self, stamp_ns, marks, lines):
        decisions = []
        if marks:
            mount = marks["sensor"]
            mount = (mount["x"], mount["y"], mount["theta"])
            for i, obs in enumerate(marks["marks"]):
                z = np.array([obs["range"], obs["bearing"]])
                R = np.array(obs["covariance"])
                mark = obs.get("id")
                if mark is None:
                    raise SystemExit("ekf_marks.py needs known correspondence (marks with ids)")
                if mark in self.index:
                    decisions.append(self.update(i, mark, z, R, mount))
                else:
                    decisions.append(self.augment(i, mark, z, R, mount))
        return {
            "pose": pose(*self.mu[:3]),
            "covariance": self.P[:3, :3].tolist(),
            "map": [
                {"id": self.uid[m], "kind": "point", "mean": self.mu[j:j + 2].tolist(),
                 "covariance": self.P[j:j + 2, j:j + 2].tolist(), "label": m}
                for m, j in self.index.items()
            ],
            "decisions": decisions,
        }

    def update(self, i, mark, z, R, mount):
        j = self.index[mark]
        s, Js, _ = oplus(self.mu[:3], mount)
        d = self.mu[j:j + 2] - s[:2]
        q = float(d @ d)
        r = math.sqrt(q)
        zhat = np.array([r, wrap(math.atan2(d[1], d[0]) - s[2])])
        Hs = np.array([[-d[0] / r, -d[1] / r, 0.0], [d[1] / q, -d[0] / q, -1.0]])
        Hm = np.array([[d[0] / r, d[1] / r], [-d[1] / q, d[0] / q]])
        n = len(self.mu)
        H = np.zeros((2, n))
        H[:, :3] = Hs @ Js
        H[:, j:j + 2] = Hm
        nu = z - zhat
        nu[1] = wrap(nu[1])
        S = H @ self.P @ H.T + R
        Sinv = np.linalg.inv(S)
        K = self.P @ H.T @ Sinv
        self.mu = self.mu + K @ nu
        self.mu[2] = wrap(self.mu[2])
        A = np.eye(n) - K @ H
        self.P = A @ self.P @ A.T + K @ R @ K.T
        return updated("point", i, self.uid[mark], float(nu @ Sinv @ nu))

    def augment(self, i, mark, z, R, mount):
        s, Js, _ = oplus(self.mu[:3], mount)
        a = s[2] + z[1]
        m = np.array([s[0] + z[0] * math.cos(a), s[1] + z[0] * math.sin(a)])
        Gs = np.array([[1.0, 0.0, -z[0] * math.sin(a)], [0.0, 1.0, z[0] * math.cos(a)]])
        Gx = Gs @ Js
        Gz = np.array([[math.cos(a), -z[0] * math.sin(a)], [math.sin(a), z[0] * math.cos(a)]])
        n = len(self.mu)
        P = np.zeros((n + 2, n + 2))
        P[:n, :n] = self.P
        P[n:, n:] = Gx @ self.P[:3, :3] @ Gx.T + Gz @ R @ Gz.T
        P[n:, :n] = Gx @ self.P[:3, :]
        P[:n, n:] = P[n:, :n].T
        self.P = P
        self.mu = np.concatenate([self.mu, m])
        self.index[mark] = n
        self.uid[mark] = len(self.uid)
        return new("point", i, self.uid[mark])


if __name__ == "__main__":
    run(EkfMarks())
