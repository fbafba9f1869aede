"""Random roads of the ISO 8608 classes: G_d(n) = G_d(n0) (n / n0)^-2 by summed harmonics
with random phases, driven at a constant speed. Heights in m, spatial frequencies in cycle/m."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bench.contract.errors import ConfigError
from rt_plant.road_base import (
    TWO_PI,
    FloatArray,
    RoadBase,
    fade_weight,
    fade_weights,
)

#: ISO 8608 reference spatial frequency n0 in cycle/m.
ISO8608_N0_CYCLE_PER_M = 0.1
#: Spatial frequency band of the generated profiles, cycle/m.
ISO8608_BAND_CYCLE_PER_M = (0.011, 2.83)
#: Geometric mean of G_d(n0) per road class, m^3 (= m^2 / (cycle/m)).
ISO8608_GD_N0_M3: dict[str, float] = {
    "A": 16e-6,
    "B": 64e-6,
    "C": 256e-6,
    "D": 1024e-6,
    "E": 4096e-6,
    "F": 16384e-6,
    "G": 65536e-6,
    "H": 262144e-6,
}
ISO8608_CLASSES = tuple(ISO8608_GD_N0_M3)


def iso8608_psd_m3(road_class: str, n_cycle_per_m: FloatArray | float) -> FloatArray:
    """One-sided displacement PSD G_d(n) in m^3 of an ISO 8608 class (geometric mean),
    G_d(n0) (n / n0)^-2, zero outside the band 0.011-2.83 cycle/m."""
    if road_class not in ISO8608_GD_N0_M3:
        raise ConfigError(f"ISO 8608 road: unknown class {road_class!r} (A..H)")
    n = np.asarray(n_cycle_per_m, dtype=np.float64)
    lo, hi = ISO8608_BAND_CYCLE_PER_M
    inband = (n >= lo) & (n <= hi)
    safe = np.where(inband, n, 1.0)
    g = ISO8608_GD_N0_M3[road_class] * (safe / ISO8608_N0_CYCLE_PER_M) ** -2
    return np.where(inband, g, 0.0)


@dataclass(frozen=True, slots=True)
class Iso8608Road(RoadBase):
    """Random road of an ISO 8608 class driven at a constant speed.

    road_class: "A" (best) .. "H". speed_mps: vehicle speed V in m/s. seed: seed of the random
    phases. length_m: profile length in m; the profile repeats after it (every length_m / V s).
    fade_in_s: raised-cosine fade-in in s (0: none; the profile starts at z_0(0) != 0).
    grid_step_m: spatial step in m of the precomputed table (rounded so that it divides
    length_m).

    The profile is a sum of harmonics z(x) = sum_k a_k cos(2 pi n_k x + phi_k) at
    n_k = k dn, dn = 1 / length_m, for n_k in 0.011..2.83 cycle/m, with a_k = sqrt(2 G_d(n_k)
    dn) and phases phi_k uniform in [0, 2 pi) from numpy's default_rng(seed); the temporal
    frequency is f = n V. z and dz/dx are computed exactly on the grid at construction (by an
    inverse FFT) and the scalar and vector paths interpolate both linearly between grid points;
    dz_0/dt = V dz/dx. With the default 0.01 m grid, the shortest wavelength (0.35 m) has 35
    points, so the interpolation error is below 0.5 % of its (tiny) amplitude.
    """

    OWNER = "ISO 8608 road"  # no run-time parameter applies to a random road

    road_class: str = "C"
    speed_mps: float = 20.0
    seed: int = 0
    length_m: float = 1000.0
    fade_in_s: float = 1.0
    grid_step_m: float = 0.01
    _n_points: int = field(init=False, repr=False, compare=False)
    _inv_dx: float = field(init=False, repr=False, compare=False)
    _lists: tuple[list[float], ...] | None = field(init=False, repr=False, compare=False)
    _z_arr: FloatArray = field(init=False, repr=False, compare=False)
    _dz_step_arr: FloatArray = field(init=False, repr=False, compare=False)
    _slope_arr: FloatArray = field(init=False, repr=False, compare=False)
    _slope_step_arr: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        owner = self.OWNER
        if self.road_class not in ISO8608_GD_N0_M3:
            raise ConfigError(f"{owner}: unknown class {self.road_class!r} (A..H)")
        self._positive("speed_mps", self.speed_mps)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"{owner}: seed must be an integer >= 0, got {self.seed!r}")
        self._positive("length_m", self.length_m)
        self._nonnegative("fade_in_s", self.fade_in_s)
        self._positive("grid_step_m", self.grid_step_m)
        lo, hi = ISO8608_BAND_CYCLE_PER_M
        if self.length_m < 1.0 / lo:
            raise ConfigError(
                f"{owner}: length_m must be >= {1.0 / lo:.0f} m to reach {lo} cycle/m"
            )
        n_points = math.ceil(self.length_m / self.grid_step_m)
        if n_points < 4 * hi * self.length_m:
            raise ConfigError(f"{owner}: grid_step_m must be <= {1.0 / (4 * hi):.3f} m")
        if n_points > 20_000_000:
            raise ConfigError(f"{owner}: length_m / grid_step_m is too large ({n_points})")
        z, slope = self.profile_on_grid(n_points)
        dx = self.length_m / n_points
        z_ext = np.append(z, z[0])
        s_ext = np.append(slope, slope[0])
        dz_step = np.diff(z_ext)
        slope_step = np.diff(s_ext)
        object.__setattr__(self, "_n_points", n_points)
        object.__setattr__(self, "_inv_dx", 1.0 / dx)
        object.__setattr__(self, "_z_arr", z)
        object.__setattr__(self, "_dz_step_arr", dz_step)
        object.__setattr__(self, "_slope_arr", slope)
        object.__setattr__(self, "_slope_step_arr", slope_step)
        object.__setattr__(self, "_lists", None)  # made at the first scalar sample

    def _scalar_tables(self) -> tuple[list[float], ...]:
        """The grid as lists of floats for :meth:`sample` (indexing a list is faster than an
        array in a scalar loop), made once, when first needed: the vectorized path never
        needs them."""
        lists = self._lists
        if lists is None:
            arrays = (self._z_arr, self._dz_step_arr, self._slope_arr, self._slope_step_arr)
            lists = tuple(a.tolist() for a in arrays)
            object.__setattr__(self, "_lists", lists)
        return lists

    def harmonics(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Spatial frequencies n_k (cycle/m), amplitudes a_k (m) and phases phi_k (rad)."""
        lo, hi = ISO8608_BAND_CYCLE_PER_M
        dn = 1.0 / self.length_m
        k = np.arange(math.ceil(lo / dn - 1e-9), math.floor(hi / dn + 1e-9) + 1)
        n: FloatArray = np.asarray(k * dn, dtype=np.float64)
        amp: FloatArray = np.sqrt(2.0 * iso8608_psd_m3(self.road_class, n) * dn)
        rng = np.random.default_rng(self.seed)
        phase: FloatArray = rng.uniform(0.0, TWO_PI, size=n.size)
        return n, amp, phase

    def profile_on_grid(self, n_points: int) -> tuple[FloatArray, FloatArray]:
        """Profile z (m) and slope dz/dx (m/m) at x_j = j length_m / n_points, j < n_points."""
        n, amp, phase = self.harmonics()
        dn = 1.0 / self.length_m
        k = np.rint(n / dn).astype(np.int64)
        spec = np.zeros(n_points, dtype=np.complex128)
        c = amp * np.exp(1j * phase)
        spec[k] = c
        z = np.real(np.fft.ifft(spec)) * n_points
        spec[k] = c * (1j * TWO_PI * n)
        slope = np.real(np.fft.ifft(spec)) * n_points
        return z, slope

    def profile(self) -> tuple[FloatArray, FloatArray]:
        """Positions x (m) and heights z (m) of the precomputed grid (no fade-in)."""
        dx_m = self.length_m / self._n_points
        x: FloatArray = np.arange(self._n_points, dtype=np.float64) * dx_m
        return x, self._z_arr.copy()

    def sample(self, t_s: float) -> tuple[float, float]:
        """z_0 in m and dz_0/dt in m/s at t_s (s)."""
        if t_s < 0.0:
            return 0.0, 0.0
        v = self.speed_mps
        u = v * t_s * self._inv_dx
        i = int(u)
        frac = u - i
        i %= self._n_points
        z_grid, dz_step, slope, slope_step = self._lists or self._scalar_tables()
        z = z_grid[i] + frac * dz_step[i]
        dz = v * (slope[i] + frac * slope_step[i])
        if t_s >= self.fade_in_s:
            return z, dz
        g, dg = fade_weight(t_s, self.fade_in_s)
        return g * z, g * dz + dg * z

    def samples(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Vectorized :meth:`sample`; t_s in s."""
        t = self._times(t_s)
        v = self.speed_mps
        u = v * np.maximum(t, 0.0) * self._inv_dx
        i = np.floor(u)
        frac = u - i
        idx = i.astype(np.int64) % self._n_points
        z = self._z_arr[idx] + frac * self._dz_step_arr[idx]
        dz = v * (self._slope_arr[idx] + frac * self._slope_step_arr[idx])
        g, dg = fade_weights(t, self.fade_in_s)
        z, dz = g * z, g * dz + dg * z
        z[t < 0.0] = 0.0
        dz[t < 0.0] = 0.0
        return z, dz
