"""Reads what a rerun recording shows, with rerun-sdk (0.36.3), and prints it as JSON: the
blueprint (view classes, the time panel's timeline and play state), the static transform of
`/world`, the true marks by label, each entity's first colour (RGBA as an int) and draw order,
and per path (truth, odometry, slam) how many pose samples its pieces hold (each piece's last
version, less the point a piece shares with the one before), and the times, every 0.37 s, at
which the true path as the viewer draws it then (each path entity's latest row, pieces and
tail) lacks a sample more than 0.11 s old."""
import json
import sys

import rerun
import rerun.experimental as rrx

assert rerun.__version__.startswith("0.36."), rerun.__version__
reader = rrx.RrdReader(sys.argv[1])
out = {"blueprint": {"present": False, "views": [], "timeline": None, "play_state": None},
       "world_scale": None, "true_marks": {}, "color": {}, "draw_order": {}, "radius": {},
       "path_samples": {}, "path_pieces": {}, "truth_path_incomplete_at": []}
truth_rows = {}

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
        if who == "truth" and path == prefix + "tail" and "LineStrips2D:strips" in d:
            for t, s in zip(d["sim_time"], d["LineStrips2D:strips"]):
                if s is not None:
                    truth_rows.setdefault(path, []).append(
                        (t.total_seconds(), [tuple(q) for q in s[0]]))
        if path.startswith(prefix) and not path.endswith("/tail") and "LineStrips2D:strips" in d:
            times = d["sim_time"]
            i = max(range(len(times)), key=lambda j: times[j])
            t, n = times[i], len(d["LineStrips2D:strips"][i][0])
            if who == "truth":
                for t, s in zip(times, d["LineStrips2D:strips"]):
                    if s is not None:
                        truth_rows.setdefault(path, []).append(
                            (t.total_seconds(), [tuple(q) for q in s[0]]))
            prev = last_piece.get(path)
            if prev is None or t >= prev[0]:
                last_piece[path] = (t, n, who)

for path, (_, n, who) in last_piece.items():
    out["path_pieces"][who] = out["path_pieces"].get(who, 0) + 1
    out["path_samples"][who] = out["path_samples"].get(who, 0) + n
for who, pieces in out["path_pieces"].items():
    out["path_samples"][who] -= pieces - 1
# The whole true path, from the pieces' last rows, and what the viewer draws at time t.
full = []
for path in sorted(p for p in truth_rows if not p.endswith("/tail")):
    last = max(truth_rows[path], key=lambda r: r[0])[1]
    full += last if not full else last[1:]
t_end = max(t for rows in truth_rows.values() for t, _ in rows)
rate = (len(full) - 1) / t_end
t = 0.5
while t < t_end:
    drawn = set()
    for rows in truth_rows.values():
        seen = [r for r in rows if r[0] <= t]
        if seen:
            drawn.update(max(seen, key=lambda r: r[0])[1])
    old = full[: int((t - 0.11) * rate)]
    if any(q not in drawn for q in old):
        out["truth_path_incomplete_at"].append(t)
    t += 0.37
print(json.dumps(out))
