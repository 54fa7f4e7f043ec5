#!/usr/bin/env python3
"""Watches a running graph from Python: each step's sensor frame and the action chosen for
it, one line a step, as a table; with --plot, the readings and the actions drawn live with
matplotlib (or into a PNG with --plot FILE).

    python3 tools/python-examples/watch.py --graph NAME [--steps N] [--plot [FILE]]

It polls, as the logger does: the graph spends no wake-up on it and never waits for it (as
a `[[node]]` whose `reads` name the topics, the writers wait for its subscription at the
start, so it misses no step). A line is printed when both the frame and the action of a step
have come; a step it never saw whole is counted and reported at the end, not hidden. On
SIGTERM it prints what is still buffered, then exits.
"""

import argparse
import sys
import time

from somnav_ipc import ActionMsg, Graph, SensorFrame

NAMES = ["turn_left", "turn_right", "forward", "backward"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--graph", help="the graph's name (default: its node of the plan, $SOMNAV_PLAN)")
    ap.add_argument("--steps", type=int, help="stop after the step with this number")
    ap.add_argument("--plot", nargs="?", const="", help="draw live (or into this PNG at the end)")
    a = ap.parse_args(argv)

    graph = Graph(a.graph, "watch")
    frames = graph.reader(SensorFrame, buffer=4096, wake=False)
    actions = graph.reader(ActionMsg, buffer=4096, wake=False)
    plot = Plot(a.plot) if a.plot is not None else None
    seen, first, last, missed = {}, None, None, 0
    print("step\tleft\tfront\tright\tcollided\taction\tq_values", flush=True)
    while True:
        # Asked to stop (the run ended): what is buffered is still taken in, then it exits.
        stopping = graph.stopping
        got = False
        while (f := frames.try_recv()) is not None:
            seen.setdefault(f.step, [None, None])[0] = f
            got = True
        while (m := actions.try_recv()) is not None:
            seen.setdefault(m.step, [None, None])[1] = m
            got = True
        for seq in sorted(s for s, (fr, ac) in seen.items() if fr is not None and ac is not None):
            if a.steps is not None and seq > a.steps:
                break
            fr, ac = seen.pop(seq)
            if last is not None and seq > last + 1:
                missed += seq - last - 1
            first = seq if first is None else first
            last = seq
            l, fr_, r = fr.paper_readings()
            q = ",".join(f"{v:.3f}" for v in ac.q_values)
            name = NAMES[ac.action] if ac.action < len(NAMES) else f"bad({ac.action})"
            print(f"{seq}\t{l:.4f}\t{fr_:.4f}\t{r:.4f}\t{fr.collided}\t{name}\t{q}", flush=True)
            if plot:
                plot.add(seq, fr.paper_readings(), ac.action)
        # A frame whose action is far behind is a step half seen: counted when it is dropped.
        if last is not None:
            for s in [s for s in seen if s < last]:
                del seen[s]
        if a.steps is not None and last is not None and last >= a.steps:
            break
        if stopping and not got:
            break
        if not got:
            time.sleep(0.001)
    if plot:
        plot.finish()
    print(f"watched steps {first}-{last}: {0 if first is None else last - first + 1 - missed} whole, "
          f"{missed} missed", file=sys.stderr)


class Plot:
    """The three readings (the paper's left, front, right) and the action of the last 300 steps, redrawn every 20 steps."""

    def __init__(self, path):
        import matplotlib

        if path:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        self.plt, self.path = plt, path
        self.fig, (self.ax, self.axa) = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
        self.steps, self.ranges, self.actions = [], [[], [], []], []

    def add(self, seq, ranges, action):
        self.steps.append(seq)
        for k in range(3):
            self.ranges[k].append(ranges[k])
        self.actions.append(action)
        if not self.path and len(self.steps) % 20 == 0:
            self.draw()
            self.plt.pause(0.001)

    def draw(self):
        self.ax.clear()
        self.axa.clear()
        s = self.steps[-300:]
        for k, name in enumerate(["left", "front", "right"]):
            self.ax.plot(s, self.ranges[k][-300:], label=name)
        self.ax.set_ylabel("reading (1 = free)")
        self.ax.legend(loc="lower left")
        self.axa.step(s, self.actions[-300:], where="mid")
        self.axa.set_yticks(range(4), NAMES)
        self.axa.set_xlabel("step")

    def finish(self):
        self.draw()
        if self.path:
            self.fig.savefig(self.path, dpi=80)


if __name__ == "__main__":
    main()
