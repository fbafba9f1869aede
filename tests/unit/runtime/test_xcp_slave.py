"""The XCP slave engine, request bytes in, response bytes out: every supported command, the
error codes of bad requests, DAQ packets and timestamps, and that nothing ends the slave."""

from __future__ import annotations

import random
import struct

import pytest

from bench.contract import xcp
from bench.contract.errors import ConfigError
from bench.contract.xcp import Cmd, Err
from bench.runtime.xcp_memory import (
    CALIBRATION_BASE,
    MEASUREMENT_BASE,
    Calibration,
    DataType,
    Measurement,
    MemoryMap,
    float32,
)
from bench.runtime.xcp_slave import EventChannel, SlaveConfig, XcpSlave

OK = b"\xff"
CAL = CALIBRATION_BASE + 4
REFUSING = CALIBRATION_BASE + 8
SIG = MEASUREMENT_BASE
STATE = MEASUREMENT_BASE + 40
BROKEN = MEASUREMENT_BASE + 44


def err(code: Err) -> bytes:
    return bytes((0xFE, code))


class Node:
    """What a node gives the slave: values, getters and setters."""

    def __init__(self) -> None:
        self.signals = [float(i) for i in range(10)]
        self.state = 1
        self.gain = 0.5
        self.applied: list[float] = []

    def set_gain(self, value: float) -> None:
        self.applied.append(value)
        self.gain = value

    @staticmethod
    def refuse(_value: float) -> None:
        raise ConfigError("the node says no")

    @staticmethod
    def broken() -> float:
        raise RuntimeError("getter bug")


def build(node: Node, config: SlaveConfig | None = None) -> XcpSlave:
    objects: list[Measurement | Calibration] = [
        Measurement(f"s{i}", SIG + 4 * i, DataType.FLOAT32, lambda i=i: node.signals[i])
        for i in range(10)
    ]
    objects += [
        Measurement("state", STATE, DataType.UINT8, lambda: node.state),
        Measurement("broken", BROKEN, DataType.FLOAT32, node.broken),
        Calibration("gain", CAL, lambda: node.gain, node.set_gain, minimum=0.0, maximum=1.0),
        Calibration("refusing", REFUSING, lambda: 0.0, node.refuse, minimum=0.0, maximum=1.0),
    ]
    return XcpSlave(
        MemoryMap("NODE", objects),
        [EventChannel(0, "tick", 2_000_000), EventChannel(5, "slow", 10_000_000)],
        a2l_name="suspension_node",
        text="test node",
        config=config,
    )


@pytest.fixture
def node() -> Node:
    return Node()


@pytest.fixture
def slave(node: Node) -> XcpSlave:
    s = build(node)
    assert s.handle(bytes((Cmd.CONNECT, 0)))
    return s


def req(*fields: int) -> bytes:
    return bytes(fields)


def set_mta(address: int, ext: int = 0) -> bytes:
    return xcp.REQ_SET_MTA.pack(Cmd.SET_MTA, ext, address)


def short_upload(address: int, size: int, ext: int = 0) -> bytes:
    return xcp.REQ_SHORT_UPLOAD.pack(Cmd.SHORT_UPLOAD, size, ext, address)


def download(data: bytes) -> bytes:
    return bytes((Cmd.DOWNLOAD, len(data))) + data


def upload_text(slave: XcpSlave, length: int) -> str:
    out = b""
    while len(out) < length:
        n = min(7, length - len(out))
        res = slave.handle(req(Cmd.UPLOAD, n))
        assert res is not None and res[0] == 0xFF
        out += res[1:]
    return out.decode("ascii")


# -- session -----------------------------------------------------------------------------


def test_nothing_but_connect_is_answered_before_connect(node: Node) -> None:
    s = build(node)
    for cmd in (Cmd.GET_STATUS, Cmd.SHORT_UPLOAD, Cmd.DISCONNECT, Cmd.SYNCH, 0x00, 0xC9):
        assert s.handle(req(cmd, 0, 0, 0, 0, 0, 0, 0)) is None
    assert s.handle(b"") is None
    assert not s.connected


def test_connect_response(node: Node) -> None:
    s = build(node)
    res = s.handle(req(Cmd.CONNECT, 0))
    assert res is not None
    pid, resource, basic, cto, dto, proto, transport = xcp.RES_CONNECT.unpack(res)
    assert (pid, resource, basic, cto, dto, proto, transport) == (0xFF, 0x05, 0x80, 8, 8, 1, 1)
    assert s.connected


def test_connect_with_a_bad_mode_or_length(node: Node) -> None:
    s = build(node)
    assert s.handle(req(Cmd.CONNECT, 7)) == err(Err.OUT_OF_RANGE)
    assert s.handle(req(Cmd.CONNECT)) == err(Err.CMD_SYNTAX)
    assert not s.connected


def test_status_synch_comm_mode_disconnect(slave: XcpSlave) -> None:
    assert slave.handle(req(Cmd.GET_STATUS)) == xcp.RES_GET_STATUS.pack(0xFF, 0, 0, 0, 0)
    assert slave.handle(req(Cmd.SYNCH)) == err(Err.CMD_SYNCH)
    assert slave.handle(req(Cmd.GET_COMM_MODE_INFO)) == xcp.RES_GET_COMM_MODE_INFO.pack(
        0xFF, 0, 0, 0, 0, xcp.DRIVER_VERSION
    )
    assert slave.handle(req(Cmd.DISCONNECT)) == OK
    assert slave.handle(req(Cmd.GET_STATUS)) is None


@pytest.mark.parametrize(
    ("kind", "expected"),
    [(1, "suspension_node"), (0, "test node"), (5, None)],
)
def test_get_id_then_upload(slave: XcpSlave, kind: int, expected: str | None) -> None:
    res = slave.handle(req(Cmd.GET_ID, kind))
    assert res is not None
    pid, mode, length = xcp.RES_GET_ID.unpack(res)
    assert (pid, mode) == (0xFF, 0)
    text = upload_text(slave, length)
    assert text == (expected if expected is not None else slave.memory.epk)


def test_get_id_of_an_unknown_type(slave: XcpSlave) -> None:
    assert slave.handle(req(Cmd.GET_ID, 3)) == err(Err.OUT_OF_RANGE)
    assert slave.handle(req(Cmd.GET_ID)) == err(Err.CMD_SYNTAX)


# -- memory ------------------------------------------------------------------------------


def test_upload_and_short_upload(slave: XcpSlave, node: Node) -> None:
    assert slave.handle(set_mta(SIG + 4)) == OK
    assert slave.handle(req(Cmd.UPLOAD, 4)) == OK + struct.pack("<f", 1.0)
    assert slave.handle(req(Cmd.UPLOAD, 4)) == OK + struct.pack("<f", 2.0)  # MTA moved on
    assert slave.handle(short_upload(CAL, 4)) == OK + struct.pack("<f", 0.5)
    assert slave.handle(short_upload(STATE, 1)) == OK + b"\x01"
    assert slave.handle(short_upload(SIG, 7)) == OK + struct.pack("<ff", 0.0, 1.0)[:7]


@pytest.mark.parametrize(
    ("request_bytes", "code"),
    [
        (req(Cmd.UPLOAD, 8), Err.OUT_OF_RANGE),  # more than MAX_CTO - 1, no block mode
        (short_upload(SIG, 8), Err.OUT_OF_RANGE),
        (short_upload(SIG, 4, ext=1), Err.OUT_OF_RANGE),
        (set_mta(SIG, ext=2), Err.OUT_OF_RANGE),
        (short_upload(0x0005_0000, 4), Err.ACCESS_DENIED),
        (short_upload(STATE, 2), Err.ACCESS_DENIED),  # one mapped byte, then a gap
        (short_upload(BROKEN, 4), Err.ACCESS_DENIED),  # the getter fails
        (short_upload(0x8000, 4), Err.ACCESS_DENIED),  # reserved, past the texts
        (req(Cmd.SET_MTA, 0, 0, 0, 0x04), Err.CMD_SYNTAX),  # short request
        (req(Cmd.SHORT_UPLOAD, 4), Err.CMD_SYNTAX),
        (req(Cmd.UPLOAD), Err.CMD_SYNTAX),
    ],
)
def test_bad_reads(slave: XcpSlave, request_bytes: bytes, code: Err) -> None:
    assert slave.handle(request_bytes) == err(code)
    assert slave.handle(req(Cmd.GET_STATUS)) is not None  # still connected and answering


def test_download_applies_through_the_setter(slave: XcpSlave, node: Node) -> None:
    assert slave.handle(set_mta(CAL)) == OK
    assert slave.handle(download(struct.pack("<f", 0.25))) == OK
    assert node.applied == [0.25]
    assert slave.handle(short_upload(CAL, 4)) == OK + struct.pack("<f", 0.25)


@pytest.mark.parametrize(
    ("address", "data", "code"),
    [
        (CAL, struct.pack("<f", 1.5), Err.OUT_OF_RANGE),
        (CAL, struct.pack("<f", float("nan")), Err.OUT_OF_RANGE),
        (CAL, struct.pack("<f", -0.01), Err.OUT_OF_RANGE),
        (REFUSING, struct.pack("<f", 0.5), Err.OUT_OF_RANGE),  # the node's setter refuses
        (CAL, b"\0\0", Err.ACCESS_DENIED),  # half a float
        (SIG, struct.pack("<f", 1.0), Err.WRITE_PROTECTED),  # a measurement
        (0x0000_0000, struct.pack("<f", 1.0), Err.WRITE_PROTECTED),  # the EPK text
        (0x0004_0000, struct.pack("<f", 1.0), Err.ACCESS_DENIED),
    ],
)
def test_bad_downloads_apply_nothing(
    slave: XcpSlave, node: Node, address: int, data: bytes, code: Err
) -> None:
    assert slave.handle(set_mta(address)) == OK
    assert slave.handle(download(data)) == err(code)
    assert node.applied == []
    assert node.gain == 0.5


def test_download_framing_errors(slave: XcpSlave) -> None:
    slave.handle(set_mta(CAL))
    assert slave.handle(req(Cmd.DOWNLOAD, 4, 0, 0)) == err(Err.CMD_SYNTAX)  # 2 of 4 bytes
    assert slave.handle(req(Cmd.DOWNLOAD, 7, 0, 0, 0, 0, 0, 0)) == err(Err.OUT_OF_RANGE)


def test_download_at_the_float32_upper_limit(node: Node) -> None:
    s = XcpSlave(
        MemoryMap(
            "N", [Calibration("lead", CAL, lambda: 0.0, node.set_gain, minimum=0.0, maximum=0.1)]
        ),
        [],
        a2l_name="n",
    )
    s.handle(req(Cmd.CONNECT, 0))
    s.handle(set_mta(CAL))
    assert s.handle(download(struct.pack("<f", 0.1))) == OK
    assert node.applied == [float32(0.1)]


UNSUPPORTED = sorted(
    set(range(256))
    - {
        Cmd.CONNECT, Cmd.DISCONNECT, Cmd.GET_STATUS, Cmd.SYNCH, Cmd.GET_COMM_MODE_INFO,
        Cmd.GET_ID, Cmd.SET_MTA, Cmd.UPLOAD, Cmd.SHORT_UPLOAD, Cmd.DOWNLOAD, Cmd.FREE_DAQ,
        Cmd.ALLOC_DAQ, Cmd.ALLOC_ODT, Cmd.ALLOC_ODT_ENTRY, Cmd.SET_DAQ_PTR, Cmd.WRITE_DAQ,
        Cmd.SET_DAQ_LIST_MODE, Cmd.GET_DAQ_LIST_MODE, Cmd.CLEAR_DAQ_LIST,
        Cmd.START_STOP_DAQ_LIST, Cmd.START_STOP_SYNCH, Cmd.GET_DAQ_PROCESSOR_INFO,
        Cmd.GET_DAQ_RESOLUTION_INFO, Cmd.GET_DAQ_EVENT_INFO,
    }
)  # fmt: skip


def test_everything_else_is_an_unknown_command(slave: XcpSlave) -> None:
    assert Cmd.GET_SEED in UNSUPPORTED and Cmd.SET_CAL_PAGE in UNSUPPORTED
    assert Cmd.TRANSPORT_LAYER_CMD in UNSUPPORTED and 0xC0 in UNSUPPORTED and 0 in UNSUPPORTED
    for cmd in UNSUPPORTED:
        assert slave.handle(req(cmd, 0, 0, 0)) == err(Err.CMD_UNKNOWN), hex(cmd)
    assert slave.connected


def test_an_empty_or_oversized_request(slave: XcpSlave) -> None:
    assert slave.handle(b"") == err(Err.CMD_SYNTAX)
    assert slave.handle(req(Cmd.GET_STATUS, *[0] * 8)) == err(Err.CMD_SYNTAX)  # 9 > MAX_CTO


# -- DAQ configuration -------------------------------------------------------------------


def alloc_daq(n: int) -> bytes:
    return xcp.REQ_ALLOC_DAQ.pack(Cmd.ALLOC_DAQ, n)


def alloc_odt(daq: int, n: int) -> bytes:
    return xcp.REQ_ALLOC_ODT.pack(Cmd.ALLOC_ODT, daq, n)


def alloc_entries(daq: int, odt: int, n: int) -> bytes:
    return xcp.REQ_ALLOC_ODT_ENTRY.pack(Cmd.ALLOC_ODT_ENTRY, daq, odt, n)


def set_ptr(daq: int, odt: int, entry: int) -> bytes:
    return xcp.REQ_SET_DAQ_PTR.pack(Cmd.SET_DAQ_PTR, daq, odt, entry)


def write_daq(address: int, size: int, bit: int = 0xFF, ext: int = 0) -> bytes:
    return xcp.REQ_WRITE_DAQ.pack(Cmd.WRITE_DAQ, bit, size, ext, address)


def list_mode(daq: int, event: int, mode: int = 0x10, prescaler: int = 1) -> bytes:
    return xcp.REQ_SET_DAQ_LIST_MODE.pack(Cmd.SET_DAQ_LIST_MODE, mode, daq, event, prescaler, 0)


def start_stop(mode: int, daq: int) -> bytes:
    return xcp.REQ_START_STOP_DAQ_LIST.pack(Cmd.START_STOP_DAQ_LIST, mode, daq)


def synch(mode: int) -> bytes:
    return req(Cmd.START_STOP_SYNCH, mode)


def run(slave: XcpSlave, *requests: bytes) -> list[bytes | None]:
    return [slave.handle(r) for r in requests]


def configure_one_list(slave: XcpSlave, timestamps: bool = True, event: int = 0) -> None:
    """List 0 on ``event``: ODT 0 = state (1 byte fits beside the 4-byte timestamp), ODT 1 =
    s0, ODT 2 = s1 (two floats and a PID are 9 bytes, more than one classic frame)."""
    replies = run(
        slave,
        req(Cmd.FREE_DAQ),
        alloc_daq(1),
        alloc_odt(0, 3),
        alloc_entries(0, 0, 1),
        alloc_entries(0, 1, 1),
        alloc_entries(0, 2, 1),
        set_ptr(0, 0, 0),
        write_daq(STATE, 1),
        set_ptr(0, 1, 0),
        write_daq(SIG, 4),
        set_ptr(0, 2, 0),
        write_daq(SIG + 4, 4),
        list_mode(0, event, 0x10 if timestamps else 0),
    )
    assert replies == [OK] * len(replies)


def test_daq_list_sends_pid_timestamp_and_values(slave: XcpSlave, node: Node) -> None:
    configure_one_list(slave)
    assert slave.handle(start_stop(2, 0)) == bytes((0xFF, 0))  # select: FIRST_PID 0
    assert slave.event(0, 5_000_000) == ()  # selected, not started
    assert slave.handle(synch(1)) == OK
    status = slave.handle(req(Cmd.GET_STATUS))
    assert status is not None and status[1] & 0x40  # DAQ_RUNNING
    node.signals[0], node.signals[1], node.state = 1.25, -3.5, 3
    packets = slave.event(0, 123_456_789)
    ts = struct.pack("<I", 123_456)  # 1 us units
    assert packets == [
        b"\x00" + ts + b"\x03",
        b"\x01" + struct.pack("<f", 1.25),
        b"\x02" + struct.pack("<f", -3.5),
    ]
    assert slave.event(5, 1) == ()  # another channel
    assert slave.handle(synch(0)) == OK
    assert slave.event(0, 1) == ()


def test_timestamps_wrap_at_32_bits(slave: XcpSlave) -> None:
    configure_one_list(slave)
    run(slave, start_stop(1, 0))
    (ts,) = struct.unpack_from("<I", slave.event(0, (2**32 + 7) * 1000)[0], 1)
    assert ts == 7


def test_list_without_timestamps_and_prescaler(slave: XcpSlave, node: Node) -> None:
    configure_one_list(slave, timestamps=False)
    assert slave.handle(list_mode(0, 0, 0, prescaler=3)) == OK
    assert slave.handle(start_stop(1, 0)) == bytes((0xFF, 0))
    sent = [len(slave.event(0, t)) for t in range(9)]
    assert sent == [3, 0, 0, 3, 0, 0, 3, 0, 0]
    node.state = 2
    assert slave.event(0, 0)[0] == b"\x00\x02"


def test_two_lists_get_consecutive_pids(slave: XcpSlave) -> None:
    replies = run(
        slave,
        req(Cmd.FREE_DAQ),
        alloc_daq(2),
        alloc_odt(0, 2),
        alloc_odt(1, 1),
        alloc_entries(0, 0, 1),
        alloc_entries(0, 1, 1),
        alloc_entries(1, 0, 2),
        set_ptr(0, 0, 0),
        write_daq(STATE, 1),
        set_ptr(0, 1, 0),
        write_daq(SIG, 4),
        set_ptr(1, 0, 0),
        write_daq(SIG + 8, 4),
        write_daq(SIG + 12, 2),  # auto-incremented pointer; half an object is fine to read
        list_mode(0, 0),
        list_mode(1, 5, 0),
    )
    assert replies == [OK] * len(replies)
    assert slave.handle(start_stop(2, 0)) == bytes((0xFF, 0))
    assert slave.handle(start_stop(2, 1)) == bytes((0xFF, 2))
    assert slave.handle(synch(1)) == OK
    assert [p[0] for p in slave.event(0, 0)] == [0, 1]
    (packet,) = slave.event(5, 0)
    assert packet == b"\x02" + struct.pack("<f", 2.0) + struct.pack("<f", 3.0)[:2]
    mode = slave.handle(xcp.REQ_GET_DAQ_LIST_MODE.pack(Cmd.GET_DAQ_LIST_MODE, 1))
    assert mode == xcp.RES_GET_DAQ_LIST_MODE.pack(0xFF, 0x40, 5, 1, 0)  # running, event 5
    # stop selected needs a selection; stop the list itself
    assert slave.handle(start_stop(0, 1)) == bytes((0xFF, 2))
    assert slave.event(5, 0) == ()
    assert len(slave.event(0, 0)) == 2


def test_adjacent_entries_and_zero_entry_odt(slave: XcpSlave) -> None:
    replies = run(
        slave,
        alloc_daq(1),
        alloc_odt(0, 2),
        alloc_entries(0, 0, 0),  # pyxcp's first ODT when nothing fits beside the timestamp
        alloc_entries(0, 1, 2),
        set_ptr(0, 1, 0),
        write_daq(SIG, 2),
        write_daq(SIG + 2, 4),
        list_mode(0, 0),
        start_stop(1, 0),
    )
    assert replies[:-1] == [OK] * (len(replies) - 1)
    ts = struct.pack("<I", 9)
    assert slave.event(0, 9_000) == [
        b"\x00" + ts,
        b"\x01" + (struct.pack("<f", 0.0) + struct.pack("<f", 1.0))[0:6],
    ]


@pytest.mark.parametrize(
    ("requests", "code"),
    [
        ([alloc_odt(0, 1)], Err.SEQUENCE),  # ALLOC_ODT before ALLOC_DAQ
        ([alloc_daq(1), alloc_entries(0, 0, 1)], Err.SEQUENCE),  # entries before ODTs
        ([alloc_daq(1), alloc_odt(0, 1), alloc_daq(2)], Err.SEQUENCE),  # DAQ after ODT
        (
            [alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 1), alloc_odt(0, 1)],
            Err.SEQUENCE,
        ),
        (
            [alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 1), write_daq(SIG, 4)],
            Err.SEQUENCE,  # WRITE_DAQ before SET_DAQ_PTR
        ),
        ([alloc_daq(33)], Err.MEMORY_OVERFLOW),
        ([alloc_daq(2), alloc_odt(0, 200), alloc_odt(1, 53)], Err.MEMORY_OVERFLOW),
        ([alloc_daq(1), alloc_odt(0, 5), *(alloc_entries(0, j, 255) for j in range(4)),
          alloc_entries(0, 4, 5)], Err.MEMORY_OVERFLOW),  # 1025 entries > 1024
        ([alloc_daq(1), alloc_odt(1, 1)], Err.OUT_OF_RANGE),
        ([alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 1, 1)], Err.OUT_OF_RANGE),
        ([alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 1), set_ptr(0, 0, 1)],
         Err.OUT_OF_RANGE),
        ([alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 1), set_ptr(0, 1, 0)],
         Err.OUT_OF_RANGE),
        ([alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 1), set_ptr(0, 0, 0),
          write_daq(SIG, 4), write_daq(SIG + 4, 4)], Err.OUT_OF_RANGE),  # past the ODT
        ([alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 2), set_ptr(0, 0, 0),
          write_daq(SIG, 4), write_daq(SIG + 4, 4)], Err.DAQ_CONFIG),  # 8 > 7 bytes
        ([alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 1), set_ptr(0, 0, 0),
          write_daq(SIG, 4, bit=0)], Err.OUT_OF_RANGE),  # bit-wise entry
        ([alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 1), set_ptr(0, 0, 0),
          write_daq(SIG, 4, ext=1)], Err.OUT_OF_RANGE),
        ([alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 1), set_ptr(0, 0, 0),
          write_daq(SIG, 8)], Err.OUT_OF_RANGE),  # entry larger than a packet
        ([alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 1), set_ptr(0, 0, 0),
          write_daq(0x0006_0000, 4)], Err.ACCESS_DENIED),
        ([alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 1), set_ptr(0, 0, 0),
          write_daq(0x0000_0000, 4)], Err.ACCESS_DENIED),  # the slave's own texts
        ([alloc_daq(1), list_mode(0, 9)], Err.OUT_OF_RANGE),  # unknown event channel
        ([alloc_daq(1), list_mode(0, 0, 0x02)], Err.OUT_OF_RANGE),  # STIM
        ([alloc_daq(1), list_mode(0, 0, 0x20)], Err.OUT_OF_RANGE),  # PID_OFF
        ([alloc_daq(1), list_mode(0, 0, prescaler=0)], Err.OUT_OF_RANGE),
        ([alloc_daq(1), list_mode(1, 0)], Err.OUT_OF_RANGE),
        ([alloc_daq(1), alloc_odt(0, 1), start_stop(1, 0)], Err.DAQ_CONFIG),  # no event
        ([alloc_daq(1), list_mode(0, 0), start_stop(1, 0)], Err.DAQ_CONFIG),  # no ODT
        ([alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 1), list_mode(0, 0),
          start_stop(2, 0)], Err.DAQ_CONFIG),  # an entry never written
        ([alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 2), set_ptr(0, 0, 0),
          write_daq(SIG, 4), write_daq(STATE, 1), list_mode(0, 0, 0x10),
          start_stop(1, 0)], Err.DAQ_CONFIG),  # 5 bytes + a timestamp > 7
        ([alloc_daq(1), start_stop(3, 0)], Err.MODE_NOT_VALID),
        ([synch(3)], Err.MODE_NOT_VALID),
        ([synch(1)], Err.DAQ_CONFIG),  # nothing allocated
        ([alloc_daq(1), start_stop(1, 4)], Err.OUT_OF_RANGE),
        ([req(Cmd.ALLOC_ODT, 0, 0)], Err.CMD_SYNTAX),
        ([req(Cmd.WRITE_DAQ, 0xFF, 4)], Err.CMD_SYNTAX),
        ([req(Cmd.GET_DAQ_EVENT_INFO, 0, 7, 0)], Err.OUT_OF_RANGE),
    ],
)  # fmt: skip
def test_bad_daq_configuration(slave: XcpSlave, requests: list[bytes], code: Err) -> None:
    replies = run(slave, *requests)
    assert replies[:-1] == [OK] * (len(replies) - 1)
    assert replies[-1] == err(code)
    assert slave.handle(req(Cmd.GET_STATUS)) is not None


def test_a_running_list_cannot_be_changed(slave: XcpSlave) -> None:
    configure_one_list(slave)
    assert slave.handle(start_stop(1, 0)) == bytes((0xFF, 0))
    for request in (alloc_daq(1), alloc_odt(0, 1), alloc_entries(0, 0, 1), set_ptr(0, 0, 0),
                    list_mode(0, 0)):  # fmt: skip
        assert slave.handle(request) == err(Err.DAQ_ACTIVE)
    assert slave.handle(req(Cmd.FREE_DAQ)) == OK  # frees and stops
    assert slave.event(0, 0) == ()


def test_clear_daq_list_empties_and_stops(slave: XcpSlave) -> None:
    configure_one_list(slave)
    slave.handle(start_stop(1, 0))
    assert slave.handle(xcp.REQ_CLEAR_DAQ_LIST.pack(Cmd.CLEAR_DAQ_LIST, 0)) == OK
    assert slave.event(0, 0) == ()
    assert slave.handle(start_stop(1, 0)) == err(Err.DAQ_CONFIG)  # entries must be written


def test_disconnect_and_reconnect_clear_the_daq_configuration(slave: XcpSlave) -> None:
    configure_one_list(slave)
    slave.handle(start_stop(1, 0))
    assert slave.handle(req(Cmd.DISCONNECT)) == OK
    assert slave.event(0, 0) == ()
    slave.handle(req(Cmd.CONNECT, 0))
    assert slave.handle(start_stop(1, 0)) == err(Err.OUT_OF_RANGE)  # no lists any more


def test_daq_information(slave: XcpSlave) -> None:
    configure_one_list(slave)
    assert slave.handle(req(Cmd.GET_DAQ_PROCESSOR_INFO)) == xcp.RES_GET_DAQ_PROCESSOR_INFO.pack(
        0xFF, 0x13, 1, 2, 0, 0x30
    )
    assert slave.handle(req(Cmd.GET_DAQ_RESOLUTION_INFO)) == (
        xcp.RES_GET_DAQ_RESOLUTION_INFO.pack(0xFF, 1, 7, 1, 0, 0x34, 1)
    )
    res = slave.handle(xcp.REQ_GET_DAQ_EVENT_INFO.pack(Cmd.GET_DAQ_EVENT_INFO, 5))
    assert res == xcp.RES_GET_DAQ_EVENT_INFO.pack(0xFF, 0x84, 0xFF, 4, 100, 5, 0)
    assert upload_text(slave, 4) == "slow"  # the MTA points at the name


def test_a_failing_getter_loses_samples_not_the_slave(slave: XcpSlave) -> None:
    replies = run(
        slave,
        alloc_daq(1),
        alloc_odt(0, 1),
        alloc_entries(0, 0, 1),
        set_ptr(0, 0, 0),
        write_daq(BROKEN, 4),
        list_mode(0, 0, 0),
        start_stop(1, 0),
    )
    assert replies[-1] == bytes((0xFF, 0))
    assert slave.event(0, 0) == []
    assert slave.daq_errors == 1


def test_values_a_float32_or_a_byte_cannot_hold_are_saturated(slave: XcpSlave, node: Node) -> None:
    configure_one_list(slave, timestamps=False)
    slave.handle(start_stop(1, 0))
    node.signals[0], node.state = 1e300, 999
    state, s0, _ = slave.event(0, 0)
    assert state == b"\x00\xff"
    assert s0 == b"\x01" + struct.pack("<f", float("inf"))


def test_fd_sized_packets(node: Node) -> None:
    s = build(node, SlaveConfig.can(fd=True))
    res = s.handle(req(Cmd.CONNECT, 0))
    assert res is not None and xcp.RES_CONNECT.unpack(res)[3:5] == (64, 64)
    assert s.handle(short_upload(SIG, 40)) == OK + struct.pack("<10f", *range(10))
    replies = run(
        s,
        alloc_daq(1),
        alloc_odt(0, 1),
        alloc_entries(0, 0, 2),
        set_ptr(0, 0, 0),
        write_daq(SIG, 40),
        write_daq(STATE, 1),
        list_mode(0, 0),
        start_stop(1, 0),
    )
    assert replies[-1] == bytes((0xFF, 0))
    (packet,) = s.event(0, 1000)
    assert packet == b"\x00" + struct.pack("<I", 1) + struct.pack("<10f", *range(10)) + b"\x01"


def test_random_requests_never_end_the_slave(slave: XcpSlave) -> None:
    rng = random.Random(14)
    for _ in range(20_000):
        n = rng.randrange(0, 9)
        request = bytes(rng.randrange(256) for _ in range(n))
        if request[:1] == bytes((Cmd.DISCONNECT,)):
            continue
        response = slave.handle(request)
        assert response is not None
        assert response[0] in (0xFF, 0xFE)
        for channel in (0, 5):
            for packet in slave.event(channel, rng.randrange(2**40)):
                assert 1 <= len(packet) <= 8
    assert slave.handle(req(Cmd.GET_STATUS)) is not None
