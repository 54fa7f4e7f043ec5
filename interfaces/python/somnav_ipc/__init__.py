"""somnav-ipc: a Python process in the somnav graph. The payloads as ctypes mirrors of the Rust
types (checked against `somnav layout --json`), the graph's topics by name, and the node loop
the Rust processes keep (docs/nodes.md).

    from somnav_ipc import Graph, serve, Percept, ActionMsg, Decisions
"""

from .graph import Graph, GraphError, Reader, Writer, plan, service_name
from .live import Live
from .node import Decisions, reward, serve
from .payloads import *  # noqa: F401,F403 (the mirrors, their tags and constants)
