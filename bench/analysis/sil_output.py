"""Writing SIL results: a table on stdout, CSV and JSON files, and the paper's Fig. 3 / Fig. 4;
for the quarter car and (the second half) for the full car."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bench.contract.errors import ConfigError
from bench.contract.signals import FULL_CAR_CORNERS as CORNERS
from bench.sim.loop import SilResult

if TYPE_CHECKING:  # the quarter car's bench sil does not import the full car
    from bench.sim.full_car_loop import FullCarSilResult

METRIC_COLUMNS = (
    ("body_accel_rms_mps2", "a_B rms m/s2", "{:.4f}"),
    ("wheel_load_std_n", "F_z std N", "{:.1f}"),
    ("wheel_load_std_rel", "F_z std rel", "{:.4f}"),
    ("wheel_load_min_n", "F_z min N", "{:.1f}"),
    ("liftoff_share", "lift-off", "{:.2%}"),
    ("spring_travel_rms_m", "travel rms mm", "{:.2f}"),
    ("spring_travel_peak_m", "travel peak mm", "{:.2f}"),
    ("hard_share", "hard", "{:.1%}"),
)
_MM = {"spring_travel_rms_m", "spring_travel_peak_m"}


CELL = 10
"""Characters per column: the widest table (the full car's, nine columns) fits 100."""


def _header(first: str, width: int, columns: Sequence[tuple[str, str, str]]) -> list[str]:
    """Two header lines and a rule: each title split at its first space (name over unit or
    kind), so that every column stays CELL wide."""
    top, bottom = f"{first:<{width}}", " " * width
    for _, title, _ in columns:
        upper, _, lower = title.partition(" ") if " " in title else ("", "", title)
        top += f"{upper:>{CELL}}"
        bottom += f"{lower:>{CELL}}"
    return [top.rstrip(), bottom, "-" * len(bottom)]


def format_table(results: Sequence[SilResult]) -> str:
    """One row per strategy with the metrics of compute_metrics."""
    lines = _header("strategy", 16, METRIC_COLUMNS)
    for r in results:
        cells = []
        for key, _, fmt in METRIC_COLUMNS:
            value = r.metrics[key] * (1e3 if key in _MM else 1.0)
            cells.append(f"{fmt.format(value):>{CELL}}")
        lines.append(f"{r.strategy:<16}" + "".join(cells))
    return "\n".join(lines)


def write_outputs(results: Sequence[SilResult], out_dir: Path, plots: bool = True) -> list[Path]:
    """metrics.json, one timeseries_<strategy>.csv each, and fig3/fig4 PNGs. Returns the paths."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create output folder {out_dir}: {exc.strerror}") from None
    written: list[Path] = []
    config = results[0].config
    summary = {
        "config": {k: v for k, v in asdict(config).items()},
        "metrics": {r.strategy: r.metrics for r in results},
    }
    try:
        path = out_dir / "metrics.json"
        path.write_text(json.dumps(summary, indent=2, default=str) + "\n")
        written.append(path)
        for r in results:
            path = out_dir / f"timeseries_{r.strategy}.csv"
            with path.open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(
                    ["time_s", "road_m", "body_accel_mps2", "wheel_accel_mps2", "wheel_load_n",
                     "spring_travel_m", "current_a"]
                )  # fmt: skip
                for row in zip(
                    r.time_s, r.road_m, r.body_accel_mps2, r.wheel_accel_mps2, r.wheel_load_n,
                    r.spring_travel_m, r.current_a, strict=True,
                ):  # fmt: skip
                    w.writerow([f"{v:.6g}" for v in row])
            written.append(path)
        if plots:
            written.extend(_plots(results, out_dir))
    except OSError as exc:
        raise ConfigError(f"cannot write results to {out_dir}: {exc.strerror}") from None
    return written


def _window_s(time_s: Any, wheel_load_n: Any, config: Any) -> float:
    """The Fig. 3/4 window of a SIL run: bench.analysis.plots.window_s of its wheel load after
    the settle time, within the metrics window."""
    from bench.analysis.plots import window_s

    longest = min(2.0, config.duration_s - config.settle_s)
    keep = time_s >= config.settle_s
    rate = 1.0 / float(time_s[1] - time_s[0]) if time_s.size > 1 else 0.0
    return window_s(wheel_load_n[keep], rate, longest)


def _plots(results: Sequence[SilResult], out_dir: Path) -> list[Path]:
    """The paper's Fig. 3 and 4: the last few road-response periods (at most 2 s and the
    metrics window) of each strategy."""
    from bench.analysis.plots import Trace, paper_figures

    config = results[0].config
    window_s = _window_s(results[0].time_s, results[0].wheel_load_n, config)
    traces = []
    for r in results:
        keep = r.time_s >= r.time_s[-1] - window_s
        traces.append(
            Trace(r.strategy, r.time_s[keep], r.body_accel_mps2[keep], r.wheel_load_n[keep])
        )
    return paper_figures(traces, out_dir, xlabel="time [s]", title_suffix=f"; road {config.road}")


# The full car (bench sil --vehicle full): a table per strategy, a row per corner, then the body.

FULL_CAR_COLUMNS = (
    *METRIC_COLUMNS,
    ("body_accel_wk_rms_mps2", "a_B Wk rms", "{:.4f}"),
)
BODY_COLUMNS = (
    ("heave_rms_mps2", "heave", "m/s2", "{:.4f}"),
    ("pitch_rms_radps2", "pitch", "rad/s2", "{:.4f}"),
    ("roll_rms_radps2", "roll", "rad/s2", "{:.4f}"),
    ("heave_wk_rms_mps2", "heave Wk", "m/s2", "{:.4f}"),
)
"""The body's figures (all RMS): key, name, unit, format."""
FULL_CAR_SERIES = ("corner_accel", "wheel_load_n", "spring_travel_m", "current_a")
"""Per-corner series of the time-series CSV (columns <name>_<corner>)."""


def strategy_label(strategy: str | tuple[str, ...]) -> str:
    """A strategy's name, or four joined by '/' (FL/FR/RL/RR)."""
    return strategy if isinstance(strategy, str) else "/".join(strategy)


def format_full_car_tables(results: Sequence[FullCarSilResult]) -> str:
    """Per strategy: one row per corner (the quarter car's columns and the Wk-weighted body
    acceleration over the corner), then one row of body figures."""
    blocks = []
    for r in results:
        corner_keys = [c for c in FULL_CAR_COLUMNS if c[0] in r.metrics.corners[0]]
        lines = [f"strategy {strategy_label(r.strategy)}", *_header("corner", 8, corner_keys)]
        for name, m in zip(CORNERS, r.metrics.corners, strict=True):
            cells = []
            for key, _, fmt in corner_keys:
                value = m[key] * (1e3 if key in _MM else 1.0)
                cells.append(f"{fmt.format(value):>{CELL}}")
            lines.append(f"{name:<8}" + "".join(cells))
        body = [c for c in BODY_COLUMNS if c[0] in r.metrics.body]
        lines.append(
            "body rms: "
            + ", ".join(
                f"{name} {fmt.format(r.metrics.body[key])} {unit}" for key, name, unit, fmt in body
            )
        )
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


def write_full_car_outputs(
    results: Sequence[FullCarSilResult], out_dir: Path, plots: bool = True
) -> list[Path]:
    """metrics.json (config; per strategy the corners by name and the body), one
    timeseries_<strategy>.csv each (per strategy label with '/' as '-'), and the paper's
    figures for the front-left corner. Returns the paths."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create output folder {out_dir}: {exc.strerror}") from None
    written: list[Path] = []
    summary = {
        "vehicle": "full",
        "config": asdict(results[0].config),
        "metrics": {
            strategy_label(r.strategy): {
                "corners": dict(zip(CORNERS, r.metrics.corners, strict=True)),
                "body": r.metrics.body,
            }
            for r in results
        },
    }
    try:
        path = out_dir / "metrics.json"
        path.write_text(json.dumps(summary, indent=2, default=str) + "\n")
        written.append(path)
        for r in results:
            path = out_dir / f"timeseries_{strategy_label(r.strategy).replace('/', '-')}.csv"
            names = [f"road_m_{c.lower()}" for c in CORNERS]
            names += ["heave_accel_mps2", "pitch_accel_radps2", "roll_accel_radps2"]
            names += [f"{s}_{c.lower()}" for s in FULL_CAR_SERIES for c in CORNERS]
            columns = [r.road_m, r.body_accel, *(getattr(r, s) for s in FULL_CAR_SERIES)]
            table = np.vstack([r.time_s, *columns])
            with path.open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["time_s", *names])
                for row in table.T:
                    w.writerow([f"{v:.6g}" for v in row])
            written.append(path)
        if plots:
            written.extend(_full_car_plots(results, out_dir))
    except OSError as exc:
        raise ConfigError(f"cannot write results to {out_dir}: {exc.strerror}") from None
    return written


def _full_car_plots(results: Sequence[FullCarSilResult], out_dir: Path) -> list[Path]:
    """Fig. 3 and 4 of the front-left corner: the body acceleration over it and its load."""
    from bench.analysis.plots import Trace, paper_figures

    config = results[0].config
    window_s = _window_s(results[0].time_s, results[0].wheel_load_n[0], config)
    traces = []
    for r in results:
        keep = r.time_s >= r.time_s[-1] - window_s
        traces.append(
            Trace(
                strategy_label(r.strategy),
                r.time_s[keep],
                r.corner_accel[0][keep],
                r.wheel_load_n[0][keep],
            )
        )
    suffix = f"; full car, FL; road {config.road}"
    return paper_figures(traces, out_dir, xlabel="time [s]", title_suffix=suffix)
