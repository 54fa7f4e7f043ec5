"""A node's live keys: what `somnav set <name>.<key> VALUE` changes while the graph runs
(docs/graph.md, "Changing a running graph"). The launcher checks a change against the key the
node declared (`[[node]] keys = { gain = 0.5 }`: the same kind of value) and orders it on the
graph's `change` topic; this class takes the orders of the node's keys, answers each QUEUED,
and applies it at its step — `values` then holds it — answering APPLIED, as the Rust
processes do (`interfaces/node/src/live.rs`).
"""

import json

from .payloads import Flag, LiveChange, LiveKind, _put_text, _text


class Live:
    """The live keys of `graph`'s node: `values` (its plan's `keys`, changed live), the
    orders still to come, and the writer of its answers."""

    def __init__(self, graph, sections=None):
        self.graph = graph
        params = graph.plan.get("params", {})
        self.values = dict(params.get("keys", {}))
        # A [[node]] owns `<name>.*`; a program in a role's place may own the role's tables.
        self.sections = list(sections or [graph.name])
        self.inbox = graph.reader(LiveChange, buffer=LiveChange.MAX_BUFFER, wake=False)
        self.out = graph.writer(LiveChange)
        self.pending = []  # [(at, id, key, value, the order)], in step order

    def _owns(self, key):
        return key.split(".", 1)[0] in self.sections

    def _answer(self, order, kind, step, why=""):
        a = LiveChange.from_buffer_copy(order)
        a.kind, a.step, a.done, a.count = kind, step, Flag.NO, 0
        _put_text(a.who, self.graph.name)
        _put_text(a.host, self.graph.host)
        _put_text(a.text, why)
        self.out.send(a)

    def poll(self, step):
        """Before step `step` runs: takes the orders waiting and applies those due (their step
        is `step` or before); the changes applied, as (key, value) in order."""
        while True:
            m = self.inbox.try_recv()
            if m is None:
                break
            key = _text(m.key)
            if m.kind != LiveKind.ORDER or not self._owns(key):
                continue
            if any(p[1] == m.id for p in self.pending):
                continue
            try:
                value = json.loads(_text(m.value))
            except ValueError as e:
                self._answer(m, LiveKind.REFUSED, step, f"{key}: no JSON value ({e})")
                continue
            self.pending.append((max(m.at, 1), m.id, key, value, m))
            self.pending.sort(key=lambda p: p[0])
            self._answer(m, LiveKind.QUEUED, max(m.at, step))
        applied = []
        while self.pending and self.pending[0][0] <= step:
            _, _, key, value, order = self.pending.pop(0)
            self.values[key.split(".", 1)[1] if "." in key else key] = value
            self._answer(order, LiveKind.APPLIED, step)
            self.graph.info(step, f"{key} = {json.dumps(value)} from step {step}")
            applied.append((key, value))
        return applied
