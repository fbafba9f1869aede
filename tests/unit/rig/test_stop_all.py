"""Stopping the nodes of `bench up` (bench.rig.supervisor.stop_all) with real child processes:
a node that ends on SIGINT needs nothing more, one that ignores SIGINT and SIGTERM is escalated
to SIGKILL with a line for each step, and one that is not reaped after its SIGKILL is a line
and a failed node, never an exception out of bench up's stop."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bench.rig import supervisor
from bench.rig.supervisor import NodeProcess, stop_all

IGNORES_STOP = (
    "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
    "signal.signal(signal.SIGTERM, signal.SIG_IGN); print('ready', flush=True); time.sleep(60)"
)
ENDS_ON_SIGINT = (  # as a node does: its own handler (a background job starts with SIGINT ignored)
    "import signal, time; signal.signal(signal.SIGINT, signal.default_int_handler); "
    "print('ready', flush=True); time.sleep(60)"
)


def _node(tmp_path: Path, name: str, code: str) -> NodeProcess:
    node = NodeProcess(name, [sys.executable, "-c", code], tmp_path / f"{name}.log")
    node.start()
    deadline = time.monotonic() + 20
    while "ready" not in node.log_path.read_text() and time.monotonic() < deadline:
        time.sleep(0.02)  # its handlers are installed
    return node


def test_sigint_is_enough_for_a_node_that_stops_and_the_rest_are_escalated(
    tmp_path: Path,
) -> None:
    good = _node(tmp_path, "ECU", ENDS_ON_SIGINT)
    stubborn = _node(tmp_path, "CTRL", IGNORES_STOP)
    notes: list[str] = []
    stop_all([good, stubborn], stop_timeout_s=1.0, note=notes.append)
    assert not good.alive and not stubborn.alive
    assert good.exit_code != 0 and stubborn.exit_code == -9  # KeyboardInterrupt; SIGKILL
    assert notes == [
        f"CTRL (pid {stubborn.pid}) still running 1 s after SIGINT: sending SIGTERM",
        f"CTRL (pid {stubborn.pid}) still running 1 s after SIGTERM: sending SIGKILL",
    ]


def test_a_node_not_reaped_after_sigkill_is_a_line_and_a_failure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    node = _node(tmp_path, "PLANT", IGNORES_STOP)
    assert node.process is not None
    real_wait = node.process.wait

    def stuck(timeout: float | None = None) -> int:
        raise subprocess.TimeoutExpired(node.argv, timeout or 0.0)

    monkeypatch.setattr(node.process, "wait", stuck)
    monkeypatch.setattr(supervisor, "KILL_WAIT_S", 0.1)
    notes: list[str] = []
    stop_all([node], stop_timeout_s=0.2, note=notes.append)  # no exception
    # stop_all's own poll reaped it meanwhile (only wait is faked): /proc has nothing to add
    assert notes[-1] == f"PLANT (pid {node.pid}) has not ended 0.1 s after SIGKILL"
    assert node.failed
    monkeypatch.undo()
    assert real_wait(timeout=10) == -9


def test_the_kernel_state_says_where_a_process_is_held() -> None:
    """What the note adds for a node that outlives SIGKILL: its state and wait channel."""
    child = subprocess.Popen(["sleep", "30"])
    try:
        # Until the child sits in its nanosleep: a read while it is still starting (exec, page
        # faults) can give "S (sleeping)" with no wait channel (once in CI).
        deadline = time.monotonic() + 5.0
        while not supervisor.kernel_state(child.pid).startswith(" (kernel: S (sleeping), in "):
            assert time.monotonic() < deadline, supervisor.kernel_state(child.pid)
            time.sleep(0.01)
        os.kill(child.pid, signal.SIGKILL)  # dead, not reaped yet: a zombie
        while "Z (zombie)" not in supervisor.kernel_state(child.pid):
            assert time.monotonic() < deadline, supervisor.kernel_state(child.pid)
            time.sleep(0.01)
        assert supervisor.kernel_state(child.pid) == " (kernel: Z (zombie))"
    finally:
        child.kill()
        child.wait()
    assert supervisor.kernel_state(child.pid) == ""  # reaped: /proc has nothing to tell
    assert supervisor.kernel_state(None) == ""
