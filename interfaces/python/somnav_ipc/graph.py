"""A Python process in a somnav graph: its iceoryx2 node and its ports, opened the way the Rust
processes open theirs (`interfaces/node/src/port.rs`), so both sides meet on one service.

Each topic is a publish-subscribe service `somnav/<graph>/<topic>` for the data and an event
service `somnav/<graph>/<topic>/wake` that wakes a blocked reader: a writer notifies after
each send, a reader sleeps in its listener. A service is opened, or created with the graph's
own settings when this process comes first.
"""

import ctypes
import json
import os
import signal
import time

import iceoryx2 as iox2

from .payloads import BY_TOPIC, CLIENT_SEATS, MAX_NODES, MAX_SUBSCRIBERS, SEATS, Event, Level, ProcStats, _put_text
from .report import REPORT_EVERY_S, Report

# What the launcher tells a process it starts (docs/nodes.md): its node of the graph's plan,
# one JSON document, the same a Rust process gets: `fd:N`, the inherited descriptor of the
# memory file that holds it (no size breaks it), or the document itself (started by hand).
ENV_PLAN = "SOMNAV_PLAN"
PLAN_FD = "fd:"
# A node started by hand on a graph over several hosts: the iceoryx2 domain and the host's
# name (a node the launcher starts has both from its plan, `iceoryx2` and `host`).
ENV_ICEORYX2_CONFIG = "SOMNAV_ICEORYX2_CONFIG"
ENV_HOST = "SOMNAV_HOST"


class GraphError(Exception):
    """A port that cannot open or a message that cannot travel; the text names the service."""


def service_name(graph: str, topic: str) -> str:
    """The service of `topic` in graph `graph`: `somnav/<graph>/<topic>`."""
    return f"somnav/{graph}/{topic}"


def plan() -> dict:
    """This process's node of the graph's plan (`$SOMNAV_PLAN`, as `somnav graph --json`
    prints it): name, role, graph, readers, inputs, outputs, params ...; {} for a process
    started by hand."""
    text = os.environ.get(ENV_PLAN)
    if not text:
        return {}
    if text.startswith(PLAN_FD):
        # Opened anew through /proc: its own offset, so the plan reads the same every time.
        path = f"/proc/self/fd/{text[len(PLAN_FD):]}"
        try:
            with open(path, encoding="utf-8") as f:
                text = f.read()
        except OSError as e:
            raise GraphError(
                f"${ENV_PLAN} = {os.environ[ENV_PLAN]}: cannot read the node of the plan from "
                f"{path} ({e}); processes are started by `somnav run`"
            ) from e
    try:
        node = json.loads(text)
    except ValueError as e:
        raise GraphError(f"${ENV_PLAN} is no node of a somnav plan ({e})") from e
    if not isinstance(node, dict):
        raise GraphError(f"${ENV_PLAN} is no node of a somnav plan (not an object)")
    return node


def payload_of(payload):
    """The payload class of a topic's name (a class is returned as it is)."""
    if not isinstance(payload, str):
        return payload
    if payload not in BY_TOPIC:
        raise GraphError(f"'{payload}' is no topic of the graph; the topics are {', '.join(BY_TOPIC)}")
    return BY_TOPIC[payload]


class Graph:
    """This process's node in graph `graph`, named `name` (default: its node of the plan,
    `$SOMNAV_PLAN`; `name` then defaults to "python"). SIGTERM and SIGINT set `stopping`: the loop finishes its step
    and the process exits cleanly, as the launcher's stop expects."""

    def __init__(self, graph=None, name=None):
        iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
        self.plan = plan()
        self.graph = graph or self.plan.get("graph")
        if not self.graph:
            raise GraphError(
                f"${ENV_PLAN} is not set: start this node from a graph config "
                f"([processes.<role>] command = [...] or [[node]]) with `somnav run`, "
                f"or pass the graph name yourself"
            )
        self.name = name or self.plan.get("name") or "python"
        # A node of the plan has its place from the plan alone; one started by hand from the
        # environment.
        memory = None
        if self.plan:
            self.host = self.plan.get("host", "")
            carried = self.plan.get("iceoryx2")
            domain, origin = None, "its node of the plan"
            if carried:
                # The node carries the domain's text (its file may be gone): iceoryx2 reads a
                # file, so it goes through an anonymous memory file of this process.
                memory = os.memfd_create("somnav-iceoryx2")
                os.write(memory, carried["toml"].encode())
                domain, origin = f"/proc/self/fd/{memory}", f"{carried['file']}, {origin}"
        else:
            self.host = os.environ.get(ENV_HOST, "")
            domain, origin = os.environ.get(ENV_ICEORYX2_CONFIG), f"${ENV_ICEORYX2_CONFIG}"
        self.stopping = False
        if domain:
            try:
                iox2.config.setup_global_config_from_file(iox2.FilePath.new(domain))
            except Exception as e:
                raise GraphError(
                    f"the iceoryx2 config {domain} ({origin}) cannot be used: {e!r}"
                ) from e
            finally:
                if memory is not None:
                    os.close(memory)
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._stop)
        try:
            self.node = (
                iox2.NodeBuilder.new()
                .name(iox2.NodeName.new(f"{self.graph}/{self.name}"))
                .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
                .create(iox2.ServiceType.Ipc)
            )
        except Exception as e:
            raise GraphError(f"cannot create node '{self.graph}/{self.name}': {e!r}") from e
        self._events = None
        self._report = Report()

    def report(self):
        """Sends this node's report of itself (`ProcStats`) if one is due (four times a
        second), as every Rust process does, for `somnav top`; best effort."""
        r = self._report
        if not r.due():
            return
        r.next = time.monotonic() + REPORT_EVERY_S
        if r.out is None:
            try:
                r.out = self._pubsub(ProcStats).publisher_builder().create()
            except Exception:
                r.out = False  # reports are best effort: never stop the node
        msg = r.build(self.host, self.name)
        r.number += 1
        if r.out:
            r.out.send_copy(msg)

    def output(self, hop_ns, step):
        """An output of the node's loop sent now, `hop_ns` after the input it answers."""
        self._report.output(hop_ns, step)

    def _stop(self, *_):
        self.stopping = True

    def _pubsub(self, payload):
        name = service_name(self.graph, payload.TOPIC)
        try:
            return (
                self.node.service_builder(iox2.ServiceName.new(name))
                .publish_subscribe(payload)
                .enable_safe_overflow(True)
                .subscriber_max_buffer_size(payload.MAX_BUFFER)
                .subscriber_max_borrowed_samples(4)
                .history_size(payload.HISTORY)
                # Beyond the graph's own: the tools' seats, as the Rust side opens it.
                .max_publishers(payload.MAX_PUBLISHERS + CLIENT_SEATS)
                .max_subscribers(getattr(payload, "MAX_SUBSCRIBERS", MAX_SUBSCRIBERS) + SEATS)
                .max_nodes(MAX_NODES + SEATS)
                .open_or_create()
            )
        except Exception as e:
            raise GraphError(
                f"cannot open service '{name}': {e!r}; if it says IncompatibleTypes, this "
                f"node's payload mirror ({payload.type_name()}, {ctypes.sizeof(payload)} bytes) "
                f"is not the graph's: update somnav-ipc (pip install -e interfaces/python)"
            ) from e

    def _wake(self, topic):
        name = service_name(self.graph, f"{topic}/wake")
        try:
            return (
                self.node.service_builder(iox2.ServiceName.new(name))
                .event()
                .max_notifiers(MAX_NODES + SEATS)
                .max_listeners(MAX_SUBSCRIBERS + SEATS)
                .max_nodes(MAX_NODES + SEATS)
                .open_or_create()
            )
        except Exception as e:
            raise GraphError(f"cannot open event service '{name}': {e!r}") from e

    def reader(self, payload, buffer=16, wake=True):
        """A subscriber of `payload`'s topic (a payload class, or a topic's name such as
        "sensor_frame"); `wake=False` polls (an observer's way: writers spend no wake-up on
        it)."""
        return Reader(self, payload_of(payload), buffer, wake)

    def writer(self, payload):
        """A publisher of `payload`'s topic (a payload class or a topic's name) with its
        wake-up notifier."""
        return Writer(self, payload_of(payload))

    def event(self, level, step, text):
        """Writes a line of the graph's event log (recorded by the logger as any process's)."""
        if self._events is None:
            self._events = self.writer(Event)
            self._sent = 0
        e = Event(step=step, level=level, pid=os.getpid(), number=self._sent)
        _put_text(e.process, self.name)
        _put_text(e.host, self.host)
        _put_text(e.text, text)
        self._sent += 1
        self._events.send(e)

    def info(self, step, text):
        self.event(Level.INFO, step, text)

    def warn(self, step, text):
        self.event(Level.WARN, step, text)


class Reader:
    """Receiving side of a topic: `recv(timeout)` returns a copy of the next message (a
    ctypes structure of its own, the shared-memory sample is released at once) or None."""

    def __init__(self, graph, payload, buffer, wake):
        self.payload = payload
        self.graph = graph
        service = graph._pubsub(payload)
        self.subscriber = (
            service.subscriber_builder()
            .buffer_size(max(1, min(buffer, payload.MAX_BUFFER)))
            .history_request(0)
            .create()
        )
        self.listener = graph._wake(payload.TOPIC).listener_builder().create() if wake else None
        self.count = graph._report.port(payload.TOPIC, False, max(1, min(buffer, payload.MAX_BUFFER)))

    def try_recv(self):
        """The next buffered message, without waiting."""
        sample = self.subscriber.receive()
        if sample is None:
            self.count.empty()
            # A loop that found its buffer empty is between two turns: the report's moment.
            self.graph.report()
            return None
        msg = self.payload.from_buffer_copy(sample.payload().contents)
        sample.delete()
        self.count.took(getattr(msg, "step", None))
        return msg

    def recv(self, timeout_s=0.05):
        """The next message, sleeping in the listener up to `timeout_s` for one."""
        msg = self.try_recv()
        if msg is not None or self.graph.stopping:
            return msg
        if self.listener is None:
            import time

            time.sleep(min(timeout_s, 0.001))
        elif timeout_s < 1e-6:
            # iceoryx2 sets the socket's receive timeout in whole microseconds, and one of 0
            # waits for good: under a microsecond is no wait.
            return None
        else:
            try:
                self.listener.timed_wait(iox2.Duration.from_secs_f64(timeout_s))
            except iox2.ListenerWaitError:
                return None  # a signal: the caller sees `stopping`
        return self.try_recv()


class Writer:
    """Sending side of a topic: `send(msg)` publishes a copy and wakes the readers."""

    def __init__(self, graph, payload):
        self.payload = payload
        self.graph = graph
        self.service = graph._pubsub(payload)
        self.publisher = self.service.publisher_builder().create()
        self.notifier = graph._wake(payload.TOPIC).notifier_builder().create()
        self.count = graph._report.port(payload.TOPIC, True, readers=self.subscribers)

    def send(self, msg):
        if not isinstance(msg, self.payload):
            raise GraphError(f"{self.payload.TOPIC}: a {type(msg).__name__} is no {self.payload.__name__}")
        self.publisher.send_copy(msg)
        self.notifier.notify()
        self.count.sent()

    def subscribers(self) -> int:
        """How many readers the topic has now."""
        return self.service.dynamic_config.number_of_subscribers

    def wait_for_subscribers(self, n) -> bool:
        """Blocks until `n` readers are connected, so nothing sent is lost (the graph's
        start-up handshake); False if a stop came first."""
        import time

        while self.subscribers() < n:
            if self.graph.stopping:
                return False
            time.sleep(0.002)
        return True
