"""The node loop every Python process of the graph can share — the Rust serve loop's
(`interfaces/node/src/task.rs`) handshake, in a screenful:

1. subscribe to the input first, so the upstream (which waits for its readers) can start;
2. wait until the output's readers are connected (the plan's `readers`, as the launcher counts
   them from the topology table), so no step is lost at start-up;
3. for each input, publish at most one output (stamped as sent, its hop counted); on
   SIGTERM / SIGINT, take in what is still buffered, then return;
4. four times a second, the node's report of itself (`proc_stats`) for `somnav top` (sent by
   any reader that finds its buffer empty, so a loop of one's own reports too).
"""

from .graph import Graph
from .payloads import ActionMsg, Action, Flag, N_ACTIONS, SensorFrame


def serve(graph: Graph, reads, writes, step, idle=None, every_s=0.05, readers=None, live=None):
    """Runs `step(msg) -> out | None` for each message of topic `reads`, publishing each
    output on `writes`; `idle() -> out | None` runs when nothing came within `every_s`.
    With `live` (a `Live`), the node's live keys are changed before each step (and answered
    while it idles). Returns the number of messages taken in."""
    inbox = graph.reader(reads)
    outbox = graph.writer(writes)
    if readers is None:
        readers = graph.plan.get("readers", 1)
    n = int(readers)
    if not outbox.wait_for_subscribers(max(1, n)):
        return 0
    seen = 0
    last = 0
    answering = None  # the stamp of the input the next output answers: the hop's start
    while not graph.stopping:
        msg = inbox.recv(every_s)
        if live is not None:
            last = getattr(msg, "step", last) if msg is not None else last
            live.poll(last if msg is not None else last + 1)
        if msg is not None:
            answering = getattr(msg, "stamp_ns", None) or answering
        out = step(msg) if msg is not None else (idle() if idle else None)
        seen += msg is not None
        if out is not None:
            now = _stamp_now()
            if hasattr(out, "stamp_ns") and not isinstance(out, SensorFrame):
                out.stamp_ns = now  # sent now: the next hop begins here
            outbox.send(out)
            graph.output(now - answering if answering else None, getattr(out, "step", None))
            answering = None
    while True:
        msg = inbox.try_recv()
        if msg is None:
            return seen
        seen += 1
        out = step(msg)
        if out is not None:
            outbox.send(out)


# Eq. 5 of the paper: R_a = -1 on a collision; R_b = +0.1 straight ahead, -0.8 backward, 0 for
# the turns (processes/q-learner/src/reward.rs).
COLLISION, FORWARD, BACKWARD = -1.0, 0.1, -0.8


def reward(action: int, collided: bool) -> float:
    """R(t) of eq. 5 for having chosen `action`, given whether the move collided."""
    r_b = {Action.FORWARD: FORWARD, Action.BACKWARD: BACKWARD}.get(action, 0.0)
    return (COLLISION if collided else 0.0) + r_b


class Decisions:
    """Writes the q-learner role's `ActionMsg` for each percept as the Rust Q-learner does:
    it closes the pending transition (its reward by eq. 5, its collision) when the percept is
    the next step of the same body; a gap or a change of body (a swap) closes nothing. A
    repeated percept gets the same answer again. The launcher's metrics read these fields."""

    def __init__(self):
        self.last = None  # (step, body, the answer)

    def decide(self, percept, action: int, q_values=None, temperature=0.0) -> ActionMsg:
        if not 0 <= action < N_ACTIONS:
            raise ValueError(f"action {action} is none of the {N_ACTIONS} moves (0-{N_ACTIONS - 1})")
        if self.last is not None and self.last[:2] == (percept.step, percept.body):
            return self.last[2]
        closes = self.last is not None and self.last[:2] == (percept.step - 1, percept.body)
        collided = percept.collided == Flag.YES
        msg = ActionMsg(
            step=percept.step,
            stamp_ns=_stamp_now(),
            body=percept.body,
            action=action,
            winner=percept.winner,
            temperature=temperature,
            quantization_error=percept.quantization_error,
            map_len=percept.map_len,
            closed=Flag.YES if closes else Flag.NO,
            closed_reward=reward(self.last[2].action, collided) if closes else 0.0,
            closed_collided=percept.collided,
        )
        for i, q in enumerate(q_values or ()):
            msg.q_values[i] = q
        self.last = (percept.step, percept.body, msg)
        return msg


def _stamp_now() -> int:
    """Nanoseconds since the UNIX epoch: the clock every stamp of the graph is read from."""
    import time

    return time.time_ns()
