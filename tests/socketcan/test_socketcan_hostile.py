"""The bus boundary on real SocketCAN: while a bench runs on vcan0 at rest, can-utils sends
remote frames and frames of the wrong length with the bench's ids, and a raw CAN socket writes
random ids and payloads (half with the bench's ids). Every node and `bench up` stay alive and
exit 0, the summary says what it rejected, and its figures match the clean run at rest (the
rest_run of test_socketcan_bench_up.py) within 1 %."""

from __future__ import annotations

import re

import pytest

from tests.socketcan.conftest import HOSTILE_RAW_FRAMES, Run

pytestmark = pytest.mark.socketcan
SIGNALS = re.compile(r"a_B rms ([\d.]+) m/s2, F_z std ([\d.]+) N, min ([\d.]+) N")


def _signals(summary: str) -> tuple[float, float, float]:
    m = SIGNALS.search(summary)
    assert m, summary
    return float(m[1]), float(m[2]), float(m[3])


def test_nodes_and_bench_up_survive_hostile_frames(hostile_run: Run) -> None:
    assert hostile_run.bench is not None
    summary = hostile_run.bench_log
    assert hostile_run.bench.returncode == 0, summary
    sent = hostile_run.extras["hostile_sent"]
    assert sent == {"cansend": sent["cansend"], "raw": HOSTILE_RAW_FRAMES}, sent  # type: ignore[index]
    assert sent["cansend"] > 0  # type: ignore[index]
    for node in ("PLANT", "ECU", "CTRL"):
        assert re.search(rf"{node}\s+exit 0\s+steps [1-9]\d*, ", summary), summary
    assert "Traceback" not in summary
    # The summary screened the hostile frames out and says so.
    m = re.search(r"rejected (\d+) frames?: ", summary)
    assert m and int(m[1]) > 100, summary


def test_summary_figures_under_hostile_frames_match_the_clean_run(
    hostile_run: Run, rest_run: Run
) -> None:
    """Both runs at rest on the same road: the figures come from checked frames only, so the
    hostile run's equal the clean run's (1 %; a_B rms of the car at rest is sensor noise, so
    it gets 1 % of the clean value plus 0.005 m/s2)."""
    a_h, std_h, min_h = _signals(hostile_run.bench_log)
    a_c, std_c, min_c = _signals(rest_run.bench_log)
    assert min_h == pytest.approx(min_c, rel=0.01), (hostile_run.bench_log, rest_run.bench_log)
    assert std_h == pytest.approx(std_c, rel=0.01, abs=0.5)
    assert a_h == pytest.approx(a_c, rel=0.01, abs=0.005)
