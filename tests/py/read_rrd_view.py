"""Reads what a rerun recording shows, with rerun-sdk (0.36.3), and prints it as JSON: the
blueprint (view classes, the time panel's timeline and play state), the static transform of
`/world`, the true marks by label, each entity's first colour (RGBA as an int) and draw order,
per path (truth, odometry, slam) its entities (slots, blocks) and how many pose samples the
whole path holds at the end (the blocks' rows, then the slots' pieces since the last block, less
the point each shares with the one before), and the times (every STEP s, default 0.37, and
around each block's end) at which the true path as the viewer draws it then (each path entity's
latest row) lacks a sample more than 0.11 s old.

    read_rrd_view.py FILE.rrd [STEP [BLOCK_S]]"""
import json
import sys

import rerun
import rerun.experimental as rrx

assert rerun.__version__.startswith("0.36."), rerun.__version__
reader = rrx.RrdReader(sys.argv[1])
out = {"blueprint": {"present": False, "views": [], "timeline": None, "play_state": None},
       "world_scale": None, "true_marks": {}, "color": {}, "draw_order": {}, "radius": {},
       "path_samples": {}, "path_entities": {}, "path_blocks": {},
       "truth_path_incomplete_at": []}
step = float(sys.argv[2]) if len(sys.argv) > 2 else 0.37
block_s = float(sys.argv[3]) if len(sys.argv) > 3 else None
rows = {}  # who -> entity -> [(t, strip)]

for store in reader.blueprints():
    out["blueprint"]["present"] = True
    for chunk in reader.stream(store=store):
        d = chunk.to_record_batch().to_pydict()
        for k, v in d.items():
            values = [x[0] if isinstance(x, list) else x for x in v if x is not None]
            if k.endswith(":class_identifier"):
                out["blueprint"]["views"] += values
            if k == "TimePanelBlueprint:timeline":
                out["blueprint"]["timeline"] = values[0]
            if k == "TimePanelBlueprint:play_state":
                out["blueprint"]["play_state"] = values[0]

for chunk in reader.stream():
    path = chunk.entity_path
    d = chunk.to_record_batch().to_pydict()
    for k, v in d.items():
        first = next((x for x in v if x is not None), None)
        if first is None:
            continue
        if k.endswith(":colors") and path not in out["color"]:
            out["color"][path] = first[0]
        if k.endswith(":draw_order") and path not in out["draw_order"]:
            out["draw_order"][path] = first[0]
        if k.endswith(":radii") and path not in out["radius"]:
            out["radius"][path] = first[0]
    if path == "/world" and "Transform3D:scale" in d:
        out["world_scale"] = d["Transform3D:scale"][0][0]
    if path == "/world/truth/marks":
        for labels, positions in zip(d["Points2D:labels"], d["Points2D:positions"]):
            out["true_marks"].update({l: p for l, p in zip(labels, positions)})
    for who in ("truth", "odometry", "slam"):
        if path.startswith(f"/world/{who}/path/") and "LineStrips2D:strips" in d:
            for t, st in zip(d["sim_time"], d["LineStrips2D:strips"]):
                if st is not None:
                    rows.setdefault(who, {}).setdefault(path, []).append(
                        (t.total_seconds(), [tuple(q) for q in st[0]]))


def last(r):
    """An entity's latest row; of rows at one time, the one logged last (rerun's latest-at)."""
    return max(enumerate(r), key=lambda x: (x[1][0], x[0]))[1]


def whole(by_entity):
    """The whole path at the end: the blocks' rows in order, then the pieces since the last
    block (the slots whose latest row is after it, in the order they began), joined."""
    latest = {p: last(r) for p, r in by_entity.items() if not p.endswith("/tail")}
    blocks = sorted(p for p in latest if "/block/" in p)
    t_block = max((latest[p][0] for p in blocks), default=-1.0)
    current = sorted((p for p in latest if "/block/" not in p and latest[p][0] > t_block),
                     key=lambda p: min(t for t, _ in by_entity[p] if t > t_block))
    full = []
    for p in blocks + current:
        full += latest[p][1] if not full else latest[p][1][1:]
    return full, len(blocks)


for who, by_entity in rows.items():
    full, blocks = whole(by_entity)
    out["path_samples"][who] = len(full)
    out["path_entities"][who] = sorted(by_entity)
    out["path_blocks"][who] = blocks
# What the viewer draws of the true path at time t.
truth_rows = rows["truth"]
full, _ = whole(truth_rows)
t_end = max(t for r in truth_rows.values() for t, _ in r)
rate = (len(full) - 1) / t_end
times = [0.5 + k * step for k in range(int((t_end - 0.5) / step) + 1)]
if block_s:
    times += [b * block_s + d for b in range(1, int(t_end / block_s) + 1)
              for d in (-0.15, -0.05, 0.0, 0.05, 0.15, 0.95, 1.05)]
for t in sorted(times):
    drawn = set()
    for r in truth_rows.values():
        seen = [x for x in r if x[0] <= t]
        if seen:
            drawn.update(last(seen)[1])
    old = full[: int((t - 0.11) * rate)]
    if any(q not in drawn for q in old):
        out["truth_path_incomplete_at"].append(t)
print(json.dumps(out))
