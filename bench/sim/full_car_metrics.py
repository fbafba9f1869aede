"""The full car's figures over t >= settle_s: a table per corner and one for the body.

Per corner: the quarter car's figures (:func:`bench.sim.metrics.compute_metrics`, one home for
their definitions: RMS body acceleration, here the body's vertical acceleration over the
corner; wheel-load std, relative std, minimum and lift-off share; spring-travel RMS and peak;
hard share) and, given a weighting, the weighted RMS of that acceleration. Body: RMS of heave
(m/s^2), pitch and roll (rad/s^2) accelerations at the CG and the weighted heave RMS.

The weighting is a digital filter as second-order sections at the plant's step rate, applied
causally from rest over the whole run: ISO 2631-1 Wk is
``bench.analysis.iso2631.wk_sos(1 / plant_step_s)``, which the caller passes (the analysis layer
sits above this one). :class:`RunningFullCarMetrics` streams the same figures over a batch
(sums, minima, maxima; the filter's state carried from period to period), equal to the series
figures up to summation rounding (about 1e-15 relative).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from bench.contract.errors import ConfigError
from bench.sim.metrics import HARD_SHARE_THRESHOLD_A, METRIC_KEYS, compute_metrics
from rt_plant.full_car import CORNERS, FullCarOutputs

__all__ = [
    "BODY_KEYS",
    "CORNER_KEYS",
    "FullCarMetrics",
    "RunningFullCarMetrics",
    "full_car_metrics",
    "metrics_table",
]

FloatArray = npt.NDArray[np.float64]
WK_KEY = "body_accel_wk_rms_mps2"
CORNER_KEYS: tuple[str, ...] = (*METRIC_KEYS, WK_KEY)
"""A corner's figures (the weighted one only with a weighting)."""
BODY_KEYS: tuple[str, ...] = (
    "heave_rms_mps2",
    "pitch_rms_radps2",
    "roll_rms_radps2",
    "heave_wk_rms_mps2",
)


@dataclass
class FullCarMetrics:
    """corners: FL, FR, RL, RR, each CORNER_KEYS -> value; body: BODY_KEYS -> value."""

    corners: list[dict[str, float]]
    body: dict[str, float]


def _weighted(weighting: FloatArray, x: FloatArray) -> FloatArray:
    from scipy.signal import sosfilt  # here, not at import: scipy is slow to import

    return np.asarray(sosfilt(weighting, x, axis=-1))


def full_car_metrics(
    time_s: FloatArray,
    body_accel: FloatArray,
    corner_accel: FloatArray,
    wheel_load_n: FloatArray,
    spring_travel_m: FloatArray,
    current_a: FloatArray,
    static_loads_n: tuple[float, ...],
    settle_s: float,
    weighting: FloatArray | None = None,
) -> FullCarMetrics:
    """The figures from series at plant-step resolution: body_accel (3, n) = heave, pitch,
    roll accelerations; per corner (4, n) the body acceleration over it, the wheel load (N),
    the spring travel (m) and the valve current (A)."""
    keep = time_s >= settle_s
    corners = []
    for i in range(4):
        m = compute_metrics(
            time_s,
            corner_accel[i],
            wheel_load_n[i],
            spring_travel_m[i],
            current_a[i],
            static_loads_n[i],
            settle_s,
        )
        if weighting is not None:
            m[WK_KEY] = _rms(_weighted(weighting, corner_accel[i])[keep])
        corners.append(m)
    body = {key: _rms(body_accel[j, keep]) for j, key in enumerate(BODY_KEYS[:3])}
    if weighting is not None:
        body["heave_wk_rms_mps2"] = _rms(_weighted(weighting, body_accel[0])[keep])
    return FullCarMetrics(corners, body)


def _rms(x: FloatArray) -> float:
    return float(np.sqrt(np.mean(x * x)))


class RunningFullCarMetrics:
    """:func:`full_car_metrics` over B cars as running sums, memory O(B); fed with the outputs
    at consecutive plant steps (arrays (n, B), e.g. a sensor period's or several periods')."""

    def __init__(
        self,
        static_loads_n: tuple[float, ...],
        batch_size: int,
        weighting: FloatArray | None = None,
    ) -> None:
        b = batch_size
        self.count = 0
        self._static = np.array(static_loads_n).reshape(4, 1)
        self._acc2 = np.zeros((4, b))
        self._dyn = np.zeros((4, b))
        self._dyn2 = np.zeros((4, b))
        self._load_min = np.full((4, b), np.inf)
        self._lift = np.zeros((4, b))
        self._travel2 = np.zeros((4, b))
        self._travel_max = np.full((4, b), -np.inf)
        self._travel_min = np.full((4, b), np.inf)
        self._hard = np.zeros((4, b))
        self._body2 = np.zeros((3, b))
        self._weighting = weighting
        self._wk2 = np.zeros((5, b))  # heave, then the four corners
        if weighting is not None:
            self._zi = np.zeros((weighting.shape[0], 2, 5, b))

    def add(self, out: FullCarOutputs, current_a: FloatArray, first_row: int) -> None:
        """Outputs at n consecutive plant steps (each (n, B)) with the currents in force at each
        (n, 4, B); rows before ``first_row`` only feed the weighting filter (they lie before the
        settle time)."""
        r = slice(first_row, None)
        if self._weighting is not None:
            from scipy.signal import sosfilt

            x = np.stack((out.body_accel[0], *out.corner_accel), axis=1)  # (div, 5, B)
            y, self._zi = sosfilt(self._weighting, x, axis=0, zi=self._zi)
            self._wk2 += np.einsum("kij,kij->ij", y[r], y[r])
        kept = out.wheel_load[0][r].shape[0]
        if kept == 0:
            return
        for j in range(3):
            v = out.body_accel[j][r]
            self._body2[j] += np.einsum("kj,kj->j", v, v)
        for i in range(4):
            acc = out.corner_accel[i][r]
            load = out.wheel_load[i][r]
            travel = out.spring_travel[i][r]
            dyn = load - self._static[i]
            self._acc2[i] += np.einsum("kj,kj->j", acc, acc)
            self._dyn[i] += dyn.sum(axis=0)
            self._dyn2[i] += np.einsum("kj,kj->j", dyn, dyn)
            np.minimum(self._load_min[i], load.min(axis=0), out=self._load_min[i])
            self._lift[i] += (load <= 0.0).sum(axis=0)
            self._travel2[i] += np.einsum("kj,kj->j", travel, travel)
            np.maximum(self._travel_max[i], travel.max(axis=0), out=self._travel_max[i])
            np.minimum(self._travel_min[i], travel.min(axis=0), out=self._travel_min[i])
        self._hard += (current_a[r] < HARD_SHARE_THRESHOLD_A).sum(axis=0)
        self.count += kept

    def result(self) -> list[FullCarMetrics]:
        """The figures per car."""
        n = self.count
        if n == 0:
            raise ConfigError("no plant step after the settle time")
        mean_dyn = self._dyn / n
        std = np.sqrt(np.maximum(self._dyn2 / n - mean_dyn * mean_dyn, 0.0))
        columns = {
            "body_accel_rms_mps2": np.sqrt(self._acc2 / n),
            "wheel_load_std_n": std,
            "wheel_load_std_rel": std / self._static,
            "wheel_load_min_n": self._load_min,
            "liftoff_share": self._lift / n,
            "spring_travel_rms_m": np.sqrt(self._travel2 / n),
            "spring_travel_peak_m": np.maximum(self._travel_max, -self._travel_min),
            "hard_share": self._hard / n,
        }
        body = {key: np.sqrt(self._body2[j] / n) for j, key in enumerate(BODY_KEYS[:3])}
        if self._weighting is not None:
            columns[WK_KEY] = np.sqrt(self._wk2[1:] / n)
            body["heave_wk_rms_mps2"] = np.sqrt(self._wk2[0] / n)
        results = []
        for b in range(self._acc2.shape[1]):
            corners = [{k: float(v[i, b]) for k, v in columns.items()} for i in range(4)]
            results.append(FullCarMetrics(corners, {k: float(v[b]) for k, v in body.items()}))
        return results


def metrics_table(metrics: FullCarMetrics) -> str:
    """The two tables as text: a row per corner, then the body."""
    keys = [k for k in CORNER_KEYS if k in metrics.corners[0]]
    lines = ["corner " + " ".join(f"{k:>22}" for k in keys)]
    for name, m in zip(CORNERS, metrics.corners, strict=True):
        lines.append(f"{name:<6} " + " ".join(f"{m[k]:>22.6g}" for k in keys))
    lines.append("body   " + "  ".join(f"{k} {v:.6g}" for k, v in metrics.body.items()))
    return "\n".join(lines)
