"""Judging a scenario run: each criterion of the file against the strategy segments of the run
(and the whole run after settle_s), PASS or FAIL with the measured values."""

from __future__ import annotations

import math
import textwrap
from dataclasses import dataclass, replace

import numpy as np

from bench.analysis.runs import RunSeries
from bench.analysis.segments import METRIC_INFO, Segment, segments
from bench.scenario.format import Criterion, Scenario


@dataclass
class Verdict:
    """The outcome of one criterion."""

    criterion: Criterion
    passed: bool
    detail: str


def whole_run(run: RunSeries, settle_s: float) -> Segment | None:
    """The whole run after settle_s as one segment (strategy "run")."""
    flat = replace(run, strategy_id=np.zeros_like(run.strategy_id))
    segs = segments(flat, settle_s, 0.0)
    if not segs:
        return None
    seg = segs[0]
    seg.strategy = "run"
    return seg


def judge(scenario: Scenario, segs: list[Segment], whole: Segment | None) -> list[Verdict]:
    """Evaluate every criterion on the segments."""
    return [judge_criterion(c, segs, whole) for c in scenario.criteria]


def judge_full_car(
    scenario: Scenario, corners: dict[str, tuple[list[Segment], Segment | None]]
) -> list[Verdict]:
    """Evaluate every criterion of a full-car scenario on the corners it names (corner -> its
    run's segments and whole run): it holds where it holds at each of them."""
    verdicts = []
    for c in scenario.criteria:
        chosen = list(corners) if c.corner == "all" else [c.corner]
        parts = [(name, judge_criterion(c, *corners[name])) for name in chosen]
        detail = "; ".join(f"{name} {v.detail}" for name, v in parts)
        verdicts.append(Verdict(c, all(v.passed for _, v in parts), detail))
    return verdicts


def judge_criterion(c: Criterion, segs: list[Segment], whole: Segment | None) -> Verdict:
    """One criterion on one run's segments (and its whole run after settle_s)."""
    if c.segment == "run":
        chosen = [whole] if whole is not None else []
    elif c.segment == "all":
        chosen = list(segs)
    elif isinstance(c.segment, int):
        chosen = [s for s in segs if s.index == c.segment]
    else:
        chosen = [s for s in segs if s.strategy == c.segment]
    if not chosen:
        return Verdict(c, False, f"no segment {c.segment!r} in the run")
    ok = True
    details = []
    for s in chosen:
        value = s.metrics[c.metric]
        unit_factor = METRIC_INFO[c.metric][2]
        unit = METRIC_INFO[c.metric][1]
        shown = f"{value * unit_factor:.4g}{' ' + unit if unit else ''}"
        good = not math.isnan(value)
        if c.max is not None:
            good = good and value <= c.max
        if c.min is not None:
            good = good and value >= c.min
        if c.less_than is not None:
            others = [o for o in segs if o.strategy == c.less_than]
            if not others:
                good = False
                shown += f" (no {c.less_than} segment to compare with)"
            else:
                ref = min(o.metrics[c.metric] for o in others)
                good = good and value < c.factor * ref
                shown += f" vs {c.less_than} {ref * unit_factor:.4g}"
        ok = ok and good
        label = s.strategy if s.strategy == "run" else f"#{s.index} {s.strategy}"
        details.append(f"{label} {shown}")
    return Verdict(c, ok, "; ".join(details))


def format_verdicts(verdicts: list[Verdict], width: int = 100) -> str:
    """Per criterion: PASS/FAIL, its name, the measured values, wrapped to ``width`` columns
    (continuation lines indented)."""
    return "\n".join(
        textwrap.fill(
            f"{'PASS' if v.passed else 'FAIL'}  {v.criterion.name}: {v.detail}",
            width=width,
            subsequent_indent="      ",
            break_long_words=False,
            break_on_hyphens=False,
        )
        for v in verdicts
    )


def verdicts_markdown(verdicts: list[Verdict]) -> str:
    """The criteria section of the scenario's report.md."""
    return "## Criteria\n\n" + "\n".join(
        f"- **{'PASS' if v.passed else 'FAIL'}** {v.criterion.name}: {v.detail}" for v in verdicts
    )
