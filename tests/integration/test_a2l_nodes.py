"""`bench a2l` for the controller and the ECU: the file pya2ldb parses is the memory map the
running node builds (every object's name, address, type, limits, unit and conversion), with
the node's event channel, EPK and the XCP ids of the DBC; and the addresses are the pinned
ones (a calibration tool's A2L must keep reading the same variables)."""

from __future__ import annotations

import logging
import uuid
from pathlib import Path
from typing import Any

import can
import pya2l
import pytest
from pya2l.api import inspect

from bench.cli import main
from bench.contract import signals
from bench.contract.dbc import load_database
from bench.runtime.xcp_memory import CALIBRATION_BASE
from controller.node import ControllerNode
from ecu_sim.node import EcuNode

DB = load_database()

CTRL_MEASUREMENTS = {
    "body_velocity_mps": 0x20000, "relative_velocity_mps": 0x20004,
    "wheel_velocity_mps": 0x20008, "wheel_load_lead_n": 0x2000C, "wheel_load_request": 0x20010,
    "internal_request": 0x20014, "external_request": 0x20018, "duty_pct": 0x2001C,
    "body_accel_mps2": 0x20020, "wheel_accel_mps2": 0x20024, "wheel_load_n": 0x20028,
    "spring_travel_m": 0x2002C, "step_count": 0x20030, "sensor_counter": 0x20034,
    "strategy": 0x20038, "active_law": 0x2003C, "degraded": 0x20040, "hop_us": 0x20044,
}  # fmt: skip
ECU_MEASUREMENTS = {
    "current_a": 0x20000, "target_current_a": 0x20004, "duty_pct": 0x20008,
    "damper_state": 0x2000C, "fault_bits": 0x20010, "echo_cmd_counter": 0x20014,
    "echo_sensor_counter": 0x20018, "step_count": 0x2001C, "commands_ok": 0x20020,
    "commands_invalid": 0x20024, "duty_range_errors": 0x20028, "timeouts": 0x2002C,
}  # fmt: skip


def node_of(name: str, bus: can.BusABC) -> ControllerNode | EcuNode:
    return ControllerNode(DB, bus) if name == "CTRL" else EcuNode(DB, bus)


@pytest.fixture(scope="module", params=["CTRL", "ECU"])
def generated(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> tuple[str, ControllerNode | EcuNode, Any]:
    name = str(request.param)
    path = tmp_path_factory.mktemp("a2l") / f"{name.lower()}.a2l"
    assert main(["a2l", "-o", str(path), "--node", name.lower()]) == 0
    logging.getLogger("pya2l").setLevel(logging.WARNING)
    session = pya2l.import_a2l(str(path), in_memory=True, progress_bar=False, loglevel="WARNING")
    bus = can.Bus(interface="virtual", channel=f"a2l-{uuid.uuid4()}", ignore_config=True)
    node = node_of(name, bus)
    bus.shutdown()
    return name, node, inspect.Module(session)


def test_pinned_addresses(generated: tuple[str, ControllerNode | EcuNode, Any]) -> None:
    name, node, _ = generated
    assert node.xcp is not None
    memory = node.xcp.slave.memory
    pinned = CTRL_MEASUREMENTS if name == "CTRL" else ECU_MEASUREMENTS
    assert {m.name: m.address for m in memory.measurements} == pinned
    owned = {p: i for p, i in DB.param_ids.items() if (p.startswith("ecu.") == (name == "ECU"))}
    owned = {p: i for p, i in owned.items() if not p.startswith("road.")}
    assert {c.name: c.address for c in memory.calibrations} == {
        p: CALIBRATION_BASE + 4 * i for p, i in owned.items()
    }


def test_measurements_match_the_node(generated: tuple[str, ControllerNode | EcuNode, Any]) -> None:
    _, node, module = generated
    assert node.xcp is not None
    parsed = {m.name: m for m in module.measurement.query()}
    objects = node.xcp.slave.memory.measurements
    assert set(parsed) == {m.name for m in objects}
    for obj in objects:
        m = parsed[obj.name]
        assert (m.datatype, m.ecuAddress, m.physUnit) == (obj.dtype.asap2, obj.address, obj.unit)
        assert (m.lowerLimit, m.upperLimit) == pytest.approx(obj.limits(), rel=1e-9)
        assert m.longIdentifier == obj.description
        if obj.states:
            table = m.compuMethod.tab_verb
            assert dict(zip(table.in_values, table.text_values, strict=True)) == obj.states
        else:
            assert m.compuMethod.conversionType == "IDENTICAL"


def test_characteristics_match_the_node(
    generated: tuple[str, ControllerNode | EcuNode, Any],
) -> None:
    _, node, module = generated
    assert node.xcp is not None
    parsed = {c.name: c for c in module.characteristic.query()}
    objects = node.xcp.slave.memory.calibrations
    assert set(parsed) == {c.name for c in objects}
    for obj in objects:
        c = parsed[obj.name]
        assert (c.type, c.address, c.physUnit) == ("VALUE", obj.address, obj.unit)
        assert c.deposit.fncValues.data_type == "FLOAT32_IEEE"
        assert (c.lowerLimit, c.upperLimit) == (obj.minimum, obj.maximum)
        assert obj.spec is not None and obj.spec.owner == node.NAME


def test_identification_events_and_can_ids_match_the_node(
    generated: tuple[str, ControllerNode | EcuNode, Any],
) -> None:
    name, node, module = generated
    assert node.xcp is not None
    slave = node.xcp.slave
    assert module.name == name
    assert module.mod_par.epk == slave.memory.epk  # what GET_ID type 5 returns
    assert module.mod_par.comment == slave.a2l_name
    (ifdata,) = module.if_data.if_data_parsed
    common, on_can = ifdata["XCP"]
    ((_version, can_side),) = on_can["XCP_ON_CAN"]
    request, response = signals.XCP_MESSAGES_OF_NODE[name]
    assert can_side == {
        "CAN_ID_MASTER": DB.message(request).frame_id,
        "CAN_ID_SLAVE": DB.message(response).frame_id,
        "BAUDRATE": DB.baudrate_bps,
    }
    (event,) = common["DAQ"][10]["EVENT"]
    cycle_message = signals.DAMPER_CMD if name == "CTRL" else signals.DAMPER_STATE
    assert round(DB.cycle_time_s(cycle_message) * 1e5) == event[5]  # in 10 us units
    assert event[6] == 4


def test_bad_output_path_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["a2l", "-o", str(tmp_path / "missing" / "x.a2l")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bench a2l: error: cannot write" in err


@pytest.mark.parametrize(
    ("option", "value"),
    [("--bitrate", "7"), ("--bitrate", "2000000"), ("--bitrate", "5e5"),
     ("--data-bitrate", "20000000"), ("--node", "PLANT")],
)  # fmt: skip
def test_bad_options_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], option: str, value: str
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["a2l", "-o", str(tmp_path / "x.a2l"), option, value])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and option in err and "error" in err, err
    assert not (tmp_path / "x.a2l").exists()


def test_the_bit_rate_option_reaches_the_file(tmp_path: Path) -> None:
    path = tmp_path / "x.a2l"
    assert main(["a2l", "-o", str(path), "--bitrate", "250000"]) == 0  # the good twin
    assert "BAUDRATE 250000" in path.read_text()
