#!/usr/bin/env python3
"""The smallest valid estimator: dead reckoning with its covariance propagated. Copy it to start
your own.

    mjslam run scenarios/two_rows.toml --estimator-cmd "python3 examples/estimators/odometry.py"

Each odometry increment u (dx, dy, dtheta in the robot frame, covariance Q) is compounded onto
the pose, x <- x (+) u, and the covariance propagated, P <- J1 P J1^T + J2 Q J2^T; the scans are
answered with the pose and covariance, no map.
"""

import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))
from mjslam_estimator import Estimator, compose, pose, run  # noqa: E402


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def transpose(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]


class DeadReckoning(Estimator):
    name = "odometry.py"
    version = "1"
    provides = {"covariance": True, "map": False, "decisions": False}

    def start(self, description):
        s = description["start"]
        self.x = (s["x"], s["y"], s["theta"])
        self.p = [[0.0] * 3 for _ in range(3)]

    def odometry(self, delta):
        u = (delta["dx"], delta["dy"], delta["dtheta"])
        s, c = math.sin(self.x[2]), math.cos(self.x[2])
        j1 = [[1.0, 0.0, -s * u[0] - c * u[1]], [0.0, 1.0, c * u[0] - s * u[1]], [0.0, 0.0, 1.0]]
        j2 = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        a = matmul(matmul(j1, self.p), transpose(j1))
        b = matmul(matmul(j2, delta["covariance"]), transpose(j2))
        self.p = [[a[i][j] + b[i][j] for j in range(3)] for i in range(3)]
        self.x = compose(self.x, u)

    def scan(self, stamp_ns, marks, lines):
        return {"pose": pose(*self.x), "covariance": self.p}


if __name__ == "__main__":
    run(DeadReckoning())
