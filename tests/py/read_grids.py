"""Reads the occupancy grids of an mjslam MCAP (Foxglove profile) with the PyPI `mcap` reader
and `mcap-protobuf-support`, and prints JSON: for /map and /truth/map, each message's log time,
and of the last message its frame, origin, cell size, column count, strides, fields, the number
of cells and how many hold each value class (-1 unknown, 0-25 free, 65-100 occupied, between)."""
import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

out = {}
with open(sys.argv[1], "rb") as f:
    for _, channel, message, grid in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=["/map", "/truth/map"]):
        o = out.setdefault(channel.topic, {"times": []})
        o["times"].append(message.log_time)
        cells = [b - 256 if b > 127 else b for b in grid.data]
        o.update({
            "frame": grid.frame_id,
            "origin": [grid.pose.position.x, grid.pose.position.y],
            "cell_size": [grid.cell_size.x, grid.cell_size.y],
            "columns": grid.column_count,
            "strides": [grid.row_stride, grid.cell_stride],
            "fields": [[fl.name, fl.offset, fl.type] for fl in grid.fields],
            "cells": len(cells),
            "unknown": sum(1 for c in cells if c < 0),
            "free": sum(1 for c in cells if 0 <= c <= 25),
            "occupied": sum(1 for c in cells if c >= 65),
            "between": sum(1 for c in cells if 25 < c < 65),
        })
print(json.dumps(out))
