"""Print the metric series of a somnav recording, read with the stock rerun-sdk.

Usage: python rrd_metrics.py RUN.rrd  ->  CSV rows step,collisions,reward,clustering_error,forward_share
"""

import sys

import rerun.experimental as rrx

COLUMNS = ["collisions", "reward", "clustering_error", "forward_share"]

store = rrx.RrdReader(sys.argv[1]).stream().collect()
table = store.reader("step", contents="/metrics/**").to_arrow_table().to_pylist()
print("step," + ",".join(COLUMNS))
for row in table:
    values = [row.get(f"/metrics/{c}:Scalars:scalars") for c in COLUMNS]
    if any(v is None or len(v) != 1 for v in values):
        continue
    print(f"{row['step']}," + ",".join(repr(v[0]) for v in values))
