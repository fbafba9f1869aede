"""The rows of `bench monitor --table` from frames with known arrival times: rate and jitter
from the arrivals, the last values decoded (without the E2E items), unknown ids in a row of
their own (hidden by a filter), a malformed twin of a known frame shown as undecodable, error
and remote frames counted in the header, stale messages marked, every line cut to the width."""

from __future__ import annotations

import math
import statistics

import can
import pytest

from bench.contract.codec import FrameCodec
from bench.contract.dbc import load_database
from bench.rig.monitor import FrameFormatter
from bench.rig.monitor_table import STALE_S, MessageTable, rate_and_jitter

DB = load_database()
ACCEL = FrameCodec(DB, "SENS_ACCEL")


def _accel(t: float, counter: int, accel: float = 0.25) -> can.Message:
    msg = ACCEL.encode({"BodyAccel": accel, "WheelAccel": 1.0}, counter % 16)
    msg.timestamp = t
    return msg


def test_rate_and_jitter_of_arrivals() -> None:
    gaps = [0.002, 0.0021, 0.0019, 0.002, 0.0022]
    times = [10.0]
    for g in gaps:
        times.append(times[-1] + g)
    rate, jitter = rate_and_jitter(times)
    assert rate == pytest.approx(len(gaps) / sum(gaps))
    assert jitter == pytest.approx(statistics.pstdev(gaps) * 1e3)
    assert all(math.isnan(v) for v in rate_and_jitter([1.0, 1.002]))  # too few
    assert all(math.isnan(v) for v in rate_and_jitter([1.0, 1.0, 1.0]))  # one instant


def test_rows_show_rate_values_and_unknown_and_malformed_frames() -> None:
    table = MessageTable(FrameFormatter(DB))
    for i in range(100):
        table.feed(_accel(100.0 + 0.002 * i, i, accel=0.5 if i == 99 else 0.25))
    bad = can.Message(arbitration_id=ACCEL.frame_id, data=b"\x01\x02", is_extended_id=False)
    bad.timestamp = 100.2
    unknown = can.Message(arbitration_id=0x7FF, data=b"\xab\xcd", is_extended_id=False)
    unknown.timestamp = 100.2
    error = can.Message(is_error_frame=True, timestamp=100.2)
    remote = can.Message(arbitration_id=0x120, is_remote_frame=True, dlc=8, timestamp=100.2)
    for msg in (unknown, error, remote):
        table.feed(msg)
    lines = table.lines(100.3)
    assert lines[0] == ("bench monitor --table: 2 messages, 103 frames, 1 error frames, "
                        "1 remote frames")  # fmt: skip
    accel_row = next(line for line in lines if " SENS_ACCEL " in line)
    cells = accel_row.split()
    assert cells[3] == "100" and float(cells[4]) == pytest.approx(500.0, rel=1e-3)
    assert "BodyAccel=0.500[m/s^2] WheelAccel=1.00[m/" in accel_row  # the last frame's values
    assert "Crc=" not in accel_row and "Counter=" not in accel_row
    unknown_row = next(line for line in lines if "?? unknown" in line)
    assert unknown_row.split()[0] == "7FF" and "AB CD" in unknown_row
    table.feed(bad)  # the malformed twin of a SENS_ACCEL frame becomes its last frame
    accel_row = next(line for line in table.lines(100.3) if " SENS_ACCEL " in line)
    assert "!! undecodable: 2 bytes" in accel_row and accel_row.split()[3] == "101"


def test_a_filter_hides_unknown_ids_and_other_messages() -> None:
    table = MessageTable(FrameFormatter(DB, messages={"DAMPER_CMD"}))
    table.feed(_accel(1.0, 0))
    unknown = can.Message(arbitration_id=0x7FF, data=b"\x00", timestamp=1.0)
    table.feed(unknown)
    lines = table.lines(1.0)
    assert lines[0].startswith("bench monitor --table: 0 messages, 2 frames") and len(lines) == 2


def test_a_silent_message_reads_stale_and_lines_fit_the_width() -> None:
    table = MessageTable(FrameFormatter(DB))
    for i in range(10):
        table.feed(_accel(50.0 + 0.002 * i, i))
    row = next(line for line in table.lines(50.0 + STALE_S + 0.1) if " SENS_ACCEL " in line)
    assert row.split()[4] == "stale"
    for line in table.lines(50.1, width=60):
        assert len(line) <= 60
