"""The generated A2L, parsed by pya2ldb (an independent, maintained A2L parser): its objects,
conversions, identification and IF_DATA XCP must be the slave's memory map, events and CAN
side, object by object."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import pya2l
import pytest
from pya2l.api import inspect

from bench.contract.dbc import load_database
from bench.contract.params import PARAMS
from bench.runtime.a2l import A2lBus, a2l_text
from bench.runtime.xcp_can import XcpCanConfig
from bench.runtime.xcp_memory import (
    MEASUREMENT_BASE,
    Calibration,
    DataType,
    Measurement,
    MemoryMap,
    param_address,
)
from bench.runtime.xcp_slave import EventChannel, SlaveConfig, XcpSlave

DB = load_database()
STATES = {0: "HARD", 1: "SOFT", 2: "TRANSITION", 3: "FAILSAFE"}


def build(fd: bool) -> XcpSlave:
    objects: list[Measurement | Calibration] = [
        Calibration.from_param(PARAMS[name], param_address(DB.param_ids[name]), float, print)
        for name in ("skyhook.deadband_mps", "estimator.body_highpass_hz", "minimax.lead_s")
    ]
    objects += [
        Measurement(
            "v_body_est", MEASUREMENT_BASE, DataType.FLOAT32, float, "body velocity", "m/s"
        ),
        Measurement(
            "duty", MEASUREMENT_BASE + 4, DataType.FLOAT32, float, "PWM duty", "%", 0.0, 100.0
        ),
        Measurement(
            "damper_state", MEASUREMENT_BASE + 8, DataType.UINT8, int, "state", states=STATES
        ),
        Measurement("steps", MEASUREMENT_BASE + 12, DataType.UINT32, int, "tick count"),
    ]
    return XcpSlave(
        MemoryMap("CTRL", objects),
        [
            EventChannel(0, "control tick", 2_000_000, "tick"),
            EventChannel(1, "status 100 ms", 100_000_000),
        ],
        a2l_name="suspension_ctrl",
        text="controller",
        config=SlaveConfig.can(fd=fd),
    )


def parse(tmp_path: Path, text: str) -> Any:
    path = tmp_path / "node.a2l"
    path.write_text(text, encoding="ascii")
    logging.getLogger("pya2l").setLevel(logging.WARNING)
    session = pya2l.import_a2l(str(path), in_memory=True, progress_bar=False, loglevel="WARNING")
    return inspect.Module(session)


@pytest.fixture(scope="module")
def classic(tmp_path_factory: pytest.TempPathFactory) -> tuple[XcpSlave, Any]:
    slave = build(fd=False)
    bus = A2lBus(XcpCanConfig(0x7E0, 0x7E1), baudrate=500_000)
    return slave, parse(tmp_path_factory.mktemp("a2l"), a2l_text(slave, bus, version="0.1.0"))


def test_measurements_are_the_maps(classic: tuple[XcpSlave, Any]) -> None:
    slave, module = classic
    parsed = {m.name: m for m in module.measurement.query()}
    assert set(parsed) == {m.name for m in slave.memory.measurements}
    for obj in slave.memory.measurements:
        m = parsed[obj.name]
        assert m.datatype == obj.dtype.asap2
        assert m.ecuAddress == obj.address
        assert (m.lowerLimit, m.upperLimit) == pytest.approx(obj.limits(), rel=1e-9)
        assert m.physUnit == obj.unit
        assert m.longIdentifier == obj.description
        if obj.states:
            assert m.compuMethod.conversionType == "TAB_VERB"
            table = m.compuMethod.tab_verb
            assert dict(zip(table.in_values, table.text_values, strict=True)) == obj.states
        else:
            assert m.compuMethod.conversionType == "IDENTICAL"


def test_characteristics_are_the_maps(classic: tuple[XcpSlave, Any]) -> None:
    slave, module = classic
    parsed = {c.name: c for c in module.characteristic.query()}
    assert set(parsed) == {c.name for c in slave.memory.calibrations}
    for obj in slave.memory.calibrations:
        c = parsed[obj.name]
        assert c.type == "VALUE"
        assert c.address == obj.address
        assert c.deposit.fncValues.data_type == "FLOAT32_IEEE"
        assert (c.lowerLimit, c.upperLimit) == (obj.minimum, obj.maximum)
        assert c.physUnit == obj.unit
        assert c.compuMethod.conversionType == "IDENTICAL"


def test_identification(classic: tuple[XcpSlave, Any]) -> None:
    slave, module = classic
    assert module.name == "CTRL"
    assert module.mod_par.epk == slave.memory.epk
    assert module.mod_par.addrEpk == [0]
    assert module.mod_par.comment == "suspension_ctrl"
    assert module.mod_par.version == "0.1.0"


def xcp_if_data(module: Any) -> tuple[Any, int, Any]:
    (ifdata,) = module.if_data.if_data_parsed
    common, on_can = ifdata["XCP"]
    ((version, can),) = on_can["XCP_ON_CAN"]
    return common, version, can


def test_if_data_describes_the_slave_and_its_can_ids(classic: tuple[XcpSlave, Any]) -> None:
    slave, module = classic
    common, version, can = xcp_if_data(module)
    protocol = common["PROTOCOL_LAYER"]
    assert protocol[8:12] == [8, 8, "BYTE_ORDER_MSB_LAST", "ADDRESS_GRANULARITY_BYTE"]
    assert "GET_ID" in protocol[12]["OPTIONAL_CMD"]
    daq = common["DAQ"]
    assert daq[:3] == ["DYNAMIC", slave.config.max_daq_lists, len(slave.events)]
    assert daq[6] == "IDENTIFICATION_FIELD_TYPE_ABSOLUTE"
    assert daq[10]["TIMESTAMP_SUPPORTED"] == [1, "SIZE_DWORD", "UNIT_1US"]
    events = {e[2]: e for e in daq[10]["EVENT"]}
    assert events[0][:8] == ["control tick", "tick", 0, "DAQ", 255, 200, 4, 0]  # 200 x 10 us
    assert events[1][:8] == ["status 100 ms", "status 1", 1, "DAQ", 255, 100, 6, 0]
    assert version == 0x0100
    assert can == {"CAN_ID_MASTER": 0x7E0, "CAN_ID_SLAVE": 0x7E1, "BAUDRATE": 500_000}


def test_fd_profile(tmp_path: Path) -> None:
    slave = build(fd=True)
    bus = A2lBus(XcpCanConfig(0x7E2, 0x7E3, fd=True), baudrate=500_000, data_baudrate=2_000_000)
    module = parse(tmp_path, a2l_text(slave, bus))
    common, version, can = xcp_if_data(module)
    assert common["PROTOCOL_LAYER"][8:10] == [64, 64]
    assert common["DAQ"][8] == 63
    assert version == 0x0102
    assert can["CAN_FD"] == [{"MAX_DLC": 64, "CAN_FD_DATA_TRANSFER_BAUDRATE": 2_000_000}]
