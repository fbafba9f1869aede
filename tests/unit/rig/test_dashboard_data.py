"""bench.rig.dashboard_data and bench.rig.frame_batch: the min/max decimation keeps a single
sample's spike (and its malformed twin: NaN, inf, empty or mismatched input), the batch decoder
agrees with cantools and leaves out bad frames, and the dashboard's snapshot carries the charts
in the documented layout."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import load_database
from bench.contract.protocol import Page
from bench.rig.dashboard_data import DashboardData, charts, decimate_many, decimate_minmax
from bench.rig.frame_batch import FrameBatch

DB = load_database()


def test_a_single_sample_spike_survives_decimation() -> None:
    t = np.arange(5000) * 0.002  # 10 s of a 500 Hz signal
    y = np.sin(2 * np.pi * 1.3 * t) * 0.5
    y[2345] = 40.0  # one sample, 2 ms wide
    y[4001] = -25.0
    lo, hi = decimate_minmax(t, y, 0.0, 10.0, 300)
    assert np.nanmax(hi) == 40.0 and np.nanmin(lo) == -25.0
    assert int(np.nanargmax(hi)) == int(2345 * 0.002 / 10.0 * 300)
    assert np.count_nonzero(hi > 1.0) == 1 and np.count_nonzero(lo < -1.0) == 1
    assert not np.isnan(lo).any()  # 16 samples per column: none empty


def test_decimation_of_malformed_input_is_empty_columns_not_an_error() -> None:
    empty = decimate_minmax(np.array([]), np.array([]), 0.0, 10.0, 50)
    assert all(np.isnan(part).all() and part.size == 50 for part in empty)
    t = np.linspace(0, 9.99, 1000)
    nan_values = decimate_minmax(t, np.full(1000, np.nan), 0.0, 10.0, 50)
    assert all(np.isnan(part).all() for part in nan_values)
    y = np.zeros(1000)
    y[500], y[501] = np.nan, np.inf  # a NaN and an inf among good samples: left out
    t_bad = t.copy()
    t_bad[10] = np.nan  # a sample without a time: left out
    lo, hi = decimate_minmax(t_bad, y, 0.0, 10.0, 50)
    assert np.nanmax(hi) == 0.0 and np.nanmin(lo) == 0.0 and not np.isnan(hi).any()
    with pytest.raises(ValueError, match="differ in length"):
        decimate_minmax(t, y[:10], 0.0, 10.0, 50)
    with pytest.raises(ValueError, match="columns"):
        decimate_minmax(t, y, 0.0, 10.0, 0)
    with pytest.raises(ValueError, match="empty window"):
        decimate_minmax(t, y, 5.0, 5.0, 50)


def test_decimation_ignores_the_order_and_the_samples_outside_the_window() -> None:
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(-2, 12, 4000))
    y = rng.normal(size=4000)
    order = rng.permutation(4000)
    a = decimate_minmax(t, y, 0.0, 10.0, 123)
    b = decimate_minmax(t[order], y[order], 0.0, 10.0, 123)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    inside = (t >= 0) & (t <= 10)
    assert np.nanmax(a[1]) == y[inside].max() and np.nanmin(a[0]) == y[inside].min()
    ((_lo, hi), (lo2, _hi2)) = decimate_many(t, [y, -y], 0.0, 10.0, 123)
    np.testing.assert_array_equal(lo2, -hi)


@pytest.mark.parametrize("dbc", [None, "full_car_fd.dbc", "full_car_classic.dbc"])
def test_batch_decoding_agrees_with_cantools(dbc: str | None) -> None:
    db = load_database(None if dbc is None else str(DB.path.parent / dbc))
    rng = random.Random(5)
    for message in dict.fromkeys(c.message for c in charts(db)):
        codec = FrameCodec(db, message)
        names = [c.signal for c in charts(db) if c.message == message]
        frames = []
        for k in range(200):
            values = {}
            for s in codec.message.signals:
                if s.name in ("Crc", "Counter") or s.is_multiplexer:
                    continue
                lo, hi = (s.minimum or 0.0), (s.maximum or 0.0)
                values[s.name] = rng.uniform(lo, hi)
            frames.append(codec.encode(values, k % 16))
        expected = {n: [codec.decode(f)[n] for f in frames] for n in names}  # type: ignore[index]
        batch = FrameBatch(db, message, names)
        keep, got = batch.decode(b"".join(bytes(f.data) for f in frames), len(frames))
        assert keep.all()
        for n in names:
            np.testing.assert_allclose(got[n], expected[n], rtol=0, atol=1e-9, err_msg=n)


def test_batch_decoding_leaves_out_bad_crc_and_repeated_frames() -> None:
    codec = FrameCodec(DB, signals.SENS_ACCEL)
    frames = [bytearray(codec.encode({"BodyAccel": 0.1 * k, "WheelAccel": 0.0}, k % 16).data)
              for k in range(6)]  # fmt: skip
    frames[2][0] ^= 0xFF  # CRC broken
    frames[4] = frames[3]  # the same counter again: no new data
    batch = FrameBatch(DB, signals.SENS_ACCEL, ["BodyAccel"])
    keep, got = batch.decode(b"".join(bytes(f) for f in frames), 6)
    assert keep.tolist() == [True, True, False, True, False, True]
    np.testing.assert_allclose(got["BodyAccel"], [0.0, 0.1, 0.3, 0.5], atol=0.002)
    assert batch.crc_errors == 1 and batch.repeated == 1


def test_snapshot_layout_and_a_spike_from_frames() -> None:
    data = DashboardData(DB)
    accel = FrameCodec(DB, signals.SENS_ACCEL)
    now = 1_000_000.0
    for k in range(1000):
        msg = accel.encode({"BodyAccel": 9.0 if k == 600 else 0.0, "WheelAccel": 1.0})
        msg.timestamp = now - 2.0 + k * 0.002
        data.feed(msg)
    short = accel.encode({"BodyAccel": 1.0, "WheelAccel": 1.0})
    short.data = short.data[:3]
    data.feed(short)  # wrong length: counted, not charted
    snap = data.snapshot(200, now_s=now)
    n = len(data.charts)
    assert snap.size == 4 + 2 * n * 200 + n
    assert snap[:4].tolist() == [200, n, 10.0, 1001]
    body = [c.key for c in data.charts].index("body_accel")
    hi = snap[4 + 2 * body * 200 + 200 : 4 + 2 * body * 200 + 400]
    assert math.isclose(float(np.nanmax(hi)), 9.0, abs_tol=0.002)
    assert np.isnan(hi[:150]).all()  # the first 8 s of the window had no frame
    assert data.length_errors == 1
    assert "length 1" in data.rejected()


def test_health_rows_from_status_pages() -> None:
    data = DashboardData(DB)
    status = FrameCodec(DB, signals.CTRL_STATUS)
    data.feed(status.encode({"Page": Page.ACK, "NodeState": 1, "Flags": 0, "AckCounter": 0,
                             "AckResult": 0, "Strategy": DB.strategy_ids["minimax"],
                             "AckParamId": 0}))  # fmt: skip
    data.feed(status.encode({"Page": 5, "NodeState": 1, "Flags": 0,
                             "E2EFrameId": DB.message(signals.SENS_ACCEL).frame_id,
                             "E2EState": 0, "E2ECrcErrors": 3, "E2EWrongSequence": 1,
                             "E2ERepeated": 0, "E2ETimeouts": 2}))  # fmt: skip
    health = data.health()
    assert health["strategy"] == "minimax"
    ctrl = next(n for n in health["nodes"] if n["name"] == "CTRL")
    assert ctrl["seen"] and ctrl["state"] == "RUN"
    assert ctrl["e2e_counters"] == [
        {"message": "SENS_ACCEL", "crc": 3, "sequence": 1, "repeated": 0, "timeouts": 2}
    ]
    assert not next(n for n in health["nodes"] if n["name"] == "PLANT")["seen"]
    assert health["frames"] == 2 and health["bus_load"] > 0


def test_the_quarter_car_has_one_series_a_panel() -> None:
    got = [(c.key, c.panel, c.legend, c.message, c.signal) for c in charts(DB)]
    assert got == [
        ("body_accel", "body_accel", "", "SENS_ACCEL", "BodyAccel"),
        ("wheel_accel", "wheel_accel", "", "SENS_ACCEL", "WheelAccel"),
        ("wheel_load", "wheel_load", "", "SENS_LOAD_TRAVEL", "WheelLoad"),
        ("spring_travel", "spring_travel", "", "SENS_LOAD_TRAVEL", "SpringTravel"),
        ("current", "current", "", "DAMPER_STATE", "Current"),
        ("damper_state", "damper_state", "", "DAMPER_STATE", "DamperState"),
    ]


@pytest.mark.parametrize("dbc", ["full_car_fd.dbc", "full_car_classic.dbc"])
def test_the_full_car_has_every_corner_its_sensor_frames_carry(dbc: str) -> None:
    db = load_database(str(DB.path.parent / dbc))
    series = charts(db)
    panels: dict[str, list[str]] = {}
    for c in series:
        panels.setdefault(c.panel, []).append(c.legend)
        assert c.key == f"{c.panel}_{c.legend.lower()}"
        assert c.signal == c.signal.removesuffix(c.legend) + c.legend
        assert c.message == db.signal_message(c.signal)  # a cyclic frame, not the truth
    four = ["FL", "FR", "RL", "RR"]
    assert panels == {
        "body_accel": ["FL", "FR", "RL"],  # the three body accelerometers
        "wheel_accel": four,
        "wheel_load": four,
        "spring_travel": four,
        "current": four,
        "damper_state": four,
    }


def test_a_full_car_spike_shows_in_its_own_corner_only() -> None:
    db = load_database(str(DB.path.parent / "full_car_fd.dbc"))
    data = DashboardData(db)
    load = next(c for c in data.charts if c.key == "wheel_load_rr")
    codec = FrameCodec(db, load.message)
    now = 1_000_000.0
    others = [s.name for s in codec.message.signals if s.name not in ("Crc", "Counter")]
    for k in range(500):
        values = {n: 3700.0 if n.startswith("WheelLoad") else 0.0 for n in others}
        values["WheelLoadRR"] = 9000.0 if k == 300 else 3700.0
        msg = codec.encode(values, k % 16)
        msg.timestamp = now - 1.0 + k * 0.002
        data.feed(msg)
    snap = data.snapshot(100, now_s=now)
    n = len(data.charts)
    top = {}
    for k, c in enumerate(data.charts):
        if c.panel == "wheel_load":
            top[c.legend] = float(np.nanmax(snap[4 + 2 * k * 100 + 100 : 4 + 2 * k * 100 + 200]))
    assert snap[1] == n
    assert top["RR"] == pytest.approx(9000.0, abs=1.0)
    assert all(top[c] == pytest.approx(3700.0, abs=1.0) for c in ("FL", "FR", "RL"))
