"""Print the live values and the choices of a somnav recording, read with the stock rerun-sdk.

Usage: python rrd_live.py RUN.rrd  ->  lines of tab-separated fields:
  live <key> <step> <value>            each point of a /live/** series
  step <step> <winner> <temperature> <q0> <q1> <q2> <q3>
"""

import sys

import rerun.experimental as rrx

store = rrx.RrdReader(sys.argv[1]).stream().collect()
for row in store.reader("step", contents="/live/**").to_arrow_table().to_pylist():
    for col, v in row.items():
        if col.startswith("/live/") and col.endswith(":Scalars:scalars") and v:
            key = col[len("/live/") : -len(":Scalars:scalars")].replace("/", ".")
            print(f"live\t{key}\t{row['step']}\t{v[0]!r}")
contents = ["/q/values", "/q/temperature", "/sensory_map/winner"]
for row in store.reader("step", contents=contents).to_arrow_table().to_pylist():
    w = row.get("/sensory_map/winner:Scalars:scalars")
    t = row.get("/q/temperature:Scalars:scalars")
    q = row.get("/q/values:BarChart:values")
    if not (w and t and q):
        continue
    values = q[0]["buffer"]
    print(f"step\t{row['step']}\t{int(w[0])}\t{t[0]!r}\t" + "\t".join(repr(x) for x in values))
