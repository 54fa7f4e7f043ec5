"""A `[[node]]` of the monitor's test: reads every frame with a loop of its own (polling, as
an observer does), so the report it sends for `somnav top` comes from somnav_ipc alone."""

import time

from somnav_ipc import Graph, SensorFrame

graph = Graph()
frames = graph.reader(SensorFrame, buffer=4096, wake=False)
while not graph.stopping:
    while frames.try_recv() is not None:
        pass
    time.sleep(0.002)
