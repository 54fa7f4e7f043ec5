"""How long a step's halves take, from a somnav recording read with the stock rerun-sdk: the
frame's stamp (when the body sensed it) to the action's (when the Q-learner chose), and the
action's to the next frame's. Across a bridge each half holds one crossing (docs/hosts.md).

Usage: target/rerun-venv/bin/python tools/bench/rrd_latency.py RUN.rrd
"""

import statistics
import sys

import rerun.experimental as rrx


def stamps(path, entity, component):
    """step -> time (ns) of the rows of `entity` that carry `component`."""
    out = {}
    for chunk in rrx.RrdReader(path).stream():
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if "time" not in names or "step" not in names or not any(component in n for n in names):
            continue
        steps = batch.column("step").to_pylist()
        times = batch.column("time").cast("int64").to_pylist()
        for s, t in zip(steps, times):
            if s is not None and t is not None:
                out[s] = t
    return out


def line(what, ms):
    ms = sorted(ms)
    p99 = ms[min(len(ms) - 1, int(0.99 * len(ms)))]
    print(f"{what}: n {len(ms)}, median {statistics.median(ms):.2f} ms, p99 {p99:.2f} ms, max {ms[-1]:.2f} ms")


path = sys.argv[1]
frames = stamps(path, "/world/robot", "Points2D:positions")
actions = stamps(path, "/q/action", "Scalars")
line("frame sensed -> action chosen", [(actions[s] - frames[s]) / 1e6 for s in frames if s in actions])
line("action chosen -> next frame sensed", [(frames[s + 1] - actions[s]) / 1e6 for s in actions if s + 1 in frames])
