"""Strategy segments of a run and their metrics.

A segment is a stretch of constant strategy. Its metrics skip the first ``settle_s`` of the
run and the first ``switch_settle_s`` after a strategy change; they are those of
:func:`bench.sim.metrics.compute_metrics` plus the ISO 2631-1 Wk-weighted RMS body acceleration
(:mod:`bench.analysis.iso2631`, bilinear at the sample rate, filtered over the whole run) and the
fail-safe share (DamperState FAILSAFE).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from bench.analysis.iso2631 import wk_filter
from bench.analysis.runs import FAILSAFE, UNKNOWN, FloatArray, RunSeries
from bench.sim.metrics import HARD_SHARE_THRESHOLD_A, compute_metrics
from controller.full_car import FULL_CAR_STRATEGIES

METRIC_INFO: dict[str, tuple[str, str, float]] = {
    "body_accel_rms_mps2": ("a_B rms", "m/s²", 1.0),
    "body_accel_wk_rms_mps2": ("a_B Wk rms", "m/s²", 1.0),
    "wheel_load_std_n": ("F_z std", "N", 1.0),
    "wheel_load_std_rel": ("F_z std / static", "", 1.0),
    "wheel_load_min_n": ("F_z min", "N", 1.0),
    "liftoff_share": ("lift-off", "%", 100.0),
    "spring_travel_rms_m": ("travel rms", "mm", 1e3),
    "spring_travel_peak_m": ("travel peak", "mm", 1e3),
    "hard_share": ("hard", "%", 100.0),
    "failsafe_share": ("fail-safe", "%", 100.0),
}
"""Metric key -> (title, unit shown, factor to that unit)."""

METRIC_KEYS: tuple[str, ...] = tuple(METRIC_INFO)


@dataclass
class Segment:
    """A stretch of one strategy in a run and its figures."""

    run: str
    index: int
    strategy: str
    start_s: float
    end_s: float
    eval_start_s: float
    metrics: dict[str, float]
    timing: dict[str, float]
    source: str


def _metrics(run: RunSeries, mask: npt.NDArray[np.bool_], weighted: FloatArray) -> dict[str, float]:
    t = run.time_s[mask]
    current = run.current_a[mask]
    # Where no DAMPER_STATE was seen the current is unknown: it counts as not hard.
    current = np.where(np.isnan(current), np.inf, current)
    m = compute_metrics(
        t, run.body_accel_mps2[mask], run.wheel_load_n[mask], run.spring_travel_m[mask],
        current, run.static_load_n, -math.inf,
    )  # fmt: skip
    m["liftoff_share"] = float(np.mean(run.lifted_off[mask]))
    m["hard_share"] = float(np.mean(current < HARD_SHARE_THRESHOLD_A))
    m["body_accel_wk_rms_mps2"] = float(np.sqrt(np.mean(weighted[mask] ** 2)))
    states = run.damper_state[mask]
    m["failsafe_share"] = (
        float(np.mean(states == FAILSAFE)) if np.all(states != UNKNOWN) else math.nan
    )
    m["duration_s"] = float(t.size / run.sample_rate_hz)
    return {k: m[k] for k in (*METRIC_KEYS, "duration_s")}


def _timing(run: RunSeries, start_s: float, end_s: float) -> dict[str, float]:
    """Lateness, turnaround and overruns of the nodes from their status pages in a window."""
    out: dict[str, float] = {}
    for node, pages in run.status.items():
        inside = [v for t, v in pages if start_s <= t < end_s]
        p1 = [v for v in inside if int(v["Page"]) == 1]
        p3 = [v for v in inside if int(v["Page"]) == 3]
        p0 = [v for v in inside if int(v["Page"]) == 0]
        key = node.lower()
        if p1:
            out[f"{key}_lateness_max_us"] = max(v["LatenessMax"] for v in p1)
            out[f"{key}_lateness_p99_us"] = max(v["LatenessP99"] for v in p1)
        if p3 and node == "PLANT":
            out["turnaround_p50_ms"] = float(np.median([v["TurnaroundP50"] for v in p3]))
            out["turnaround_p99_ms"] = max(v["TurnaroundP99"] for v in p3)
            out["turnaround_max_ms"] = max(v["TurnaroundMax"] for v in p3)
        if len(p0) >= 2:
            out[f"{key}_overruns"] = float((p0[-1]["Overruns"] - p0[0]["Overruns"]) % 65536)
    return out


def segments(run: RunSeries, settle_s: float = 3.0, switch_settle_s: float = 1.0) -> list[Segment]:
    """The strategy segments of a run with their metrics (see the module docstring)."""
    if run.time_s.size == 0:
        return []
    weighted = wk_filter(run.body_accel_mps2, run.sample_rate_hz)
    sid = run.strategy_id
    change = np.flatnonzero(np.diff(sid) != 0) + 1
    starts = np.concatenate(([0], change))
    ends = np.concatenate((change, [sid.size]))
    out: list[Segment] = []
    for i0, i1 in zip(starts, ends, strict=True):
        strategy_id = int(sid[i0])
        if strategy_id == UNKNOWN:
            continue
        t0 = float(run.time_s[i0])
        t1 = float(run.time_s[i1 - 1]) + 1.0 / run.sample_rate_hz
        eval_start = max(settle_s, t0 + (switch_settle_s if i0 > 0 else 0.0))
        mask = np.zeros(sid.size, dtype=bool)
        mask[i0:i1] = run.time_s[i0:i1] >= eval_start
        if not mask.any():
            continue
        name = (
            FULL_CAR_STRATEGIES[strategy_id]  # the quarter car's ids, then skyhook_modal (10)
            if 0 <= strategy_id < len(FULL_CAR_STRATEGIES)
            else str(strategy_id)
        )
        out.append(
            Segment(
                run=run.label,
                index=len(out),
                strategy=name,
                start_s=t0,
                end_s=t1,
                eval_start_s=eval_start,
                metrics=_metrics(run, mask, weighted),
                timing=_timing(run, eval_start, t1),
                source=run.source,
            )
        )
    return out
