"""The data of an XCP slave's DAQ processor (:mod:`bench.runtime.xcp_slave`): the slave's
configuration and event channels, the request error, and the dynamic DAQ lists, ODTs and
the compiled sampling plan of a running list."""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

from bench.contract import xcp
from bench.contract.xcp import (
    DaqListMode,
    Err,
    TimeUnit,
)
from bench.runtime.xcp_memory import MemoryMap, MemoryObject

TIMESTAMP_SIZE = 4
INFO_ALIGN = 16


@dataclass(frozen=True, slots=True)
class EventChannel:
    """A DAQ event channel: the node calls ``XcpSlave.event(number, t)`` each time it occurs.

    ``cycle_ns`` is its nominal period (0: sporadic); names are ASCII, at most 100 and 8
    characters (A2L EVENT)."""

    number: int
    name: str
    cycle_ns: int = 0
    short_name: str = ""
    priority: int = 0

    def __post_init__(self) -> None:
        if not 0 <= self.number <= 0xFFFF:
            raise ValueError(f"event channel number {self.number} is not 0-65535")
        if not self.name.isascii() or not 0 < len(self.name) <= 100:
            raise ValueError(f"event channel name {self.name!r}: 1-100 ASCII characters")
        if len(self.short_name) > 8 or not self.short_name.isascii():
            raise ValueError(f"event short name {self.short_name!r}: at most 8 ASCII characters")
        xcp.event_cycle_code(self.cycle_ns)  # ValueError when it has no exact encoding

    @property
    def short(self) -> str:
        return self.short_name or self.name[:8]


@dataclass(frozen=True, slots=True)
class SlaveConfig:
    """Limits and formats of one slave. MAX_CTO/MAX_DTO 8 for classic CAN, up to 64 on FD."""

    max_cto: int = xcp.MAX_CTO_CAN
    max_dto: int = xcp.MAX_DTO_CAN
    timestamp_unit: TimeUnit = TimeUnit.UNIT_1US
    timestamp_ticks: int = 1
    max_daq_lists: int = 32
    max_odt_entries: int = 1024
    """Total ODT entries over all lists (ODTs are limited by the PID space, 252)."""

    def __post_init__(self) -> None:
        if not 8 <= self.max_cto <= 255:
            raise ValueError(f"MAX_CTO {self.max_cto} is not 8-255")
        if not 8 <= self.max_dto <= 0xFFFF:
            raise ValueError(f"MAX_DTO {self.max_dto} is not 8-65535")
        if not 1 <= self.timestamp_ticks <= 0xFFFF:
            raise ValueError("timestamp ticks must be 1-65535")

    @classmethod
    def can(cls, fd: bool = False) -> SlaveConfig:
        """The configuration for a classic CAN or a CAN FD transport."""
        if fd:
            return cls(max_cto=xcp.MAX_CTO_CAN_FD, max_dto=xcp.MAX_DTO_CAN_FD)
        return cls()

    @property
    def max_entry_size(self) -> int:
        """Largest ODT entry: what fits one DAQ packet after its PID."""
        return min(self.max_dto - 1, 255)

    @property
    def timestamp_unit_ns(self) -> int:
        return self.timestamp_unit.ns * self.timestamp_ticks


class XcpRequestError(Exception):
    """Internal: a request answered with an ERR packet."""

    def __init__(self, code: Err) -> None:
        super().__init__(code.name)
        self.code = code


class Alloc(IntEnum):
    """Where the dynamic DAQ configuration stands (cxcp's transition table)."""

    FREED = 0
    DAQ = 1
    ODT = 2
    ENTRY = 3


class Odt:
    __slots__ = ("entries",)

    def __init__(self) -> None:
        self.entries: list[tuple[int, int] | None] = []
        """(address, size) per entry; None until WRITE_DAQ fills it."""

    def payload(self) -> int:
        return sum(e[1] for e in self.entries if e is not None)


class DaqList:
    __slots__ = (
        "countdown",
        "event",
        "mode",
        "odts",
        "plan",
        "prescaler",
        "priority",
        "running",
        "selected",
    )

    def __init__(self) -> None:
        self.odts: list[Odt] = []
        self.event: int | None = None
        self.mode = 0
        self.prescaler = 1
        self.priority = 0
        self.selected = False
        self.running = False
        self.countdown = 0
        self.plan: Plan | None = None

    @property
    def timestamped(self) -> bool:
        return bool(self.mode & DaqListMode.TIMESTAMP)


class Plan:
    """A started DAQ list compiled for speed: the getters of the objects it samples, one
    struct that packs them all, and per ODT its PID and byte slices of the packed sample."""

    __slots__ = ("dtypes", "getters", "odts", "packer")

    def __init__(
        self, objects: Sequence[MemoryObject], odts: list[tuple[bytes, tuple[slice, ...], bool]]
    ) -> None:
        self.getters = tuple(o.read for o in objects)
        self.dtypes = tuple(o.dtype for o in objects)
        self.packer = struct.Struct("<" + "".join(o.dtype.code for o in objects))
        self.odts = tuple(odts)

    def sample(self) -> bytes:
        values = [get() for get in self.getters]
        try:
            return self.packer.pack(*values)
        except (struct.error, OverflowError, TypeError, ValueError):
            return self.packer.pack(
                *(t.coerce(v) for t, v in zip(self.dtypes, values, strict=True))
            )

    def emit(self, timestamp: bytes, out: list[bytes]) -> None:
        data = self.sample()
        for pid, slices, with_ts in self.odts:
            body = data[slices[0]] if len(slices) == 1 else b"".join(data[s] for s in slices)
            out.append(pid + timestamp + body if with_ts else pid + body)


EMPTY: tuple[bytes, ...] = ()


def compile_plan(dl: DaqList, memory: MemoryMap, first_pid: int, capacities: list[int]) -> Plan:
    """The sampling plan of a configured DAQ list: the memory objects it reads (each once, by
    address) and per ODT its packet id, the slices of the sampled bytes, and whether it carries
    the timestamp. DAQ_CONFIG error when the list has no event or ODT, an entry is unset or an
    ODT exceeds its capacity (``capacities[j]`` bytes)."""
    if dl.event is None or not dl.odts:
        raise XcpRequestError(Err.DAQ_CONFIG)
    needed: dict[int, MemoryObject] = {}
    for j, odt in enumerate(dl.odts):
        if any(e is None for e in odt.entries) or odt.payload() > capacities[j]:
            raise XcpRequestError(Err.DAQ_CONFIG)
        for address, size in odt.entries:  # type: ignore[misc]
            for obj, _, _ in memory.span(address, size) or ():
                needed[obj.address] = obj
    objects = [needed[a] for a in sorted(needed)]
    offset: dict[int, int] = {}
    pos = 0
    for obj in objects:
        offset[obj.address] = pos
        pos += obj.size
    odts: list[tuple[bytes, tuple[slice, ...], bool]] = []
    for j, odt in enumerate(dl.odts):
        slices: list[slice] = []
        for address, size in odt.entries:  # type: ignore[misc]
            parts = memory.span(address, size)
            assert parts is not None  # checked at WRITE_DAQ, the map never changes
            obj, lo, _ = parts[0]
            start = offset[obj.address] + lo
            if slices and slices[-1].stop == start:  # adjacent entries: one slice
                slices[-1] = slice(slices[-1].start, start + size)
            else:
                slices.append(slice(start, start + size))
        if not slices:
            slices.append(slice(0, 0))
        odts.append((bytes((first_pid + j,)), tuple(slices), j == 0 and dl.timestamped))
    return Plan(objects, odts)
