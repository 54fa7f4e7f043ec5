"""Print the event log and the blueprint's views of a somnav recording, read with the stock
rerun-sdk.

Usage: python rrd_layout.py RUN.rrd  ->  lines "event<TAB>step<TAB>level<TAB>text" and
"view<TAB>name"
"""

import sys

import rerun.experimental as rrx

reader = rrx.RrdReader(sys.argv[1])
for chunk in reader.stream():
    if chunk.entity_path != "/events":
        continue
    batch = chunk.to_record_batch()
    rows = zip(
        batch.column("step").to_pylist(),
        batch.column("TextLog:level").to_pylist(),
        batch.column("TextLog:text").to_pylist(),
    )
    for step, level, text in rows:
        print(f"event\t{step}\t{level[0]}\t{text[0]}")
for blueprint in reader.blueprints():
    for chunk in reader.stream(store=blueprint):
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name == "ViewBlueprint:display_name":
                for value in batch.column(name).to_pylist():
                    print(f"view\t{value[0]}")
