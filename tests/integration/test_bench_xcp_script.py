"""scripts/bench_xcp.py runs and writes its figures (the figures themselves are not asserted:
they are this machine's): the per-event part, and the rig part shortened to one pair of
2-second windows (a real `bench up` without and with pyxcp's 10-signal DAQ list)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.e2e  # the rig part runs real bench up nodes: with the serial stage


def test_bench_xcp_quick_writes_valid_json(tmp_path: Path) -> None:
    out = tmp_path / "xcp.json"
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_xcp.py"), "--events", "400",
         "--repeats", "1", "--pairs", "1", "--warmup", "1", "--window", "2",
         "--json", str(out)],
        capture_output=True, text=True, timeout=400, cwd=ROOT,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads(out.read_text())
    assert result["classic"]["packets_per_event"] == 11  # ODT 0: timestamp, then one float each
    assert result["classic"]["frame_lengths"] == [5] * 11
    assert result["fd"]["packets_per_event"] == 1
    assert result["fd"]["frame_lengths"] == [48]
    # ten floats every 2 ms do not fit a classic 500 kbit/s bus; on FD they take a sixth of it
    assert result["classic"]["bus_share_nominal"] > 0.9
    assert 0.1 < result["fd"]["bus_share_worst"] < 0.2
    for name in ("classic", "fd"):
        assert result[name]["engine"]["median_us"] > 0
        assert result[name]["frames_sent_udp_multicast"]["median_us"] > 0
    assert result["controller_compute_udp_multicast"]["median_us"] > 0
    rig = result["rig"]
    assert [r["daq"] for r in rig["runs"]] == [False, True]
    without, with_daq = rig["runs"]
    assert without["daq_samples"] == 0 and without["xcp"]["requests"] == 0
    # the list ran in the window: samples arrived and the controller sent DAQ packets
    assert with_daq["daq_samples"] > 0 and with_daq["xcp"]["dtos"] > 0
    assert with_daq["xcp"]["errors"] == 0
    assert "plant_overruns" in rig["without"] and "plant_overruns" in rig["with"]
    assert "ratio" in done.stdout


def test_bench_xcp_raw_master_and_prescaler(tmp_path: Path) -> None:
    """The list set up over the bench's bus and left unread, every 5th control step."""
    out = tmp_path / "xcp.json"
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_xcp.py"), "--no-micro", "--master", "raw",
         "--prescaler", "5", "--pairs", "1", "--warmup", "1", "--window", "2",
         "--json", str(out)],
        capture_output=True, text=True, timeout=400, cwd=ROOT,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    rig = json.loads(out.read_text())["rig"]
    assert (rig["master"], rig["prescaler"]) == ("raw", 5)
    without, with_daq = rig["runs"]
    assert without["xcp"]["dtos"] == 0
    # 11 packets per sampled step; the controller steps at up to 500 Hz, a fifth sampled
    steps_s = 1 + 2 + 60  # warm-up + window, and at most the rest of the run's duration
    assert 0 < with_daq["xcp"]["dtos"] <= 11 * 100 * steps_s
    assert with_daq["xcp"]["dtos"] % 11 == 0 and with_daq["xcp"]["errors"] == 0
    assert "every 5th control step (10 ms, prescaler 5)" in done.stdout
