"""Loads a rerun recording with rerun-sdk (0.36.3) and prints, per entity, how many rows it
holds, how many distinct `sim_time` points, and whether it is static, as JSON."""
import json
import sys

import rerun
import rerun.experimental as rrx

assert rerun.__version__.startswith("0.36."), rerun.__version__
entities = {}
for chunk in rrx.RrdReader(sys.argv[1]).stream():
    e = entities.setdefault(chunk.entity_path, {"rows": 0, "times": set(), "static": False})
    e["rows"] += chunk.num_rows
    if chunk.is_static:
        e["static"] = True
        continue
    batch = chunk.to_record_batch()
    if "sim_time" in batch.schema.names:
        for t in batch.column(batch.schema.names.index("sim_time")).to_pylist():
            e["times"].add(t)
print(json.dumps({k: {"rows": v["rows"], "times": len(v["times"]), "static": v["static"]}
                  for k, v in entities.items()}))
