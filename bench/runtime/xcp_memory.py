"""The memory an XCP master sees in a node: calibration objects (parameters it may read and
write) and measurement objects (variables it may read and sample with DAQ), each at a fixed
address in one 32-bit address space (address extension 0, byte granularity, Intel byte order).

Nothing here is real memory. A measurement is a getter the node supplies; a calibration
object a getter, a range check and a setter. UPLOAD and DAQ pack what the getters return;
DOWNLOAD decodes the bytes, checks the range and calls the setter. The slave engine
(bench.runtime.xcp_slave) calls these from ``XcpSlave.handle``, which the node calls from its
own loop between two ticks, so a setter runs at a tick boundary on the node's thread and can
apply the value the way a bench-control SET_PARAM does; its ConfigError refuses the write.

Addresses (why they stay stable across versions):

- 0x0000_0000-0x0000_FFFF: reserved for the slave's own read-only texts (the EPK at
  0x0000_0000, GET_ID texts, event channel names); a node's map cannot use it.
- Calibration objects of runtime parameters: ``CALIBRATION_BASE + 4 * ParamId``, the number the
  DBC's BENCH_CTRL.ParamId value table gives the parameter (:func:`param_address`). That number
  is already a contract (``bench set`` sends it), so a parameter keeps its address as long as
  the DBC keeps its id, whatever order tables or dicts list parameters in.
- Measurement objects: the address written next to each variable in the node's own table
  (from ``MEASUREMENT_BASE`` upward, new variables appended, none ever moved); tests pin them.

A map refuses overlapping objects, misaligned ones, names A2L cannot carry and anything in the
reserved range, so a layout mistake fails at node start, not in a calibration tool. The EPK
(:attr:`MemoryMap.epk`) is a CRC of the layout; the A2L file carries the same string, so a
tool can tell an A2L written for another layout.
"""

from __future__ import annotations

import bisect
import logging
import math
import re
import struct
import zlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from enum import Enum
from typing import Generic, TypeVar

from bench.contract.errors import BenchError, ConfigError
from bench.contract.params import ParamSpec
from bench.contract.xcp import Err

LOG = logging.getLogger(__name__)

RESERVED_END = 0x0001_0000
"""Addresses below this belong to the slave's own texts."""
CALIBRATION_BASE = 0x0001_0000
MEASUREMENT_BASE = 0x0002_0000
ADDRESS_LIMIT = 1 << 32

A2L_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_.\[\]]*\Z")
"""An ASAP2 identifier (1.6 and later allow '.' and '[]' for structure members)."""

FLOAT32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]


class DataType(Enum):
    """Element types the map holds: (struct code, size in bytes, ASAP2 data type)."""

    FLOAT32 = ("f", 4, "FLOAT32_IEEE")
    UINT8 = ("B", 1, "UBYTE")
    UINT16 = ("H", 2, "UWORD")
    UINT32 = ("I", 4, "ULONG")

    @property
    def code(self) -> str:
        return self.value[0]

    @property
    def size(self) -> int:
        return int(self.value[1])

    @property
    def asap2(self) -> str:
        return self.value[2]

    @property
    def limits(self) -> tuple[float, float]:
        """The range the type can hold."""
        if self is DataType.FLOAT32:
            return -FLOAT32_MAX, FLOAT32_MAX
        return 0.0, float((1 << (8 * self.size)) - 1)

    def coerce(self, value: float) -> float | int:
        """A getter's value made packable: float32 saturates to +-inf, integers clamp to the
        type's range (a non-finite value gives 0)."""
        if self is DataType.FLOAT32:
            x = float(value)
            if math.isfinite(x) and abs(x) > FLOAT32_MAX:
                return math.copysign(math.inf, x)
            return x
        x = float(value)
        if not math.isfinite(x):
            return 0
        hi = (1 << (8 * self.size)) - 1
        return min(max(round(x), 0), hi)


def float32(value: float) -> float:
    """``value`` rounded to the nearest IEEE 754 single, as a master sends it."""
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


@dataclass(frozen=True, slots=True)
class Measurement:
    """A variable the master may read and sample: ``read()`` gives its present value.

    ``states`` names the values of an enumeration (e.g. damper state) for the A2L's verbal
    conversion table; ``minimum``/``maximum`` are the A2L limits (the type's range if None).
    """

    name: str
    address: int
    dtype: DataType
    read: Callable[[], float]
    description: str = ""
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    states: Mapping[int, str] | None = None

    @property
    def size(self) -> int:
        return self.dtype.size

    @property
    def writable(self) -> bool:
        return False

    def limits(self) -> tuple[float, float]:
        """The A2L lower and upper limit."""
        lo, hi = self.dtype.limits
        if self.states:
            lo, hi = float(min(self.states)), float(max(self.states))
        return (
            lo if self.minimum is None else self.minimum,
            hi if self.maximum is None else self.maximum,
        )


@dataclass(frozen=True, slots=True)
class Calibration:
    """A float32 parameter the master may read and write.

    ``write(value)`` applies a value that passed the range check (the node's setter; a
    ConfigError from it refuses the write). The range is checked as the master sees it: the
    ends are compared as float32, so writing the A2L's upper limit 0.1 (0.10000000149 as a
    single) is accepted, as it is through BENCH_CTRL, whose ParamValue is a single too.
    """

    name: str
    address: int
    read: Callable[[], float]
    write: Callable[[float], None]
    minimum: float
    maximum: float
    minimum_open: bool = False
    description: str = ""
    unit: str = ""
    dtype: DataType = field(default=DataType.FLOAT32)
    spec: ParamSpec | None = None
    """The runtime parameter this object is (from_param): its range check is the one
    `bench set` and BENCH_CTRL make, ParamSpec.contains with float32 ends."""

    @property
    def size(self) -> int:
        return self.dtype.size

    @property
    def writable(self) -> bool:
        return True

    def limits(self) -> tuple[float, float]:
        return self.minimum, self.maximum

    def accepts(self, value: float) -> bool:
        """True for a finite value inside the range, the ends taken as float32."""
        if self.spec is not None:
            return self.spec.contains(value, float32=True)
        if not math.isfinite(value):
            return False
        lo, hi = float32(self.minimum), float32(self.maximum)
        low_ok = value > lo if self.minimum_open else value >= lo
        return low_ok and value <= hi

    @classmethod
    def from_param(
        cls,
        spec: ParamSpec,
        address: int,
        read: Callable[[], float],
        write: Callable[[float], None],
    ) -> Calibration:
        """A calibration object for a runtime parameter, with its unit, range and text."""
        return cls(
            name=spec.name,
            address=address,
            read=read,
            write=write,
            minimum=spec.minimum,
            maximum=spec.maximum,
            minimum_open=spec.minimum_open,
            description=spec.description,
            unit=spec.unit,
            spec=spec,
        )


MemoryObject = Measurement | Calibration

NodeT = TypeVar("NodeT")


@dataclass(frozen=True, slots=True)
class Variable(Generic[NodeT]):
    """One row of a node's table of measurement objects: what the A2L says of it and how to
    read it from the node (``get(node)``). :meth:`bind` makes the Measurement of one node; a
    table bound to no node (the A2L writer's) reads 0."""

    name: str
    address: int
    dtype: DataType
    get: Callable[[NodeT], float]
    description: str = ""
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    states: Mapping[int, str] | None = None

    def bind(self, node: NodeT | None) -> Measurement:
        get = self.get
        read: Callable[[], float] = (lambda: 0.0) if node is None else (lambda: get(node))
        return Measurement(
            self.name,
            self.address,
            self.dtype,
            read,
            description=self.description,
            unit=self.unit,
            minimum=self.minimum,
            maximum=self.maximum,
            states=self.states,
        )


def param_address(param_id: int) -> int:
    """The address of a runtime parameter's calibration object: CALIBRATION_BASE + 4 x its
    DBC ParamId (BENCH_CTRL.ParamId is 8 bits, so ids 1-255 fit below MEASUREMENT_BASE)."""
    if not 0 <= param_id <= 0xFF:
        raise ConfigError(f"a ParamId is 0-255, got {param_id}")
    return CALIBRATION_BASE + 4 * param_id


class MemoryMap:
    """The objects of one node, sorted by address, with the reads and writes XCP needs.

    ``module`` names the node in the A2L (MODULE) and in the EPK.
    """

    def __init__(self, module: str, objects: Iterable[MemoryObject]) -> None:
        if not A2L_IDENT.match(module):
            raise ConfigError(f"memory map name {module!r} is not an A2L identifier")
        self.module = module
        self.objects: tuple[MemoryObject, ...] = tuple(sorted(objects, key=lambda o: o.address))
        self._starts = [o.address for o in self.objects]
        self._by_name: dict[str, MemoryObject] = {}
        previous: MemoryObject | None = None
        for obj in self.objects:
            if not A2L_IDENT.match(obj.name):
                raise ConfigError(f"{module}: {obj.name!r} is not an A2L identifier")
            if obj.name in self._by_name:
                raise ConfigError(f"{module}: two objects named {obj.name}")
            self._by_name[obj.name] = obj
            if obj.address < RESERVED_END or obj.address + obj.size > ADDRESS_LIMIT:
                raise ConfigError(
                    f"{module}: {obj.name} at 0x{obj.address:08X} is outside "
                    f"0x{RESERVED_END:08X}-0x{ADDRESS_LIMIT - 1:08X}"
                )
            if obj.address % obj.size:
                raise ConfigError(
                    f"{module}: {obj.name} at 0x{obj.address:08X} is not aligned to its "
                    f"{obj.size} bytes"
                )
            if isinstance(obj, Calibration) and obj.dtype is not DataType.FLOAT32:
                raise ConfigError(f"{module}: calibration object {obj.name} must be FLOAT32")
            if previous is not None and previous.address + previous.size > obj.address:
                raise ConfigError(
                    f"{module}: {previous.name} (0x{previous.address:08X}) overlaps "
                    f"{obj.name} (0x{obj.address:08X})"
                )
            previous = obj

    def __getitem__(self, name: str) -> MemoryObject:
        return self._by_name[name]

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __len__(self) -> int:
        return len(self.objects)

    @property
    def measurements(self) -> tuple[Measurement, ...]:
        return tuple(o for o in self.objects if isinstance(o, Measurement))

    @property
    def calibrations(self) -> tuple[Calibration, ...]:
        return tuple(o for o in self.objects if isinstance(o, Calibration))

    @property
    def epk(self) -> str:
        """``MODULE:CRC32`` over every object's name, address, type and kind: changes
        whenever the layout does, not when values or texts do."""
        layout = ";".join(
            f"{o.name}@{o.address:08X}:{o.dtype.name}:{'C' if o.writable else 'M'}"
            for o in self.objects
        )
        return f"{self.module}:{zlib.crc32(layout.encode()):08X}"

    # -- address look-ups --------------------------------------------------------------------

    def span(self, address: int, size: int) -> list[tuple[MemoryObject, int, int]] | None:
        """The objects that cover ``size`` bytes from ``address`` with no gap, each with the
        first and one-past-last byte used inside it; None when a byte is not mapped."""
        if size <= 0 or address < 0 or address + size > ADDRESS_LIMIT:
            return None
        i = bisect.bisect_right(self._starts, address) - 1
        if i < 0:
            return None
        out: list[tuple[MemoryObject, int, int]] = []
        pos, end = address, address + size
        while pos < end:
            if i >= len(self.objects):
                return None
            obj = self.objects[i]
            if not obj.address <= pos < obj.address + obj.size:
                return None
            stop = min(end, obj.address + obj.size)
            out.append((obj, pos - obj.address, stop - obj.address))
            pos = stop
            i += 1
        return out

    # -- XCP reads and writes ----------------------------------------------------------------

    def read(self, address: int, size: int) -> bytes | Err:
        """``size`` bytes from ``address`` as the getters give them now (UPLOAD);
        Err.ACCESS_DENIED when a byte is not mapped or a getter fails."""
        if size == 0:
            return b""
        parts = self.span(address, size)
        if parts is None:
            return Err.ACCESS_DENIED
        out = bytearray()
        for obj, lo, hi in parts:
            try:
                raw = struct.pack("<" + obj.dtype.code, obj.dtype.coerce(obj.read()))
            except Exception:  # a node's getter: XCP must not end the node
                LOG.warning("%s: reading %s failed", self.module, obj.name, exc_info=True)
                return Err.ACCESS_DENIED
            out += raw[lo:hi]
        return bytes(out)

    def write(self, address: int, data: bytes, source: str = "XCP") -> Err | None:
        """Write whole calibration objects (DOWNLOAD). All values are checked before any is
        applied; None on success, else the XCP error: ACCESS_DENIED (a byte not mapped, or
        part of an object), WRITE_PROTECTED (a measurement), OUT_OF_RANGE (a value outside
        the object's range, or refused by the node's setter)."""
        if not data:
            return None
        parts = self.span(address, len(data))
        if parts is None:
            return Err.ACCESS_DENIED
        values: list[tuple[Calibration, float]] = []
        pos = 0
        for obj, lo, hi in parts:
            if not isinstance(obj, Calibration):
                return Err.WRITE_PROTECTED
            if lo != 0 or hi != obj.size:
                return Err.ACCESS_DENIED
            (value,) = struct.unpack_from("<" + obj.dtype.code, data, pos)
            pos += obj.size
            if not obj.accepts(value):
                LOG.warning(
                    "%s: %s = %r refused by %s: out of range %s%g, %g]",
                    self.module, obj.name, value, source,
                    "(" if obj.minimum_open else "[", obj.minimum, obj.maximum,
                )  # fmt: skip
                return Err.OUT_OF_RANGE
            values.append((obj, float(value)))
        for obj, value in values:
            try:
                old = obj.read()
            except Exception:  # only for the log line
                old = math.nan
            try:
                obj.write(value)
            except (BenchError, ValueError) as exc:
                LOG.warning(
                    "%s: %s = %g refused by %s: %s", self.module, obj.name, value, source, exc
                )
                return Err.OUT_OF_RANGE
            LOG.debug("%s: %s = %g (was %g) by %s", self.module, obj.name, value, old, source)
        return None
