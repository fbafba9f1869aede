"""The XCP slaves of the full car's controller and ECU nodes (controller/full_car_xcp_map.py,
ecu_sim/full_car_xcp_map.py), in process on a python-can virtual bus with the classic profile
(the virtual bus carries classic frames only; the FD profile's slave runs over udp_multicast in
tests/e2e/test_full_car_xcp_rig.py): ids and packet limits from each profile, the full car's
A2L name and EPK, a calibration write reaching all four corners, DAQ after the node's own
cyclic frames equal to each corner's state, and every measurement readable before and after
the first sample."""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

import pytest

from bench.contract import signals, xcp
from bench.contract.codec import FrameCodec
from bench.contract.dbc import FULL_CAR_DBC_PATHS, load_database
from bench.contract.frame_group import FrameGroup
from bench.contract.xcp import Cmd
from bench.runtime.xcp_memory import float32, param_address
from bench.runtime.xcp_node import build_slave
from controller import full_car_xcp_map as ctrl_map
from controller.full_car_node import FullCarControllerNode
from ecu_sim import full_car_xcp_map as ecu_map
from ecu_sim.full_car_node import FullCarEcuNode
from tests.unit.runtime.test_node_xcp import MS, Wire, address, ask, download, ok, start_daq

CLASSIC = load_database(FULL_CAR_DBC_PATHS["classic"])
FD = load_database(FULL_CAR_DBC_PATHS["fd"])
SENSORS = FrameGroup(CLASSIC, signals.FULL_CAR_SENSOR_SIGNALS, key="Counter")


@pytest.fixture
def wire() -> Iterator[Wire]:
    w = Wire()
    yield w
    w.close()


def sample(counter: int, bump: float = 0.0) -> dict[str, float]:
    values = {name: 0.0 for name in signals.FULL_CAR_SENSOR_SIGNALS}
    for i, c in enumerate(signals.FULL_CAR_CORNERS):
        values[f"WheelLoad{c}"] = 4000.0 + 10.0 * i
        values[f"SpringTravel{c}"] = 0.001 * (i + 1) * (1 + bump)
    for i, c in enumerate(signals.FULL_CAR_BODY_SENSOR_CORNERS):
        values[f"BodyAccel{c}"] = 0.5 + 0.1 * i + bump
    return values


def feed(node: FullCarControllerNode, counter: int, bump: float = 0.0) -> None:
    for frame in SENSORS.encode(sample(counter, bump), counter):
        node.dispatch(frame, counter * 4 * MS)


def test_ids_limits_name_and_epk_come_from_each_profile(wire: Wire) -> None:
    node = FullCarControllerNode(CLASSIC, wire.bus)
    assert node.xcp is not None
    assert node.xcp.config.request_id == CLASSIC.message(signals.XCP_CTRL_REQUEST).frame_id
    assert not node.xcp.config.fd
    assert node.xcp.slave.config.max_cto == node.xcp.slave.config.max_dto == 8
    response = ok(node, wire, bytes((Cmd.CONNECT, 0)))
    assert xcp.RES_CONNECT.unpack(response)[3:5] == (8, 8)
    _, _, length = xcp.RES_GET_ID.unpack(ok(node, wire, bytes((Cmd.GET_ID, 1))))
    name = b""
    while len(name) < length:
        name += ok(node, wire, bytes((Cmd.UPLOAD, min(7, length - len(name)))))[1:]
    assert name == b"full_car_ctrl"
    assert node.xcp.slave.memory.epk == build_slave(CLASSIC, ctrl_map.SLAVE).memory.epk
    # The FD profile: FD frames, 64-byte DTOs, the same requests (MAX_CTO 8).
    fd_slave = build_slave(FD, ctrl_map.SLAVE)
    assert (fd_slave.config.max_cto, fd_slave.config.max_dto) == (8, 64)
    assert build_slave(FD, ecu_map.SLAVE).config.max_dto == 64


def test_a_calibration_write_reaches_every_corner_and_the_modal_skyhook(wire: Wire) -> None:
    node = FullCarControllerNode(CLASSIC, wire.bus, strategies=("skyhook_modal",) * 4)
    ok(node, wire, bytes((Cmd.CONNECT, 0)))
    deadband = param_address(CLASSIC.param_ids["skyhook.deadband_mps"])
    assert download(node, wire, deadband, 0.25) == b"\xff"
    assert [c.params.skyhook.deadband_mps for c in node.car.cores] == [float32(0.25)] * 4
    assert node.car.get_param("skyhook.deadband_mps") == float32(0.25)
    assert node.totals()["param_changes"] == {"XCP": 1}
    refused = xcp.error_packet(xcp.Err.OUT_OF_RANGE)
    assert download(node, wire, deadband, 1.5) == refused  # the table's range, as for bench set


def test_controller_daq_follows_each_command_and_equals_each_corner(wire: Wire) -> None:
    node = FullCarControllerNode(CLASSIC, wire.bus, strategies=("skyhook_modal",) * 4)
    ok(node, wire, bytes((Cmd.CONNECT, 0)))
    names = ["duty_rr_pct", "body_velocity_rl_mps", "modal_roll_velocity", "step_count"]
    start_daq(node, wire, [(address(ctrl_map.VARIABLES, n), 4) for n in names])
    cmd_id = CLASSIC.message(signals.DAMPER_CMD4).frame_id
    response_id = CLASSIC.message(signals.XCP_CTRL_RESPONSE).frame_id
    cmd = FrameCodec(CLASSIC, signals.DAMPER_CMD4)
    for counter in range(6):
        feed(node, counter, bump=0.2 * counter)
        out = wire.sent()
        assert [m.arbitration_id for m in out] == [cmd_id, *[response_id] * 5]
        values = [struct.unpack("<f", m.data[1:])[0] for m in out[2:5]]
        (step,) = struct.unpack("<I", out[5].data[1:])
        assert values == [
            float32(node.duties[3]),
            float32(node.car.cores[2].body_velocity_mps),
            float32(node.car.modal_velocity[2]),
        ]
        decoded = cmd.decode(out[0])
        assert decoded is not None and decoded["PwmDutyRR"] == pytest.approx(
            node.duties[3], abs=0.1
        )
        assert step == node.step_count == counter + 1
    assert node.car.modal_velocity[0] != 0.0  # the body moved: the modal estimate is live


def test_ecu_daq_at_each_state_publication_per_channel(wire: Wire) -> None:
    node = FullCarEcuNode(CLASSIC, wire.bus)
    ok(node, wire, bytes((Cmd.CONNECT, 0)))
    start_daq(node, wire, [(address(ecu_map.VARIABLES, "current_rr_a"), 4),
                           (address(ecu_map.VARIABLES, "duty_rl_pct"), 4)])  # fmt: skip
    state_ids = [CLASSIC.message(n).frame_id for n in ("DAMPER_STATE_F", "DAMPER_STATE_R")]
    response_id = CLASSIC.message(signals.XCP_ECU_RESPONSE).frame_id
    cmd = FrameCodec(CLASSIC, signals.DAMPER_CMD4)
    duties = {"PwmDutyFL": 0.0, "PwmDutyFR": 0.0, "PwmDutyRL": 40.0, "PwmDutyRR": 100.0}
    published = 0
    for tick in range(40):
        if tick % 4 == 0:
            node.dispatch(cmd.encode({**duties, "EchoSensorCounter": 0, "Strategy": 2}), 0)
        node._tick(tick * MS)
        out = wire.sent()
        if not out:
            continue
        published += 1
        assert [m.arbitration_id for m in out] == [*state_ids, *[response_id] * 3]
        current, duty = (struct.unpack("<f", m.data[1:])[0] for m in out[3:5])
        assert current == float32(node.driver.unit.channels[3].current_a)
        assert duty == float32(40.0)
    assert published == 10
    assert node.driver.unit.channels[3].current_a > 0  # RR soft: its current rises
    assert node.driver.unit.channels[0].current_a == 0.0  # FL hard


@pytest.mark.parametrize("which", ["CTRL", "ECU"])
def test_every_measurement_reads_before_and_after_the_first_sample(wire: Wire, which: str) -> None:
    node: FullCarControllerNode | FullCarEcuNode
    if which == "CTRL":
        node, table = FullCarControllerNode(CLASSIC, wire.bus), ctrl_map.VARIABLES
    else:
        node, table = FullCarEcuNode(CLASSIC, wire.bus), ecu_map.VARIABLES
    ok(node, wire, bytes((Cmd.CONNECT, 0)))
    addresses = [v.address for v in table]
    assert len(set(addresses)) == len(addresses)
    assert addresses == sorted(addresses) and addresses[1] - addresses[0] == 4
    for rounds in range(2):
        for v in table:
            size = v.dtype.size
            read = ask(node, wire, xcp.REQ_SHORT_UPLOAD.pack(Cmd.SHORT_UPLOAD, size, 0, v.address))
            assert read[0] == 0xFF, (v.name, read.hex())
        if which == "CTRL":
            assert isinstance(node, FullCarControllerNode)
            feed(node, rounds)
        else:
            node._tick(rounds * MS)
    if which == "CTRL":
        wheel_load = address(table, "wheel_load_rr")
        read = ok(node, wire, xcp.REQ_SHORT_UPLOAD.pack(Cmd.SHORT_UPLOAD, 4, 0, wheel_load))
        assert struct.unpack("<f", read[1:]) == (float32(4030.0),)


CTRL_PINNED = {"step_count": 0x20000, "hop_us": 0x20010, "body_velocity_fl_mps": 0x20014,
               "duty_rr_pct": 0x2008C, "active_law_rr": 0x20090, "modal_heave_velocity": 0x20094,
               "modal_roll_velocity": 0x2009C, "body_accel_fl": 0x200A0,
               "wheel_load_rr": 0x200D8}  # fmt: skip
ECU_PINNED = {"step_count": 0x20000, "echo_sensor_counter": 0x20008, "current_fl_a": 0x2000C,
              "current_rr_a": 0x20078, "timeouts_rr": 0x20098}  # fmt: skip
"""Addresses an A2L written for this map must keep reading (new objects are appended)."""


def test_pinned_addresses_and_table_sizes() -> None:
    ctrl = {v.name: v.address for v in ctrl_map.VARIABLES}
    ecu = {v.name: v.address for v in ecu_map.VARIABLES}
    assert {k: ctrl[k] for k in CTRL_PINNED} == CTRL_PINNED and len(ctrl) == 55
    assert {k: ecu[k] for k in ECU_PINNED} == ECU_PINNED and len(ecu) == 39


@pytest.mark.parametrize("node", ["CTRL", "ECU"])
def test_the_fd_profiles_a2l_is_the_slave_on_can_fd(
    node: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """pya2ldb reads the file `bench a2l --dbc dbc/full_car_fd.dbc` writes: the map's objects
    at their addresses, the EPK, XCP on CAN FD with 64-byte frames at the DBC's bit rates."""
    import logging

    import pya2l
    from pya2l.api import inspect

    from bench.cli import main

    path = tmp_path / f"{node.lower()}.a2l"
    assert (
        main(["a2l", "-o", str(path), "--node", node, "--dbc", str(FULL_CAR_DBC_PATHS["fd"])]) == 0
    )
    spec = ctrl_map.SLAVE if node == "CTRL" else ecu_map.SLAVE
    assert f"{spec.a2l_name}), " in capsys.readouterr().out
    logging.getLogger("pya2l").setLevel(logging.WARNING)
    session = pya2l.import_a2l(str(path), in_memory=True, progress_bar=False, loglevel="WARNING")
    module = inspect.Module(session)
    parsed = {m.name: m.ecuAddress for m in module.measurement.query()}
    assert parsed == {v.name: v.address for v in spec.variables}
    assert module.mod_par.epk == build_slave(FD, spec).memory.epk
    (ifdata,) = module.if_data.if_data_parsed
    _, on_can = ifdata["XCP"]
    ((_version, can_side),) = on_can["XCP_ON_CAN"]
    request, response = signals.XCP_MESSAGES_OF_NODE[node]
    assert can_side == {
        "CAN_ID_MASTER": FD.message(request).frame_id,
        "CAN_ID_SLAVE": FD.message(response).frame_id,
        "BAUDRATE": 500_000,
        "CAN_FD": [{"MAX_DLC": 64, "CAN_FD_DATA_TRANSFER_BAUDRATE": 2_000_000}],
    }
