#!/usr/bin/env python3
"""Dead reckoning that hands the testbed a map made elsewhere (for the tests of an estimator's
own grid and of a smoother's final trajectory: tests/suite/grids.rs).

    given_map.py grid MAP.yaml     sends the map_server map MAP.yaml (and its PGM) as its own
                                   grid, in its first estimate only (it stands until the next)
    given_map.py final TRAJ.tum    a "smoother": at the end, TRAJ.tum's poses are its final
                                   trajectory

Between scans it follows the odometry (examples/estimators/odometry.py's pose, without the
covariance): the map it hands over is all that differs from dead reckoning.
"""

import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))
from mjslam_estimator import Estimator, compose, grid, pose, run  # noqa: E402

mode, path = sys.argv[1], sys.argv[2]


def read_map_server(yaml_path):
    """A map_server map (trinary): the YAML's image, resolution, origin, thresholds, negate."""
    keys = {}
    with open(yaml_path) as f:
        for line in f:
            if ":" in line:
                k, v = line.split(":", 1)
                keys[k.strip()] = v.strip()
    origin = [float(v) for v in keys["origin"].strip("[]").split(",")]
    image = os.path.join(os.path.dirname(yaml_path), keys["image"])
    occupied, free = float(keys["occupied_thresh"]), float(keys["free_thresh"])
    negate = int(keys["negate"])
    with open(image, "rb") as f:
        data = f.read()
    # P5 header: magic, width, height, maxval, each after whitespace or a comment line.
    fields, at = [], 0
    while len(fields) < 4:
        while data[at:at + 1].isspace():
            at += 1
        if data[at:at + 1] == b"#":
            at = data.index(b"\n", at)
            continue
        start = at
        while not data[at:at + 1].isspace():
            at += 1
        fields.append(data[start:at])
    if fields[0] != b"P5":
        raise SystemExit("%s: not a binary PGM" % image)
    width, height, maxval = int(fields[1]), int(fields[2]), int(fields[3])
    pixels = data[at + 1:at + 1 + width * height]
    cells = []
    # The image's first row is the map's top (highest y): the grid's rows go up from row 0.
    for j in range(height - 1, -1, -1):
        for i in range(width):
            p = pixels[j * width + i]
            occ = p / maxval if negate else (maxval - p) / maxval
            cells.append(100 if occ > occupied else 0 if occ < free else -1)
    return grid(float(keys["resolution"]), origin[:2], width, height, cells)


def read_tum(tum_path):
    poses = []
    with open(tum_path) as f:
        for line in f:
            if not line.strip() or line.startswith("#"):
                continue
            t, x, y, _z, _qx, _qy, qz, qw = line.split()
            sec, _, frac = t.partition(".")
            stamp = int(sec) * 1_000_000_000 + int(frac.ljust(9, "0")[:9])
            poses.append({"stamp_ns": stamp, "pose": pose(float(x), float(y), 2.0 * math.atan2(float(qz), float(qw)))})
    return poses


class GivenMap(Estimator):
    name = "given_map.py"
    version = "1"
    provides = {"covariance": False, "map": False, "decisions": False,
                "grid": mode == "grid", "trajectory": mode == "final"}

    def start(self, description):
        s = description["start"]
        self.x = (s["x"], s["y"], s["theta"])
        self.grid = read_map_server(path) if mode == "grid" else None

    def odometry(self, delta):
        self.x = compose(self.x, (delta["dx"], delta["dy"], delta["dtheta"]))

    def scan(self, stamp_ns, marks, lines):
        estimate = {"pose": pose(*self.x)}
        if self.grid is not None:
            estimate["grid"], self.grid = self.grid, None
        return estimate

    def end(self):
        return {"trajectory": read_tum(path)} if mode == "final" else None


if __name__ == "__main__":
    run(GivenMap())
