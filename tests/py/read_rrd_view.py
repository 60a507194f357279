"""Reads what a rerun recording shows, with rerun-sdk (0.36.3), and prints it as JSON: the
blueprint (view classes, the time panel's timeline and play state), the static transform of
`/world`, the true marks by label, each entity's first colour (RGBA as an int) and draw order,
and per path (truth, odometry, slam) how many pose samples its pieces hold (each piece's last
version, less the point a piece shares with the one before)."""
import json
import sys

import rerun
import rerun.experimental as rrx

assert rerun.__version__.startswith("0.36."), rerun.__version__
reader = rrx.RrdReader(sys.argv[1])
out = {"blueprint": {"present": False, "views": [], "timeline": None, "play_state": None},
       "world_scale": None, "true_marks": {}, "color": {}, "draw_order": {}, "radius": {},
       "path_samples": {}, "path_pieces": {}}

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

last_piece = {}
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
        prefix = f"/world/{who}/path/"
        if path.startswith(prefix) and not path.endswith("/tail") and "LineStrips2D:strips" in d:
            times = d["sim_time"]
            i = max(range(len(times)), key=lambda j: times[j])
            t, n = times[i], len(d["LineStrips2D:strips"][i][0])
            prev = last_piece.get(path)
            if prev is None or t >= prev[0]:
                last_piece[path] = (t, n, who)

for path, (_, n, who) in last_piece.items():
    out["path_pieces"][who] = out["path_pieces"].get(who, 0) + 1
    out["path_samples"][who] = out["path_samples"].get(who, 0) + n
for who, pieces in out["path_pieces"].items():
    out["path_samples"][who] -= pieces - 1
print(json.dumps(out))
