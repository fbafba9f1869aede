"""The report of one or more runs (`bench report`, `bench run`): the segments' metrics as a
plain-text table, report.json, the plots of bench.analysis.plots and report.md linking them."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.analysis.plots import report_plots
from bench.analysis.runs import RunSeries, describe_gaps, gaps
from bench.analysis.segments import METRIC_INFO, METRIC_KEYS, Segment, segments
from bench.contract.errors import ConfigError
from bench.sim.metrics import HARD_SHARE_THRESHOLD_A


@dataclass
class Report:
    """What :func:`write_report` wrote."""

    segments: list[Segment]
    files: list[Path]
    summary_path: Path


def _fmt(key: str, value: float) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    factor = METRIC_INFO[key][2] if key in METRIC_INFO else 1.0
    v = value * factor
    if key in ("liftoff_share", "hard_share", "failsafe_share"):
        return f"{v:.1f}"
    if abs(v) >= 100:
        return f"{v:.0f}"
    return f"{v:.3f}" if abs(v) < 10 else f"{v:.2f}"


def default_report_dir(path: Path) -> Path:
    """The report folder of a recording or SIL result, beside it and named after the whole
    name: run.log -> run-log-report, run.asc -> run-asc-report (the two never share one),
    metrics.json -> metrics-json-report, a SIL folder NAME -> NAME-report."""
    if path.is_dir():
        return path.with_name(path.name + "-report")
    return path.with_name(path.name.replace(".", "-") + "-report")


TABLE_KEYS = ("body_accel_rms_mps2", "body_accel_wk_rms_mps2", "wheel_load_std_n",
              "wheel_load_min_n", "liftoff_share", "spring_travel_rms_m", "hard_share",
              "failsafe_share")  # fmt: skip
SHORT_TITLES = {"body_accel_rms_mps2": "a_B rms", "body_accel_wk_rms_mps2": "a_B Wk",
                "wheel_load_std_n": "F_z std", "wheel_load_min_n": "F_z min",
                "liftoff_share": "lift-off", "spring_travel_rms_m": "travel",
                "hard_share": "hard", "failsafe_share": "failsafe"}  # fmt: skip
"""The table's column titles (8 characters at most; units on the line below)."""


def format_segments(segs: Sequence[Segment]) -> str:
    """A plain-text table of 100 columns, one row per segment, the units under the titles;
    segments of several runs (the full car's corners) under a line naming their run."""
    head = f"{'#':>2} {'strategy':<14}{'window s':>11}" + "".join(
        f"{SHORT_TITLES[k]:>9}" for k in TABLE_KEYS
    )
    units = " " * 28 + "".join(f"{METRIC_INFO[k][1]:>9}" for k in TABLE_KEYS)
    lines = [head, units.rstrip(), "-" * len(head)]
    several = len({s.run for s in segs}) > 1
    last_run = None
    for s in segs:
        if several and s.run != last_run:
            lines.append(s.run)
        last_run = s.run
        window = f"{s.eval_start_s:.1f}-{s.end_s:.1f}"
        lines.append(
            f"{s.index:>2} {s.strategy:<14}{window:>11}"
            + "".join(f"{_fmt(k, s.metrics[k]):>9}" for k in TABLE_KEYS)
        )
    return "\n".join(lines)


def write_report(
    runs: Sequence[RunSeries],
    out_dir: Path,
    settle_s: float = 3.0,
    switch_settle_s: float = 1.0,
    title: str = "Bench report",
    plots: bool = True,
    extra_markdown: str = "",
) -> Report:
    """Segments of every run, report.json, PNG plots and report.md linking them."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create report folder {out_dir}: {exc.strerror}") from None
    segs: list[Segment] = []
    for run in runs:
        segs.extend(segments(run, settle_s, switch_settle_s))
    files: list[Path] = []
    try:
        data = {
            "title": title,
            "settle_s": settle_s,
            "switch_settle_s": switch_settle_s,
            "runs": [
                {"label": r.label, "source": r.source, "sample_rate_hz": r.sample_rate_hz,
                 "duration_s": _duration_s(r), "samples": int(r.time_s.size), "road": r.road,
                 "receive_check": r.screened,
                 "gaps": [g.__dict__ for g in gaps(r)], "gaps_summary": describe_gaps(gaps(r)),
                 "changes": [c.__dict__ for c in r.changes]}
                for r in runs
            ],
            "segments": [s.__dict__ for s in segs],
        }  # fmt: skip
        json_path = out_dir / "report.json"
        json_path.write_text(json.dumps(data, indent=2, default=_json_default) + "\n")
        files.append(json_path)
        if plots:
            files.extend(report_plots(runs, segs, out_dir, settle_s))
        md = _markdown(runs, segs, files, title, settle_s, switch_settle_s, extra_markdown)
        md_path = out_dir / "report.md"
        md_path.write_text(md)
        files.append(md_path)
    except OSError as exc:
        raise ConfigError(f"cannot write the report to {out_dir}: {exc.strerror}") from None
    return Report(segs, files, md_path)


def _duration_s(run: RunSeries) -> float:
    """Plant time the run spans (first to last sample, one period more), gaps included."""
    if run.time_s.size == 0:
        return 0.0
    return float(run.time_s[-1] - run.time_s[0]) + 1.0 / run.sample_rate_hz


def _json_default(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


def _markdown(
    runs: Sequence[RunSeries],
    segs: Sequence[Segment],
    files: Sequence[Path],
    title: str,
    settle_s: float,
    switch_settle_s: float,
    extra: str,
) -> str:
    lines = [f"# {title}", ""]
    for r in runs:
        found = gaps(r)
        lines.append(
            f"- **{r.label}**: {_duration_s(r):.1f} s at "
            f"{r.sample_rate_hz:g} Hz; metrics from {r.source}"
            + (f"; road `{r.road}`" if r.road else "")
            + (f"; receive check of the recording: {r.screened}" if r.screened else "")
            + (f"; **{describe_gaps(found)}** (left empty in the plots)" if found else "")
        )
    lines += [
        "",
        f"Metrics skip the first {settle_s:g} s of a run and {switch_settle_s:g} s after each "
        "strategy change. Wk: ISO 2631-1 weighting (bilinear at the sample rate). Hard: "
        f"current below {HARD_SHARE_THRESHOLD_A} A. Wheel load std: of the dynamic load "
        "(static load subtracted).",
        "",
        "## Segments",
        "",
    ]
    keys = [k for k in METRIC_KEYS if k != "wheel_load_std_rel"]
    header = ["#", "run", "strategy", "window s"] + [
        f"{METRIC_INFO[k][0]}" + (f" [{METRIC_INFO[k][1]}]" if METRIC_INFO[k][1] else "")
        for k in keys
    ]
    lines.append("| " + " | ".join(header) + " |")
    lines.append("|" + "---|" * len(header))
    for s in segs:
        row = [str(s.index), s.run, s.strategy, f"{s.eval_start_s:.1f}–{s.end_s:.1f}"]
        row += [_fmt(k, s.metrics[k]) for k in keys]
        lines.append("| " + " | ".join(row) + " |")
    timing = [s for s in segs if s.timing]
    if timing:
        tkeys = sorted({k for s in timing for k in s.timing})
        lines += ["", "## Timing (status pages)", ""]
        lines.append("| # | strategy | " + " | ".join(tkeys) + " |")
        lines.append("|" + "---|" * (len(tkeys) + 2))
        for s in timing:
            cells = [f"{s.timing[k]:.4g}" if k in s.timing else "–" for k in tkeys]
            lines.append(f"| {s.index} | {s.strategy} | " + " | ".join(cells) + " |")
    changes = [(r.label, c) for r in runs for c in r.changes]
    if changes:
        lines += ["", "## Strategy, parameter and fault changes", ""]
        lines += ["| run | t [s] | kind | name | value |", "|---|---|---|---|---|"]
        for label, c in changes:
            value = f"{c.value:.6g}" if isinstance(c.value, float) else str(c.value)
            lines.append(f"| {label} | {c.t_s:.3f} | {c.kind} | {c.name} | {value} |")
    pngs = [f for f in files if f.suffix == ".png"]
    if pngs:
        lines += ["", "## Plots", ""]
        for f in pngs:
            lines += [f"![{f.stem}]({f.name})", ""]
    if extra:
        lines += ["", extra.rstrip(), ""]
    return "\n".join(lines) + "\n"
