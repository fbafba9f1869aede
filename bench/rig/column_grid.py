"""Min/max decimation kept up to date sample by sample: the dashboard's charts at 25 Hz.

The window's pixel columns are fixed in absolute time (column k covers [k dt, (k+1) dt), dt the
window over the columns), so a column, once its time has passed, never changes: each tick folds
in only the samples that arrived since the last one and clears the columns that the window
enters. Decimating the whole 10 s ring at every tick instead cost most of the dashboard's web
loop (scripts/bench_ui.py). The result is the same as :func:`bench.rig.dashboard_data.
decimate_many` over the window [(k_now - columns + 1) dt, (k_now + 1) dt), whose right edge
lies at most one column after now.
"""

from __future__ import annotations

import numpy as np


class ColumnGrid:
    """The minimum and maximum of each of `rows` signals in each of the window's `columns`
    columns, stored by absolute column index modulo `columns` (a ring)."""

    def __init__(self, rows: int, columns: int, window_s: float) -> None:
        if columns < 1 or not window_s > 0:
            raise ValueError(f"a grid needs columns >= 1 and a window > 0: {columns}, {window_s}")
        self.columns = columns
        self.dt_s = window_s / columns
        self.lo = np.full((rows, columns), np.nan)
        self.hi = np.full((rows, columns), np.nan)
        self.newest: int | None = None
        """Absolute index of the newest column (None before the first sample or tick)."""
        self.cursor = 0
        """How many samples of the source (a ring's running count) are folded in."""

    def column_of(self, t_s: float) -> int:
        return int(np.floor(t_s / self.dt_s))

    def advance(self, k: int) -> None:
        """Make column k the newest, clearing the columns between (they had no sample yet)."""
        if self.newest is not None and k <= self.newest:
            return
        if self.newest is None or k - self.newest >= self.columns:
            self.lo.fill(np.nan)
            self.hi.fill(np.nan)
        else:
            index = np.arange(self.newest + 1, k + 1) % self.columns
            self.lo[:, index] = np.nan
            self.hi[:, index] = np.nan
        self.newest = k

    def fold(self, t_s: np.ndarray, values: np.ndarray, k_now: int) -> None:
        """Fold in samples (times t_s, values rows x n) in any order. Samples older than the
        window, later than the column after k_now, or without a finite time are left out; a
        non-finite value is no sample."""
        t = np.asarray(t_s, dtype=float)
        if t.size == 0:
            return
        with np.errstate(invalid="ignore"):
            k = np.floor(t / self.dt_s)
        ok = np.isfinite(k) & (k <= k_now + 1)
        if not ok.any():
            return
        cols = k[ok].astype(np.int64)
        self.advance(int(cols.max()))
        assert self.newest is not None
        recent = cols > self.newest - self.columns
        cols = cols[recent] % self.columns
        v = np.asarray(values, dtype=float)[:, ok][:, recent]
        v = np.where(np.isfinite(v), v, np.nan)
        for row in range(v.shape[0]):
            np.fmin.at(self.lo[row], cols, v[row])  # fmin/fmax skip NaN (no sample)
            np.fmax.at(self.hi[row], cols, v[row])

    def window(self, k_now: int) -> tuple[np.ndarray, np.ndarray]:
        """(minima, maxima), rows x columns, oldest column first, the window ending at column
        k_now (or at the newest column, if a sample came later than k_now)."""
        self.advance(k_now)
        assert self.newest is not None
        index = np.arange(self.newest - self.columns + 1, self.newest + 1) % self.columns
        return self.lo[:, index], self.hi[:, index]
