"""The e2e helper run_bench kills the whole process group on a timeout: a `bench run --live`
timed out by a test leaves no `bench up` and none of its nodes on the bus. subprocess.run
killed only the runner, and its rig ran on for the scenario's duration plus
bench.scenario.live.OWN_END_MARGIN_S, loading the machine for the tests after it."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest

from tests.e2e.conftest import run_bench

pytestmark = [pytest.mark.e2e, pytest.mark.no_timing]

SCENARIO = """\
name = "long"
duration_s = 60.0
settle_s = 0.5
strategy = "skyhook"

[road]
spec = "sine"
"""


def _running_with(needle: str) -> list[int]:
    """Pids of live (not zombie) processes whose command line holds ``needle``."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = (proc / "stat").read_text().split(") ")[-1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            continue
        if needle in cmdline and state != "Z":
            pids.append(int(proc.name))
    return pids


def test_a_timed_out_live_run_leaves_no_rig_running(tmp_path: Path, bus_args: list[str]) -> None:
    path = tmp_path / "long.toml"
    path.write_text(SCENARIO)
    port = next(a for a in bus_args if a.startswith("port="))
    argv = ["run", str(path), "--live", "--out", str(tmp_path / "out"), *bus_args]
    with pytest.raises(subprocess.TimeoutExpired):
        run_bench(argv, timeout_s=12)
    until = time.monotonic() + 5.0
    while _running_with(port) and time.monotonic() < until:
        time.sleep(0.2)
    assert _running_with(port) == []
