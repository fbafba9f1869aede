"""A recorded road from a CSV file: time (or distance at a speed) and height, interpolated
linearly. Heights in m, times in s."""

from __future__ import annotations

import bisect
import csv
import math
from dataclasses import dataclass, field

import numpy as np

from bench.contract.errors import ConfigError
from rt_plant.road_base import FloatArray, RoadBase


def _read_csv_profile(
    path: str, speed_mps: float | None, column: str = "z_m"
) -> tuple[list[float], list[float]]:
    """Times (s) and heights (m, column ``column``) from a road CSV; ConfigError naming file
    and line (a missing or non-numeric column included)."""
    where = f"road CSV {path!r}"
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{where}: cannot read: {exc}") from exc
    numbered = [(i + 1, r) for i, r in enumerate(rows) if r and any(c.strip() for c in r)]
    if not numbered:
        raise ConfigError(f"{where}: file is empty")
    header_line, header = numbered[0]
    names = [c.strip() for c in header]
    if column not in names:
        raise ConfigError(f"{where}: line {header_line}: header lacks column {column!r}")
    if "time_s" in names:
        key = "time_s"
    elif "x_m" in names:
        key = "x_m"
        if speed_mps is None:
            raise ConfigError(f"{where}: column x_m needs a speed (speed_mps / speed=)")
    else:
        raise ConfigError(f"{where}: line {header_line}: header needs 'time_s' or 'x_m'")
    ia = names.index(key)
    iz = names.index(column)
    axis: list[float] = []
    zs: list[float] = []
    for line, row in numbered[1:]:
        if len(row) <= max(ia, iz):
            raise ConfigError(f"{where}: line {line}: expected {len(names)} columns")
        vals = []
        for col, idx in ((key, ia), (column, iz)):
            text = row[idx].strip()
            try:
                val = float(text)
            except ValueError:
                raise ConfigError(
                    f"{where}: line {line}: non-numeric {col} value {text!r}"
                ) from None
            if not math.isfinite(val):
                raise ConfigError(f"{where}: line {line}: non-finite {col} value {text!r}")
            vals.append(val)
        if axis and vals[0] <= axis[-1]:
            raise ConfigError(f"{where}: line {line}: {key} is not strictly increasing")
        axis.append(vals[0])
        zs.append(vals[1])
    if len(axis) < 2:
        raise ConfigError(f"{where}: needs at least two data rows, found {len(axis)}")
    if key == "x_m":
        assert speed_mps is not None
        x0 = axis[0]
        axis = [(x - x0) / speed_mps for x in axis]
    return axis, zs


@dataclass(frozen=True, slots=True)
class CsvRoad(RoadBase):
    """Road height from a CSV file with a header row.

    Columns ``time_s`` and ``z_m`` (time in s, height in m), or ``x_m`` and ``z_m`` with
    ``speed_mps`` (m/s): then t = (x - x_first) / speed_mps; ``column`` names another height
    column than ``z_m`` (one wheel of a four-column file). Other columns are ignored. The
    first column must be strictly increasing. z_0 is interpolated linearly; dz_0/dt comes from
    finite differences at the rows (numpy.gradient: central inside, one-sided at the ends) and
    is interpolated linearly too. Before the first row z_0 holds the first value, after the
    last row the last value, with dz_0/dt = 0 (and t < 0 is flat like every road).
    """

    OWNER = "CSV road"  # no run-time parameter applies to a recorded road

    path: str
    speed_mps: float | None = None
    column: str = "z_m"
    _t: list[float] = field(init=False, repr=False, compare=False)
    _z: list[float] = field(init=False, repr=False, compare=False)
    _dz: list[float] = field(init=False, repr=False, compare=False)
    _t_arr: FloatArray = field(init=False, repr=False, compare=False)
    _z_arr: FloatArray = field(init=False, repr=False, compare=False)
    _dz_arr: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", str(self.path))
        if self.speed_mps is not None:
            self._positive("speed_mps", self.speed_mps)
        t, z = _read_csv_profile(self.path, self.speed_mps, self.column)
        t_arr = np.asarray(t)
        z_arr = np.asarray(z)
        dz_arr = np.gradient(z_arr, t_arr)
        object.__setattr__(self, "_t", t)
        object.__setattr__(self, "_z", z)
        object.__setattr__(self, "_dz", dz_arr.tolist())
        object.__setattr__(self, "_t_arr", t_arr)
        object.__setattr__(self, "_z_arr", z_arr)
        object.__setattr__(self, "_dz_arr", dz_arr)

    @property
    def end_s(self) -> float | None:
        return self._t[-1]

    def sample(self, t_s: float) -> tuple[float, float]:
        """z_0 in m and dz_0/dt in m/s at t_s (s)."""
        if t_s < 0.0:
            return 0.0, 0.0
        ts = self._t
        if t_s <= ts[0]:
            return self._z[0], 0.0
        if t_s >= ts[-1]:
            return self._z[-1], 0.0
        i = bisect.bisect_right(ts, t_s) - 1
        frac = (t_s - ts[i]) / (ts[i + 1] - ts[i])
        z = self._z[i] + frac * (self._z[i + 1] - self._z[i])
        dz = self._dz[i] + frac * (self._dz[i + 1] - self._dz[i])
        return z, dz

    def samples(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Vectorized :meth:`sample`; t_s in s."""
        t = self._times(t_s)
        ts = self._t_arr
        i = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 2)
        frac = (t - ts[i]) / (ts[i + 1] - ts[i])
        zs = self._z_arr
        dzs = self._dz_arr
        z = zs[i] + frac * (zs[i + 1] - zs[i])
        dz = dzs[i] + frac * (dzs[i + 1] - dzs[i])
        first = t <= ts[0]
        last = t >= ts[-1]
        z[first] = zs[0]
        z[last] = zs[-1]
        dz[first | last] = 0.0
        z[t < 0.0] = 0.0
        dz[t < 0.0] = 0.0
        return z, dz
