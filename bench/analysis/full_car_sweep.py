"""Stepped-sine frequency response of the full car's closed loop: heave, pitch and roll
transmissibility per strategy (`bench sweep --vehicle full`).

As the quarter car's sweep (:mod:`bench.analysis.sweep`): each frequency is one sine dwell,
``settle_s`` of transient and a window of whole periods, run as one car of the full car's
batch SIL (:func:`bench.sim.full_car_batch.run_full_car_sil_batch`); the gains are RMS over RMS
in the window. What is new is the input: a *modal* road, the four wheels driven as a shaker rig
(no wheelbase delay) by one body coordinate's pattern (rt_plant.full_car: z_i = G_i . q,
G_i = [1, -x_i, y_i]):

* ``heave``: q_0 = [A, 0, 0], every wheel up by A (m);
* ``pitch``: q_0 = [0, Theta, 0], Theta = A / (L / 2) rad (wheelbase L): wheel i by -x_i Theta,
  the front down when the rear goes up (A at each axle when the CG is centred);
* ``roll``: q_0 = [0, 0, Phi], Phi = A / (T / 2) rad (mean track T): wheel i by y_i Phi.

A negative wheel amplitude is the same sine with phase pi. Road amplitude A (m) constant, or
from a constant road-velocity amplitude V (m/s), A = V / (2 pi f).

Gains per mode (in the window):

* ``body_gain``: RMS of the mode's body acceleration at the CG over the RMS of its road input:
  (m/s^2)/m for heave, (rad/s^2)/rad for pitch and roll;
* ``transmissibility``: body_gain / w^2, dimensionless (for the linear passive car the
  amplitude ratio of body to road displacement in that coordinate);
* ``wheel_load_gain``: the four corners' mean of RMS dynamic wheel load over the RMS of that
  wheel's road, N/m; ``wheel_load_per_velocity``: the same per m/s of road velocity.

Resonances (:meth:`FullCarSweepResult.peaks`): the body peak of a mode is the maximum of its
transmissibility up to ``BODY_BAND_MAX_HZ`` (the default car's body modes, passive soft, linear
model: 1.26, 1.39 and 1.75 Hz); wheel hop is the highest local maximum of the wheel load per
road velocity above ``BAND_SPLIT_HZ``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from bench.analysis.sweep import (
    BAND_SPLIT_HZ,
    DwellExcitation,
    _refine,
    check_choices,
    chunk_bounds,
    run_chunks,
)
from bench.contract.errors import ConfigError
from bench.sim.full_car_config import FullCarSilConfig
from bench.sim.full_car_metrics import FullCarMetrics
from controller.full_car import FULL_CAR_STRATEGIES
from rt_plant.full_car import FullCarParams
from rt_plant.road_sines import SineRoad
from rt_plant.road_wheels import WheelRoads

FloatArray = npt.NDArray[np.float64]

MODES = ("heave", "pitch", "roll")
MODE_UNITS = {"heave": ("m", "(m/s²)/m"), "pitch": ("rad", "(rad/s²)/rad"),
              "roll": ("rad", "(rad/s²)/rad")}  # fmt: skip
"""Per mode: the unit of its road input and of its body gain."""
BODY_KEY = {"heave": "heave_rms_mps2", "pitch": "pitch_rms_radps2", "roll": "roll_rms_radps2"}
BODY_BAND_MAX_HZ = 3.0
"""Upper end of the body band: above the roll mode (1.75 Hz passive soft; the hard damper's
overdamped roots reach 3.2 Hz), well below wheel hop (about 14 Hz)."""
DEFAULT_STRATEGIES = ("passive_soft", "passive_hard", "skyhook", "skyhook_modal", "minimax")


def modal_input_m(params: FullCarParams, mode: str, amplitude_m: float) -> float:
    """The amplitude of the mode's road coordinate (m or rad) for a road amplitude A (m)."""
    if mode == "heave":
        return amplitude_m
    if mode == "pitch":
        return amplitude_m / (params.wheelbase_m / 2.0)
    if mode == "roll":
        track = (params.track_front_m + params.track_rear_m) / 2.0
        return amplitude_m / (track / 2.0)
    raise ConfigError(f"unknown sweep mode {mode!r}; choose from {', '.join(MODES)}")


def wheel_amplitudes_m(params: FullCarParams, mode: str, amplitude_m: float) -> FloatArray:
    """Signed road amplitude (m) of each wheel, FL FR RL RR: G_i . q_0."""
    column = MODES.index(mode)
    return params.geometry_rows()[:, column] * modal_input_m(params, mode, amplitude_m)


def modal_roads(params: FullCarParams, mode: str, amplitude_m: float, freq_hz: float) -> WheelRoads:
    """The four wheels' sines of one dwell (a shaker rig: no delay between the axles)."""
    roads = tuple(
        SineRoad(abs(float(a)), freq_hz, phase_rad=0.0 if a >= 0 else math.pi)
        for a in wheel_amplitudes_m(params, mode, amplitude_m)
    )
    return WheelRoads(roads)  # type: ignore[arg-type]


@dataclass(frozen=True)
class FullCarSweepSpec(DwellExcitation):
    """What to sweep on the full car: strategies, body modes, the dwells (DwellExcitation) and
    the car."""

    strategies: tuple[str, ...] = ("passive_soft", "skyhook")
    modes: tuple[str, ...] = MODES
    vehicle: FullCarParams = field(default_factory=FullCarParams)

    def __post_init__(self) -> None:
        check_choices("strategy", self.strategies, FULL_CAR_STRATEGIES)
        check_choices("sweep mode", self.modes, MODES)
        self.check_dwells()

    def config(self) -> FullCarSilConfig:
        """The FullCarSilConfig every dwell shares."""
        return FullCarSilConfig(**self.dwell_settings(), vehicle=self.vehicle)


@dataclass
class FullCarSweepResult:
    """Metrics per (mode, strategy) over frequency (lists aligned with frequencies_hz)."""

    spec: FullCarSweepSpec
    frequencies_hz: FloatArray
    metrics: dict[tuple[str, str], list[FullCarMetrics]]

    def _omega(self) -> FloatArray:
        return 2.0 * math.pi * self.frequencies_hz

    def input_rms(self, mode: str) -> FloatArray:
        """RMS of the mode's road coordinate per dwell (m or rad)."""
        p = self.spec.vehicle
        a = [modal_input_m(p, mode, self.spec.amplitude_at(f)) for f in self.frequencies_hz]
        return np.array(a) / math.sqrt(2.0)

    def body_gain(self, mode: str, strategy: str) -> FloatArray:
        """RMS body acceleration of the mode over the RMS of its road input."""
        rms = [m.body[BODY_KEY[mode]] for m in self.metrics[(mode, strategy)]]
        return np.array(rms) / self.input_rms(mode)

    def transmissibility(self, mode: str, strategy: str) -> FloatArray:
        """body_gain / w^2: dimensionless."""
        return self.body_gain(mode, strategy) / self._omega() ** 2

    def wheel_load_gain(self, mode: str, strategy: str) -> FloatArray:
        """Mean over the corners of RMS dynamic wheel load per RMS of the wheel's road, N/m."""
        p = self.spec.vehicle
        out = []
        for f, m in zip(self.frequencies_hz, self.metrics[(mode, strategy)], strict=True):
            wheel_rms = np.abs(wheel_amplitudes_m(p, mode, self.spec.amplitude_at(f))) / math.sqrt(
                2
            )
            stds = np.array([c["wheel_load_std_n"] for c in m.corners])
            out.append(float(np.mean(stds / wheel_rms)))
        return np.array(out)

    def wheel_load_per_velocity(self, mode: str, strategy: str) -> FloatArray:
        """wheel_load_gain per m/s of road velocity, N/(m/s)."""
        return self.wheel_load_gain(mode, strategy) / self._omega()

    def corner_max(self, mode: str, strategy: str, key: str) -> FloatArray:
        """The largest of the four corners' figure ``key`` per dwell (e.g. liftoff_share)."""
        return np.array([max(c[key] for c in m.corners) for m in self.metrics[(mode, strategy)]])

    def peaks(self, mode: str, strategy: str) -> dict[str, float]:
        """The mode's body resonance (the maximum of its transmissibility up to
        BODY_BAND_MAX_HZ: frequency, transmissibility and body gain there; body_is_peak 0 where
        it lies on the band edge) and the wheel hop (Hz, N/(m/s)); NaN where there is no local
        maximum. Peak frequencies refined as the quarter car's."""
        from scipy.signal import find_peaks

        f = self.frequencies_hz
        out: dict[str, float] = {}
        body = self.transmissibility(mode, strategy)
        idx = np.flatnonzero(f <= BODY_BAND_MAX_HZ)
        if not idx.size:
            out.update(body_hz=math.nan, body_transmissibility=math.nan, body_is_peak=0.0)
        else:
            best = int(idx[np.argmax(body[idx])])
            interior = 0 < best < idx[-1]
            hz, peak = _refine(f, body, best) if interior else (float(f[best]), float(body[best]))
            out.update(body_hz=hz, body_transmissibility=peak, body_is_peak=float(interior))
        out["body_gain"] = out["body_transmissibility"] * (2.0 * math.pi * out["body_hz"]) ** 2
        curve = self.wheel_load_per_velocity(mode, strategy)
        idx = np.flatnonzero(f > BAND_SPLIT_HZ)
        found = find_peaks(curve[idx])[0] if idx.size >= 3 else np.array([], dtype=int)
        if found.size:
            top = int(idx[found[np.argmax(curve[idx][found])]])
            out["wheel_hop_hz"], out["wheel_hop_gain"] = _refine(f, curve, top)
        else:
            out["wheel_hop_hz"], out["wheel_hop_gain"] = math.nan, math.nan
        return out


# --------------------------------------------------------------------------- running


def _run_task(config: FullCarSilConfig, dwells: Sequence[Any]) -> list[FullCarMetrics]:
    """One chunk of dwells (strategy, mode, amplitude m, frequency Hz) through the batch SIL
    (runs in a worker)."""
    from bench.sim.full_car_batch import FullCarScenario, run_full_car_sil_batch

    cars = [
        FullCarScenario(strategy, modal_roads(config.vehicle, mode, amp, freq))
        for strategy, mode, amp, freq in dwells
    ]
    return run_full_car_sil_batch(config, cars).metrics


def run_full_car_sweep(
    spec: FullCarSweepSpec,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    tasks: int | None = None,
    progress: bool | None = None,
    on_done: Callable[[int, int], None] | None = None,
) -> FullCarSweepResult:
    """Run the sweep (arguments as :func:`bench.analysis.sweep.run_sweep`'s)."""
    n_workers = workers or os.cpu_count() or 1
    freqs = spec.frequencies_hz
    keys = [(m, s, i) for m in spec.modes for s in spec.strategies for i in range(len(freqs))]
    ranges = chunk_bounds(len(keys), tasks or max(2 * n_workers, 1))
    chunks = [
        [(s, m, spec.amplitude_at(freqs[i]), freqs[i]) for m, s, i in keys[a:b]] for a, b in ranges
    ]
    results = run_chunks(
        _run_task, spec.config(), chunks, scheduler=scheduler, workers=n_workers,
        progress=progress, on_done=on_done,
    )  # fmt: skip
    metrics: dict[tuple[str, str], list[FullCarMetrics]] = {
        (m, s): [] for m in spec.modes for s in spec.strategies
    }
    for (a, b), got in zip(ranges, results, strict=True):
        for (m, s, _), one in zip(keys[a:b], got, strict=True):
            metrics[(m, s)].append(one)
    return FullCarSweepResult(spec, np.array(freqs), metrics)


# --------------------------------------------------------------------------- output


def format_full_car_peaks(result: FullCarSweepResult) -> str:
    """One line per mode and strategy: body resonance (Hz, gain, transmissibility) and wheel
    hop (Hz, N/(m/s)); 80 columns."""
    lines = [
        f"{'mode':<7}{'strategy':<15}{'body peak Hz':>13}{'gain':>10}{'T':>7}"
        f"{'wheel hop Hz':>14}{'N/(m/s)':>10}"
    ]
    for mode in result.spec.modes:
        for s in result.spec.strategies:
            p = result.peaks(mode, s)
            lines.append(
                f"{mode:<7}{s:<15}{p['body_hz']:>12.3f}{' ' if p['body_is_peak'] else '*'}"
                f"{p['body_gain']:>10.1f}{p['body_transmissibility']:>7.2f}"
                f"{p['wheel_hop_hz']:>14.3f}{p['wheel_hop_gain']:>10.0f}"
            )
    return "\n".join(lines)


def write_full_car_sweep(
    result: FullCarSweepResult, out_dir: Path, plots: bool = True
) -> list[Path]:
    """sweep.csv (every dwell), sweep.json (spec and peaks) and transmissibility.png."""
    import csv
    import json

    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create output folder {out_dir}: {exc.strerror}") from None
    files = []
    spec = result.spec
    try:
        path = out_dir / "sweep.csv"
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["mode", "strategy", "frequency_hz", "road_amplitude_m", "input_amplitude",
                        "body_gain", "transmissibility", "wheel_load_gain_n_per_m",
                        "wheel_load_n_per_mps", "liftoff_share_max", "hard_share_max"])  # fmt: skip
            for mode in spec.modes:
                for s in spec.strategies:
                    rows = zip(
                        result.frequencies_hz, result.input_rms(mode) * math.sqrt(2),
                        result.body_gain(mode, s), result.transmissibility(mode, s),
                        result.wheel_load_gain(mode, s), result.wheel_load_per_velocity(mode, s),
                        result.corner_max(mode, s, "liftoff_share"),
                        result.corner_max(mode, s, "hard_share"), strict=True,
                    )  # fmt: skip
                    for f, q0, g, t, fz, fv, lift, hard in rows:
                        w.writerow([mode, s, f"{f:.6g}", f"{spec.amplitude_at(f):.6g}",
                                    f"{q0:.6g}", f"{g:.6g}", f"{t:.6g}", f"{fz:.6g}",
                                    f"{fv:.6g}", f"{lift:.4g}", f"{hard:.4g}"])  # fmt: skip
        files.append(path)
        path = out_dir / "sweep.json"
        summary = {
            "vehicle": "full",
            "spec": {
                "strategies": list(spec.strategies), "modes": list(spec.modes),
                "frequencies_hz": list(spec.frequencies_hz), "amplitude_m": spec.amplitude_m,
                "velocity_mps": spec.velocity_mps, "settle_s": spec.settle_s,
                "window_s": spec.window_s, "sensors": spec.sensors, "seed": spec.seed,
                "ideal_state": spec.ideal_state,
            },
            "excitation": spec.mode,
            "units": {m: {"input": MODE_UNITS[m][0], "body_gain": MODE_UNITS[m][1]}
                      for m in spec.modes},
            "peaks": {m: {s: result.peaks(m, s) for s in spec.strategies} for m in spec.modes},
        }  # fmt: skip
        path.write_text(json.dumps(summary, indent=2) + "\n")
        files.append(path)
        if plots:
            files.append(_plot(result, out_dir / "transmissibility.png"))
    except OSError as exc:
        raise ConfigError(f"cannot write the sweep to {out_dir}: {exc.strerror}") from None
    return files


def _plot(result: FullCarSweepResult, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = result.frequencies_hz
    modes = result.spec.modes
    fig, axes = plt.subplots(len(modes), 2, figsize=(12, 3.4 * len(modes)), dpi=100,
                             sharex=True, squeeze=False)  # fmt: skip
    for row, mode in enumerate(modes):
        left, right = axes[row]
        for s in result.spec.strategies:
            (line,) = left.loglog(f, result.transmissibility(mode, s), marker=".", label=s, lw=1.2)
            right.loglog(f, result.wheel_load_per_velocity(mode, s), marker=".", label=s, lw=1.2,
                         color=line.get_color())  # fmt: skip
            p = result.peaks(mode, s)
            if p["body_is_peak"]:
                left.plot(p["body_hz"], p["body_transmissibility"], "o", mfc="none",
                          color=line.get_color())  # fmt: skip
        left.set_ylabel(f"{mode}: body / road\n(transmissibility)")
        right.set_ylabel(f"{mode}: dynamic wheel load\nper road velocity [N/(m/s)]")
        for ax in (left, right):
            ax.grid(True, which="both", alpha=0.3)
            ax.axvline(BAND_SPLIT_HZ, color="0.6", linestyle=":", linewidth=0.8)
    axes[0][0].legend(loc="lower left", fontsize=8)
    fig.suptitle(
        f"Full car: heave, pitch and roll transmissibility, {result.spec.mode} at the wheels"
    )
    for ax in axes[-1]:
        ax.set_xlabel("frequency [Hz]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
