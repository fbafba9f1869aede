"""The full car's two DBC profiles (dbc/full_car_fd.dbc, dbc/full_car_classic.dbc): strict
loads, every signal the full car needs, E2E and plausibility attributes as the quarter car's,
and bus loads computed FD-aware (against bench.contract.frames) under 60 % in the worst case."""

from __future__ import annotations

from pathlib import Path

import cantools
import pytest

from bench.contract import signals
from bench.contract.dbc import FULL_CAR_DBC_PATHS, load_database, write_loop_profile
from bench.contract.e2e import crc_ok, protect
from bench.contract.errors import DbcError
from bench.contract.frames import frame_time_s
from bench.contract.plausibility import signal_limits

FD = load_database(FULL_CAR_DBC_PATHS["fd"])
CLASSIC = load_database(FULL_CAR_DBC_PATHS["classic"])
QUARTER = load_database()
PROFILES = {"fd": FD, "classic": CLASSIC}
NOMINAL_BPS, DATA_BPS = 500_000, 2_000_000


@pytest.mark.parametrize("profile", PROFILES)
def test_loads_strictly_as_a_full_car_with_the_four_nodes(profile: str) -> None:
    raw = cantools.database.load_file(str(FULL_CAR_DBC_PATHS[profile]), strict=True)
    assert {n.name for n in raw.nodes} == {"PLANT", "ECU", "CTRL", "BENCH"}
    assert PROFILES[profile].vehicle == "full" and QUARTER.vehicle == "quarter"


@pytest.mark.parametrize("profile", PROFILES)
def test_every_signal_of_the_full_car_is_in_one_default_cyclic_message(profile: str) -> None:
    db = PROFILES[profile]
    default = [m for m in db.cyclic_messages() if not db.is_optional(m.name)]
    for name in signals.FULL_CAR_SIGNALS:
        carriers = [m.name for m in default if name in {s.name for s in m.signals}]
        assert carriers == [db.signal_message(name)], name
    for message, names in signals.FULL_CAR_REQUIRED_MESSAGES.items():
        assert set(names) <= {s.name for s in db.message(message).signals}


@pytest.mark.parametrize("profile", PROFILES)
def test_every_cyclic_frame_carries_e2e_and_sensors_the_quarter_cars_limits(profile: str) -> None:
    db = PROFILES[profile]
    for m in db.cyclic_messages():
        assert m.get_signal_by_name("Crc").start == 0 and m.get_signal_by_name("Crc").length == 8
        assert m.get_signal_by_name("Counter").start == 8, m.name
        assert db.e2e_data_id(m.name) == m.frame_id
    kinds = {"BodyAccel": "SENS_ACCEL", "WheelAccel": "SENS_ACCEL",
             "SpringTravel": "SENS_LOAD_TRAVEL", "WheelLoad": "SENS_LOAD_TRAVEL"}  # fmt: skip
    for name in signals.FULL_CAR_SENSOR_SIGNALS:
        quarter = signal_limits(QUARTER, kinds[name[:-2]])[name[:-2]]
        assert signal_limits(db, db.signal_message(name))[name] == quarter, name
    for corner in signals.FULL_CAR_CORNERS:
        message = db.signal_message(f"Current{corner}")
        assert signal_limits(db, message)[f"Current{corner}"].maximum == 2.0


def test_an_fd_frame_round_trips_through_cantools_and_e2e() -> None:
    message = FD.message(FD.signal_message("BodyAccelFL"))
    assert message.is_fd and message.length == 32
    values = {s.name: 0 for s in message.signals}
    values.update(BodyAccelFL=-1.234, WheelLoadRR=3659.5, SpringTravelRL=0.01234, Counter=7)
    payload = protect(FD.e2e_data_id(message.name), bytearray(message.encode(values)))
    assert crc_ok(FD.e2e_data_id(message.name), payload)
    decoded = message.decode(bytes(payload))
    assert decoded["BodyAccelFL"] == pytest.approx(-1.234)
    assert decoded["WheelLoadRR"] == 3659.5 and decoded["Counter"] == 7
    payload[20] ^= 0x01
    assert not crc_ok(FD.e2e_data_id(message.name), payload)


def test_the_fd_profile_is_fd_with_bit_rate_switch_and_the_loop_at_2_ms() -> None:
    assert FD.is_fd and FD.data_bitrate_bps == DATA_BPS
    assert all(m.is_fd and FD.is_brs(m) for m in FD.db.messages)
    for name in signals.FULL_CAR_SIGNALS:
        assert FD.cycle_time_s(FD.signal_message(name)) == 0.002, name


def test_the_classic_profile_is_classic_and_the_loop_at_4_ms() -> None:
    assert not CLASSIC.is_fd
    assert all(not m.is_fd and m.length <= 8 for m in CLASSIC.db.messages)
    for name in signals.FULL_CAR_SIGNALS:
        assert CLASSIC.cycle_time_s(CLASSIC.signal_message(name)) == 0.004, name


def test_fd_loads_are_the_frame_model_of_frames_py() -> None:
    total = 0.0
    for ml in FD.message_loads():
        m = FD.message(ml.name)
        expected = frame_time_s(m.length, fd=True, brs=True, nominal_bps=NOMINAL_BPS,
                                data_bps=DATA_BPS, stuffing="worst")  # fmt: skip
        assert ml.fd and ml.brs
        assert ml.frame_time_s(NOMINAL_BPS, DATA_BPS, "worst") == pytest.approx(expected, 1e-12)
        if not ml.optional:
            total += ml.rate_hz * expected
    assert FD.bus_load(NOMINAL_BPS) == pytest.approx(total, 1e-12)
    # By hand, the 32-byte sensor frame at worst: SOF .. BRS 17 bits + 4 stuff, ACK .. IFS 12 at
    # 500 kbit/s; ESI, DLC, 256 data bits, CRC-21 field 33 bits and 65 stuff bits at 2 Mbit/s.
    sensors = next(ml for ml in FD.message_loads() if ml.name == "SENS_CAR")
    assert (sensors.bits_worst - sensors.data_bits_worst, sensors.data_bits_worst) == (33, 359)
    assert sensors.frame_time_s(NOMINAL_BPS, DATA_BPS) == pytest.approx(33 / 5e5 + 359 / 2e6)
    # A faster data phase only speeds up the data phase.
    assert FD.bus_load(NOMINAL_BPS, data_bitrate_bps=5_000_000) < FD.bus_load(NOMINAL_BPS)


def test_classic_loads_are_classic_frames() -> None:
    for ml in CLASSIC.message_loads():
        assert not ml.fd and ml.data_bits_worst == 0
        expected = frame_time_s(ml.dlc, nominal_bps=NOMINAL_BPS, stuffing="worst")
        assert ml.frame_time_s(NOMINAL_BPS, DATA_BPS) == pytest.approx(expected, 1e-12)


@pytest.mark.parametrize("profile", PROFILES)
def test_worst_case_load_is_under_60_percent(profile: str) -> None:
    db = PROFILES[profile]
    worst = db.bus_load(NOMINAL_BPS, stuffing="worst")
    assert db.bus_load(NOMINAL_BPS, stuffing="none") < worst <= 0.60


def test_the_quarter_cars_load_is_unchanged() -> None:
    # Classic frames only: the figure of every earlier release (46.1 % worst case).
    assert QUARTER.bus_load(NOMINAL_BPS, stuffing="worst") == pytest.approx(0.4608, abs=5e-5)
    assert QUARTER.bus_load(NOMINAL_BPS, data_bitrate_bps=8e6) == QUARTER.bus_load(NOMINAL_BPS)


def _edited(tmp_path: Path, old: str, new: str, profile: str = "fd") -> Path:
    text = FULL_CAR_DBC_PATHS[profile].read_text()
    assert old in text
    path = tmp_path / "edited.dbc"
    path.write_text(text.replace(old, new, 1))
    return path


def test_without_bit_rate_switch_the_whole_frame_goes_at_the_nominal_rate(tmp_path: Path) -> None:
    path = _edited(tmp_path, 'BA_ "CANFD_BRS" BO_ 288 1;', 'BA_ "CANFD_BRS" BO_ 288 0;')
    db = load_database(path)
    sensors = next(ml for ml in db.message_loads() if ml.name == "SENS_CAR")
    assert not sensors.brs and sensors.data_bits_worst == 0
    expected = frame_time_s(32, fd=True, brs=False, nominal_bps=NOMINAL_BPS)
    assert sensors.frame_time_s(NOMINAL_BPS, DATA_BPS) == pytest.approx(expected)
    assert db.bus_load(NOMINAL_BPS) > FD.bus_load(NOMINAL_BPS)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        (" SG_ CurrentRR :", " SG_ CurrentXX :", "lacks CurrentRR"),
        ('BA_ "BenchVehicle" "full";', 'BA_ "BenchVehicle" "truck";', "BenchVehicle 'truck'"),
        ('BA_ "VFrameFormat" BO_ 288 14;', 'BA_ "VFrameFormat" BO_ 288 0;', "not a CAN FD frame"),
        (" SG_ FaultCmdTimeoutFL :", " SG_ BodyAccelFL :", "BodyAccelFL is in both"),
    ],
    ids=["missing signal", "unknown vehicle", "long classic frame", "signal twice"],
)
def test_a_broken_full_car_dbc_is_one_line(tmp_path: Path, old: str, new: str, match: str) -> None:
    with pytest.raises(DbcError, match=match) as info:
        load_database(_edited(tmp_path, old, new))
    assert "\n" not in str(info.value)


def test_a_dbc_of_the_other_vehicle_is_refused() -> None:
    with pytest.raises(DbcError, match="describes the full car, not the quarter car"):
        load_database(FULL_CAR_DBC_PATHS["classic"], vehicle="quarter")
    with pytest.raises(DbcError, match="describes the quarter car, not the full car"):
        QUARTER.require_vehicle("full")
    assert load_database(vehicle="full").path == FULL_CAR_DBC_PATHS["fd"]


@pytest.mark.parametrize(
    ("profile", "loop"),
    [
        ("fd", {"SENS_CAR", "DAMPER_CMD4", "DAMPER_STATE4"}),
        ("classic", {"SENS_BODY", "SENS_FL", "SENS_FR", "SENS_RL", "SENS_RR", "DAMPER_CMD4",
                     "DAMPER_STATE_F", "DAMPER_STATE_R"}),
    ],
)  # fmt: skip
def test_a_rate_profile_of_a_full_car_dbc_sets_its_loop_messages(
    tmp_path: Path, profile: str, loop: set[str]
) -> None:
    """write_loop_profile on a full-car DBC (the socketcan tier's 10 ms profile): every frame
    of the loop at the new period, the on-demand and status frames as they were."""
    source = load_database(FULL_CAR_DBC_PATHS[profile])
    assert set(source.loop_messages()) == loop
    slow = load_database(write_loop_profile(source.path, tmp_path / "slow.dbc", 10))
    for m in slow.db.messages:
        if m.cycle_time is not None:
            expected = 0.010 if m.name in loop else source.cycle_time_s(m.name)
            assert slow.cycle_time_s(m.name) == expected, m.name
    assert slow.vehicle == "full"
