"""Reads the Foxglove scene and transforms of an MCAP with the PyPI `mcap` reader and
`mcap-protobuf-support`, and prints JSON: for /scene/world the log times and, of its first
message, the number of wall lines and each cylinder's base height (centre z − height / 2) and
height; the number of /scene/map messages and how many of them carry the robot's ellipse
(entity `slam_robot`) and the map (entity `slam`); /tf's message count and the (parent, child)
pairs."""
import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

out = {"world_times": [], "world_lines": None, "cylinders": [], "map_messages": 0,
       "map_entities": {},
       "tf_messages": 0, "tf_frames": []}
frames = set()
with open(sys.argv[1], "rb") as f:
    for _, channel, message, proto in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=["/scene/world", "/scene/map", "/tf"]):
        if channel.topic == "/scene/world":
            out["world_times"].append(message.log_time)
            if out["world_lines"] is None:
                e = proto.entities[0]
                out["world_lines"] = len(e.lines)
                out["cylinders"] = [[c.pose.position.z - c.size.z / 2, c.size.z] for c in e.cylinders]
        elif channel.topic == "/scene/map":
            out["map_messages"] += 1
            for e in proto.entities:
                out["map_entities"][e.id] = out["map_entities"].get(e.id, 0) + 1
        else:
            out["tf_messages"] += 1
            frames.update((t.parent_frame_id, t.child_frame_id) for t in proto.transforms)
out["tf_frames"] = sorted(frames)
print(json.dumps(out))
