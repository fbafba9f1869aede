"""The XCP slave inside the controller and ECU nodes (NodeBase.attach_xcp), in process on a
python-can virtual bus: ids from the DBC, requests answered between ticks through
NodeBase.send, calibration writes through change_param (range, core rules, log, count), DAQ
sampled at the node's own event after its cyclic frame, nothing per tick while no list runs."""

from __future__ import annotations

import logging
import struct
import uuid
from collections.abc import Iterator
from pathlib import Path

import can
import pytest

from bench.contract import signals, xcp
from bench.contract.codec import FrameCodec
from bench.contract.dbc import DEFAULT_DBC_PATH, BenchDatabase, load_database, write_loop_profile
from bench.contract.protocol import Command
from bench.contract.xcp import Cmd, Err
from bench.runtime.xcp_memory import float32, param_address
from controller.node import ControllerNode
from controller.xcp_map import VARIABLES as CTRL_VARIABLES
from ecu_sim.node import EcuNode
from ecu_sim.xcp_map import VARIABLES as ECU_VARIABLES

DB = load_database()
MS = 1_000_000


def address(variables: tuple, name: str) -> int:  # type: ignore[type-arg]
    return next(v.address for v in variables if v.name == name)


class Wire:
    """A node on a virtual bus, with a second bus end that hears what the node sends."""

    def __init__(self) -> None:
        channel = f"xcp-{uuid.uuid4()}"
        self.bus = can.Bus(interface="virtual", channel=channel, ignore_config=True)
        self.tap = can.Bus(interface="virtual", channel=channel, ignore_config=True)

    def sent(self) -> list[can.Message]:
        out = []
        while (msg := self.tap.recv(0.0)) is not None:
            out.append(msg)
        return out

    def close(self) -> None:
        self.bus.shutdown()
        self.tap.shutdown()


@pytest.fixture
def wire() -> Iterator[Wire]:
    w = Wire()
    yield w
    w.close()


def request(node_id: int, packet: bytes) -> can.Message:
    return can.Message(arbitration_id=node_id, data=packet, is_extended_id=False)


def ask(node: ControllerNode | EcuNode, wire: Wire, packet: bytes) -> bytes:
    """One request through the node's receive path; the one response frame it sent."""
    assert node.xcp is not None
    wire.sent()
    node.dispatch(request(node.xcp.config.request_id, packet), 0)
    frames = [m for m in wire.sent() if m.arbitration_id == node.xcp.config.response_id]
    assert len(frames) == 1, frames
    return bytes(frames[0].data)


def ok(node: ControllerNode | EcuNode, wire: Wire, packet: bytes) -> bytes:
    response = ask(node, wire, packet)
    assert response[0] == 0xFF, (packet.hex(), response.hex())
    return response


def download(node: ControllerNode | EcuNode, wire: Wire, at: int, value: float) -> bytes:
    ok(node, wire, xcp.REQ_SET_MTA.pack(Cmd.SET_MTA, 0, at))
    return ask(node, wire, bytes((Cmd.DOWNLOAD, 4)) + struct.pack("<f", value))


def start_daq(node: ControllerNode | EcuNode, wire: Wire, entries: list[tuple[int, int]]) -> None:
    """One DAQ list on event 0 with a timestamp: ODT 0 empty (the timestamp), then one ODT per
    entry, as pyxcp lays out classic CAN."""
    ok(node, wire, bytes((Cmd.FREE_DAQ,)))
    ok(node, wire, xcp.REQ_ALLOC_DAQ.pack(Cmd.ALLOC_DAQ, 1))
    ok(node, wire, xcp.REQ_ALLOC_ODT.pack(Cmd.ALLOC_ODT, 0, 1 + len(entries)))
    ok(node, wire, xcp.REQ_ALLOC_ODT_ENTRY.pack(Cmd.ALLOC_ODT_ENTRY, 0, 0, 0))
    for j in range(len(entries)):
        ok(node, wire, xcp.REQ_ALLOC_ODT_ENTRY.pack(Cmd.ALLOC_ODT_ENTRY, 0, j + 1, 1))
    for j, (at, size) in enumerate(entries):
        ok(node, wire, xcp.REQ_SET_DAQ_PTR.pack(Cmd.SET_DAQ_PTR, 0, j + 1, 0))
        ok(node, wire, xcp.REQ_WRITE_DAQ.pack(Cmd.WRITE_DAQ, 0xFF, size, 0, at))
    ok(node, wire, xcp.REQ_SET_DAQ_LIST_MODE.pack(Cmd.SET_DAQ_LIST_MODE, 0x10, 0, 0, 1, 0))
    ok(node, wire, xcp.REQ_START_STOP_DAQ_LIST.pack(Cmd.START_STOP_DAQ_LIST, 1, 0))


def sensor_pair(counter: int, body_accel: float = 0.5) -> list[can.Message]:
    accel = FrameCodec(DB, signals.SENS_ACCEL)
    load = FrameCodec(DB, signals.SENS_LOAD_TRAVEL)
    return [
        accel.encode({"BodyAccel": body_accel, "WheelAccel": -1.0}, counter),
        load.encode({"WheelLoad": 4100.0, "SpringTravel": 0.002}, counter),
    ]


def test_ids_and_limits_come_from_the_dbc(wire: Wire) -> None:
    for node, (req, res) in (
        (ControllerNode(DB, wire.bus), signals.XCP_MESSAGES_OF_NODE["CTRL"]),
        (EcuNode(DB, wire.bus), signals.XCP_MESSAGES_OF_NODE["ECU"]),
    ):
        assert node.xcp is not None
        assert node.xcp.config.request_id == DB.message(req).frame_id
        assert node.xcp.config.response_id == DB.message(res).frame_id
        assert not node.xcp.config.fd
        assert node.xcp.slave.config.max_cto == node.xcp.slave.config.max_dto == 8
        assert node.handlers[node.xcp.config.request_id] == node._on_xcp_request
    assert (DB.message(signals.XCP_CTRL_REQUEST).frame_id, DB.message(signals.XCP_ECU_RESPONSE)
            .frame_id) == (0x7E0, 0x7E3)  # fmt: skip


def test_moved_ids_in_another_dbc_move_the_slave(wire: Wire, tmp_path: Path) -> None:
    text = DEFAULT_DBC_PATH.read_text()
    moved = tmp_path / "moved.dbc"
    for old, new in ((2016, 1536), (2017, 1537)):
        text = text.replace(f" {old} ", f" {new} ").replace(f"BO_ {old} ", f"BO_ {new} ")
    moved.write_text(text)
    node = ControllerNode(load_database(moved), wire.bus)
    assert node.xcp is not None
    assert (node.xcp.config.request_id, node.xcp.config.response_id) == (0x600, 0x601)


def test_connect_get_id_and_a_calibration_write_through_change_param(
    wire: Wire, caplog: pytest.LogCaptureFixture
) -> None:
    node = ControllerNode(DB, wire.bus)
    response = ok(node, wire, bytes((Cmd.CONNECT, 0)))
    assert xcp.RES_CONNECT.unpack(response)[3:5] == (8, 8)
    _, _, length = xcp.RES_GET_ID.unpack(ok(node, wire, bytes((Cmd.GET_ID, 1))))
    name = b""
    while len(name) < length:  # no block mode: at most MAX_CTO - 1 bytes per UPLOAD
        name += ok(node, wire, bytes((Cmd.UPLOAD, min(7, length - len(name)))))[1:]
    assert name == b"suspension_ctrl"
    deadband = param_address(DB.param_ids["skyhook.deadband_mps"])
    with caplog.at_level(logging.INFO, logger="bench.runtime.node"):
        assert download(node, wire, deadband, 0.25) == b"\xff"
    assert node.core.params.skyhook.deadband_mps == float32(0.25)
    assert "CTRL: parameter skyhook.deadband_mps set to 0.25 by XCP" in caplog.text
    read = ok(node, wire, xcp.REQ_SHORT_UPLOAD.pack(Cmd.SHORT_UPLOAD, 4, 0, deadband))
    assert struct.unpack("<f", read[1:]) == (float32(0.25),)
    totals = node.totals()
    assert totals["param_changes"] == {"XCP": 1}
    assert totals["xcp"]["requests"] >= 6 and totals["xcp"]["errors"] == 0  # type: ignore[index]


def test_out_of_range_and_core_refusals_are_err_out_of_range(wire: Wire, tmp_path: Path) -> None:
    # The slow profile (10 ms samples): the core refuses a low-pass above its 50 Hz Nyquist
    # frequency that the table's range (0, 240] Hz allows.
    slow = load_database(write_loop_profile(DEFAULT_DBC_PATH, tmp_path / "slow.dbc", 10))
    node = ControllerNode(slow, wire.bus)
    ok(node, wire, bytes((Cmd.CONNECT, 0)))
    deadband = param_address(slow.param_ids["skyhook.deadband_mps"])
    lowpass = param_address(slow.param_ids["estimator.rel_lowpass_hz"])
    refused = xcp.error_packet(Err.OUT_OF_RANGE)
    assert download(node, wire, deadband, 1.5) == refused  # the table's range
    assert download(node, wire, deadband, float("nan")) == refused
    assert download(node, wire, lowpass, 100.0) == refused  # the core's own rule
    assert download(node, wire, lowpass, 30.0) == b"\xff"
    assert node.core.params.skyhook.deadband_mps == 0.0
    assert node.core.params.estimator.rel_lowpass_hz == 30.0
    assert node.param_changes == {"XCP": 1}


def test_bench_ctrl_changes_are_logged_and_counted_alike(
    wire: Wire, caplog: pytest.LogCaptureFixture
) -> None:
    node = EcuNode(DB, wire.bus)
    msg = FrameCodec(DB, signals.BENCH_CTRL).encode(
        {"Command": int(Command.SET_PARAM), "ParamId": DB.param_ids["ecu.lag_tau_s"],
         "ParamValue": 0.004, "Strategy": 0, "QueryParamId": 0}, 3
    )  # fmt: skip
    with caplog.at_level(logging.INFO, logger="bench.runtime.node"):
        node.dispatch(msg, 0)
    assert "ECU: parameter ecu.lag_tau_s set to 0.004 by BENCH_CTRL" in caplog.text
    assert node.driver.params.lag_tau_s == float32(0.004)
    assert node.totals()["param_changes"] == {"BENCH_CTRL": 1}


def test_controller_daq_after_the_command_and_equal_to_the_step(wire: Wire) -> None:
    node = ControllerNode(DB, wire.bus)
    ok(node, wire, bytes((Cmd.CONNECT, 0)))
    velocity = address(CTRL_VARIABLES, "body_velocity_mps")
    steps = address(CTRL_VARIABLES, "step_count")
    assert not node.xcp_daq
    start_daq(node, wire, [(velocity, 4), (steps, 4)])
    assert node.xcp_daq
    cmd_id = DB.message(signals.DAMPER_CMD).frame_id
    response_id = DB.message(signals.XCP_CTRL_RESPONSE).frame_id
    for counter in range(5):
        for frame in sensor_pair(counter, body_accel=0.5 + 0.1 * counter):
            node.dispatch(frame, counter * 2 * MS)
        out = wire.sent()
        assert [m.arbitration_id for m in out] == [cmd_id, response_id, response_id, response_id]
        pids = [m.data[0] for m in out[1:]]
        assert pids == [0, 1, 2]
        assert len(out[1].data) == 1 + 4  # PID + timestamp
        (value,) = struct.unpack("<f", out[2].data[1:])
        (step,) = struct.unpack("<I", out[3].data[1:])
        assert value == float32(node.core.body_velocity_mps)
        assert step == node.step_count == counter + 1


def test_no_daq_list_no_event(wire: Wire, monkeypatch: pytest.MonkeyPatch) -> None:
    node = ControllerNode(DB, wire.bus)

    def fail(*_args: object) -> None:
        raise AssertionError("xcp_event called without a DAQ list")

    monkeypatch.setattr(node, "xcp_event", fail)
    for counter in range(3):
        for frame in sensor_pair(counter):
            node.dispatch(frame, counter * 2 * MS)
    assert node.step_count == 3
    ok(node, wire, bytes((Cmd.CONNECT, 0)))  # connected, no list: still nothing per step
    for frame in sensor_pair(3):
        node.dispatch(frame, 6 * MS)
    assert node.step_count == 4


def test_ecu_daq_at_each_damper_state(wire: Wire) -> None:
    node = EcuNode(DB, wire.bus)
    ok(node, wire, bytes((Cmd.CONNECT, 0)))
    current = address(ECU_VARIABLES, "current_a")
    start_daq(node, wire, [(current, 4)])
    state_id = DB.message(signals.DAMPER_STATE).frame_id
    response_id = DB.message(signals.XCP_ECU_RESPONSE).frame_id
    cmd = FrameCodec(DB, signals.DAMPER_CMD)
    published = 0
    for tick in range(20):
        if tick % 2 == 0:
            node.dispatch(cmd.encode({"PwmDuty": 100.0, "EchoSensorCounter": 0, "Strategy": 2}), 0)
        node._tick(tick * MS)
        out = wire.sent()
        if not out:
            continue
        published += 1
        assert [m.arbitration_id for m in out] == [state_id, response_id, response_id]
        (value,) = struct.unpack("<f", out[2].data[1:])
        assert value == float32(node.driver.current_a)
    assert published == 10
    assert node.driver.current_a > 0  # soft commands: the current rises


def test_a_remote_frame_on_the_request_id_is_a_bad_frame(wire: Wire) -> None:
    node = ControllerNode(DB, wire.bus)
    node.dispatch(
        can.Message(arbitration_id=0x7E0, is_remote_frame=True, dlc=2, is_extended_id=False), 0
    )
    assert node.rx_bad == 1 and wire.sent() == []


def test_a2l_name_and_epk_do_not_need_a_node() -> None:
    from bench.runtime.xcp_node import build_slave
    from controller.xcp_map import SLAVE

    db: BenchDatabase = DB
    bus = can.Bus(interface="virtual", channel=f"x-{uuid.uuid4()}", ignore_config=True)
    try:
        node = ControllerNode(db, bus)
        assert node.xcp is not None
        assert build_slave(db, SLAVE).memory.epk == node.xcp.slave.memory.epk
    finally:
        bus.shutdown()


def fd_dbc(tmp_path: Path) -> Path:
    """The default DBC with the controller's XCP messages as 64-byte CAN FD frames."""
    text = DEFAULT_DBC_PATH.read_text()
    text = text.replace("BO_ 2016 XCP_CTRL_REQUEST: 8 BENCH", "BO_ 2016 XCP_CTRL_REQUEST: 64 BENCH")
    text = text.replace("BO_ 2017 XCP_CTRL_RESPONSE: 8 CTRL", "BO_ 2017 XCP_CTRL_RESPONSE: 64 CTRL")
    formats = ['"StandardCAN"', '"ExtendedCAN"', *['"reserved"'] * 12, '"StandardCAN_FD"']
    text = text.replace(
        'BA_DEF_ "BusType" STRING ;',
        f'BA_DEF_ BO_ "VFrameFormat" ENUM {",".join(formats)};\nBA_DEF_ "BusType" STRING ;',
    )
    text = text.replace(
        'BA_ "GenMsgSendType" BO_ 2016 2;',
        'BA_ "GenMsgSendType" BO_ 2016 2;\nBA_ "VFrameFormat" BO_ 2016 14;\n'
        'BA_ "VFrameFormat" BO_ 2017 14;',
    )
    path = tmp_path / "fd.dbc"
    path.write_text(text)
    return path


def test_fd_messages_in_the_dbc_make_an_fd_slave(wire: Wire, tmp_path: Path) -> None:
    db = load_database(fd_dbc(tmp_path))
    node = ControllerNode(db, wire.bus)
    assert node.xcp is not None and node.xcp.config.fd
    assert node.xcp.slave.config.max_cto == node.xcp.slave.config.max_dto == 64
    response = ok(node, wire, bytes((Cmd.CONNECT, 0)))
    assert xcp.RES_CONNECT.unpack(response)[3:5] == (64, 64)
    sent = node.xcp.frames_out
    node.dispatch(request(0x7E0, bytes((Cmd.GET_STATUS,))), 0)
    (frame,) = [m for m in wire.sent() if m.arbitration_id == 0x7E1]
    assert frame.is_fd and node.xcp.frames_out == sent + 1
    # the default DBC: classic (test_ids_and_limits_come_from_the_dbc), so the FD comes from it
    assert not DB.message(signals.XCP_CTRL_RESPONSE).is_fd
