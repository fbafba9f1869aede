"""A run as the analysis sees it: one continuous stretch of plant time sampled at a fixed rate
(RunSeries), the changes made during it (ParamRecord), and the run of a SIL result (true plant
outputs at every plant step), also as the CSV file that :mod:`bench.analysis.loading` reads
back."""

from __future__ import annotations

import csv
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from bench.contract import signals
from bench.contract.errors import ConfigError
from bench.sim.events import ParamChange, StrategyChange
from bench.sim.full_car_loop import FullCarSilResult
from bench.sim.loop import SilResult
from controller.full_car import FULL_CAR_STRATEGIES
from controller.strategies import STRATEGY_IDS
from rt_plant.full_car import CORNERS
from rt_plant.model import QuarterCarParams

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

SOURCE_TRUTH = "plant truth (PLANT_TRUTH frames)"
SOURCE_SENSORS = "sensor frames (SENS_ACCEL, SENS_LOAD_TRAVEL: measured, not true values)"
SOURCE_SIL = "SIL (true plant outputs at every plant step)"

FAILSAFE = int(signals.DamperState.FAILSAFE)
UNKNOWN = -1


@dataclass
class ParamRecord:
    """A BENCH_CTRL command seen on the bus (or a SIL event), at plant time t_s (s)."""

    t_s: float
    kind: str
    """"strategy", "param" or "fault"."""
    name: str
    value: float | str


@dataclass
class RunSeries:
    """One continuous run sampled at ``sample_rate_hz``, time from the plant's start (s)."""

    label: str
    source: str
    time_s: FloatArray
    body_accel_mps2: FloatArray
    wheel_load_n: FloatArray
    spring_travel_m: FloatArray
    current_a: FloatArray
    lifted_off: npt.NDArray[np.bool_]
    damper_state: IntArray
    """DamperState per sample, UNKNOWN (-1) where no DAMPER_STATE was seen."""
    strategy_id: IntArray
    """DBC Strategy id per sample, UNKNOWN (-1) before the first strategy is known."""
    sample_rate_hz: float
    static_load_n: float = field(default_factory=lambda: QuarterCarParams().static_wheel_load_n)
    road: str = ""
    changes: list[ParamRecord] = field(default_factory=list)
    status: dict[str, list[tuple[float, dict[str, float]]]] = field(default_factory=dict)
    """Node name -> (plant time s, decoded status page) in order (recordings only)."""
    screened: str = ""
    """Recordings: what the receive check rejected (bench.contract.screen summary)."""

    def select(self, index: slice | npt.NDArray[np.bool_], **changes: Any) -> RunSeries:
        """The samples at index (a slice or a boolean mask), with other fields as given."""
        return replace(
            self,
            time_s=self.time_s[index],
            body_accel_mps2=self.body_accel_mps2[index],
            wheel_load_n=self.wheel_load_n[index],
            spring_travel_m=self.spring_travel_m[index],
            current_a=self.current_a[index],
            lifted_off=self.lifted_off[index],
            damper_state=self.damper_state[index],
            strategy_id=self.strategy_id[index],
            **changes,
        )


GAP_PERIODS = 1.5
"""Consecutive samples further apart than this many sample periods have a gap between them."""


@dataclass(frozen=True)
class Gap:
    """Missing samples in a run: from start_s (the last sample before) for length_s."""

    start_s: float
    length_s: float
    samples: int


def gaps(run: RunSeries) -> list[Gap]:
    """The gaps of a run (missing sensor periods of a recording: frames lost, a stalled plant,
    a recorder that fell behind), in time order. SIL runs have none."""
    if run.time_s.size < 2 or run.sample_rate_hz <= 0:
        return []
    period = 1.0 / run.sample_rate_hz
    dt = np.diff(run.time_s)
    where = np.flatnonzero(dt > GAP_PERIODS * period)
    return [
        Gap(float(run.time_s[i]), float(dt[i] - period), round(float(dt[i]) / period) - 1)
        for i in where
    ]


def describe_gaps(found: list[Gap]) -> str:
    """ "no gap", or e.g. "3 gaps, 120 samples missing (0.240 s); longest 214 ms at 12.30 s"."""
    if not found:
        return "no gap"
    longest = max(found, key=lambda g: g.length_s)
    missing = sum(g.samples for g in found)
    lost_s = sum(g.length_s for g in found)
    return (
        f"{len(found)} gap{'s' if len(found) != 1 else ''}, {missing} samples missing "
        f"({lost_s:.3f} s); longest {longest.length_s * 1e3:.0f} ms at {longest.start_s:.2f} s"
    )


def run_from_sil(result: SilResult, label: str | None = None) -> RunSeries:
    """A SIL result as a run (true outputs at every plant step)."""
    n = result.time_s.size
    strategy = (
        np.asarray(result.strategy_id, dtype=np.int64)
        if result.strategy_id is not None
        else np.full(n, STRATEGY_IDS[result.strategy], dtype=np.int64)
    )
    state = (
        np.asarray(result.damper_state, dtype=np.int64)
        if result.damper_state is not None
        else np.full(n, UNKNOWN, dtype=np.int64)
    )
    changes = _changes(result.events)
    step_s = result.config.plant_step_s
    return RunSeries(
        label=label or f"SIL {result.strategy}",
        source=SOURCE_SIL,
        time_s=result.time_s,
        body_accel_mps2=result.body_accel_mps2,
        wheel_load_n=result.wheel_load_n,
        spring_travel_m=result.spring_travel_m,
        current_a=result.current_a,
        lifted_off=result.wheel_load_n <= 0.0,
        damper_state=state,
        strategy_id=strategy,
        sample_rate_hz=1.0 / step_s,
        road=result.config.road,
        changes=changes,
    )


def _changes(events: Any) -> list[ParamRecord]:
    changes = []
    for e in events:
        if isinstance(e, StrategyChange):
            changes.append(ParamRecord(e.at_s, "strategy", "strategy", e.strategy))
        elif isinstance(e, ParamChange):
            changes.append(ParamRecord(e.at_s, "param", e.name, e.value))
        else:
            changes.append(ParamRecord(e.at_s, "fault", f"{e.message} {e.kind}", e.amount))
    return changes


def runs_from_full_car_sil(result: FullCarSilResult, label: str | None = None) -> list[RunSeries]:
    """A full-car SIL result as one run per corner (FL, FR, RL, RR; label "<label> <corner>"):
    the body's vertical acceleration over the corner, its wheel load, spring travel, valve
    current and DamperState, the strategy of all four corners (the run's one strategy, or its
    trace with events; UNKNOWN where the corners' laws differ)."""
    n = result.time_s.size
    if result.strategy_id is not None:
        strategy = np.asarray(result.strategy_id, dtype=np.int64)
    elif isinstance(result.strategy, str):
        strategy = np.full(n, FULL_CAR_STRATEGIES.index(result.strategy), dtype=np.int64)
    else:
        same = len(set(result.strategy)) == 1
        sid = FULL_CAR_STRATEGIES.index(result.strategy[0]) if same else UNKNOWN
        strategy = np.full(n, sid, dtype=np.int64)
    name = result.strategy if isinstance(result.strategy, str) else "/".join(result.strategy)
    base = label or f"SIL {name}"
    changes = _changes(result.events)
    static = result.config.vehicle.static_wheel_loads_n
    runs = []
    for i, corner in enumerate(CORNERS):
        state = (
            np.asarray(result.damper_state[i], dtype=np.int64)
            if result.damper_state is not None
            else np.full(n, UNKNOWN, dtype=np.int64)
        )
        load = result.wheel_load_n[i]
        runs.append(
            RunSeries(
                label=f"{base} {corner}",
                source=SOURCE_SIL,
                time_s=result.time_s,
                body_accel_mps2=result.corner_accel[i],
                wheel_load_n=load,
                spring_travel_m=result.spring_travel_m[i],
                current_a=result.current_a[i],
                lifted_off=load <= 0.0,
                damper_state=state,
                strategy_id=strategy,
                sample_rate_hz=1.0 / result.config.plant_step_s,
                static_load_n=static[i],
                road=result.config.road,
                changes=list(changes),
            )
        )
    return runs


def write_sil_run(result: SilResult, out_dir: Path, name: str = "scenario") -> Path:
    """The time series of a SIL run as timeseries_<name>.csv (full precision) with its
    DamperState and strategy columns, readable by :func:`load_runs`. Returns the path."""
    return write_run_csv(run_from_sil(result), out_dir / f"timeseries_{name}.csv")


def write_run_csv(run: RunSeries, path: Path) -> Path:
    """A run as a CSV file of the SIL result format (full precision, DamperState and strategy
    columns, and the corner's static wheel load, the reference of the relative wheel-load
    figure: a full car's corners each have their own), readable by :func:`load_runs`. Returns
    the path."""
    columns: dict[str, Any] = {
        "time_s": run.time_s,
        "body_accel_mps2": run.body_accel_mps2,
        "wheel_load_n": run.wheel_load_n,
        "spring_travel_m": run.spring_travel_m,
        "current_a": run.current_a,
        "damper_state": run.damper_state,
        "strategy_id": run.strategy_id,
        "static_load_n": np.full(run.time_s.size, float(run.static_load_n)),
    }
    try:
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(list(columns))
            for row in zip(*columns.values(), strict=True):
                w.writerow([repr(float(v)) if isinstance(v, float) else int(v) for v in row])
    except OSError as exc:
        raise ConfigError(f"cannot write {path}: {exc.strerror}") from None
    return path
