"""Scores a TUM trajectory against a true one with the PyPI `evo` (the library behind evo_ape
and evo_rpe) and prints JSON: the APE RMSE (translation, no alignment, as `evo_ape tum REF EST`)
and, for each path length given, the RPE RMSE of translation (m) and rotation (rad) with
consecutive pairs chosen on the reference (`evo_rpe tum REF EST --delta D --delta_unit m
--pairs_from_reference`, with `--pose_relation trans_part` and `angle_rad`).

usage: evo_metrics.py truth.tum estimate.tum [delta_m ...]"""
import json
import sys

from evo.core import metrics, sync
from evo.tools import file_interface

ref = file_interface.read_tum_trajectory_file(sys.argv[1])
est = file_interface.read_tum_trajectory_file(sys.argv[2])
ref, est = sync.associate_trajectories(ref, est, max_diff=0.01)

ape = metrics.APE(metrics.PoseRelation.translation_part)
ape.process_data((ref, est))
out = {"poses": ref.num_poses, "ape_rmse": ape.get_statistic(metrics.StatisticsType.rmse), "rpe": {}}
for delta in map(float, sys.argv[3:]):
    row = {}
    for name, relation in [("translation", metrics.PoseRelation.translation_part),
                           ("rotation", metrics.PoseRelation.rotation_angle_rad)]:
        rpe = metrics.RPE(relation, delta=delta, delta_unit=metrics.Unit.meters,
                          all_pairs=False, pairs_from_reference=True)
        rpe.process_data((ref, est))
        row[name] = rpe.get_statistic(metrics.StatisticsType.rmse)
        row["pairs"] = len(rpe.error)
    out["rpe"][str(delta)] = row
print(json.dumps(out))
