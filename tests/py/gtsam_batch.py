"""GTSAM as the oracle of mjslam's batch least squares on a dataset in GTSAM's planar format.

    python gtsam_batch.py DATASET START_TUM START_MAP OURS_TUM OURS_MAP

Builds the factor graph with GTSAM's own loader (`gtsam.load2D`: BetweenFactor<Pose2> for each
ODOMETRY record, BearingRangeFactor2D for each LANDMARK/BR record, the loader's noise models),
holds the first pose at the origin with a NonlinearEquality (mjslam's gauge: x0 fixed), starts
Levenberg-Marquardt from START (mjslam's filter estimate: a TUM file with one pose per
trajectory pose, in the file's pose order, and a map.csv in mjslam's layout, `kind,uid,label,x_or_rho,y_or_phi,cov_00,...`; START_TUM `-`
starts from load2D's dead reckoning instead), and prints as JSON:

- `error`: GTSAM's graph error (1/2 sum of squared whitened residuals) at its solution, its
  iterations and time, the solution's poses (x, y, theta) and landmarks by id;
- `error_at_ours`: GTSAM's error at mjslam's solution (OURS_TUM, OURS_MAP);
- `filter_vs_optimum`: the filter's map (START_MAP with its covariances) against GTSAM's
  landmarks, computed here independently of mjslam: RMS distance, RMS after the best rigid
  motion (Kabsch by SVD), and the fraction of GTSAM's landmarks inside the filter's own 95%
  ellipses (d' S^-1 d < chi2_2(0.95) = -2 ln 0.05).
"""

import csv
import importlib.metadata
import json
import math
import sys
import time

import gtsam
import numpy as np


def pose_ids(path):
    """The pose ids in trajectory order: the first ODOMETRY record's i, then each j."""
    ids = []
    with open(path) as f:
        for line in f:
            p = line.split()
            if p and p[0] == "ODOMETRY":
                if not ids:
                    ids.append(int(p[1]))
                ids.append(int(p[2]))
    return ids


def read_tum(path):
    poses = []
    with open(path) as f:
        for line in f:
            if line.startswith("#") or not line.strip():
                continue
            v = [float(x) for x in line.split()]
            _, x, y, _, _, _, qz, qw = v
            poses.append((x, y, 2.0 * math.atan2(qz, qw)))
    return poses


def read_map(path):
    out = {}
    with open(path) as f:
        for row in csv.DictReader(f):
            out[row["label"]] = row
    return out


def values_from(ids, poses, landmarks, keys):
    v = gtsam.Values()
    if len(poses) != len(ids):
        sys.exit(f"gtsam_batch: {len(poses)} poses in the TUM file, {len(ids)} in the dataset")
    for i, (x, y, th) in zip(ids, poses):
        v.insert(i, gtsam.Pose2(x, y, th))
    for key in keys:
        name = gtsam.DefaultKeyFormatter(key)
        row = landmarks[name[1:]]
        v.insert(key, np.array([float(row["x_or_rho"]), float(row["y_or_phi"])]))
    return v


def main():
    dataset, start_tum, start_map, ours_tum, ours_map = sys.argv[1:6]
    graph, _ = gtsam.load2D(dataset)
    ids = pose_ids(dataset)
    landmark_keys = sorted(
        {k for i in range(graph.size()) for k in graph.at(i).keys() if gtsam.Symbol(k).chr() == ord("l")}
    )
    if start_tum == "-":
        # GTSAM's own start: load2D's dead reckoning.
        start = gtsam.load2D(dataset)[1]
    else:
        start = values_from(ids, read_tum(start_tum), read_map(start_map), landmark_keys)
    ours = values_from(ids, read_tum(ours_tum), read_map(ours_map), landmark_keys)

    fixed = gtsam.NonlinearFactorGraph(graph)
    fixed.add(gtsam.NonlinearEqualityPose2(ids[0], start.atPose2(ids[0])))
    params = gtsam.LevenbergMarquardtParams()
    # Tighter than GTSAM's defaults (1e-5), so that its solution is the optimum to well
    # within the comparison's 1e-6.
    params.setRelativeErrorTol(1e-12)
    params.setAbsoluteErrorTol(1e-12)
    params.setMaxIterations(100)
    t = time.perf_counter()
    opt = gtsam.LevenbergMarquardtOptimizer(fixed, start, params)
    result = opt.optimize()
    seconds = time.perf_counter() - t

    # The filter's map against GTSAM's landmarks.
    filt = read_map(start_map)
    p, q, inside = [], [], 0
    for key in landmark_keys:
        name = gtsam.DefaultKeyFormatter(key)[1:]
        row = filt[name]
        m = np.array([float(row["x_or_rho"]), float(row["y_or_phi"])])
        c = np.array([[float(row["cov_00"]), float(row["cov_01"])], [float(row["cov_01"]), float(row["cov_11"])]])
        g = result.atPoint2(key)
        d = g - m
        inside += float(d @ np.linalg.solve(c, d)) < -2.0 * math.log(0.05)
        p.append(m)
        q.append(g)
    p, q = np.array(p), np.array(q)
    rms = float(np.sqrt(np.mean(np.sum((q - p) ** 2, axis=1))))
    pc, qc = p.mean(axis=0), q.mean(axis=0)
    u, _, vt = np.linalg.svd((p - pc).T @ (q - qc))
    r = vt.T @ np.diag([1.0, np.linalg.det(vt.T @ u.T)]) @ u.T
    aligned = (r @ (p - pc).T).T + qc
    rms_aligned = float(np.sqrt(np.mean(np.sum((q - aligned) ** 2, axis=1))))

    json.dump(
        {
            "gtsam": importlib.metadata.version("gtsam"),
            "factors": graph.size(),
            "initial_error": graph.error(start),
            "error": graph.error(result),
            "constraint_error": fixed.error(result) - graph.error(result),
            "error_at_ours": graph.error(ours),
            "iterations": opt.iterations(),
            "seconds": seconds,
            "poses": [[result.atPose2(i).x(), result.atPose2(i).y(), result.atPose2(i).theta()] for i in ids],
            "landmarks": {
                gtsam.DefaultKeyFormatter(k)[1:]: list(result.atPoint2(k)) for k in landmark_keys
            },
            "filter_vs_optimum": {
                "landmarks": len(landmark_keys),
                "rms": rms,
                "rms_aligned": rms_aligned,
                "inside_own_95": inside / len(landmark_keys),
            },
        },
        sys.stdout,
    )


main()
