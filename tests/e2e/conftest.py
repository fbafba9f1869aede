"""End-to-end tests: real node processes on a cross-process bus.

On this host that bus is python-can's udp_multicast with hop limit 0 (datagrams stay on the
host) and a port unique to each test, so tests never hear each other."""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def run_bench(
    args: list[str], timeout_s: float = 120.0, **kwargs: object
) -> subprocess.CompletedProcess[str]:
    """`python -m bench ARGS` as a real process; returns its completed process (text). It runs
    in a session of its own: on a timeout the whole group (bench up's nodes too) is killed
    before subprocess.TimeoutExpired is raised, so no node outlives the test."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    with subprocess.Popen(
        [sys.executable, "-m", "bench", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=str(ROOT),
        env=env,
        start_new_session=True,
        **kwargs,  # type: ignore[call-overload]
    ) as proc:
        try:
            out, err = proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            raise
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def start_bench(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    """`python -m bench ARGS` in the background, output to log."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    with log.open("wb") as fh:
        return subprocess.Popen(
            [sys.executable, "-m", "bench", *args], stdout=fh, stderr=subprocess.STDOUT,
            cwd=str(ROOT), env=env,
        )  # fmt: skip


def one_line_error(result: subprocess.CompletedProcess[str], needle: str) -> None:
    """Bad input: exit code 2, one line with "error" on stderr naming `needle`, no traceback."""
    assert result.returncode == 2, result.stdout + result.stderr
    lines = [line for line in result.stderr.strip().splitlines() if "error" in line]
    assert len(lines) == 1 and needle in lines[0], result.stderr
    assert "Traceback" not in result.stderr


def wait_until_up(bus_args: list[str], timeout_s: float = 60.0) -> None:
    """Until every node answers: `bench get` of one parameter per node succeeds."""
    deadline = time.monotonic() + timeout_s
    names = ["road.frequency_hz", "ecu.lag_tau_s", "minimax.lead_s"]
    while time.monotonic() < deadline:
        if run_bench(["get", *names, "--timeout", "1", *bus_args], timeout_s=30).returncode == 0:
            return
        time.sleep(0.5)
    raise AssertionError("the bench did not come up")


def run_live_scenario(
    path: Path, out: Path, bus_args: list[str]
) -> subprocess.CompletedProcess[str]:
    """`bench run PATH --live --out OUT`, once more when the first run had ECU fail-safe in a
    segment, whether its criteria passed (exit 0) or not (exit 1): a host stall beyond the
    ECU's 20 ms command timeout makes a run that is no comparison of the physics (a clean-clone
    CI run once had 1.3 % of the quarter car's MiniMax segment in fail-safe, and MiniMax came
    5.2 % off; another had all four channels of the full car in fail-safe for 0.3-0.7 % of 7 s
    and failed its criteria). The second run is final: a fault that puts the ECU in fail-safe
    every time still fails."""
    for attempt in (1, 2):
        result = run_bench(["run", str(path), "--live", "--out", str(out), *bus_args],
                           timeout_s=180)  # fmt: skip
        report = out / "report.json"
        if result.returncode not in (0, 1) or attempt == 2 or not report.exists():
            break
        segments = json.loads(report.read_text())["segments"]
        worst = max(s["metrics"]["failsafe_share"] for s in segments)
        if worst == 0.0:
            break
        print(f"live run 1 (exit {result.returncode}) had ECU fail-safe in {worst:.1%} of a "
              "segment: running again")  # fmt: skip
    return result


def private_bus_args() -> list[str]:
    """python-can options of a test-private udp_multicast bus on this host (a random port)."""
    port = random.Random().randrange(40000, 60000)
    return [
        "--interface", "udp_multicast", "--channel", "239.192.77.1",
        "--bus-kwargs", f"port={port}", "hop_limit=0",
    ]  # fmt: skip


@pytest.fixture
def bus_args() -> list[str]:
    """python-can options of a test-private udp_multicast bus on this host."""
    return private_bus_args()
