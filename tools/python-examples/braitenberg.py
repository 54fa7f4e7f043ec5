#!/usr/bin/env python3
"""A hand-written obstacle-avoiding policy in the Q-learner's place: no learning, a rule on
the three normalised IR readings (1 = free, 0 = touching; 0.2 is one forward step).

    [processes.q-learner]
    command = ["python3", "tools/python-examples/braitenberg.py"]
    reads = ["sensor_frame"]

It reads the percepts, as the Q-learner does (they pace the lockstep ring), and the frames
of the same steps for the readings; it answers each percept with an ActionMsg whose closed
transition the launcher counts (collisions, reward), so the run's metrics.csv and its Rerun
recording are those of any run. config/braitenberg.toml is a whole graph with it.
"""

from somnav_ipc import Action, ActionMsg, Decisions, Graph, Percept, SensorFrame, serve

# Readings below these turn the robot: the front one leaves room for a step and a half.
FRONT, SIDE = 0.35, 0.15


class Braitenberg:
    """Turn away from what is near, towards the freer side, and keep turning the same way
    until the front is clear (so a corner does not make it dither left and right)."""

    def __init__(self):
        self.turning = None

    def choose(self, ranges) -> int:
        left, front, right = ranges
        if front < FRONT or (self.turning is not None and front < 2 * FRONT):
            if self.turning is None:
                self.turning = Action.TURN_LEFT if left > right else Action.TURN_RIGHT
            return self.turning
        self.turning = None
        if left < SIDE:
            return Action.TURN_RIGHT
        if right < SIDE:
            return Action.TURN_LEFT
        return Action.FORWARD


def main():
    graph = Graph()
    # Subscribed before the percepts: the map waits for this node's percept subscription, so
    # no frame of a step can be sent before this reader exists.
    frames = graph.reader(SensorFrame, buffer=256, wake=False)
    policy, decisions = Braitenberg(), Decisions()
    pending = {}
    missing = 0

    def step(p):
        nonlocal missing
        # The frame of step p.step was sent before the map's percept of it: it is buffered.
        while p.step not in pending:
            f = frames.try_recv()
            if f is None:
                break
            pending[f.step] = f
        frame = pending.pop(p.step, None)
        for old in [s for s in pending if s < p.step]:
            del pending[old]
        if frame is None:
            missing += 1
            if missing == 1:
                graph.warn(p.step, f"no frame for step {p.step}: driving straight ahead")
            return decisions.decide(p, Action.FORWARD)
        return decisions.decide(p, policy.choose(frame.paper_readings()))

    graph.info(0, "braitenberg policy in the q-learner's place")
    n = serve(graph, Percept, ActionMsg, step)
    graph.info(decisions.last[0] if decisions.last else 0, f"answered {n} percepts; {missing} without a frame")


if __name__ == "__main__":
    main()
