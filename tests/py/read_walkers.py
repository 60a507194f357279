"""The walkers in a run's logs: from the MCAP (PyPI `mcap` reader, with mcap-protobuf-support for
`/scene/walkers`) every `/truth/walkers` message and every cylinder of `/scene/walkers`, and from
the .rrd (rerun-sdk 0.36.3) every position of each `world/truth/walkers/NAME` entity on the
`sim_time` timeline, as JSON.

usage: read_walkers.py RUN.mcap RUN.rrd
"""
import json
import sys

import rerun.experimental as rrx
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

mcap_path, rrd_path = sys.argv[1], sys.argv[2]
truth, scene = [], []
with open(mcap_path, "rb") as f:
    reader = make_reader(f)
    protobuf = DecoderFactory()
    for schema, channel, message in reader.iter_messages(
        topics=["/truth/walkers", "/scene/walkers"]
    ):
        if channel.topic == "/truth/walkers":
            truth.append({"t_ns": message.log_time, "walkers": json.loads(message.data)})
        else:
            decoded = protobuf.decoder_for(channel.message_encoding, schema)(message.data)
            cylinders = [
                {
                    "x": c.pose.position.x,
                    "y": c.pose.position.y,
                    "z": c.pose.position.z,
                    "diameter": c.size.x,
                    "height": c.size.z,
                }
                for e in decoded.entities
                for c in e.cylinders
            ]
            scene.append({"t_ns": message.log_time, "cylinders": cylinders})

rrd = {}
for chunk in rrx.RrdReader(rrd_path).stream():
    path = chunk.entity_path
    if "/world/truth/walkers/" not in path or chunk.is_static:
        continue
    batch = chunk.to_record_batch()
    names = batch.schema.names
    times = batch.column(names.index("sim_time")).to_pylist()
    positions = batch.column(names.index("Points2D:positions")).to_pylist()
    rows = rrd.setdefault(path.rsplit("/", 1)[-1], [])
    for t, p in zip(times, positions):
        rows.append({"t_s": t.total_seconds(), "x": p[0][0], "y": p[0][1]})
print(json.dumps({"truth": truth, "scene": scene, "rrd": rrd}))
