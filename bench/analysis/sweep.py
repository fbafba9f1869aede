"""Stepped-sine frequency response of the closed loop: transmissibility per strategy.

Each frequency is one sine dwell, run as its own scenario of the vectorized batch SIL
(:func:`bench.sim.batch.run_sil_batch`: the lockstep of ``bench sil`` for many scenarios at
once): ``settle_s`` of transient, then a measurement window of ``window_s``. Frequencies are
rounded to whole multiples of 1 / window_s, so the window holds whole periods and the RMS of
the road is exactly A / sqrt(2). Road: constant amplitude A (m), or constant road-velocity
amplitude V (m/s), A = V / (2 pi f).

Gains (RMS of the output over RMS of the input in the window, as the domain notes define
the frequency response of switching laws):

* ``body_accel_gain``: RMS body acceleration per metre of road, (m/s^2)/m;
* ``wheel_load_gain``: RMS dynamic wheel load per metre of road, N/m;
* ``wheel_load_per_velocity``: RMS dynamic wheel load per m/s of road velocity, N/(m/s).

Resonances (:meth:`SweepResult.peaks`): the body peak is the maximum of the body acceleration
gain up to ``BODY_BAND_MAX_HZ`` (a resonance when it is not on the band edge); wheel hop is the
highest local maximum of the dynamic wheel load per road velocity above ``BAND_SPLIT_HZ``.
Per metre of road the dynamic wheel load F = (c_W + j w k_W)(z_0 - z_W) carries the tire's
stiffness-plus-damping factor, which pushes its peak above the wheel's natural frequency
(16.2 Hz for passive soft in the linear model, against 14.4 Hz) and makes it rise again at
high frequency; per unit road velocity (the input whose spectrum is flat on an ISO 8608 road,
waviness 2) the peak sits at 14.2 Hz. Both gains are reported and plotted.

Tasks are chunks of (strategy, frequency) scenarios; they run on local worker processes
(concurrent.futures) or on a Dask distributed cluster (``scheduler``). A scenario's metrics do
not depend on the chunk it ran in, so both give the same numbers.
"""

from __future__ import annotations

import itertools
import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from bench.contract.errors import ConfigError
from bench.sim.config import SilConfig
from controller.strategies import STRATEGY_NAMES

FloatArray = npt.NDArray[np.float64]

BAND_SPLIT_HZ = 4.0
"""Between the body mode (about 1.3 Hz) and wheel hop (about 14 Hz): wheel hop is looked for
above it."""

BODY_BAND_MAX_HZ = 2.0
"""Upper end of the body band (about 1.5 x the body resonance): the body peak is the maximum
of the body acceleration gain up to here."""


def sweep_frequencies(
    lo_hz: float = 0.5, hi_hz: float = 25.0, count: int = 40, window_s: float = 8.0
) -> tuple[float, ...]:
    """``count`` log-spaced frequencies (Hz) from lo_hz to hi_hz, each rounded to a whole
    number of periods in window_s (at least one), duplicates removed."""
    if not (0 < lo_hz <= hi_hz and math.isfinite(hi_hz)):
        raise ConfigError(f"frequency range must be 0 < lo <= hi, got {lo_hz}..{hi_hz}")
    if count < 1:
        raise ConfigError(f"need at least one frequency, got {count}")
    if not window_s > 0:
        raise ConfigError(f"window must be > 0 s, got {window_s}")
    out: list[float] = []
    for f in np.geomspace(lo_hz, hi_hz, count):
        snapped = max(1, round(f * window_s)) / window_s
        if snapped not in out:
            out.append(snapped)
    return tuple(out)


def check_choices(what: str, given: tuple[str, ...], allowed: Sequence[str]) -> None:
    """ConfigError (one line) unless ``given`` is a non-empty selection from ``allowed``."""
    unknown = [s for s in given if s not in allowed]
    if not given or unknown:
        raise ConfigError(
            f"unknown {what} {', '.join(unknown) or '(none given)'}; "
            f"choose from {', '.join(allowed)}"
        )


@dataclass(frozen=True, kw_only=True)
class DwellExcitation:
    """What both vehicles' sweep specs share: the road of each dwell (a constant amplitude,
    or a constant road velocity), its timing and the sensors, their checks, and one line
    naming them. Amplitudes in m, velocities in m/s, times in s."""

    frequencies_hz: tuple[float, ...] = field(default_factory=sweep_frequencies)
    amplitude_m: float = 0.01
    velocity_mps: float | None = None
    settle_s: float = 3.0
    window_s: float = 8.0
    sensors: str = "realistic"
    seed: int = 1
    ideal_state: bool = False

    def check_dwells(self) -> None:
        """ConfigError for a frequency, amplitude, velocity or time out of range."""
        if not self.frequencies_hz or min(self.frequencies_hz) <= 0:
            raise ConfigError("sweep frequencies must be > 0 Hz")
        if self.velocity_mps is None and not self.amplitude_m > 0:
            raise ConfigError(f"amplitude must be > 0 m, got {self.amplitude_m}")
        if self.velocity_mps is not None and not self.velocity_mps > 0:
            raise ConfigError(f"road velocity must be > 0 m/s, got {self.velocity_mps}")
        if not (self.settle_s >= 0 and self.window_s > 0):
            raise ConfigError("settle must be >= 0 s and the window > 0 s")

    def dwell_settings(self) -> dict[str, Any]:
        """The SIL settings every dwell shares (SilConfig's and FullCarSilConfig's names)."""
        return {
            "duration_s": self.settle_s + self.window_s,
            "settle_s": self.settle_s,
            "sensors": self.sensors,
            "seed": self.seed,
            "ideal_state": self.ideal_state,
        }

    def amplitude_at(self, f_hz: float) -> float:
        """Road amplitude (m) of the dwell at f_hz."""
        if self.velocity_mps is not None:
            return self.velocity_mps / (2.0 * math.pi * f_hz)
        return self.amplitude_m

    @property
    def mode(self) -> str:
        """One line naming the excitation."""
        if self.velocity_mps is not None:
            return f"constant road velocity {self.velocity_mps:g} m/s"
        return f"constant amplitude {self.amplitude_m * 1e3:g} mm"


@dataclass(frozen=True)
class SweepSpec(DwellExcitation):
    """What to sweep on the quarter car: the strategies, and the dwells (DwellExcitation)."""

    strategies: tuple[str, ...] = ("passive_soft", "skyhook")

    def __post_init__(self) -> None:
        check_choices("strategy", self.strategies, STRATEGY_NAMES)
        self.check_dwells()

    def config(self) -> SilConfig:
        """The SilConfig every dwell shares."""
        return SilConfig(**self.dwell_settings())


@dataclass
class SweepResult:
    """Gains per strategy over frequency (arrays aligned with frequencies_hz)."""

    spec: SweepSpec
    frequencies_hz: FloatArray
    metrics: dict[str, list[dict[str, float]]]
    """strategy -> the bench.sim.metrics.compute_metrics dictionary of every dwell."""

    def _metric(self, strategy: str, key: str) -> FloatArray:
        return np.array([m[key] for m in self.metrics[strategy]])

    def _road_rms_m(self) -> FloatArray:
        return np.array([self.spec.amplitude_at(f) for f in self.frequencies_hz]) / math.sqrt(2)

    def body_accel_gain(self, strategy: str) -> FloatArray:
        """RMS body acceleration per RMS road height, (m/s^2)/m."""
        return self._metric(strategy, "body_accel_rms_mps2") / self._road_rms_m()

    def wheel_load_gain(self, strategy: str) -> FloatArray:
        """RMS dynamic wheel load per RMS road height, N/m."""
        return self._metric(strategy, "wheel_load_std_n") / self._road_rms_m()

    def wheel_load_per_velocity(self, strategy: str) -> FloatArray:
        """RMS dynamic wheel load per RMS road velocity, N/(m/s)."""
        return self.wheel_load_gain(strategy) / (2.0 * math.pi * self.frequencies_hz)

    def liftoff_share(self, strategy: str) -> FloatArray:
        """Share of the window with the tire lifted off, per dwell."""
        return self._metric(strategy, "liftoff_share")

    def peaks(self, strategy: str) -> dict[str, float]:
        """Body resonance and wheel hop of one strategy: frequency (Hz) and gain.

        body: the maximum of the body acceleration gain up to BODY_BAND_MAX_HZ
        (``body_is_peak`` 0 when it lies on the band edge: no resonant peak, as with skyhook);
        wheel_hop: the highest local maximum of the dynamic wheel load per road velocity above
        BAND_SPLIT_HZ; wheel_load_per_m: the same of the load per metre of road. Peak
        frequencies are refined by a parabola through the three points around the maximum
        on log-log axes. NaN where there is no local maximum.
        """
        from scipy.signal import find_peaks

        f = self.frequencies_hz
        out: dict[str, float] = {}
        body = self.body_accel_gain(strategy)
        idx = np.flatnonzero(f <= BODY_BAND_MAX_HZ)
        best = int(idx[np.argmax(body[idx])]) if idx.size else -1
        if best < 0:
            out.update(body_hz=math.nan, body_gain=math.nan, body_is_peak=0.0)
        else:
            interior = 0 < best < idx[-1]
            hz, gain = _refine(f, body, best) if interior else (float(f[best]), float(body[best]))
            out.update(body_hz=hz, body_gain=gain, body_is_peak=float(interior))
        for name, curve in (
            ("wheel_hop", self.wheel_load_per_velocity(strategy)),
            ("wheel_load_per_m", self.wheel_load_gain(strategy)),
        ):
            idx = np.flatnonzero(f > BAND_SPLIT_HZ)
            found = find_peaks(curve[idx])[0] if idx.size >= 3 else np.array([], dtype=int)
            if found.size:
                top = int(idx[found[np.argmax(curve[idx][found])]])
                out[f"{name}_hz"], out[f"{name}_gain"] = _refine(f, curve, top)
            else:
                out[f"{name}_hz"], out[f"{name}_gain"] = math.nan, math.nan
        return out


def _refine(f: FloatArray, gain: FloatArray, i: int) -> tuple[float, float]:
    """Vertex of the parabola through points i-1, i, i+1 in (ln f, ln gain)."""
    if not 0 < i < f.size - 1:
        return float(f[i]), float(gain[i])
    x = np.log(f[i - 1 : i + 2])
    y = np.log(gain[i - 1 : i + 2])
    a, b, c = np.polyfit(x, y, 2)
    if a >= 0:
        return float(f[i]), float(gain[i])
    xv = float(np.clip(-b / (2 * a), x[0], x[2]))
    return float(math.exp(xv)), float(math.exp(a * xv * xv + b * xv + c))


# --------------------------------------------------------------------------- running


def _run_task(config: SilConfig, scenarios: Sequence[Any]) -> list[dict[str, float]]:
    """One chunk of dwells through the batch SIL (runs in a worker)."""
    from bench.sim.batch import run_sil_batch

    return run_sil_batch(config, list(scenarios)).metrics


def _tasks(spec: SweepSpec, n_tasks: int) -> list[tuple[list[tuple[str, int]], list[Any]]]:
    """Chunks of (strategy, frequency index) keys and their BatchScenario objects."""
    from bench.sim.batch import BatchScenario

    keys = [(s, i) for s in spec.strategies for i in range(len(spec.frequencies_hz))]
    out = []
    for a, b in chunk_bounds(len(keys), n_tasks):
        chunk = keys[a:b]
        scenarios = [
            BatchScenario(
                strategy=s,
                road=f"sine:amp={spec.amplitude_at(spec.frequencies_hz[i])!r},"
                f"freq={spec.frequencies_hz[i]!r}",
            )
            for s, i in chunk
        ]
        out.append((chunk, scenarios))
    return out


def run_sweep(
    spec: SweepSpec,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    tasks: int | None = None,
    progress: bool | None = None,
    on_done: Callable[[int, int], None] | None = None,
) -> SweepResult:
    """Run the sweep; ``scheduler``: address of a Dask distributed scheduler (else local
    processes, ``workers`` of them, default the CPU count; 1 runs in this process).
    ``tasks``: number of chunks (default twice the workers). ``progress``: a tqdm bar on
    stderr (None: when stderr is a terminal)."""
    n_workers = workers or os.cpu_count() or 1
    chunks = _tasks(spec, tasks or max(2 * n_workers, 1))
    results = run_chunks(
        _run_task, spec.config(), [sc for _, sc in chunks], scheduler=scheduler,
        workers=n_workers, progress=progress, on_done=on_done,
    )  # fmt: skip
    per_strategy: dict[str, list[dict[str, float]]] = {
        s: [{}] * len(spec.frequencies_hz) for s in spec.strategies
    }
    for (keys, _), metrics in zip(chunks, results, strict=True):
        for (s, fi), m in zip(keys, metrics, strict=True):
            per_strategy[s][fi] = m
    return SweepResult(spec, np.array(spec.frequencies_hz), per_strategy)


def run_chunks(
    task: Callable[[Any, Sequence[Any]], list[Any]],
    config: Any,
    chunks: Sequence[Sequence[Any]],
    *,
    scheduler: str | None = None,
    workers: int = 1,
    progress: bool | None = None,
    on_done: Callable[[int, int], None] | None = None,
) -> list[list[Any]]:
    """``task(config, chunk)`` for every chunk, in chunk order: on a Dask distributed scheduler
    (its address), on ``workers`` local processes, or in this process (workers 1). ``task``
    must be a module-level function (it is pickled). ``progress``: a tqdm bar on stderr (None:
    when stderr is a terminal); ``on_done(done, total)`` after each chunk."""
    from tqdm import tqdm

    results: dict[int, list[Any]] = {}
    show = sys.stderr.isatty() if progress is None else progress
    bar = tqdm(total=len(chunks), desc="sweep", unit="task", disable=not show, file=sys.stderr)

    def done(i: int, out: list[Any]) -> None:
        results[i] = out
        bar.update(1)
        if on_done is not None:
            on_done(len(results), len(chunks))

    try:
        if scheduler is not None:
            try:
                from distributed import Client, as_completed
            except ImportError:
                raise ConfigError("--scheduler needs dask[distributed] installed") from None
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise ConfigError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
            try:
                futures = {
                    client.submit(task, config, chunk, pure=False): i
                    for i, chunk in enumerate(chunks)
                }
                for fut in as_completed(futures):
                    done(futures[fut], fut.result())
            finally:
                client.close()
        elif workers == 1:
            for i, chunk in enumerate(chunks):
                done(i, task(config, chunk))
        else:
            from concurrent.futures import ProcessPoolExecutor
            from concurrent.futures import as_completed as cf_completed

            with ProcessPoolExecutor(max_workers=workers) as pool:
                pending = {pool.submit(task, config, chunk): i for i, chunk in enumerate(chunks)}
                for fut in cf_completed(pending):
                    done(pending[fut], fut.result())
    finally:
        bar.close()
    return [results[i] for i in range(len(chunks))]


def chunk_bounds(n_items: int, n_tasks: int) -> list[tuple[int, int]]:
    """``n_tasks`` (at most n_items, at least 1) contiguous index ranges covering n_items."""
    n_tasks = max(1, min(n_tasks, n_items))
    bounds = np.linspace(0, n_items, n_tasks + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in itertools.pairwise(bounds)]


# --------------------------------------------------------------------------- output


def format_peaks(result: SweepResult) -> str:
    """One line per strategy: body resonance and wheel hop, frequency and gain."""
    lines = [
        f"{'strategy':<15}{'body peak Hz':>13}{'a_B gain (m/s2)/m':>18}"
        f"{'wheel hop Hz':>13}{'F_dyn N/(m/s)':>14}{'F_dyn/z0 peak Hz':>17}{'N/m':>9}"
    ]  # 99 columns
    for s in result.spec.strategies:
        p = result.peaks(s)
        lines.append(
            f"{s:<15}{p['body_hz']:>12.3f}{' ' if p['body_is_peak'] else '*'}"
            f"{p['body_gain']:>18.1f}{p['wheel_hop_hz']:>13.3f}"
            f"{p['wheel_hop_gain']:>14.0f}{p['wheel_load_per_m_hz']:>17.3f}"
            f"{p['wheel_load_per_m_gain']:>9.0f}"
        )
    return "\n".join(lines)


def write_sweep(result: SweepResult, out_dir: Path, plots: bool = True) -> list[Path]:
    """sweep.csv (every dwell), sweep.json (spec and peaks) and transmissibility.png."""
    import csv
    import json
    from dataclasses import asdict

    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create output folder {out_dir}: {exc.strerror}") from None
    files = []
    try:
        path = out_dir / "sweep.csv"
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["strategy", "frequency_hz", "road_amplitude_m", "body_accel_gain_per_m",
                        "wheel_load_gain_n_per_m", "wheel_load_n_per_mps", "liftoff_share",
                        "hard_share"])  # fmt: skip
            for s in result.spec.strategies:
                rows = zip(
                    result.frequencies_hz, result.body_accel_gain(s), result.wheel_load_gain(s),
                    result.wheel_load_per_velocity(s), result.liftoff_share(s),
                    [m["hard_share"] for m in result.metrics[s]], strict=True,
                )  # fmt: skip
                for f, a, fz, fv, lift, hard in rows:
                    w.writerow([s, f"{f:.6g}", f"{result.spec.amplitude_at(f):.6g}",
                                f"{a:.6g}", f"{fz:.6g}", f"{fv:.6g}", f"{lift:.4g}",
                                f"{hard:.4g}"])  # fmt: skip
        files.append(path)
        path = out_dir / "sweep.json"
        path.write_text(
            json.dumps(
                {
                    "spec": asdict(result.spec),
                    "mode": result.spec.mode,
                    "peaks": {s: result.peaks(s) for s in result.spec.strategies},
                },
                indent=2,
            )
            + "\n"
        )
        files.append(path)
        if plots:
            files.append(_plot(result, out_dir / "transmissibility.png"))
    except OSError as exc:
        raise ConfigError(f"cannot write the sweep to {out_dir}: {exc.strerror}") from None
    return files


def _plot(result: SweepResult, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = result.frequencies_hz
    fig, axes = plt.subplots(3, 1, figsize=(9, 10), dpi=110, sharex=True)
    panels = (
        ("body_accel_gain", "body acceleration / road\n[(m/s²)/m]", "body"),
        ("wheel_load_gain", "dynamic wheel load / road\n[N/m]", "wheel_load_per_m"),
        ("wheel_load_per_velocity", "dynamic wheel load / road velocity\n[N/(m/s)]", "wheel_hop"),
    )
    for ax, (method, ylabel, peak) in zip(axes, panels, strict=True):
        for s in result.spec.strategies:
            gain = getattr(result, method)(s)
            (line,) = ax.loglog(f, gain, marker=".", label=s, linewidth=1.2)
            p = result.peaks(s)
            if not math.isnan(p[f"{peak}_hz"]):
                ax.plot(p[f"{peak}_hz"], p[f"{peak}_gain"], "o", mfc="none", color=line.get_color())
                ax.annotate(f"{p[f'{peak}_hz']:.2f} Hz", (p[f"{peak}_hz"], p[f"{peak}_gain"]),
                            textcoords="offset points", xytext=(4, 6), fontsize=7,
                            color=line.get_color())  # fmt: skip
        ax.set_ylabel(ylabel)
        ax.grid(True, which="both", alpha=0.3)
        ax.axvline(BAND_SPLIT_HZ, color="0.6", linestyle=":", linewidth=0.8)
    axes[0].legend(loc="lower right", fontsize=8)
    axes[0].set_title(
        f"Stepped-sine transmissibility, {result.spec.mode}; body resonance and wheel hop marked"
    )
    axes[-1].set_xlabel("frequency [Hz]")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
