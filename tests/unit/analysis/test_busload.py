"""bench.analysis.busload on a synthetic log with known periods, jitter and one error frame."""

from __future__ import annotations

import math
from pathlib import Path

import can
import pytest

from bench.analysis.busload import analyze, dbc_load, message_frame_bits
from bench.contract.dbc import load_database
from bench.contract.errors import ConfigError
from bench.runtime.logs import read_log

DB = load_database()
T0 = 1000.0
BITRATE = 500_000
# Hand-computed bits per frame, 11-bit id (47 + 8 n; worst adds floor((34 + 8 n - 1) / 4)):
BITS_DLC6 = (95, 115)
BITS_DLC4 = (79, 95)
BITS_DLC8 = (111, 135)
BITS_REMOTE = (47, 55)  # a remote frame carries no data: dlc 0 in the frame model


def synthetic() -> list[can.Message]:
    """SENS_ACCEL every 2 ms with one late frame (+0.1 ms), DAMPER_CMD every 4 ms (5),
    one unknown 8-byte frame, one remote frame and one error frame, over 20 ms."""
    frames = []
    accel_ms = [0, 2, 4.1, 6, 8, 10, 12, 14, 16, 18, 20]
    for t in accel_ms:
        frames.append(can.Message(timestamp=T0 + t / 1e3, arbitration_id=0x120,
                                  is_extended_id=False, data=bytes(6)))  # fmt: skip
    for k in range(5):
        frames.append(can.Message(timestamp=T0 + 0.0005 + k * 0.004, arbitration_id=0x100,
                                  is_extended_id=False, data=bytes(4)))  # fmt: skip
    frames.append(can.Message(timestamp=T0 + 0.0071, arbitration_id=0x7FE, is_extended_id=False,
                              data=bytes(8)))  # fmt: skip
    frames.append(can.Message(timestamp=T0 + 0.0081, arbitration_id=0x7FD, is_extended_id=False,
                              is_remote_frame=True, dlc=2))  # fmt: skip
    frames.append(can.Message(timestamp=T0 + 0.0091, is_error_frame=True, arbitration_id=0))
    return sorted(frames, key=lambda f: f.timestamp)


def test_frame_bits_match_the_hand_computed_model() -> None:
    for dlc, bits in ((6, BITS_DLC6), (4, BITS_DLC4), (8, BITS_DLC8)):
        msg = can.Message(arbitration_id=1, is_extended_id=False, data=bytes(dlc))
        assert (message_frame_bits(msg, "none"), message_frame_bits(msg, "worst")) == bits
    remote = can.Message(arbitration_id=1, is_extended_id=False, is_remote_frame=True, dlc=8)
    assert (message_frame_bits(remote, "none"), message_frame_bits(remote, "worst")) == BITS_REMOTE


def check(stats_frames: list[can.Message]) -> None:
    stats = analyze(stats_frames, BITRATE, DB)
    assert stats.duration_s == pytest.approx(0.020, abs=1e-6)
    assert stats.frames == 18 and stats.error_frames == 1 and stats.remote_frames == 1
    by_name = {m.name: m for m in stats.messages}
    assert set(by_name) == {"SENS_ACCEL", "DAMPER_CMD", "0x7FE", "0x7FD"}
    accel = by_name["SENS_ACCEL"]
    assert accel.count == 11
    assert accel.mean_period_s == pytest.approx(0.002, abs=1e-7)
    assert accel.rate_hz == pytest.approx(500.0, rel=1e-4)
    assert accel.rate_ratio == pytest.approx(1.0, rel=1e-4)
    # periods 2, 2.1, 1.9, then seven of 2 ms: std sqrt(2 * 0.1^2 / 10) ms, max deviation 0.1 ms
    assert accel.period_std_s == pytest.approx(math.sqrt(0.002) * 1e-3, abs=1e-7)
    assert accel.period_max_dev_s == pytest.approx(0.0001, abs=1e-7)
    assert accel.max_period_s == pytest.approx(0.0021, abs=1e-7)
    cmd = by_name["DAMPER_CMD"]
    assert cmd.count == 5
    assert cmd.rate_hz == pytest.approx(250.0, rel=1e-4)
    assert cmd.rate_ratio == pytest.approx(0.5, rel=1e-4)
    assert cmd.period_std_s == pytest.approx(0.0, abs=1e-7)
    assert by_name["0x7FE"].count == 1 and math.isnan(by_name["0x7FE"].rate_hz)
    assert by_name["0x7FE"].dbc_rate_hz is None
    nominal = 11 * BITS_DLC6[0] + 5 * BITS_DLC4[0] + BITS_DLC8[0] + BITS_REMOTE[0]
    worst = 11 * BITS_DLC6[1] + 5 * BITS_DLC4[1] + BITS_DLC8[1] + BITS_REMOTE[1]
    assert (stats.bits_nominal, stats.bits_worst) == (nominal, worst)
    assert (accel.bits_nominal, accel.bits_worst) == (11 * 95, 11 * 115)
    assert stats.load_nominal == pytest.approx(nominal / (0.020 * BITRATE), rel=1e-4)
    assert stats.load_worst == pytest.approx(worst / (0.020 * BITRATE), rel=1e-4)
    # The DBC side: the default profile (no on-demand message was in the frames).
    assert stats.dbc_load_nominal == pytest.approx(DB.bus_load(BITRATE, stuffing="none"))
    assert stats.dbc_load_worst == pytest.approx(DB.bus_load(BITRATE, stuffing="worst"))
    assert stats.load_ratio_nominal == pytest.approx(stats.load_nominal / stats.dbc_load_nominal)
    d = stats.to_dict()
    assert d["messages"][0]["name"] == "DAMPER_CMD" and d["error_frames"] == 1


def test_statistics_of_the_synthetic_frames() -> None:
    check(synthetic())


@pytest.mark.parametrize("suffix", [".log", ".asc"])
def test_statistics_of_the_synthetic_log_file(tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"synthetic{suffix}"
    with can.Logger(str(path)) as logger:
        for f in synthetic():
            logger.on_message_received(f)
    frames = read_log(path)
    assert len(frames) == 19
    shift = T0 - frames[0].timestamp  # .asc keeps time relative to its start
    for f in frames:
        f.timestamp += shift
    check(frames)


def test_window_skip_and_trim_and_a_live_duration() -> None:
    frames = synthetic()
    stats = analyze(frames, BITRATE, DB, skip_s=0.0099, trim_s=0.0001)
    assert stats.duration_s == pytest.approx(0.010, abs=1e-6)
    by_name = {m.name: m for m in stats.messages}
    assert by_name["SENS_ACCEL"].count == 5  # 10, 12, 14, 16, 18 ms
    assert stats.error_frames == 0
    live = analyze(frames, BITRATE, DB, duration_s=0.040)
    assert live.load_nominal == pytest.approx(live.bits_nominal / (0.040 * BITRATE))
    with pytest.raises(ConfigError):
        analyze(frames, BITRATE, DB, skip_s=0.015, trim_s=0.010)
    with pytest.raises(ConfigError):
        analyze(frames, 0)


def test_on_demand_messages_join_the_dbc_load_when_seen() -> None:
    truth = DB.message("PLANT_TRUTH")
    seen = {(truth.frame_id, False)}
    nominal, worst = dbc_load(DB, BITRATE, seen)
    assert worst > DB.bus_load(BITRATE, stuffing="worst")
    assert nominal == pytest.approx(
        DB.bus_load(BITRATE, stuffing="none") + 111 * 500 / BITRATE  # 8 bytes at 500 Hz
    )


def test_an_empty_log_and_a_bad_file(tmp_path: Path) -> None:
    stats = analyze([], BITRATE, DB)
    assert stats.frames == 0 and stats.messages == [] and math.isnan(stats.load_nominal)
    with pytest.raises(ConfigError, match="no such log file"):
        read_log(tmp_path / "missing.log")
    bad = tmp_path / "bad.xyz"
    bad.write_text("not a log")
    with pytest.raises(ConfigError):
        read_log(bad)


def test_xcp_frames_are_counted_apart_and_out_of_the_dbc_comparison() -> None:
    """A DAQ list of 10 floats on the controller's 2 ms event, as pyxcp lays it out on classic
    CAN: ODT 0 the PID and the timestamp (5 bytes), then one float per frame (5 bytes); plus a
    request and its response."""
    from bench.analysis.busload import format_stats

    frames = synthetic()
    request_id = DB.message("XCP_CTRL_REQUEST").frame_id
    response_id = DB.message("XCP_CTRL_RESPONSE").frame_id
    frames.append(can.Message(timestamp=T0 + 0.0001, arbitration_id=request_id,
                              is_extended_id=False, data=bytes((0xFD,))))  # fmt: skip
    frames.append(can.Message(timestamp=T0 + 0.0003, arbitration_id=response_id,
                              is_extended_id=False, data=bytes(6)))  # fmt: skip
    for k in range(10):
        for j in range(11):
            frames.append(can.Message(timestamp=T0 + 0.001 + k * 0.002 + j * 1e-5,
                                      arbitration_id=response_id, is_extended_id=False,
                                      data=bytes((j,)) + bytes(4)))  # fmt: skip
    frames.sort(key=lambda f: f.timestamp)
    clean = analyze(synthetic(), BITRATE, DB)
    stats = analyze(frames, BITRATE, DB)
    by_name = {m.name: m for m in stats.messages}
    response = by_name["XCP_CTRL_RESPONSE"]
    assert response.xcp and by_name["XCP_CTRL_REQUEST"].xcp and not by_name["SENS_ACCEL"].xcp
    assert response.count == 111 and response.dbc_rate_hz is None
    bits_5 = (47 + 40, 47 + 40 + (34 + 40 - 1) // 4)
    bits_1, bits_6 = (47 + 8, 47 + 8 + (34 + 8 - 1) // 4), (95, 115)
    xcp_nominal = 110 * bits_5[0] + bits_6[0] + bits_1[0]
    xcp_worst = 110 * bits_5[1] + bits_6[1] + bits_1[1]
    assert (stats.xcp_bits_nominal, stats.xcp_bits_worst) == (xcp_nominal, xcp_worst)
    assert stats.bits_nominal == clean.bits_nominal + xcp_nominal  # the bus carries them
    # The DBC predicts nothing for XCP, so the comparison leaves it out.
    assert stats.dbc_load_nominal == clean.dbc_load_nominal
    assert stats.load_ratio_nominal == pytest.approx(clean.load_ratio_nominal)
    assert stats.load_ratio_worst == pytest.approx(clean.load_ratio_worst)
    text = format_stats(stats)
    assert "of which XCP (on demand, not in the DBC load)" in text
    assert "measured without XCP / DBC" in text
    row = next(line for line in text.splitlines() if "XCP_CTRL_RESPONSE" in line)
    assert row.split()[4] == "XCP"
    d = stats.to_dict()
    assert d["xcp_load_nominal"] == pytest.approx(xcp_nominal / (0.020 * BITRATE), rel=1e-3)
