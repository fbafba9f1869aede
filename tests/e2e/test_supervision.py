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
from tests.e2e.conftest import start_bench, wait_until_up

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


BACKOFF_SPREAD_S = 0.15
"""Each wait is measured from the SIGKILL (the test's clock) to the start of the new process
(its start time in /proc, 10 ms resolution, on the same boot clock): the backoff plus the
watch loop's reaction. Measured waits (s) on 2 loaded cores, 4 runs: 0.500-0.515, 1.002-1.053
and 2.002-2.013 (at most 53 ms over the backoff; the bound is about 3x that). So each wait is
its backoff within this; a constant backoff (0.5, 0.5, 0.5) or a linear one (0.5, 1, 1.5)
fails. (On the bus the outages are 2.6-4.4 s: the node's start-up, which varies by a second
under load, hides the backoff.)"""


def started_at(pid: int) -> float:
    """A process's start on CLOCK_BOOTTIME (s), from /proc/PID/stat."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[19]) / os.sysconf("SC_CLK_TCK")


def test_backoff_doubles_with_every_restart_and_the_last_death_ends_the_run(
    tmp_path: Path, bus_args: list[str]
) -> None:
    """--max-restarts 3: the ECU killed four times is started again 0.5, 1 and 2 s after each
    of the first three deaths (said in the output, and measured from the kill to the new
    process's start), and the fourth death ends the run with exit code 1."""
    out = tmp_path / "up.out"
    bench = start_bench(
        ["up", "--duration", "90", "--quiet", "--strategy", "passive_soft", "--restart",
         "on-failure", "--max-restarts", "3", "--log-dir", str(tmp_path), *bus_args],
        out,
    )  # fmt: skip
    waits: list[float] = []
    try:
        pid = int(wait_for(out, r"ECU \(pid (\d+)\)").group(1))
        wait_until_up(bus_args)  # a node that dies before the run starts ends bench up
        for k in range(1, 5):
            time.sleep(1.0)
            os.kill(pid, signal.SIGKILL)
            killed = time.clock_gettime(time.CLOCK_BOOTTIME)
            if k < 4:
                pid = int(wait_for(out, rf"restart ECU \(pid (\d+)\).*#{k}\b").group(1))
                waits.append(started_at(pid) - killed)
        code = bench.wait(timeout=60)
    finally:
        if bench.poll() is None:
            bench.kill()
    text = out.read_text()
    assert code == 1, text
    for k, delay in enumerate(["0.5", "1", "2"], start=1):
        assert f"restarting in {delay} s ({k}/3)" in text, text
    assert re.search(r"ECU\s+killed by SIGKILL\s+.*restarts 3", text), text
    print("waits", [round(w, 3) for w in waits])
    for wait, backoff in zip(waits, (0.5, 1.0, 2.0), strict=True):
        assert backoff - 0.02 <= wait <= backoff + BACKOFF_SPREAD_S, waits


@pytest.mark.no_timing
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
