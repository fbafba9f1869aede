"""Supervision: `bench up --restart on-failure` restarts a node that died while the others keep
running, with bounded retries, and the ECU holds fail-safe until the controller is back and a
run of good commands has arrived (recover_good_cmds = 5)."""

from __future__ import annotations

import os
import re
import signal
import time
from pathlib import Path

import can
import pytest

from bench.contract.dbc import load_database
from bench.contract.faults import FaultKind
from tests.e2e.conftest import start_bench

pytestmark = pytest.mark.e2e
DB = load_database()
FAILSAFE = 3


def wait_for(path: Path, pattern: str, timeout_s: float = 90.0) -> re.Match[str]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = re.search(pattern, path.read_text())
        if found:
            return found
        time.sleep(0.1)
    raise AssertionError(f"{pattern!r} not in {path.read_text()}")


IN_FLIGHT_S = 0.05
"""A command may still be on its way when the kill marker is recorded (sent between the marker
and the SIGKILL); later ones can only come from the restarted controller."""


def test_restart_on_failure_bounded_and_ecu_holds_failsafe(
    tmp_path: Path, bus_args: list[str]
) -> None:
    log, out = tmp_path / "run.log", tmp_path / "up.out"
    bench = start_bench(
        ["up", "--duration", "60", "--quiet", "--strategy", "passive_soft", "--restart",
         "on-failure", "--max-restarts", "1", "--fault", "kill:controller@2s", "--record",
         str(log), "--log-dir", str(tmp_path), *bus_args],
        out,
    )  # fmt: skip
    try:
        ecu_pid = int(wait_for(out, r"ECU \(pid (\d+)\)").group(1))
        wait_for(out, r"restart CTRL \(pid \d+\)")  # the injected kill, restarted
        wait_for(out, r"t=\d+\.\d+ s fault restart CTRL")
        time.sleep(4.0)  # the controller comes up again and the loop closes
        os.kill(ecu_pid, signal.SIGKILL)  # a crash the bench did not inject: restarted once
        new_pid = int(wait_for(out, r"restart ECU \(pid (\d+)\)").group(1))
        time.sleep(4.0)
        os.kill(new_pid, signal.SIGKILL)  # and again: beyond --max-restarts 1, the run ends
        code = bench.wait(timeout=60)
    finally:
        if bench.poll() is None:
            bench.kill()
    text = out.read_text()
    assert code == 1, text  # a node died that the bench did not kill itself
    assert "node ECU died (killed by SIGKILL)" in text
    assert re.search(r"CTRL\s+exit 0\s+.*restarts 1 \(killed by SIGKILL \(bench\)\)", text), text
    assert re.search(r"ECU\s+killed by SIGKILL\s+.*restarts 1", text), text
    assert re.search(r"PLANT\s+exit 0", text), text  # kept running throughout

    frames = list(can.LogReader(str(log)))
    fault_id = DB.message("BENCH_FAULT").frame_id
    kill = next(
        f for f in frames
        if f.arbitration_id == fault_id
        and DB.db.decode_message(fault_id, f.data)["FaultKind"] == "KILL"
    )  # fmt: skip
    assert int(DB.db.decode_message(fault_id, kill.data, decode_choices=False)["FaultKind"]) == (
        FaultKind.KILL
    )
    cmd_id, state_id = DB.message("DAMPER_CMD").frame_id, DB.message("DAMPER_STATE").frame_id
    plant_status = DB.message("PLANT_STATUS").frame_id
    after = [f for f in frames if f.timestamp > kill.timestamp]
    # The ECU fails safe after the kill and holds it while no command comes.
    # bench up sends the marker, then the SIGKILL: a command the controller sent in between may
    # follow the marker (seen once: 38 us after it). At most one such, within IN_FLIGHT_S.
    in_flight = [
        f for f in after
        if f.arbitration_id == cmd_id and f.timestamp - kill.timestamp <= IN_FLIGHT_S
    ]  # fmt: skip
    assert len(in_flight) <= 1, [f.timestamp - kill.timestamp for f in in_flight]
    first_cmd = next(
        i for i, f in enumerate(after)
        if f.arbitration_id == cmd_id and f.timestamp - kill.timestamp > IN_FLIGHT_S
    )  # fmt: skip
    gap = after[first_cmd].timestamp - kill.timestamp
    assert gap > 0.5  # the restart took its backoff and start-up time
    states = [
        int(DB.db.decode_message(state_id, f.data, decode_choices=False)["DamperState"])
        for f in after[:first_cmd]
        if f.arbitration_id == state_id
    ]
    assert len(states) > 100 and all(s == FAILSAFE for s in states[30:])
    # The plant kept running while the controller was away.
    assert sum(f.arbitration_id == plant_status for f in after[:first_cmd]) >= 4
    # It leaves fail-safe only after 5 good commands in a row.
    cmds = 0
    for f in after[first_cmd:]:
        if f.arbitration_id == cmd_id:
            cmds += 1
        elif f.arbitration_id == state_id:
            state = int(DB.db.decode_message(state_id, f.data, decode_choices=False)["DamperState"])
            if state != FAILSAFE:
                break
    assert cmds >= 5


@pytest.mark.parametrize(
    ("module", "extra", "needle"),
    [
        ("ecu_sim", [], "ecu_sim emulates a node and refuses to transmit on socketcan can0"),
        ("rt_plant", [], "rt_plant emulates a node and refuses to transmit on socketcan can0"),
        ("ecu_sim", ["--allow-real-bus"], "cannot open CAN bus socketcan can0"),
        ("controller", [], "cannot open CAN bus socketcan can0"),  # the controller may
    ],
)
def test_real_bus_guard(module: str, extra: list[str], needle: str) -> None:
    """Plant and ECU emulators refuse a non-virtual interface without --allow-real-bus; the
    controller is the node meant for a real bus (here can0 does not exist: a one-line error)."""
    import subprocess
    import sys

    from tests.e2e.conftest import ROOT

    env = dict(os.environ, PYTHONPATH=str(ROOT))
    result = subprocess.run(
        [sys.executable, "-m", module, "--interface", "socketcan", "--channel", "can0",
         "--duration", "1", *extra],
        capture_output=True, text=True, timeout=60, env=env, cwd=ROOT,
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.strip().splitlines() if "error" in line]
    assert len(lines) == 1 and needle in lines[0], result.stderr
    assert "Traceback" not in result.stderr
