"""XCP on CAN framing: ids, DLC padding, FD frames, what counts as a request."""

from __future__ import annotations

import struct

import can
import pytest

from bench.contract.xcp import Cmd
from bench.runtime.xcp_can import XcpCanConfig, XcpOnCan
from bench.runtime.xcp_memory import MEASUREMENT_BASE, DataType, Measurement, MemoryMap
from bench.runtime.xcp_slave import EventChannel, SlaveConfig, XcpSlave


def make(fd: bool = False, **kwargs: object) -> XcpOnCan:
    memory = MemoryMap(
        "N",
        [
            Measurement(f"s{i}", MEASUREMENT_BASE + 4 * i, DataType.FLOAT32, lambda i=i: float(i))
            for i in range(10)
        ],
    )
    slave = XcpSlave(
        memory, [EventChannel(0, "tick", 2_000_000)], a2l_name="n", config=SlaveConfig.can(fd)
    )
    return XcpOnCan(slave, XcpCanConfig(0x7E0, 0x7E1, fd=fd, **kwargs))  # type: ignore[arg-type]


def request(data: bytes, arbitration_id: int = 0x7E0, **kwargs: object) -> can.Message:
    return can.Message(arbitration_id=arbitration_id, is_extended_id=False, data=data, **kwargs)  # type: ignore[arg-type]


def test_response_on_the_response_id() -> None:
    x = make()
    response = x.on_request(request(bytes((Cmd.CONNECT, 0))))
    assert response is not None
    assert response.arbitration_id == 0x7E1 and not response.is_extended_id
    assert response.dlc == 8 and not response.is_fd
    status = x.on_request(request(bytes((Cmd.GET_STATUS,))))
    assert status is not None and status.dlc == 6  # the packet's own length


def test_max_dlc_required_pads_to_8() -> None:
    x = make(max_dlc_required=True, padding=0xAA)
    x.on_request(request(bytes((Cmd.CONNECT, 0))))
    status = x.on_request(request(bytes((Cmd.GET_STATUS,))))
    assert status is not None and bytes(status.data) == b"\xff\0\0\0\0\0\xaa\xaa"


def test_only_data_frames_on_the_request_id_are_requests() -> None:
    x = make()
    assert x.is_request(request(b"\xff\x00"))
    assert not x.is_request(request(b"\xff\x00", arbitration_id=0x7E1))
    assert not x.is_request(
        can.Message(arbitration_id=0x7E0, is_extended_id=True, data=b"\xff\x00")
    )
    assert not x.is_request(request(b"", is_remote_frame=True))
    assert not x.is_request(can.Message(arbitration_id=0x7E0, is_error_frame=True))


def test_fd_daq_frames_are_padded_to_an_fd_length() -> None:
    x = make(fd=True)
    for data in (
        bytes((Cmd.CONNECT, 0)),
        bytes((Cmd.ALLOC_DAQ, 0, 1, 0)),
        bytes((Cmd.ALLOC_ODT, 0, 0, 0, 1)),
        bytes((Cmd.ALLOC_ODT_ENTRY, 0, 0, 0, 0, 1)),
        bytes((Cmd.SET_DAQ_PTR, 0, 0, 0, 0, 0)),
        struct.pack("<BBBBI", Cmd.WRITE_DAQ, 0xFF, 40, 0, MEASUREMENT_BASE),
        struct.pack("<BBHHBB", Cmd.SET_DAQ_LIST_MODE, 0x10, 0, 0, 1, 0),
        bytes((Cmd.START_STOP_DAQ_LIST, 1, 0, 0)),
    ):
        response = x.on_request(request(data, is_fd=True))
        assert response is not None and response.data[0] == 0xFF, data
    (frame,) = x.event(0, 2_000)
    assert frame.is_fd and frame.bitrate_switch
    assert len(frame.data) == 48  # PID + timestamp + 40 bytes = 45 -> 48
    assert bytes(frame.data[:5]) == b"\x00" + struct.pack("<I", 2)
    assert bytes(frame.data[5:45]) == struct.pack("<10f", *range(10))
    assert bytes(frame.data[45:]) == b"\0\0\0"
    assert x.event(1, 0) == []


@pytest.mark.parametrize(
    "kwargs",
    [
        {"request_id": 0x800, "response_id": 0x7E1},
        {"request_id": 0x7E0, "response_id": 0x7E0},
        {"request_id": 0x7E0, "response_id": 0x7E1, "padding": 256},
    ],
)
def test_bad_can_configurations(kwargs: dict[str, int]) -> None:
    with pytest.raises(ValueError):
        XcpCanConfig(**kwargs)


def test_fd_sized_slave_needs_an_fd_transport() -> None:
    slave = XcpSlave(MemoryMap("N", []), [], a2l_name="n", config=SlaveConfig.can(fd=True))
    with pytest.raises(ValueError):
        XcpOnCan(slave, XcpCanConfig(0x7E0, 0x7E1))
