"""Print the robot's pose of every step of a somnav recording, in the order it was recorded,
read with the stock rerun-sdk.

Usage: python rrd_poses.py RUN.rrd [ENTITY]  ->  lines "step<TAB>x<TAB>y"
ENTITY: the robot's pose, /world/robot (a lone robot's, the default), /world/robots/NAME (a
fleet's robot's) or /worlds/NAME/robot (a fleet's robot in a world of its own).
"""

import sys

import rerun.experimental as rrx

entity = sys.argv[2] if len(sys.argv) > 2 else "/world/robot"
for chunk in rrx.RrdReader(sys.argv[1]).stream():
    if chunk.entity_path != entity:
        continue
    batch = chunk.to_record_batch()
    if "Points2D:positions" not in batch.schema.names:
        continue
    steps = batch.column("step").to_pylist()
    for step, pos in zip(steps, batch.column("Points2D:positions").to_pylist()):
        if step is None or not pos:
            continue
        x, y = pos[0]
        print(f"{step}\t{x}\t{y}")
