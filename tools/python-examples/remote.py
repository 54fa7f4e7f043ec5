#!/usr/bin/env python3
"""Drives the robot of a running graph by hand or by a script: each command is a move the
Q-learner executes instead of its own choice while the command holds (and learns from, as
from a logged action).

    python3 tools/python-examples/remote.py --graph NAME            # keys: w a d s, q quits
    python3 tools/python-examples/remote.py --graph NAME --script "backward:1.0,left:0.5"

A graph takes no such command unless its config says so (`[teleop] enabled = true`): this
program then finds no Q-learner reading the `teleop` topic and exits 2 with that fix.
"""

import argparse
import os
import sys
import time

import iceoryx2 as iox2

from somnav_ipc import Action, Graph, GraphError, Teleop, service_name

MOVES = {
    "left": Action.TURN_LEFT,
    "right": Action.TURN_RIGHT,
    "forward": Action.FORWARD,
    "backward": Action.BACKWARD,
}
KEYS = {"a": "left", "d": "right", "w": "forward", "s": "backward"}
# A command holds this long; one is sent every PERIOD while a move goes on, so the robot is
# back with the learner within HOLD of the last one.
HOLD_MS, PERIOD = 200, 0.05


def open_teleop(graph: Graph):
    """The publisher of `teleop` commands, if the graph takes them; else a GraphError that
    says how to enable it. A Q-learner that takes them waits on the topic's wake-up event;
    an observer (the raw recorder) only polls it, so a listener there is the graph's yes."""
    name = service_name(graph.graph, f"{Teleop.TOPIC}/wake")
    refused = GraphError(
        f"graph '{graph.graph}' takes no teleoperation: no Q-learner listens on '{name}'; "
        f"set [teleop] enabled = true in its config and run it again"
    )
    try:
        wake = graph.node.service_builder(iox2.ServiceName.new(name)).event().open()
    except Exception as e:
        raise refused from e
    if wake.dynamic_config.number_of_listeners == 0:
        raise refused
    return graph.writer(Teleop)


class Operator:
    def __init__(self, writer):
        self.writer, self.sent = writer, 0

    def hold(self, move: str, seconds: float):
        """Sends `move` every PERIOD for `seconds` (or until a stop)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end and not self.writer.graph.stopping:
            t = Teleop(number=self.sent, stamp_ns=time.time_ns(), action=MOVES[move],
                       hold_ms=HOLD_MS, from_pid=os.getpid())
            self.writer.send(t)
            self.sent += 1
            time.sleep(PERIOD)


def script(op: Operator, text: str):
    """`move:seconds,...` (`pause:1.0` sends nothing for a second)."""
    for part in filter(None, (p.strip() for p in text.split(","))):
        move, _, secs = part.partition(":")
        if move != "pause" and move not in MOVES:
            raise SystemExit(f"remote: '{move}' is no move; use {', '.join(MOVES)} or pause")
        print(f"remote: {move} for {float(secs or 1):.2f} s", flush=True)
        if move == "pause":
            time.sleep(float(secs or 1))
        else:
            op.hold(move, float(secs or 1))


def keyboard(op: Operator):
    """w a s d drive while pressed (each key press holds its move for 0.3 s); q quits."""
    import termios
    import tty

    fd = sys.stdin.fileno()
    old = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        print("remote: w forward, a left, d right, s backward, q quit", flush=True)
        while not op.writer.graph.stopping:
            k = sys.stdin.read(1)
            if k == "q":
                break
            if k in KEYS:
                op.hold(KEYS[k], 0.3)
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, old)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--graph", help="the graph's name (default: its node of the plan, $SOMNAV_PLAN)")
    ap.add_argument("--script", help="moves and their seconds instead of the keyboard")
    a = ap.parse_args(argv)
    graph = Graph(a.graph, "remote")
    try:
        writer = open_teleop(graph)
    except GraphError as e:
        print(f"remote: {e}", file=sys.stderr)
        return 2
    op = Operator(writer)
    if a.script is not None:
        script(op, a.script)
    else:
        keyboard(op)
    print(f"remote: sent {op.sent} commands", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
