"""somnav-ipc: a Python process in the somnav graph. The payloads as ctypes mirrors of the Rust
types (checked against `somnav layout --json`), the graph's topics by name, and the node loop
the Rust processes keep (docs/nodes.md).

    from somnav_ipc import Graph, serve, Percept, ActionMsg, Decisions
"""

from .graph import Graph, GraphError, Reader, Writer, plan, service_name
from .live import Live
from .node import Decisions, reward, serve
from .payloads import *  # noqa: F401,F403 (the mirrors, their tags and constants)

# Names of an earlier release, each with the name that replaced it: a node written against one
# gets a warning naming the new one (for one release), not an AttributeError.
RENAMED = {"BodyTag": "BodyKind", "Change": "MapChange", "ChangeKind": "MapChangeKind"}


# Names an earlier release had that nothing replaces one for one: what to use instead.
GONE = {
    "N_SENSORS": "a frame holds `frame.sensors` readings (3 or 8): use `frame.readings()`; "
    "MAX_SENSORS (8) is the length of `frame.ranges`",
}


def __getattr__(name):
    if name in GONE:
        raise AttributeError(f"somnav_ipc.{name} is gone: {GONE[name]}")
    if name in RENAMED:
        import warnings

        new = RENAMED[name]
        warnings.warn(
            f"somnav_ipc.{name} is now somnav_ipc.{new}; the old name goes in the next release",
            DeprecationWarning,
            stacklevel=2,
        )
        return globals()[new]
    raise AttributeError(f"module 'somnav_ipc' has no attribute {name!r}")
