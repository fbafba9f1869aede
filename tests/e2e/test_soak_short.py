"""The README's soak, shortened: scripts/soak.py as a user runs it (a real `bench up` with a
fault every 5 s and hostile traffic at 1000 items/s all along), for 90 s instead of 30 minutes.

Every fault kind of the soak's list is injected at least once (16 faults, 11 kinds); the run
must end with no node dead, every judged fault detected by its receiver and recovered from,
and the resident memory of every node grown less than 10 % (over a 60 s window here, so that
figure is weaker than the 30-minute one, which stays a measurement of the script:
docs/figures/soak-30min-*.json). The test fails when the soak's judge fails, and checks that
its JSON holds what the exit code claims (a judge that judged nothing fails too)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.e2e.conftest import ROOT

pytestmark = [pytest.mark.e2e, pytest.mark.soak]
# Not in CI (deselected by pyproject's addopts; `python -m pytest -m soak` runs it): five
# early 90 s runs on this host, two of them on a quiet machine, each missed one or two of the 16
# faults, a different one each time (delay:DAMPER_STATE:30 by one deadline miss; then, after
# its background was taken over fault-free time, delay:DAMPER_STATE:12's DEGRADED and the
# flood's RxUnknown), while the 30-minute run of the same script judged all 358. The last three
# runs (stops 23 and 24, idle machine) passed in 96-102 s; beside other load it still misses.

SOAK_MINUTES = 1.5


def _fifo_where_permitted() -> None:
    """In the child before exec: SCHED_FIFO 10 when root, inherited by bench up and its nodes,
    as the README runs the soak on a loaded machine (`chrt -f 10 python scripts/soak.py`: all
    358 faults of 30 minutes judged; with default scheduling bench up's campaign thread was
    starved and 28 of 358 were missed or late, and a 90 s run here beside a browser test missed
    4 of 16)."""
    if os.geteuid() == 0:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))


def test_short_soak_detects_and_recovers_every_fault_kind(tmp_path: Path) -> None:
    out = tmp_path / "soak.json"
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "soak.py"), "--minutes", str(SOAK_MINUTES),
         "--log-dir", str(tmp_path / "logs"), "--json", str(out)],
        capture_output=True, text=True, timeout=SOAK_MINUTES * 60 + 120, check=False, cwd=ROOT,
        preexec_fn=_fifo_where_permitted,
    )  # fmt: skip
    assert "Traceback" not in result.stderr, result.stderr
    report = json.loads(out.read_text())
    assert result.returncode == 0, result.stdout + result.stderr
    assert report["ok"] is True and report["bench_up_exit"] == 0
    assert report["hostile_sent"] > 0.5 * report["hostile_rate_hz"] * SOAK_MINUTES * 60
    faults = report["faults"]
    for spec, counts in faults.items():
        assert counts["injected"] == counts["detected"] == counts["recovered"] >= 1, spec
    # Every kind was injected; faults whose BENCH_FAULT frames came together (bench up's
    # campaign thread starved by the load) are counted apart and not judged, but most are.
    overlapped = {str(r["fault"]) for r in report["overlapped"]}
    assert len(set(faults) | overlapped) == 11, (sorted(faults), overlapped)
    assert sum(c["injected"] for c in faults.values()) >= 12, faults
    assert set(report["rss"]) == {"PLANT", "ECU", "CTRL"}
    assert all(r["growth"] < 0.10 for r in report["rss"].values()), report["rss"]
