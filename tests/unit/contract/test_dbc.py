"""dbc/suspension.dbc is the contract: it loads strictly, carries what the issue asks, and the
code's quantizers and look-ups agree with cantools."""

from __future__ import annotations

import random
from pathlib import Path

import cantools
import pytest

from bench.contract import signals
from bench.contract.dbc import DEFAULT_DBC_PATH, load_database
from bench.contract.errors import DbcError
from bench.contract.frames import fd_frame_bits, frame_bits, frame_time_s

DB = load_database()
FAST_MESSAGES = (
    signals.SENS_ACCEL,
    signals.SENS_LOAD_TRAVEL,
    signals.DAMPER_CMD,
    signals.DAMPER_STATE,
)


def test_loads_strictly_with_the_four_nodes() -> None:
    db = cantools.database.load_file(str(DEFAULT_DBC_PATH), strict=True)
    assert {n.name for n in db.nodes} == {"PLANT", "ECU", "CTRL", "BENCH"}


def test_every_cyclic_message_has_cycle_time_counter_and_crc() -> None:
    cyclic = DB.cyclic_messages()
    assert {m.name for m in cyclic} >= set(FAST_MESSAGES) | set(
        signals.STATUS_MESSAGE_OF_NODE.values()
    )
    for m in cyclic:
        names = {s.name for s in m.signals}
        assert {"Counter", "Crc"} <= names, m.name
        assert m.get_signal_by_name("Crc").length == 8
        assert m.get_signal_by_name("Crc").start == 0


def test_command_and_state_echo_the_counter_they_answer() -> None:
    assert (
        DB.signal(signals.DAMPER_CMD, "EchoSensorCounter").length
        == DB.signal(signals.SENS_ACCEL, "Counter").length
    )
    assert (
        DB.signal(signals.DAMPER_STATE, "EchoCmdCounter").length
        == DB.signal(signals.DAMPER_CMD, "Counter").length
    )
    assert (
        DB.signal(signals.DAMPER_STATE, "EchoSensorCounter").length
        == DB.signal(signals.SENS_ACCEL, "Counter").length
    )


def test_default_profile_rates_and_worst_case_bus_load() -> None:
    for name in FAST_MESSAGES:
        assert DB.cycle_time_s(name) <= 0.002, name
    assert DB.bus_load(500_000, stuffing="worst") <= 0.60
    assert DB.is_optional("PLANT_TRUTH") and DB.is_optional("WHEEL_LOAD_REQUEST")
    assert not DB.is_optional("SENS_ACCEL")
    assert DB.bus_load(500_000, stuffing="none") < DB.bus_load(500_000, stuffing="worst")


def test_frame_bits_known_values() -> None:
    assert frame_bits(8, stuffing="none") == 111
    assert frame_bits(8, stuffing="worst") == 135
    assert frame_bits(0, stuffing="worst") == 55
    assert frame_bits(8, extended=True, stuffing="worst") == 160
    with pytest.raises(DbcError):
        frame_bits(9)


@pytest.mark.parametrize(
    ("message", "signal", "low", "high"),
    [
        (signals.SENS_ACCEL, "BodyAccel", -50.0, 50.0),
        (signals.SENS_ACCEL, "WheelAccel", -300.0, 300.0),  # wheel hop: well over 100 m/s^2
        (signals.SENS_LOAD_TRAVEL, "WheelLoad", 0.0, 6 * 4032.0),  # several times static
        (signals.SENS_LOAD_TRAVEL, "SpringTravel", -0.3, 0.3),
        (signals.DAMPER_STATE, "Current", 0.0, 1.6),
        (signals.DAMPER_CMD, "PwmDuty", 0.0, 100.0),
    ],
)
def test_ranges_hold_the_physics(message: str, signal: str, low: float, high: float) -> None:
    q = DB.quantizer(message, signal)
    assert q.minimum <= low and q.maximum >= high


@pytest.mark.parametrize(
    ("message", "signal"),
    [
        (signals.SENS_ACCEL, "BodyAccel"),
        (signals.SENS_ACCEL, "WheelAccel"),
        (signals.SENS_LOAD_TRAVEL, "WheelLoad"),
        (signals.SENS_LOAD_TRAVEL, "SpringTravel"),
        (signals.DAMPER_STATE, "Current"),
        (signals.DAMPER_CMD, "PwmDuty"),
    ],
)
def test_quantizer_equals_a_cantools_round_trip(message: str, signal: str) -> None:
    m = DB.message(message)
    q = DB.quantizer(message, signal)
    rng = random.Random(7)
    base = {s.name: 0 for s in m.signals}
    for _ in range(2000):
        value = rng.uniform(q.minimum, q.maximum)
        frame = m.encode({**base, signal: value}, scaling=True, strict=True)
        decoded = m.decode(frame, decode_choices=False)[signal]
        assert q(value) == decoded
    assert q(q.maximum * 10) == pytest.approx(q.maximum)
    assert q(float("nan")) == pytest.approx(q.minimum)


def test_strategy_and_param_tables_are_consistent_across_messages() -> None:
    table = DB.value_table(signals.BENCH_CTRL, "Strategy")
    for message in (signals.DAMPER_CMD, signals.CTRL_STATUS):
        assert DB.value_table(message, "Strategy") == table
    assert len(set(DB.param_ids.values())) == len(DB.param_ids)


def test_missing_message_is_a_one_line_error(tmp_path: Path) -> None:
    text = DEFAULT_DBC_PATH.read_text()
    start = text.index("BO_ 256 DAMPER_CMD")
    end = text.index("BO_ 257 DAMPER_STATE")
    broken = tmp_path / "broken.dbc"
    # Drop the message and everything that refers to it.
    lines = (text[:start] + text[end:]).splitlines()
    broken.write_text("\n".join(line for line in lines if " 256 " not in line) + "\n")
    with pytest.raises(DbcError, match="lacks DAMPER_CMD") as info:
        load_database(broken)
    assert "\n" not in str(info.value)


def test_unparsable_and_missing_files_are_one_line_errors(tmp_path: Path) -> None:
    bad = tmp_path / "bad.dbc"
    bad.write_text("this is not a dbc\n")
    with pytest.raises(DbcError, match="not a valid DBC") as info:
        load_database(bad)
    assert "\n" not in str(info.value)
    with pytest.raises(DbcError, match="no such DBC file"):
        load_database(tmp_path / "absent.dbc")


def test_codec_keeps_float_signals_and_saturates_integer_ones() -> None:
    from bench.contract.codec import FrameCodec

    ctrl = FrameCodec(DB, signals.BENCH_CTRL)
    frame = ctrl.encode({"Command": 2, "ParamId": 3, "ParamValue": 0.02})
    assert ctrl.decode(frame)["ParamValue"] == pytest.approx(0.02, rel=1e-7)
    assert ctrl.crc_ok(frame)
    accel = FrameCodec(DB, signals.SENS_ACCEL)
    decoded = accel.decode(accel.encode({"BodyAccel": 1e6, "WheelAccel": -1e6}))
    assert decoded is not None
    assert decoded["BodyAccel"] == pytest.approx(
        DB.quantizer(signals.SENS_ACCEL, "BodyAccel").maximum
    )
    assert decoded["WheelAccel"] == pytest.approx(
        DB.quantizer(signals.SENS_ACCEL, "WheelAccel").minimum
    )


@pytest.mark.parametrize(
    ("length", "nominal_us", "worst_us"),
    [(16, 138.5, 163.0), (32, 205.0, 245.5), (64, 333.0, 405.5)],
)
def test_fd_frame_times_at_500k_2m_match_linux_length_h(
    length: int, nominal_us: float, worst_us: float
) -> None:
    """shared/notes/next-stack.md: about 138-163 us for 16 bytes, 205-246 for 32, 333-406
    for 64 (Linux include/linux/can/length.h formulas)."""
    assert frame_time_s(length, fd=True, stuffing="none") * 1e6 == pytest.approx(nominal_us)
    assert frame_time_s(length, fd=True) * 1e6 == pytest.approx(worst_us)


def test_fd_frame_bits_follow_linux_and_reject_lengths_fd_cannot_carry() -> None:
    # Linux: 22 + 8 n + 28 (CRC17 field) + 9 (footer) + 3 (intermission) without stuffing.
    assert sum(fd_frame_bits(8, stuffing="none")) == 22 + 64 + 28 + 9 + 3
    assert sum(fd_frame_bits(20, stuffing="none")) == 22 + 160 + 33 + 9 + 3
    assert sum(fd_frame_bits(64, extended=True, stuffing="none")) == 41 + 512 + 33 + 9 + 3
    # Worst case adds floor((header + data - 1) / 4) stuff bits.
    assert sum(fd_frame_bits(64)) - sum(fd_frame_bits(64, stuffing="none")) == (22 + 512 - 1) // 4
    # Without a bit-rate switch the whole frame runs at the nominal rate.
    assert frame_time_s(16, fd=True, brs=False) == pytest.approx(sum(fd_frame_bits(16)) / 500e3)
    # A classic frame's time is its bits at the nominal rate.
    assert frame_time_s(8) == frame_bits(8) / 500e3
    for bad in (9, 13, 65):
        with pytest.raises(DbcError, match="cannot carry"):
            fd_frame_bits(bad)


def test_xcp_messages_per_slave_node_on_demand_and_out_of_the_load() -> None:
    ids = {}
    for node, (request, response) in signals.XCP_MESSAGES_OF_NODE.items():
        for name, sender in ((request, "BENCH"), (response, node)):
            m = DB.message(name)
            assert m.length == 8 and not m.is_fd and not m.is_extended_frame, name
            assert m.senders == [sender] and m.cycle_time is None, name
            assert DB.is_optional(name), name  # GenMsgSendType IfActive
            assert m.comment and "XCP" in m.comment, name
            ids[name] = m.frame_id
    assert ids == {
        "XCP_CTRL_REQUEST": 0x7E0, "XCP_CTRL_RESPONSE": 0x7E1,
        "XCP_ECU_REQUEST": 0x7E2, "XCP_ECU_RESPONSE": 0x7E3,
    }  # fmt: skip
    assert max(m.frame_id for m in DB.db.messages) == 0x7E3  # the lowest priority
    assert all(m.name not in signals.XCP_MESSAGES for m in DB.cyclic_messages())
    assert DB.bus_load(500_000, stuffing="worst") == pytest.approx(0.4608, abs=1e-4)
    choices = DB.signal("XCP_CTRL_REQUEST", "XcpCommand").choices or {}
    assert {int(k): str(v) for k, v in choices.items()}[0xFF] == "CONNECT"
