"""README, "The DBC": the code "refuses a DBC that lacks a message or signal it needs"; bad input
is one line and exit 2. A DBC without one signal (SENS_ACCEL.BodyAccel, which the plant sends
and the controller reads) given to `bench up --dbc FILE` and to each node alone: refused in one
line naming the signal, exit 2, and nothing started (no node log, not one frame on the bus).
The good twin, the same file with the signal, runs: the refusal is the signal's doing, not the
file's path or its copying."""

from __future__ import annotations

import os
import random
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from tests.e2e.claims import DB
from tests.e2e.conftest import ROOT, one_line_error

pytestmark = pytest.mark.e2e
COMMANDS = {
    "bench up": ["bench", "up", "--duration", "2", "--quiet"],
    "rt_plant": ["rt_plant", "--duration", "1"],
    "ecu_sim": ["ecu_sim", "--duration", "1"],
    "controller": ["controller", "--duration", "1"],
}


def without_body_accel(text: str) -> str:
    """The DBC text without SENS_ACCEL.BodyAccel (its SG_ line in BO_ 288 and its attributes)."""
    block = text.index("BO_ 288 SENS_ACCEL")
    line = text.index(" SG_ BodyAccel", block)
    end = text.index("\n", line) + 1
    text = text[:line] + text[end:]
    return "\n".join(
        s for s in text.splitlines() if not s.startswith(("BA_ ", "CM_ ")) or "SG_ 288 BodyAccel"
        not in s
    ) + "\n"  # fmt: skip


def run_with_listener(argv: list[str], tmp: Path) -> tuple[subprocess.CompletedProcess[str], int]:
    """`python -m ARGV` on a test-private bus; (its result, frames heard meanwhile)."""
    port = random.Random().randrange(40000, 60000)
    bus_args = ["--interface", "udp_multicast", "--channel", "239.192.77.1",
                "--bus-kwargs", f"port={port}", "hop_limit=0"]  # fmt: skip
    extra = ["--log-dir", str(tmp / "logs")] if argv[:2] == ["bench", "up"] else []
    bus = can.Bus(interface="udp_multicast", channel="239.192.77.1", port=port, hop_limit=0)
    try:
        env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
        result = subprocess.run(
            [sys.executable, "-m", *argv, *extra, *bus_args], capture_output=True, text=True,
            timeout=180, cwd=str(ROOT), env=env,
        )  # fmt: skip
        heard = 0
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            if bus.recv(0.05) is not None:
                heard += 1
    finally:
        bus.shutdown()
    return result, heard


@pytest.mark.no_timing
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_dbc_without_a_needed_signal_is_refused_and_nothing_starts(
    command: str, tmp_path: Path
) -> None:
    broken = tmp_path / "no_body_accel.dbc"
    broken.write_text(without_body_accel(DB.path.read_text()))
    result, heard = run_with_listener([*COMMANDS[command], "--dbc", str(broken)], tmp_path)
    one_line_error(result, "lacks SENS_ACCEL.BodyAccel that the bench needs")
    assert str(broken) in result.stderr
    assert result.stdout == "", result.stdout  # no summary: nothing ran
    assert heard == 0, heard  # not one frame (a heartbeat, a sample) went out
    logs = tmp_path / "logs"
    assert not logs.exists() or not any(logs.iterdir()), list(logs.iterdir())


@pytest.mark.parametrize("command", list(COMMANDS))
def test_the_good_twin_runs(command: str, tmp_path: Path) -> None:
    good = tmp_path / "good.dbc"
    good.write_text(DB.path.read_text())
    result, heard = run_with_listener([*COMMANDS[command], "--dbc", str(good)], tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    assert heard > 0
