"""Reads an MCAP file with the PyPI `mcap` reader and prints what it found as JSON.

Every message is read; JSON channels are parsed, protobuf channels decoded against the schema
the file carries (mcap-protobuf-support); /odometry's numbers are printed as decoded. Exits
non-zero on any read or decode error.
"""
import json
import sys
from collections import Counter

from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory

path = sys.argv[1]
counts = Counter()
schemas = {}
encodings = {}
decoded = Counter()
last_time = {}
examples = {}
protobuf = DecoderFactory()
decoders = {}
odometry = []


def odometry_row(o):
    """An /odometry message's numbers: stamp, pose (x, y, θ), then, when it has an increment,
    its start and stamp, (dx, dy, dθ) and the 9 covariance values; a field the message lacks is
    null."""
    has = o.HasField
    row = [o.stamp_ns if has("stamp_ns") else None]
    p = o.pose
    row += [getattr(p, k) if has("pose") and p.HasField(k) else None for k in ("x", "y", "theta")]
    if has("delta"):
        d = o.delta
        row += [getattr(d, k) if d.HasField(k) else None
                for k in ("start_ns", "stamp_ns", "dx", "dy", "dtheta")]
        row += list(d.covariance)
    return row

with open(path, "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        topic = channel.topic
        counts[topic] += 1
        last_time[topic] = max(last_time.get(topic, 0), message.log_time)
        if schema is None or not schema.data:
            raise SystemExit(f"{topic}: no schema")
        schemas[topic] = schema.name
        encodings[topic] = f"{channel.message_encoding}/{schema.encoding}"
        if channel.message_encoding == "json":
            value = json.loads(message.data)
            json.loads(schema.data)  # the schema itself is JSON Schema
        elif channel.message_encoding == "protobuf":
            if channel.id not in decoders:
                decoders[channel.id] = protobuf.decoder_for("protobuf", schema)
            value = decoders[channel.id](message.data)
            if topic == "/odometry":
                odometry.append(odometry_row(value))
            value = type(value).__name__
        else:
            raise SystemExit(f"{topic}: unexpected encoding {channel.message_encoding}")
        decoded[topic] += 1
        if topic not in examples and isinstance(value, dict):
            examples[topic] = sorted(value.keys())
    metadata = [m.name for m in reader.iter_metadata()]
    attachments = [a.name for a in reader.iter_attachments()]
# The chunk records in the file, read front to back (not through the summary's index).
with open(path, "rb") as f:
    chunk_records = sum(isinstance(r, Chunk) for r in StreamReader(f, emit_chunks=True).records)
print(json.dumps({
    "counts": counts,
    "decoded": decoded,
    "schemas": schemas,
    "encodings": encodings,
    "last_time": last_time,
    "keys": examples,
    "odometry": odometry,
    "metadata": metadata,
    "attachments": attachments,
    "chunks": len(summary.chunk_indexes) if summary else 0,
    "chunk_records": chunk_records,
    "statistics_chunks": summary.statistics.chunk_count if summary and summary.statistics else None,
    "compression": sorted({c.compression for c in summary.chunk_indexes}) if summary else [],
    "statistics_messages": summary.statistics.message_count if summary and summary.statistics else None,
}))
