"""The APE RMSE (translation, no alignment) between two pose topics of a ROS 2 bag, as
`evo_ape bag2 BAG REF EST` computes it: evo's own bag reader (through rosbags), its timestamp
association, its metric. Prints JSON.

usage: evo_bag_ape.py BAG.mcap /reference/topic /estimate/topic"""
import json
import sys

from evo.core import metrics, sync
from evo.tools import file_interface
from rosbags.rosbag2 import Reader

with Reader(sys.argv[1]) as reader:
    ref = file_interface.read_bag_trajectory(reader, sys.argv[2])
    est = file_interface.read_bag_trajectory(reader, sys.argv[3])
ref, est = sync.associate_trajectories(ref, est, max_diff=0.001)
ape = metrics.APE(metrics.PoseRelation.translation_part)
ape.process_data((ref, est))
print(json.dumps({"poses": ref.num_poses, "ape_rmse": ape.get_statistic(metrics.StatisticsType.rmse)}))
