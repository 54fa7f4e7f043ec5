"""The graph's payloads as ctypes structures, mirroring `interfaces/node/src/payload/` field for
field. iceoryx2 connects a port only when the type name, size and alignment agree with the
Rust type's; `tests/tests/python.rs` checks every field's offset and type as well, against
`somnav layout --json`. Change a payload there, and this file must follow (bump
LAYOUT_VERSION with it).
"""

import ctypes

# Bumped on any change to a payload; part of every type name (`somnav::SensorFrame@13`).
LAYOUT_VERSION = 13

MAX_SENSORS = 8  # the Khepera's ring; a frame uses `sensors` of them (3 or 8)
PAPER_GROUPS = [(0, 1), (2, 3), (4, 5)]  # the Khepera's pairs that make the paper's three
N_ACTIONS = 4
MAX_ACTIVE = 512
MAX_CHANGES = 8
MAX_NEURONS = 512
MAX_EDGES = 1536
MAX_PROCS = 32
MAX_PORTS = 12
CURVE_POINTS = 120
EVENT_TEXT = 240
REPLY_TEXT = 200
LIVE_KEY = 64
LIVE_VALUE = 192
LIVE_TEXT = 256
MAX_BUFFER = 256
MAX_PUBLISHERS = 4
MAX_SUBSCRIBERS = 8
MAX_NODES = 32
MAX_ROBOTS = 8  # a fleet's robots: a body and a motor each on the topics of a step
MONITOR_SEATS = 4
CLIENT_SEATS = 4
SEATS = MONITOR_SEATS + CLIENT_SEATS  # the tools' ports every service holds beyond the graph's
TELEOP_HOLD_MAX_MS = 2000

u8, u16, u32, u64, f32 = (
    ctypes.c_uint8,
    ctypes.c_uint16,
    ctypes.c_uint32,
    ctypes.c_uint64,
    ctypes.c_float,
)


class Flag:
    """A yes/no field: 0 or 1 (`u32`); anything else is no answer a peer sends."""

    NO = 0
    YES = 1


class MapChangeKind:
    """What a structural change did to a growing map (`u32`)."""

    INSERTED = 1
    REMOVED = 2


class MapKindTag:
    """The kind of sensory map a snapshot shows (`u32`)."""

    KOHONEN = 1
    NEURAL_GAS = 2
    GNG = 3


class Level:
    """How serious an event is (`u32`)."""

    INFO = 0
    WARN = 1
    ERROR = 2


class LiveKind:
    """What a message of a live change is (`u32`): asked, ordered, answered."""

    SET = 1
    GET = 2
    ORDER = 3
    QUEUED = 4
    APPLIED = 5
    REFUSED = 6
    VALUE = 7
    ANSWER = 8
    CHECKPOINT = 9


class BodyKind:
    """A body of the graph (`u32`): the config's `body`, the one a step's messages come from (a
    change of body is a swap), and the one a swap request asks for. (Its earlier name,
    `BodyTag`, still works for one release, with a warning naming this one.)"""

    SIM = 1
    KHEPERA = 2
    REPLAY = 3


class Action:
    """The paper's four moves, by their index in a Q-value row (`ActionMsg.action`)."""

    TURN_LEFT = 0
    TURN_RIGHT = 1
    FORWARD = 2
    BACKWARD = 3


def _text(buf) -> str:
    """The text of a NUL-padded UTF-8 field (whole characters only, as the Rust side reads)."""
    raw = bytes(buf).split(b"\0", 1)[0]
    return raw.decode("utf-8", errors="ignore")


def _put_text(buf, s: str) -> None:
    """Writes `s` into a NUL-padded field, cut at a character boundary to fit."""
    data = s.encode("utf-8")
    n = min(len(data), len(buf))
    while n > 0 and n < len(data) and (data[n] & 0xC0) == 0x80:
        n -= 1
    ctypes.memset(ctypes.addressof(buf), 0, len(buf))
    ctypes.memmove(ctypes.addressof(buf), data, n)


class _Payload(ctypes.Structure):
    """A payload: its iceoryx2 type name is `somnav::<class name>@<LAYOUT_VERSION>`."""

    TOPIC = None
    # A message type's service limits; a peer that creates the service asks for these.
    MAX_BUFFER = None
    MAX_PUBLISHERS = None
    HISTORY = None

    @classmethod
    def type_name(cls) -> str:
        return f"somnav::{cls.__name__}@{LAYOUT_VERSION}"


class _Message(_Payload):
    """A payload with a topic of its own, and its service's default limits."""

    MAX_BUFFER = MAX_BUFFER
    MAX_PUBLISHERS = MAX_PUBLISHERS
    HISTORY = 0  # each writer's last messages kept for a later reader


class SensorFrame(_Message):
    """x(t) from the body, and whether the move that led here collided."""

    TOPIC = "sensor_frame"
    MAX_BUFFER = 4096  # deep: the logger must not miss a step
    MAX_PUBLISHERS = MAX_PUBLISHERS + MAX_ROBOTS  # a fleet's bodies
    _fields_ = [
        ("step", u64),
        ("stamp_ns", u64),
        ("body", u32),
        ("robot", u32),  # the fleet's robot (its index in [[fleet]]; 0 for a lone robot)
        ("collided", u32),
        ("sensors", u32),
        ("ranges", f32 * MAX_SENSORS),
        ("raw", u16 * 8),
        ("pose", f32 * 3),
    ]

    def readings(self):
        """x(t): the `sensors` readings in use (3: left, front, right; 8: K-Team's ring)."""
        return list(self.ranges[: min(self.sensors, MAX_SENSORS)])

    def paper_readings(self):
        """x(t) as the paper's three (left, front, right): of eight, the nearer of each pair
        0-1, 2-3, 4-5 (`somnav_interfaces::in_paper_space`)."""
        x = self.readings()
        if len(x) == MAX_SENSORS:
            return [min(x[a], x[b]) for a, b in PAPER_GROUPS]
        return x


class Activation(_Payload):
    """One (neuron, activation y) pair of a percept (eq. 2)."""

    _fields_ = [("neuron", u32), ("y", f32)]


class MapChange(_Payload):
    """A structural change of a growing map (a map change)."""

    _fields_ = [("kind", u32), ("id", u32), ("parents", u32 * 2)]


class Percept(_Message):
    """What the sensory map made of a frame: the winner r' (eq. 1) and its neighbourhood."""

    TOPIC = "percept"
    _fields_ = [
        ("step", u64),
        ("stamp_ns", u64),
        ("body", u32),
        ("robot", u32),
        ("collided", u32),
        ("winner", u32),
        ("quantization_error", f32),
        ("map_len", u32),
        ("n_active", u32),
        ("n_changes", u32),
        ("active", Activation * MAX_ACTIVE),
        ("changes", MapChange * MAX_CHANGES),
        ("pose", f32 * 3),  # the frame's pose: a fleet's simulators see each other here
    ]

    def activations(self):
        """The used (neuron, y) pairs, the winner first."""
        n = min(self.n_active, MAX_ACTIVE)
        return [(a.neuron, a.y) for a in self.active[:n]]


class ActionMsg(_Message):
    """A decision for a percept, and the outcome of the transition it closed."""

    TOPIC = "action"
    MAX_BUFFER = 4096  # deep: the launcher and the logger must not miss a step
    MAX_SUBSCRIBERS = MAX_SUBSCRIBERS + MAX_ROBOTS  # a fleet's motors
    _fields_ = [
        ("step", u64),
        ("stamp_ns", u64),
        ("body", u32),
        ("robot", u32),
        ("action", u32),
        ("winner", u32),
        ("q_values", f32 * N_ACTIONS),
        ("temperature", f32),
        ("quantization_error", f32),
        ("map_len", u32),
        ("closed", u32),
        ("closed_reward", f32),
        ("closed_collided", u32),
        ("pose", f32 * 3),
    ]


class WheelCommand(_Message):
    """The command for the body: the action as wheel speeds for a time."""

    TOPIC = "wheel_command"
    MAX_PUBLISHERS = MAX_PUBLISHERS + MAX_ROBOTS  # a fleet's motors
    MAX_SUBSCRIBERS = MAX_SUBSCRIBERS + MAX_ROBOTS  # a fleet's bodies
    HISTORY = 4  # each motor's last two commands and stops, for a restarted body
    _fields_ = [
        ("step", u64),
        ("stamp_ns", u64),
        ("body", u32),
        ("robot", u32),
        ("action", u32),
        ("stop", u32),
        ("left", f32),
        ("right", f32),
        ("duration_ms", u32),
        ("pose", f32 * 3),
    ]


class MapSnapshot(_Message):
    """The sensory map's reference vectors and topology (the paper's Fig. 3)."""

    TOPIC = "map_snapshot"
    MAX_BUFFER = 4  # big and rare
    _fields_ = [
        ("step", u64),
        ("learning_steps", u64),
        ("kind", u32),
        ("n_neurons", u32),
        ("n_edges", u32),
        ("dim", u32),
        ("refs", (f32 * MAX_SENSORS) * MAX_NEURONS),
        ("edges", (u32 * 2) * MAX_EDGES),
    ]


class Event(_Message):
    """A line of the graph's event log: starts, restarts, swaps, faults, checkpoints."""

    TOPIC = "event"
    MAX_PUBLISHERS = MAX_NODES  # every process may report
    _fields_ = [
        ("step", u64),
        ("level", u32),
        ("process", u8 * 16),
        ("host", u8 * 16),
        ("pid", u32),
        ("number", u32),
        ("text", u8 * EVENT_TEXT),
    ]

    def sender(self) -> str:
        """The sender's role (and host, on a graph over several: `launcher@robot`)."""
        host = _text(self.host)
        return _text(self.process) + (f"@{host}" if host else "")

    def message(self) -> str:
        """What happened."""
        return _text(self.text)


class ProcStatus(_Payload):
    """One process of the graph, as the launcher sees it."""

    UP, RESTARTING, GONE = 0, 1, 2
    _fields_ = [
        ("name", u8 * 16),
        ("pid", u32),
        ("restarts", u32),
        ("alive", u32),
        ("state", u32),
        ("restart_in_ms", u32),
    ]


class RobotStatus(_Payload):
    """One robot of a fleet, as the launcher's record of its steps has it."""

    _fields_ = [
        ("name", u8 * 16),
        ("step", u64),
        ("missing", u64),
        ("collisions_100", f32),
        ("reward_100", f32),
        ("forward_100", f32),
        ("body", u32),
        ("gone", u32),
    ]


class GraphStatus(_Message):
    """The running graph as the launcher publishes it twice a second."""

    TOPIC = "status"
    _fields_ = [
        ("launcher_pid", u32),
        ("n_procs", u32),
        ("step", u64),
        ("uptime_s", f32),
        ("steps_per_s", f32),
        ("collisions_100", f32),
        ("reward_100", f32),
        ("gaps", u64),
        ("logger_steps", u64),
        ("logger_gaps", u64),
        ("procs", ProcStatus * MAX_PROCS),
        ("map_size", u32),
        ("host", u8 * 16),
        ("temperature", f32),
        ("forward_100", f32),
        ("n_robots", u32),
        ("robots", RobotStatus * MAX_ROBOTS),
    ]


class LinkStatus(_Message):
    """The link from one host of a graph to another, as that host's bridge sees it."""

    TOPIC = "link"
    _fields_ = [
        ("host", u8 * 16),
        ("peer", u8 * 16),
        ("up", u32),
        ("downs", u32),
        ("rtt_us", u32),
        ("rtt_median_us", u32),
        ("probes", u64),
        ("since_ms", u64),
        ("rtt_p99_us", u32),
    ]


class LoggerStats(_Message):
    """The logger's counts: steps recorded and missed."""

    TOPIC = "logger_stats"
    _fields_ = [
        ("steps", u64),
        ("gaps", u64),
        ("last_step", u64),
        ("decisions_missed", u64),
    ]


class SwapRequest(_Payload):
    """`somnav swap` to the launcher: replace the body (request-response) — of the robot
    named in `robot` (NUL-padded; empty: the lone robot)."""

    TOPIC = "swap"
    _fields_ = [("body", u32), ("from_pid", u32), ("robot", u8 * 16)]


class SwapReply(_Payload):
    """The launcher's answer to a swap request."""

    _fields_ = [("step", u64), ("done", u32), ("text", u8 * REPLY_TEXT)]


class SwapOrder(_Message):
    """A swap relayed to the launcher of the host that runs the body."""

    TOPIC = "swap_order"
    _fields_ = [("id", u64), ("from_host", u8 * 16), ("request", SwapRequest)]


class SwapAnswer(_Message):
    """The answer to a relayed swap."""

    TOPIC = "swap_answer"
    _fields_ = [("id", u64), ("reply", SwapReply)]


class Teleop(_Message):
    """A move asked by an operator, for a graph whose config takes them ([teleop])."""

    TOPIC = "teleop"
    _fields_ = [
        ("number", u64),
        ("stamp_ns", u64),
        ("action", u32),
        ("hold_ms", u32),
        ("from_pid", u32),
    ]


class LiveChange(_Message):
    """A live change of a parameter: asked (`somnav set`), ordered, applied by its owner."""

    TOPIC = "change"
    MAX_BUFFER = 256  # rare, but a GET's answer is a message per key, and changes come one a step
    MAX_PUBLISHERS = 16  # the launchers, the owners, the clients asking
    MAX_SUBSCRIBERS = 16  # every process of the graph, the clients asking, a bridge
    _fields_ = [
        ("id", u64),
        ("at", u64),
        ("step", u64),
        ("from", u64),
        ("kind", u32),
        ("done", u32),
        ("from_pid", u32),
        ("to_pid", u32),
        ("count", u32),
        ("host", u8 * 16),
        ("who", u8 * 16),
        ("key", u8 * LIVE_KEY),
        ("value", u8 * LIVE_VALUE),
        ("text", u8 * LIVE_TEXT),
    ]


class PortStats(_Payload):
    """One port of a process, as its report of itself counts it."""

    _fields_ = [
        ("topic", u8 * 24),
        ("writes", u32),
        ("buffer", u32),
        ("count", u64),
        ("missed", u64),
        ("deepest", u32),
        ("readers", u32),
    ]


class ProcStats(_Message):
    """A process's report of itself, four times a second, for `somnav top`."""

    TOPIC = "proc_stats"
    MAX_PUBLISHERS = 16  # every process of a host
    _fields_ = [
        ("number", u64),
        ("step", u64),
        ("uptime_ms", u64),
        ("cpu_ns", u64),
        ("rss_kib", u64),
        ("hops", u64),
        ("pid", u32),
        ("cpu_pct", f32),
        ("hop_p50_us", f32),
        ("hop_p99_us", f32),
        ("run_p50_us", f32),
        ("run_p99_us", f32),
        ("hops_1s", u32),
        ("n_ports", u32),
        ("period_p50_us", f32),
        ("period_p99_us", f32),
        ("host", u8 * 16),
        ("name", u8 * 24),
        ("wait", u8 * 24),
        ("ports", PortStats * MAX_PORTS),
    ]


class LearningCurves(_Message):
    """The learning of the whole run so far, as the launcher keeps it (the monitor's curves)."""

    TOPIC = "curves"
    MAX_BUFFER = 4  # big and twice a second
    _fields_ = [
        ("every", u64),
        ("n", u32),
        ("host", u8 * 16),
        ("collisions_100", f32 * CURVE_POINTS),
        ("reward_100", f32 * CURVE_POINTS),
        ("map_size", f32 * CURVE_POINTS),
        ("temperature", f32 * CURVE_POINTS),
        ("forward_100", f32 * CURVE_POINTS),
    ]


# Every payload and struct inside one, as `somnav layout --json` lists them.
LAYOUTS = [
    SensorFrame,
    Activation,
    MapChange,
    Percept,
    ActionMsg,
    WheelCommand,
    MapSnapshot,
    Event,
    ProcStatus,
    RobotStatus,
    GraphStatus,
    LinkStatus,
    LoggerStats,
    SwapRequest,
    SwapReply,
    SwapOrder,
    SwapAnswer,
    Teleop,
    LiveChange,
    PortStats,
    ProcStats,
    LearningCurves,
]

# The payload of each topic.
BY_TOPIC = {t.TOPIC: t for t in LAYOUTS if t.TOPIC is not None}

# The tags, by their Rust name.
TAGS = {
    "Flag": Flag,
    "MapChangeKind": MapChangeKind,
    "MapKindTag": MapKindTag,
    "Level": Level,
    "BodyKind": BodyKind,
    "LiveKind": LiveKind,
    "Action": Action,
}
