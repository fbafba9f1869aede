"""A node's XCP slave, assembled from the tables every user of it shares: the runtime
parameters it owns (bench.contract.params, at ``param_address(ParamId)``) as calibration
objects, the node package's table of measurement objects (``controller/xcp_map.py``,
``ecu_sim/xcp_map.py``), its event channels and the CAN ids of its DBC messages.

The node builds it bound to itself (:meth:`bench.runtime.node.NodeBase.attach_xcp`); `bench
a2l` builds the same slave bound to no node and writes its A2L, so the file and the running
node cannot disagree on a name, an address, a type, a range or an id (the EPK, a CRC of the
layout, says so to a tool: GET_ID type 5 and the A2L's EPK are the same string).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from bench.contract.dbc import BenchDatabase
from bench.contract.errors import ConfigError
from bench.contract.params import PARAMS
from bench.runtime.a2l import A2lBus, a2l_text
from bench.runtime.xcp_can import XcpCanConfig, slave_config_from_dbc
from bench.runtime.xcp_memory import Calibration, MemoryMap, Variable, param_address
from bench.runtime.xcp_slave import EventChannel, XcpSlave

XCP_SOURCE = "XCP"
"""How a parameter change made by an XCP DOWNLOAD is named in logs and exit reports."""


class ParamOwner(Protocol):
    """What the calibration objects need of a node (NodeBase has both)."""

    def get_param(self, name: str) -> float: ...

    def change_param(self, name: str, value: float, source: str) -> float: ...


@dataclass(frozen=True)
class SlaveSpec:
    """What a node package declares of its slave.

    ``module``: the node's DBC name (CTRL, ECU), also the A2L MODULE; ``a2l_name``: the A2L
    file name without extension (GET_ID type 1); ``variables``: its measurement objects;
    ``events(db)``: its event channels (cycle times from the DBC)."""

    module: str
    a2l_name: str
    text: str
    variables: Sequence[Variable[Any]]
    events: Callable[[BenchDatabase], Sequence[EventChannel]]


def parameter_calibrations(
    db: BenchDatabase, owner: str, node: ParamOwner | None
) -> list[Calibration]:
    """A calibration object per runtime parameter ``owner`` applies that the DBC's ParamId
    table names. Bound to a node, a read is its get_param and a write its change_param (the
    range check of `bench set`, then the core's own rules, at the node's tick boundary); bound
    to none, a read gives the default and a write is refused."""
    out = []
    for name, spec in PARAMS.items():
        if spec.owner != owner or name not in db.param_ids:
            continue
        read, write = _accessors(node, name, spec.default)
        out.append(Calibration.from_param(spec, param_address(db.param_ids[name]), read, write))
    return out


def _accessors(
    node: ParamOwner | None, name: str, default: float
) -> tuple[Callable[[], float], Callable[[float], None]]:
    if node is None:

        def read_default() -> float:
            return default

        def refuse(_value: float) -> None:
            raise ConfigError("no node behind this memory map")

        return read_default, refuse

    def read() -> float:
        return node.get_param(name)

    def write(value: float) -> None:
        node.change_param(name, value, XCP_SOURCE)

    return read, write


def memory_map(db: BenchDatabase, spec: SlaveSpec, node: Any | None = None) -> MemoryMap:
    """The node's memory map: its parameters, then its measurement table."""
    return MemoryMap(
        spec.module,
        [*parameter_calibrations(db, spec.module, node), *(v.bind(node) for v in spec.variables)],
    )


def build_slave(db: BenchDatabase, spec: SlaveSpec, node: Any | None = None) -> XcpSlave:
    """The slave of a node (or, with node None, of the table alone: for the A2L)."""
    return XcpSlave(
        memory_map(db, spec, node),
        spec.events(db),
        a2l_name=spec.a2l_name,
        text=spec.text,
        config=slave_config_from_dbc(db, spec.module),
    )


def a2l_for(
    db: BenchDatabase,
    spec: SlaveSpec,
    *,
    baudrate_bps: int | None = None,
    data_baudrate_bps: int = 2_000_000,
    version: str = "",
) -> str:
    """The A2L text of a node's slave on the DBC's bus (ids from the DBC, bit rate from its
    Baudrate attribute unless given)."""
    can_side = XcpCanConfig.from_dbc(db, spec.module)
    bus = A2lBus(can_side, baudrate_bps or db.baudrate_bps, data_baudrate_bps)
    return a2l_text(build_slave(db, spec), bus, version=version)
