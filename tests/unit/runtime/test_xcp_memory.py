"""The XCP memory map: layout checks, stable addresses, reads, range-checked writes."""

from __future__ import annotations

import math
import struct
from collections.abc import Callable

import pytest

from bench.contract.dbc import load_database
from bench.contract.errors import ConfigError
from bench.contract.params import PARAMS
from bench.contract.xcp import Err
from bench.runtime.xcp_memory import (
    CALIBRATION_BASE,
    MEASUREMENT_BASE,
    Calibration,
    DataType,
    Measurement,
    MemoryMap,
    float32,
    param_address,
)

DB = load_database()


def f32(x: float) -> bytes:
    return struct.pack("<f", x)


class Store:
    """Values and the writes a node applied."""

    def __init__(self) -> None:
        self.values = {"a": 1.5, "b": -2.25, "lead": 0.01}
        self.writes: list[tuple[str, float]] = []

    def setter(self, name: str) -> Callable[[float], None]:
        def write(value: float) -> None:
            self.writes.append((name, value))
            self.values[name] = value

        return write


def make_map(store: Store) -> MemoryMap:
    return MemoryMap(
        "TEST",
        [
            Measurement("a", MEASUREMENT_BASE, DataType.FLOAT32, lambda: store.values["a"]),
            Measurement("b", MEASUREMENT_BASE + 4, DataType.FLOAT32, lambda: store.values["b"]),
            Measurement("state", MEASUREMENT_BASE + 8, DataType.UINT8, lambda: 2),
            Measurement("count", MEASUREMENT_BASE + 10, DataType.UINT16, lambda: 513),
            Calibration.from_param(
                PARAMS["minimax.lead_s"],
                param_address(DB.param_ids["minimax.lead_s"]),
                read=lambda: store.values["lead"],
                write=store.setter("lead"),
            ),
        ],
    )


def test_calibration_addresses_come_from_the_dbc_param_ids() -> None:
    # pinned: a published parameter never moves (the DBC id is the contract)
    assert param_address(DB.param_ids["skyhook.deadband_mps"]) == 0x0001_0004
    assert param_address(DB.param_ids["ecu.cmd_timeout_s"]) == 0x0001_0038
    addresses = {param_address(DB.param_ids[name]) for name in PARAMS}
    assert len(addresses) == len(PARAMS)
    assert all(CALIBRATION_BASE <= a < MEASUREMENT_BASE for a in addresses)


def test_reads_pack_the_getters_values() -> None:
    m = make_map(Store())
    assert m.read(MEASUREMENT_BASE, 8) == f32(1.5) + f32(-2.25)
    assert m.read(MEASUREMENT_BASE + 2, 4) == (f32(1.5) + f32(-2.25))[2:6]
    assert m.read(MEASUREMENT_BASE + 8, 1) == b"\x02"
    assert m.read(MEASUREMENT_BASE + 10, 2) == struct.pack("<H", 513)
    assert m.read(MEASUREMENT_BASE + 8, 2) is Err.ACCESS_DENIED  # a gap at +9
    assert m.read(0x0003_0000, 4) is Err.ACCESS_DENIED
    assert m.read(MEASUREMENT_BASE, 0) == b""


def test_write_applies_through_the_setter_after_the_range_check() -> None:
    store = Store()
    m = make_map(store)
    address = param_address(DB.param_ids["minimax.lead_s"])
    assert m.write(address, f32(0.05)) is None
    assert store.writes == [("lead", float32(0.05))]
    # out of range, not finite: refused, nothing applied
    for bad in (0.2, -0.001, math.nan, math.inf):
        assert m.write(address, f32(bad)) is Err.OUT_OF_RANGE
    assert len(store.writes) == 1
    # the A2L's upper limit 0.1 arrives as the single 0.10000000149: accepted
    assert m.write(address, f32(0.1)) is None
    assert store.values["lead"] == float32(0.1) > 0.1


def test_write_refusals() -> None:
    store = Store()
    m = make_map(store)
    address = param_address(DB.param_ids["minimax.lead_s"])
    assert m.write(address, f32(0.05)[:2]) is Err.ACCESS_DENIED  # half an object
    assert m.write(address + 2, b"\0\0") is Err.ACCESS_DENIED
    assert m.write(MEASUREMENT_BASE, f32(1.0)) is Err.WRITE_PROTECTED
    assert m.write(0x0001_F000, f32(1.0)) is Err.ACCESS_DENIED
    assert store.writes == []


def test_a_setter_refusal_is_out_of_range() -> None:
    def refuse(_value: float) -> None:
        raise ConfigError("not now")

    m = MemoryMap(
        "TEST",
        [Calibration("p", CALIBRATION_BASE, lambda: 0.0, refuse, minimum=0.0, maximum=1.0)],
    )
    assert m.write(CALIBRATION_BASE, f32(0.5)) is Err.OUT_OF_RANGE


def test_open_minimum() -> None:
    c = Calibration.from_param(PARAMS["road.frequency_hz"], CALIBRATION_BASE, float, print)
    assert not c.accepts(0.0)
    assert c.accepts(1e-6)
    assert c.accepts(1000.0)
    assert not c.accepts(1000.001)


@pytest.mark.parametrize(
    "objects",
    [
        [Measurement("x", 0x100, DataType.FLOAT32, float)],  # reserved range
        [Measurement("x", MEASUREMENT_BASE + 2, DataType.FLOAT32, float)],  # misaligned
        [
            Measurement("x", MEASUREMENT_BASE, DataType.FLOAT32, float),
            Measurement("y", MEASUREMENT_BASE + 3, DataType.UINT8, float),
        ],  # overlap
        [
            Measurement("x", MEASUREMENT_BASE, DataType.FLOAT32, float),
            Measurement("x", MEASUREMENT_BASE + 4, DataType.FLOAT32, float),
        ],  # same name
        [Measurement("body velocity", MEASUREMENT_BASE, DataType.FLOAT32, float)],  # not A2L
        [Measurement("x", 0xFFFF_FFFE, DataType.FLOAT32, float)],  # past 32 bits
        [
            Calibration(
                "c", CALIBRATION_BASE, float, print, 0, 1, dtype=DataType.UINT8
            )  # not a float
        ],
    ],
)
def test_bad_layouts_are_refused(objects: list[Measurement | Calibration]) -> None:
    with pytest.raises(ConfigError):
        MemoryMap("TEST", objects)


def test_epk_follows_the_layout_only() -> None:
    store = Store()
    epk = make_map(store).epk
    assert epk.startswith("TEST:") and len(epk) == 13
    store.values["a"] = 99.0
    assert make_map(store).epk == epk  # values do not matter
    moved = MemoryMap("TEST", [Measurement("a", MEASUREMENT_BASE + 4, DataType.FLOAT32, float)])
    assert (
        moved.epk
        != MemoryMap("TEST", [Measurement("a", MEASUREMENT_BASE, DataType.FLOAT32, float)]).epk
    )


def test_coerce_saturates() -> None:
    assert DataType.FLOAT32.coerce(1e39) == math.inf
    assert DataType.FLOAT32.coerce(-1e39) == -math.inf
    assert DataType.UINT8.coerce(300) == 255
    assert DataType.UINT8.coerce(-3) == 0
    assert DataType.UINT16.coerce(math.nan) == 0
    assert DataType.UINT32.coerce(7.6) == 8


def test_span() -> None:
    m = make_map(Store())
    parts = m.span(MEASUREMENT_BASE + 2, 4)
    assert parts is not None
    assert [(o.name, lo, hi) for o, lo, hi in parts] == [("a", 2, 4), ("b", 0, 2)]
    assert m.span(MEASUREMENT_BASE - 1, 2) is None
    assert m.span(MEASUREMENT_BASE, 0) is None
