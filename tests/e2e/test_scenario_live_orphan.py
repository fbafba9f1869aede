"""`bench run --live` killed with SIGKILL (a caller's timeout does this) cannot stop its
`bench up`; the rig then ends on its own, --duration of the scenario's duration plus
bench.scenario.live.OWN_END_MARGIN_S, and leaves no node process behind (an orphaned rig once
kept three nodes running until killed by hand)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bench.scenario.live import OWN_END_MARGIN_S
from tests.e2e.conftest import ROOT

pytestmark = [pytest.mark.e2e, pytest.mark.no_timing]

SCENARIO = """\
name = "orphan"
duration_s = 2.0
settle_s = 0.5
strategy = "skyhook"

[road]
spec = "sine"
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    status = Path(f"/proc/{pid}/stat").read_text().split(") ")[-1].split()[0]
    return status != "Z"


def _children(pid: int) -> list[int]:
    """The child processes of every thread of ``pid``."""
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(p) for p in (task / "children").read_text().split()]
    return out


def test_a_killed_live_run_leaves_a_rig_that_ends_on_its_own(
    tmp_path: Path, bus_args: list[str]
) -> None:
    path = tmp_path / "orphan.toml"
    path.write_text(SCENARIO)
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    runner = subprocess.Popen(
        [sys.executable, "-m", "bench", "run", str(path), "--live", "--out",
         str(tmp_path / "out"), *bus_args],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=str(ROOT), env=env,
    )  # fmt: skip
    assert runner.stdout is not None
    started = None
    for line in runner.stdout:
        found = re.search(r"bench up started \(pid (\d+)\)", line)
        if found:
            started = int(found.group(1))
            break
    assert started is not None, "bench run did not start bench up"
    nodes: list[int] = []
    until = time.monotonic() + 30.0
    while len(nodes) < 3 and time.monotonic() < until:  # the three node processes
        time.sleep(0.2)
        nodes = _children(started)
    runner.send_signal(signal.SIGKILL)
    runner.wait(timeout=10)
    assert _alive(started) and len(nodes) == 3, ("bench up should outlive the runner", nodes)
    deadline = time.monotonic() + 60.0 + 2.0 + OWN_END_MARGIN_S  # start-up, run, margin
    while time.monotonic() < deadline and (_alive(started) or any(map(_alive, nodes))):
        time.sleep(0.5)
    left = [p for p in (started, *nodes) if _alive(p)]
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"still running {OWN_END_MARGIN_S:g} s after the scenario's end: {left}"
