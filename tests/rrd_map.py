"""Print the sensory-map snapshots and size series of a somnav recording, read with the stock
rerun-sdk.

Usage: python rrd_map.py RUN.rrd  ->  lines "snapshot<TAB>step<TAB>neurons<TAB>edges" (3-D view)
and "size<TAB>step<TAB>neurons" (the per-step size series)
"""

import sys

import rerun.experimental as rrx

neurons = {}
edges = {}
for chunk in rrx.RrdReader(sys.argv[1]).stream():
    if not chunk.entity_path.startswith("/sensory_map/"):
        continue
    batch = chunk.to_record_batch()
    steps = batch.column("step").to_pylist()
    if chunk.entity_path == "/sensory_map/reference_vectors":
        for step, pos in zip(steps, batch.column("Points3D:positions").to_pylist()):
            neurons[step] = len(pos)
    elif chunk.entity_path == "/sensory_map/reference_vectors/edges":
        for step, strips in zip(steps, batch.column("LineStrips3D:strips").to_pylist()):
            edges[step] = len(strips)
    elif chunk.entity_path == "/sensory_map/size":
        for step, v in zip(steps, batch.column("Scalars:scalars").to_pylist()):
            print(f"size\t{step}\t{v[0]:.0f}")
for step in sorted(neurons):
    print(f"snapshot\t{step}\t{neurons[step]}\t{edges.get(step, 0)}")
