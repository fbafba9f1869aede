"""`bench monitor` shows XCP frames (as long as their packet) by their first byte and the raw
packet, not as undecodable frames."""

from __future__ import annotations

import can

from bench.contract.dbc import load_database
from bench.rig.monitor import FrameFormatter

DB = load_database()


def line(formatter: FrameFormatter, frame_id: int, data: bytes) -> str:
    text = formatter.format(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
    assert text is not None
    return text


def test_xcp_frames_of_any_length_up_to_eight_bytes() -> None:
    f = FrameFormatter(DB)
    assert line(f, 0x7E0, b"\xff\x00").endswith(
        "XCP_CTRL_REQUEST   BENCH XcpCommand=CONNECT [2] FF 00"
    )
    assert "XcpPid=RES [8] FF" in line(f, 0x7E1, b"\xff\x05\x80\x08\x08\x00\x01\x01")
    assert "XcpPid=ERR [2] FE 22" in line(f, 0x7E3, b"\xfe\x22")
    assert "XcpPid=3 [5] 03 00 00 80 3F" in line(f, 0x7E1, b"\x03\x00\x00\x80\x3f")  # DAQ, ODT 3
    assert "XcpCommand=ALLOC_ODT_ENTRY [1] D3" in line(f, 0x7E2, b"\xd3")
    assert f.counts.undecodable == 0 and f.counts.shown == 5
    # An empty XCP frame carries no packet: undecodable, as any frame of the wrong length.
    assert "!! undecodable" in line(f, 0x7E0, b"")
