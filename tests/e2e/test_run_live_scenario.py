"""The e2e helper run_live_scenario runs a live scenario once more when its first run had ECU
fail-safe (a host stall), whether that run's criteria passed or failed, and never more than
once; a failed run without fail-safe, or one without a report, is final at once. bench itself
is replaced here by a recorded sequence of outcomes (the helper's decision is what is tested;
the real runs are the live scenario tests)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from tests.e2e import conftest

pytestmark = [pytest.mark.e2e, pytest.mark.no_timing]


def _fake_bench(
    monkeypatch: pytest.MonkeyPatch, out: Path, outcomes: list[tuple[int, float | None]]
) -> list[list[str]]:
    """run_bench replaced: each call takes the next (exit code, worst fail-safe share or None
    for no report) and writes that report.json into ``out``."""
    calls: list[list[str]] = []

    def run_bench(args: list[str], timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
        code, failsafe = outcomes[len(calls)]
        calls.append(args)
        report = out / "report.json"
        report.unlink(missing_ok=True)
        if failsafe is not None:
            out.mkdir(parents=True, exist_ok=True)
            segments = [
                {"metrics": {"failsafe_share": 0.0}},
                {"metrics": {"failsafe_share": failsafe}},
            ]
            report.write_text(json.dumps({"segments": segments}))
        return subprocess.CompletedProcess(args, code, "", "")

    monkeypatch.setattr(conftest, "run_bench", run_bench)
    return calls


@pytest.mark.parametrize(
    ("outcomes", "runs", "final"),
    [
        ([(0, 0.0)], 1, 0),  # clean and passed: final
        ([(1, 0.0)], 1, 1),  # failed without fail-safe: a real failure, final
        ([(0, 0.01), (0, 0.0)], 2, 0),  # passed with fail-safe: once more
        ([(1, 0.007), (0, 0.0)], 2, 0),  # failed with fail-safe (a stall): once more
        ([(1, 0.007), (1, 0.007)], 2, 1),  # fail-safe every time: fails, no third run
        ([(2, None)], 1, 2),  # bad input, no report: final
    ],
)
def test_a_run_with_fail_safe_is_run_once_more(
    outcomes: list[tuple[int, float | None]],
    runs: int,
    final: int,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    out = tmp_path / "live"
    calls = _fake_bench(monkeypatch, out, outcomes)
    result = conftest.run_live_scenario(tmp_path / "s.toml", out, ["--interface", "virtual"])
    assert len(calls) == runs
    assert result.returncode == final
