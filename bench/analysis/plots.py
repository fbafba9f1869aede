"""Plots of runs (PNG, matplotlib's Agg backend): the paper's Fig. 3 and Fig. 4 (body
acceleration and wheel load over the last seconds, one curve per strategy), for SIL results
and reports alike; and for reports the PSD of body acceleration per segment and the damper
current and DamperState over time."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bench.analysis.runs import UNKNOWN, FloatArray, RunSeries, gaps
from bench.analysis.segments import Segment
from bench.contract.signals import DamperState

FIGSIZE_IN = (9, 4.5)
DPI = 110
PAPER_FIGURES = (
    ("fig3_body_accel.png", "body_accel_mps2", "body acceleration [m/s²]",
     "Body acceleration (cf. paper Fig. 3)"),
    ("fig4_wheel_load.png", "wheel_load_n", "wheel load [N]", "Wheel load (cf. paper Fig. 4)"),
)  # fmt: skip
"""(file name, Trace field, y label, title) of the paper's Fig. 3 and Fig. 4."""
WINDOW_PERIODS = 4.0
"""Fig. 3/4 show this many periods of the dominant road response (at most MAX_WINDOW_S, at
least MIN_WINDOW_S): at 14 Hz a fixed 2 s drew 28 cycles, a solid band."""
MAX_WINDOW_S = 2.0
MIN_WINDOW_S = 0.25
PSD_DECADES = 6.0
"""The PSD's y axis spans this many decades below its highest value (the Welch estimate of a
quiet band went down to 1e-15 and flattened the curves of interest)."""


@dataclass(frozen=True)
class Trace:
    """One curve of Fig. 3/4: its label, time (s) and the two signals at those times."""

    label: str
    time_s: FloatArray
    body_accel_mps2: FloatArray
    wheel_load_n: FloatArray


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def dominant_frequency_hz(y: FloatArray, sample_rate_hz: float) -> float | None:
    """The frequency of the highest peak of y's spectrum above 0.3 Hz (None: too short)."""
    x = np.asarray(y, dtype=np.float64)
    x = x[np.isfinite(x)]
    if x.size < 16 or sample_rate_hz <= 0:
        return None
    spectrum = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size)))
    freqs = np.fft.rfftfreq(x.size, 1.0 / sample_rate_hz)
    band = freqs > 0.3
    if not np.any(band) or not np.any(spectrum[band] > 0):
        return None
    return float(freqs[band][np.argmax(spectrum[band])])


def window_s(y: FloatArray, sample_rate_hz: float, longest_s: float = MAX_WINDOW_S) -> float:
    """How much of a signal Fig. 3/4 show: WINDOW_PERIODS periods of its dominant frequency,
    within MIN_WINDOW_S .. longest_s (longest_s when no frequency stands out)."""
    f = dominant_frequency_hz(y, sample_rate_hz)
    if f is None:
        return longest_s
    return float(min(longest_s, max(MIN_WINDOW_S, WINDOW_PERIODS / f)))


def broken_at_gaps(t: FloatArray, *ys: FloatArray) -> tuple[FloatArray, ...]:
    """t and ys with a NaN after every gap (a step over 1.5 times the median step), so a line
    plot leaves the gap empty instead of bridging it with a straight line."""
    t = np.asarray(t, dtype=np.float64)
    if t.size < 3:
        return (t, *ys)
    dt = np.diff(t)
    cut = np.flatnonzero(dt > 1.5 * np.median(dt)) + 1
    if cut.size == 0:
        return (t, *ys)
    return tuple(np.insert(np.asarray(a, dtype=np.float64), cut, np.nan) for a in (t, *ys))


def paper_figures(
    traces: Sequence[Trace], out_dir: Path, *, xlabel: str, title_suffix: str = ""
) -> list[Path]:
    """fig3_body_accel.png and fig4_wheel_load.png in out_dir: one row per trace on shared
    axes (curves of several strategies drawn over one another hid each other), each labelled;
    gaps in a trace are left empty."""
    plt = _pyplot()
    paths = []
    rows = max(1, len(traces))
    for name, attr, ylabel, title in PAPER_FIGURES:
        height = FIGSIZE_IN[1] if rows == 1 else 1.2 + 1.5 * rows
        fig, axes = plt.subplots(
            rows, 1, figsize=(FIGSIZE_IN[0], height), dpi=DPI, sharex=True, sharey=True,
            squeeze=False,
        )  # fmt: skip
        for i, (ax, trace) in enumerate(zip(axes[:, 0], traces, strict=False)):
            t, y = broken_at_gaps(trace.time_s, getattr(trace, attr))
            ax.plot(t, y, label=trace.label, linewidth=1.1, color=f"C{i}")
            ax.grid(True, alpha=0.3)
            ax.legend(loc="upper right", fontsize=8)
        for ax in axes[:, 0]:
            ax.set_ylabel(ylabel, fontsize=10 if rows == 1 else 7)
        axes[-1, 0].set_xlabel(xlabel)
        axes[0, 0].set_title(title + title_suffix)
        paths.append(_save(fig, out_dir / name))
    return paths


def report_plots(
    runs: Sequence[RunSeries], segs: Sequence[Segment], out_dir: Path, settle_s: float
) -> list[Path]:
    """The plots of a report: Fig. 3/4 over the last 2 s of each segment, the PSD of body
    acceleration per segment, damper current and DamperState per run."""
    by_run = {r.label: r for r in runs}
    multi_run = len(runs) > 1

    def seg_label(s: Segment) -> str:
        where = f"{s.start_s:.1f}-{s.end_s:.1f} s"
        return f"{s.strategy} ({s.run}, {where})" if multi_run else f"{s.strategy} ({where})"

    windows = []
    for s in segs:
        run = by_run[s.run]
        keep = (run.time_s >= s.eval_start_s) & (run.time_s < s.end_s)
        windows.append(window_s(run.wheel_load_n[keep], run.sample_rate_hz))
    window = min(windows, default=MAX_WINDOW_S)
    traces = []
    for s in segs:
        run = by_run[s.run]
        shown = min(window, s.end_s - s.eval_start_s)
        keep = (run.time_s >= s.end_s - shown) & (run.time_s < s.end_s)
        t = run.time_s[keep]
        if t.size:
            traces.append(
                Trace(seg_label(s), t - t[0], run.body_accel_mps2[keep], run.wheel_load_n[keep])
            )
    paths = paper_figures(
        traces, out_dir, xlabel=f"time in the last {window:.3g} s of each segment [s]"
    )
    paths.append(_psd(by_run, segs, seg_label, out_dir))
    paths.append(_damper_states(runs, segs, out_dir, settle_s))
    return paths


def _psd(by_run: dict[str, RunSeries], segs: Sequence[Segment], label: Any, out_dir: Path) -> Path:
    from scipy.signal import welch

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=FIGSIZE_IN, dpi=DPI)
    top = 0.0
    for s in segs:
        run = by_run[s.run]
        keep = (run.time_s >= s.eval_start_s) & (run.time_s < s.end_s)
        x = run.body_accel_mps2[keep]
        if x.size < 16:
            continue
        nper = int(min(x.size, 4 * run.sample_rate_hz))
        f, pxx = welch(x, fs=run.sample_rate_hz, nperseg=nper)
        band = (f > 0) & (f <= 50) & (pxx > 0)
        ax.loglog(f[band], pxx[band], label=label(s), linewidth=1.1)
        if np.any(band):
            top = max(top, float(pxx[band].max()))
    if top > 0:
        ax.set_ylim(top * 10.0**-PSD_DECADES, top * 3.0)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("PSD of body acceleration [(m/s²)²/Hz]")
    ax.set_title("Body acceleration PSD (Welch, 0.25 Hz resolution)")
    ax.grid(True, which="both", alpha=0.3)
    if segs:
        ax.legend(loc="lower left", fontsize=8)
    return _save(fig, out_dir / "psd_body_accel.png")


def _damper_states(
    runs: Sequence[RunSeries], segs: Sequence[Segment], out_dir: Path, settle_s: float
) -> Path:
    plt = _pyplot()
    from matplotlib.patches import Patch

    fig, axes = plt.subplots(
        len(runs), 1, figsize=(9, 2.2 + 1.6 * len(runs)), dpi=DPI, sharex=True, squeeze=False
    )
    names = [state.name for state in DamperState]
    for ax, run in zip(axes[:, 0], runs, strict=True):
        t, current, state = broken_at_gaps(
            run.time_s, run.current_a, run.damper_state.astype(np.float64)
        )
        handles = ax.plot(t, current, color="0.3", linewidth=0.6, label="damper current [A]")
        ax.set_ylabel("current [A]")
        if np.any(run.damper_state != UNKNOWN):
            ax2 = ax.twinx()
            shown = np.where(state == UNKNOWN, np.nan, state)
            handles += ax2.plot(t, shown, color="tab:red", linewidth=0.6, alpha=0.7,
                                label="DamperState (right axis)")  # fmt: skip
            ax2.set_yticks(range(len(names)), names, fontsize=7)
            ax2.set_ylim(-0.5, 3.5)
        found = gaps(run)
        for gap in found:
            ax.axvspan(gap.start_s, gap.start_s + gap.length_s, color="tab:orange", alpha=0.35)
        if found:
            handles.append(Patch(color="tab:orange", alpha=0.35, label="gap in the recording"))
        ax.legend(handles=handles, loc="upper right", fontsize=7)
        for s in (s for s in segs if s.run == run.label):
            ax.axvspan(s.start_s, s.end_s, alpha=0.08 * (1 + s.index % 2), color="tab:blue")
            ax.text(s.start_s, 1.65, s.strategy, fontsize=7, va="bottom")
        ax.axvline(settle_s, color="k", linestyle=":", linewidth=0.8)
        ax.set_ylim(-0.1, 1.9)
        ax.set_title(run.label, fontsize=9)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("Damper current and DamperState over time")
    return _save(fig, out_dir / "damper_state.png")
