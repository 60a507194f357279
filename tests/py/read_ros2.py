"""Reads a ros2-profile MCAP with rosbags (the ROS 2 Humble type store, plus the bag's own
definition of mjslam_msgs/msg/Record) and prints, as JSON: the header's profile, the schema and
message encodings and the summary's message count (PyPI `mcap`), the messages per topic (every
one deserialized), the first scan's ranges, and the largest gap between map → odom → base_link on
/tf and the SLAM step's pose at the same stamp (m, rad); the first ten /imu messages' fields (a
robot with an IMU); of /map and /truth/map each message's stamp and the last one's frame, size,
origin and cells by class (the occupancy grids)."""
import json
import math
import sys
from collections import Counter

from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

store = get_typestore(Stores.ROS2_HUMBLE)
counts = Counter()
first_scan = None
map_odom, odom_base, steps = {}, {}, {}
types = {}
imu = []
grids = {}
with Reader(sys.argv[1]) as reader:
    for c in reader.connections:
        if c.msgtype not in store.types:
            types.update(get_types_from_msg(c.msgdef.data.split("=" * 80)[0], c.msgtype))
    store.register(types)
    for c, _, raw in reader.messages():
        m = store.deserialize_cdr(raw, c.msgtype)
        counts[c.topic] += 1
        if c.topic == "/scan" and first_scan is None:
            # JSON has no infinity: no return (+inf) and dropouts (NaN) become null.
            first_scan = [float(r) if math.isfinite(r) else None for r in m.ranges]
        elif c.topic == "/tf":
            for t in m.transforms:
                ns = t.header.stamp.sec * 10**9 + t.header.stamp.nanosec
                q = t.transform.rotation
                pose = (t.transform.translation.x, t.transform.translation.y, 2 * math.atan2(q.z, q.w))
                key = (t.header.frame_id, t.child_frame_id)
                if key == ("map", "odom"):
                    map_odom[ns] = pose
                elif key == ("odom", "base_link"):
                    odom_base[ns] = pose
        elif c.topic == "/imu" and len(imu) < 10:
            imu.append({
                "stamp_ns": m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                "frame_id": m.header.frame_id,
                "angular_velocity": [m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z],
                "linear_acceleration": [m.linear_acceleration.x, m.linear_acceleration.y,
                                        m.linear_acceleration.z],
                "angular_velocity_covariance": [float(v) for v in m.angular_velocity_covariance],
                "linear_acceleration_covariance": [float(v) for v in m.linear_acceleration_covariance],
                "orientation_covariance": [float(v) for v in m.orientation_covariance],
            })
        elif c.topic in ("/map", "/truth/map"):
            g = grids.setdefault(c.topic, {"times": []})
            g["times"].append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
            data = [int(v) for v in m.data]
            g.update({
                "frame_id": m.header.frame_id,
                "resolution": float(m.info.resolution),
                "size": [m.info.width, m.info.height],
                "origin": [m.info.origin.position.x, m.info.origin.position.y],
                "cells": len(data),
                "occupied": sum(1 for v in data if v >= 65),
                "free": sum(1 for v in data if 0 <= v <= 25),
                "unknown": sum(1 for v in data if v < 0),
                "out_of_range": sum(1 for v in data if v > 100 or v < -1),
            })
        elif c.topic == "/mjslam/slam_step":
            s = json.loads(m.json)
            steps[s["stamp_ns"]] = (s["pose"]["x"], s["pose"]["y"], s["pose"]["theta"])


def compose(a, b):
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


gap_xy, gap_theta, checked = 0.0, 0.0, 0
for ns, correction in map_odom.items():
    if ns in odom_base and ns in steps:
        p, s = compose(correction, odom_base[ns]), steps[ns]
        gap_xy = max(gap_xy, math.hypot(p[0] - s[0], p[1] - s[1]))
        gap_theta = max(gap_theta, abs(wrap(p[2] - s[2])))
        checked += 1
# The file itself, with the PyPI `mcap` reader: profile, encodings, statistics.
from mcap.reader import make_reader

with open(sys.argv[1], "rb") as f:
    mcap_reader = make_reader(f)
    header = mcap_reader.get_header()
    summary = mcap_reader.get_summary()
schema_encodings = sorted({s.encoding for s in summary.schemas.values()})
message_encodings = sorted({c.message_encoding for c in summary.channels.values()})
print(json.dumps({
    "profile": header.profile,
    "schema_encodings": schema_encodings,
    "message_encodings": message_encodings,
    "statistics_messages": summary.statistics.message_count if summary.statistics else None,
    "counts": counts,
    "first_scan": first_scan,
    "tf_checked": checked,
    "tf_gap_xy": gap_xy,
    "tf_gap_theta": gap_theta,
    "custom_types": sorted(types),
    "imu": imu,
    "grids": grids,
}))
