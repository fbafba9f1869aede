"""What a report's reader sees: gaps in a recording found, flagged in report.md and
report.json and left empty in the plots; Fig. 3/4 windows of a few road periods, one labelled
row per segment; legends by strategy and time, not "0: minimax"; a PSD axis that spans six
decades; a damper-state plot with a legend; report folders that never collide."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench.analysis import plots
from bench.analysis.report import default_report_dir, write_report
from bench.analysis.runs import RunSeries, describe_gaps, gaps
from bench.contract.dbc import load_database

RATE_HZ = 500.0
DB = load_database()


def _run(freq_hz: float = 1.3, duration_s: float = 12.0, drop: slice | None = None) -> RunSeries:
    n = int(duration_s * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    keep = np.ones(n, dtype=bool)
    if drop is not None:
        keep[drop] = False
    t = t[keep]
    wave = np.sin(2 * np.pi * freq_hz * t)
    half = t.size // 2
    strategy = np.where(np.arange(t.size) < half, DB.strategy_ids["skyhook"],
                        DB.strategy_ids["minimax"]).astype(np.int64)  # fmt: skip
    return RunSeries(
        label="recording run.log", source="test", time_s=t, body_accel_mps2=0.5 * wave,
        wheel_load_n=3700 + 300 * wave, spring_travel_m=0.01 * wave,
        current_a=np.where(wave > 0, 1.6, 0.0), lifted_off=np.zeros(t.size, dtype=bool),
        damper_state=np.where(wave > 0, 1, 0).astype(np.int64), strategy_id=strategy,
        sample_rate_hz=RATE_HZ,
    )  # fmt: skip


def test_gaps_are_found_with_their_length_and_a_whole_run_has_none() -> None:
    assert gaps(_run()) == [] and describe_gaps([]) == "no gap"
    run = _run(drop=slice(1000, 1107))  # 107 samples (214 ms) missing after t = 1.998 s
    (gap,) = gaps(run)
    assert gap.samples == 107
    assert gap.start_s == pytest.approx(999 / RATE_HZ)
    assert gap.length_s == pytest.approx(107 / RATE_HZ)
    assert describe_gaps([gap]) == "1 gap, 107 samples missing (0.214 s); longest 214 ms at 2.00 s"
    one = _run(drop=slice(3000, 3001))
    assert [g.samples for g in gaps(one)] == [1]  # a single lost frame is a gap too


def test_broken_at_gaps_leaves_the_gap_empty() -> None:
    t = np.array([0.0, 0.002, 0.004, 0.2, 0.202])
    y = np.arange(5.0)
    bt, by = plots.broken_at_gaps(t, y)
    assert np.isnan(bt[3]) and np.isnan(by[3]) and bt.size == 6
    assert np.array_equal(plots.broken_at_gaps(t[:3], y[:3])[0], t[:3])  # no gap, unchanged


def test_the_window_shows_four_periods_of_the_road_response() -> None:
    t = np.arange(int(8 * RATE_HZ)) / RATE_HZ
    assert plots.window_s(np.sin(2 * np.pi * 14 * t), RATE_HZ) == pytest.approx(4 / 14, rel=0.02)
    assert plots.window_s(np.sin(2 * np.pi * 1.3 * t), RATE_HZ) == pytest.approx(2.0)  # at most
    assert plots.window_s(np.sin(2 * np.pi * 40 * t), RATE_HZ) == plots.MIN_WINDOW_S
    assert plots.window_s(np.zeros(t.size), RATE_HZ) == plots.MAX_WINDOW_S  # nothing stands out
    assert plots.window_s(np.array([np.nan] * 8), RATE_HZ) == plots.MAX_WINDOW_S  # malformed


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """The figures the report draws, by file name, kept open for inspection."""
    kept: dict[str, Any] = {}

    def keep(fig: Any, path: Path) -> Path:
        kept[path.name] = fig
        path.write_bytes(b"")
        return path

    monkeypatch.setattr(plots, "_save", keep)
    return kept


def _legend_texts(ax: Any) -> list[str]:
    legend = ax.get_legend()
    return [t.get_text() for t in legend.get_texts()] if legend is not None else []


def test_report_plots_label_by_strategy_and_time_and_flag_the_gap(
    tmp_path: Path, figures: dict[str, Any]
) -> None:
    run = _run(freq_hz=14.0, drop=slice(4000, 4107))
    write_report([run], tmp_path, settle_s=1.0, switch_settle_s=1.0)
    fig4 = figures["fig4_wheel_load.png"]
    rows = fig4.axes
    assert len(rows) == 2  # one row per segment, not curves over one another
    labels = [_legend_texts(ax)[0] for ax in rows]
    assert labels[0].startswith("skyhook (") and labels[1].startswith("minimax (")
    assert not any(label[0].isdigit() for label in labels)
    x = rows[0].lines[0].get_xdata()
    assert np.nanmax(x) == pytest.approx(4 / 14, abs=0.01)  # 4 periods at 14 Hz, not 2 s
    psd = figures["psd_body_accel.png"].axes[0]
    low, high = psd.get_ylim()
    assert high / low == pytest.approx(3.0 * 10**plots.PSD_DECADES, rel=1e-6)
    damper = figures["damper_state.png"].axes[0]
    texts = _legend_texts(damper)
    assert "damper current [A]" in texts and "DamperState (right axis)" in texts
    assert "gap in the recording" in texts
    y = damper.lines[0].get_ydata()
    assert np.isnan(y).sum() == 1  # the line breaks at the gap
    md = (tmp_path / "report.md").read_text()
    assert "**1 gap, 107 samples missing (0.214 s); longest 214 ms at 8.00 s**" in md
    data = json.loads((tmp_path / "report.json").read_text())
    assert data["runs"][0]["gaps"][0]["samples"] == 107
    assert data["runs"][0]["duration_s"] == pytest.approx(12.0)


def test_a_run_without_gaps_says_nothing_of_them(tmp_path: Path, figures: dict[str, Any]) -> None:
    write_report([_run()], tmp_path, settle_s=1.0)
    assert "gap" not in (tmp_path / "report.md").read_text()
    assert "gap in the recording" not in _legend_texts(figures["damper_state.png"].axes[0])


def test_report_folders_of_two_formats_of_one_run_differ(tmp_path: Path) -> None:
    log, asc = tmp_path / "run.log", tmp_path / "run.asc"
    assert default_report_dir(log) == tmp_path / "run-log-report"
    assert default_report_dir(asc) == tmp_path / "run-asc-report"
    sil = tmp_path / "sil-results"
    sil.mkdir()
    assert default_report_dir(sil) == tmp_path / "sil-results-report"
    assert default_report_dir(sil / "metrics.json") == sil / "metrics-json-report"
