"""Print the IR-reading series and the last map snapshot of a somnav recording, read with the
stock rerun-sdk.

Usage: python rrd_sensors.py RUN.rrd  ->  lines "series<TAB>entity<TAB>points<TAB>min<TAB>max"
per `sensors/ir/*` entity, and "snapshots<TAB>count<TAB>neurons of the last<TAB>min<TAB>max"
"""

import sys

import rerun.experimental as rrx

series = {}
snapshots = []
for chunk in rrx.RrdReader(sys.argv[1]).stream():
    path = chunk.entity_path
    batch = chunk.to_record_batch()
    if path.startswith("/sensors/ir/"):
        values = [v[0] for v in batch.column("Scalars:scalars").to_pylist() if v]
        series.setdefault(path, []).extend(values)
    elif path == "/sensory_map/reference_vectors":
        snapshots.extend(batch.column("Points3D:positions").to_pylist())
for path in sorted(series):
    v = series[path]
    print(f"series\t{path}\t{len(v)}\t{min(v)}\t{max(v)}")
if snapshots:
    last = [c for p in snapshots[-1] for c in p]
    print(f"snapshots\t{len(snapshots)}\t{len(snapshots[-1])}\t{min(last)}\t{max(last)}")
