#!/usr/bin/env python3
"""A policy in the Q-learner's place that misbehaves once, for the tests of what the graph does
about a user's node that fails (tests/tests/python.rs):

    faulty_policy.py --fault die|hang|garbage|nan|old-seq|stale-layout --at STEP

At step STEP it exits 1 (die), stops answering and ignores SIGTERM (hang), sends an action
index past the four moves (garbage), a NaN reward (nan) or the action of step STEP-5
(old-seq). `stale-layout` dies at STEP and comes back with a mirror of another layout
version, as a node whose package was edited while the graph ran: each restart is refused.
The fault happens once a run (a marker file in its node's state_dir); otherwise it drives
forward and turns left before walls.
"""

import argparse
import ctypes
import os
import sys
import time

from somnav_ipc import Action, ActionMsg, Decisions, Graph, GraphError, Percept, SensorFrame, plan, serve


class StaleActionMsg(ctypes.Structure):
    """The action message as an older build laid it out."""

    _fields_ = ActionMsg._fields_

    @staticmethod
    def type_name():
        return "somnav::ActionMsg@6"

    TOPIC = ActionMsg.TOPIC
    MAX_BUFFER = ActionMsg.MAX_BUFFER
    MAX_PUBLISHERS = ActionMsg.MAX_PUBLISHERS


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fault", required=True)
    ap.add_argument("--at", type=int, required=True)
    a = ap.parse_args()
    marker = os.path.join(plan()["state_dir"], f"faulty-{a.fault}.done")
    done = os.path.exists(marker)
    graph = Graph()
    if a.fault == "stale-layout" and done:
        try:
            graph.writer(StaleActionMsg)
        except GraphError as e:
            print(f"faulty_policy: {e}", file=sys.stderr)
            sys.exit(1)
    frames = graph.reader(SensorFrame, buffer=256, wake=False)
    decisions = Decisions()
    pending = {}

    def fault_now(seq):
        nonlocal done
        if done or seq != a.at:
            return False
        done = True
        os.makedirs(os.path.dirname(marker), exist_ok=True)
        open(marker, "w").close()
        return True

    def step(p):
        while p.step not in pending and (f := frames.try_recv()) is not None:
            pending[f.step] = f
        f = pending.pop(p.step, None)
        action = Action.TURN_LEFT if f is not None and f.ranges[1] < 0.35 else Action.FORWARD
        if fault_now(p.step):
            if a.fault in ("die", "stale-layout"):
                sys.exit(1)
            if a.fault == "hang":
                while True:
                    time.sleep(1)
            before = decisions.last
            bad = ActionMsg.from_buffer_copy(decisions.decide(p, action))
            # The next answer for this step (the body sends its frame again) is a good one.
            decisions.last = before
            if a.fault == "garbage":
                bad.action = 7
            elif a.fault == "nan":
                bad.closed_reward = float("nan")
            elif a.fault == "old-seq":
                bad.step = p.step - 5
            return bad
        return decisions.decide(p, action)

    serve(graph, Percept, ActionMsg, step)


if __name__ == "__main__":
    main()
