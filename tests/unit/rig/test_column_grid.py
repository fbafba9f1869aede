"""bench.rig.column_grid.ColumnGrid: folded in chunk by chunk as the dashboard's ticks do, it
equals the whole-window min/max decimation (decimate_many) of every sample so far, whatever the
order, the gaps or the malformed values; and the dashboard's snapshot, tick after tick, equals
that reference for every chart."""

from __future__ import annotations

import numpy as np
import pytest

from bench.contract import signals
from bench.contract.codec import FrameCodec
from bench.contract.dbc import load_database
from bench.rig.column_grid import ColumnGrid
from bench.rig.dashboard_data import DashboardData, decimate_many

DB = load_database()


def reference(grid: ColumnGrid, t: np.ndarray, ys: np.ndarray, k_now: int) -> list[np.ndarray]:
    end = max(k_now, grid.newest or k_now)
    t0, t1 = (end - grid.columns + 1) * grid.dt_s, (end + 1) * grid.dt_s
    inside = t < t1  # decimate_many keeps t == t1; the grid puts it in the next column
    out = decimate_many(t[inside], list(ys[:, inside]), t0, t1, grid.columns)
    return [np.array([lo for lo, _ in out]), np.array([hi for _, hi in out])]


def test_folding_chunk_by_chunk_equals_decimating_the_window() -> None:
    rng = np.random.default_rng(11)
    grid = ColumnGrid(2, 150, 3.0)
    t_all, y_all = np.empty(0), np.empty((2, 0))
    now = 1000.0
    for tick in range(400):
        now += rng.choice([0.04, 0.04, 0.3, 5.0]) if tick % 37 == 36 else 0.04  # gaps too
        n = int(rng.integers(0, 40))
        t = now - rng.uniform(0, 0.05, n)  # a little out of order, and some late
        y = rng.normal(size=(2, n))
        if n > 3:
            y[0, 1], y[1, 2], t[3] = np.nan, np.inf, np.nan  # malformed twins: no sample
        k_now = grid.column_of(now)
        grid.fold(t, y, k_now)
        t_all, y_all = np.r_[t_all, t], np.c_[y_all, y]
        lo, hi = grid.window(k_now)
        ref_lo, ref_hi = reference(grid, t_all, np.where(np.isfinite(y_all), y_all, np.nan), k_now)
        np.testing.assert_array_equal(lo, ref_lo, err_msg=f"tick {tick}")
        np.testing.assert_array_equal(hi, ref_hi, err_msg=f"tick {tick}")
    assert np.isfinite(lo).any()  # the comparison saw data, not only empty windows


def test_samples_too_old_or_far_ahead_are_left_out() -> None:
    grid = ColumnGrid(1, 10, 1.0)  # 0.1 s columns
    k_now = grid.column_of(50.0)
    grid.fold(np.array([50.0, 10.0, 50.25, np.inf]), np.array([[1.0, 99.0, 98.0, 97.0]]), k_now)
    lo, hi = grid.window(k_now)
    assert np.nanmax(hi) == 1.0 and np.nanmin(lo) == 1.0  # 10 s old, 0.25 s ahead, inf: out
    grid.fold(np.array([50.1]), np.array([[5.0]]), k_now)  # the column after now: kept
    assert np.nanmax(grid.window(k_now)[1]) == 5.0
    assert grid.newest == k_now + 1
    with pytest.raises(ValueError, match="columns >= 1"):
        ColumnGrid(1, 0, 1.0)


def test_the_snapshot_tick_after_tick_equals_the_whole_window_decimation() -> None:
    data = DashboardData(DB)
    accel = FrameCodec(DB, signals.SENS_ACCEL)
    rng = np.random.default_rng(2)
    now, counter, sent = 2_000_000.0, 0, []
    body = [c.key for c in data.charts].index("body_accel")
    for tick in range(60):
        for _ in range(20):  # 500 Hz frames between two 25 Hz ticks
            now += 0.002
            value = float(rng.normal()) if tick != 30 else 30.0
            msg = accel.encode({"BodyAccel": value, "WheelAccel": 0.0}, counter % 16)
            msg.timestamp = now
            counter += 1
            data.feed(msg)
            sent.append((now, accel.decode(msg)["BodyAccel"]))  # type: ignore[index]
        snap = data.snapshot(300, now_s=now)
        grid = ColumnGrid(1, 300, data.window_s)  # for its columns only
        t, y = np.array(sent).T
        lo, hi = reference(grid, t, y[None, :], grid.column_of(now))
        base = 4 + 2 * body * 300
        np.testing.assert_allclose(snap[base : base + 300], lo[0], rtol=1e-6)
        np.testing.assert_allclose(snap[base + 300 : base + 600], hi[0], rtol=1e-6)
    assert np.nanmax(snap[base + 300 : base + 600]) == pytest.approx(30.0, abs=0.01)
