"""`bench sil` as a user runs it: outputs, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def bench(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "bench", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )


def test_sil_writes_table_json_csv_and_the_papers_plots(tmp_path: Path) -> None:
    out = tmp_path / "sil"
    result = bench("sil", "--freq", "1.3", "--duration", "5", "--settle", "2", "--out", str(out))
    assert result.returncode == 0, result.stderr
    for strategy in ("passive_soft", "passive_hard", "skyhook", "minimax"):
        assert strategy in result.stdout
        assert (out / f"timeseries_{strategy}.csv").stat().st_size > 1000
    summary = json.loads((out / "metrics.json").read_text())
    assert set(summary["metrics"]) == {"passive_soft", "passive_hard", "skyhook", "minimax"}
    assert summary["metrics"]["skyhook"]["body_accel_rms_mps2"] > 0
    for png in ("fig3_body_accel.png", "fig4_wheel_load.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "x real time" in result.stdout
    table = [line for line in result.stdout.splitlines() if not line.startswith("wrote ")]
    assert max(len(line) for line in table) <= 100  # a 100-column terminal


def test_sil_help() -> None:
    result = bench("sil", "--help")
    assert result.returncode == 0 and "--strategies" in result.stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--strategies", "skyhook,flyhook"], "unknown strategy flyhook"),
        (["--freq", "-2"], "out of range (0, 1000] Hz"),
        (["--freq", "abc"], "is not a number"),
        (["--road", "csv:path=/nonexistent/road.csv"], "/nonexistent/road.csv"),
        (["--road", "warp:speed=9"], "warp"),
        (["--sensors", "psychic"], "psychic"),
        (["--duration", "2", "--settle", "5"], "settle"),
    ],
)
def test_sil_bad_arguments_are_one_line_errors(
    args: list[str], needle: str, tmp_path: Path
) -> None:
    result = bench("sil", *args, "--out", str(tmp_path / "x"), "--no-plots")
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert needle in lines[0]
    assert "Traceback" not in result.stderr
