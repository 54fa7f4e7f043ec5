"""Print where a somnav recording draws the world's movers at each step, read with the stock
rerun-sdk.

Usage: python rrd_movers.py RUN.rrd  ->  lines "KIND<TAB>step<TAB>x,y;x,y;..." per recorded
row of `world/movers/discs` (KIND disc: centres) and `world/movers/boxes` (KIND box: centres),
an empty list while none is there; and "walls<TAB>step<TAB>pieces" per row of `world/walls`
(the world drawn from that step).
"""

import sys

import rerun.experimental as rrx

COLUMNS = {
    "/world/movers/discs": ("disc", "Points2D:positions"),
    "/world/movers/boxes": ("box", "Boxes2D:centers"),
}

for chunk in rrx.RrdReader(sys.argv[1]).stream():
    if chunk.entity_path == "/world/walls":
        batch = chunk.to_record_batch()
        if "LineStrips2D:strips" in batch.schema.names and "step" in batch.schema.names:
            for step, strips in zip(batch.column("step").to_pylist(), batch.column("LineStrips2D:strips").to_pylist()):
                if step is not None and strips is not None:
                    print(f"walls\t{step}\t{len(strips)}")
        continue
    if chunk.entity_path not in COLUMNS:
        continue
    kind, column = COLUMNS[chunk.entity_path]
    batch = chunk.to_record_batch()
    if column not in batch.schema.names or "step" not in batch.schema.names:
        continue
    for step, points in zip(batch.column("step").to_pylist(), batch.column(column).to_pylist()):
        if step is None or points is None:
            continue
        print(f"{kind}\t{step}\t" + ";".join(f"{x},{y}" for x, y in points))
