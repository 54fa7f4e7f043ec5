"""Print when the body sensed each step's frame in somnav recordings, read with the stock
rerun-sdk: the `time` timeline of the robot's pose is the frame's stamp.

Usage: python rrd_step_times.py RUN.rrd [RUN.1.rrd ...]  ->  lines "step<TAB>time_ns"
"""

import sys

import rerun.experimental as rrx

for path in sys.argv[1:]:
    for chunk in rrx.RrdReader(path).stream():
        if chunk.entity_path != "/world/robot":
            continue
        batch = chunk.to_record_batch()
        if "Points2D:positions" not in batch.schema.names or "time" not in batch.schema.names:
            continue
        steps = batch.column("step").to_pylist()
        times = batch.column("time").cast("int64").to_pylist()
        for step, t in zip(steps, times):
            if step is not None and t is not None:
                print(f"{step}\t{t}")
