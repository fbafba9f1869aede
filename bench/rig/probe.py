"""Is a bench running on this bus, and in which state are its nodes (`bench status`, and `bench
params list` for its current values)?

The nodes and bench up send a status heartbeat every status cycle (100 ms in the DBC); NodeState
and Flags are in every page. So one listening window of PROBE_WINDOW_S, ended early once every
node was heard, answers in about one heartbeat period when a bench runs, and says "no bench"
when nothing was heard by its end (bench.runtime.presence.heard_status).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from bench.contract.protocol import NODES, Flag

if TYPE_CHECKING:
    import can

    from bench.contract.dbc import BenchDatabase

PROBE_WINDOW_S = 0.25
"""Longest listening of a probe: 2.5 status cycles, so a node that is up is heard (a lost
datagram aside) and "no bench" comes within 0.3 s."""
PROBED = (*NODES, "BENCH")
"""The heartbeats a probe listens for: the three nodes and bench up's own."""


@dataclass(frozen=True)
class NodeStatus:
    """What one heartbeat said: the node's state and flags by name."""

    name: str
    state: str
    flags: tuple[str, ...]


@dataclass(frozen=True)
class BenchStatus:
    """The answer of a probe: the heartbeats heard, how long it listened."""

    nodes: dict[str, NodeStatus] = field(default_factory=dict)
    listened_s: float = 0.0

    @property
    def running(self) -> bool:
        """True when any node or bench up was heard."""
        return bool(self.nodes)

    def lines(self, bus_name: str) -> list[str]:
        """What `bench status` prints: a headline, then one line per node."""
        if not self.running:
            return [f"no bench on {bus_name} (no heartbeat in {self.listened_s:.2f} s)"]
        who = "bench up" if "BENCH" in self.nodes else "nodes without bench up"
        out = [f"{who} running on {bus_name} (heard in {self.listened_s:.2f} s)"]
        for name in NODES:
            node = self.nodes.get(name)
            if node is None:
                out.append(f"  {name:<5} not heard")
            else:
                flags = f"  flags {', '.join(node.flags)}" if node.flags else ""
                out.append(f"  {name:<5} {node.state}{flags}")
        return out


def _flag_names(value: float) -> tuple[str, ...]:
    bits = Flag(int(value) & sum(Flag))
    return tuple(f.name.lower() for f in Flag if f in bits and f.name)


def probe_bench(
    bus: can.BusABC, db: BenchDatabase, window_s: float = PROBE_WINDOW_S
) -> BenchStatus:
    """Listen for the heartbeats of a running bench for at most window_s."""
    from bench.contract.signals import NodeState
    from bench.runtime.presence import heard_status

    start = time.monotonic()
    heard = heard_status(bus, db, PROBED, window_s, until_all=True)
    listened_s = time.monotonic() - start
    nodes = {}
    for name, (_count, values) in heard.items():
        raw = int(values.get("NodeState", -1))
        try:
            state = NodeState(raw).name
        except ValueError:
            state = f"state {raw}"
        nodes[name] = NodeStatus(name, state, _flag_names(values.get("Flags", 0)))
    return BenchStatus(nodes, listened_s)
