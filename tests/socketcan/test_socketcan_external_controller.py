"""The path to a real interface: `bench up --without controller` plus `python -m controller` on
vcan0 close the loop as three bench nodes do; `bench record` (.log) reads back frame for frame."""

from __future__ import annotations

import itertools

import can
import pytest

from bench.contract.dbc import load_database
from tests.socketcan.conftest import Run
from tests.socketcan.test_socketcan_bench_up import assert_same_frames

pytestmark = pytest.mark.socketcan
DB = load_database()
HARD, SOFT, FAILSAFE = 0, 1, 3


def test_external_controller_closes_the_loop(external_controller_run: Run) -> None:
    run = external_controller_run
    assert run.bench is not None
    assert run.bench.returncode == 0, run.bench_log
    assert "CTRL  left out" in run.bench_log, run.bench_log
    assert run.extras["controller.rc"] in (0, -2, 130), run.extras["controller.out"]
    frames = run.frames()
    cmd_id = DB.message("DAMPER_CMD").frame_id
    state_id = DB.message("DAMPER_STATE").frame_id
    sensor_id = DB.message("SENS_ACCEL").frame_id
    commands = [f for f in frames if f.arbitration_id == cmd_id]
    assert len(commands) > 500, "the external controller sent too few commands"
    # Start-up: until 1 s after the first command the ECU may still be in its fail-safe.
    settled = commands[0].timestamp + 1.0
    states = [
        int(DB.db.decode_message(f.arbitration_id, f.data, decode_choices=False)["DamperState"])
        for f in frames
        if f.arbitration_id == state_id and f.timestamp > settled
    ]
    assert len(states) > 500
    assert {HARD, SOFT} <= set(states), set(states)
    # Under software emulation a process can stall for longer than the ECU's command timeout;
    # such a stall shows as a few FAILSAFE states. The loop must be closed all but briefly.
    # Measured (stop 30): 0.48 % and 0.51 % in two tier runs (1448 and 984 states after
    # start-up), once 5.05 % (990 states, a clean-clone CI run); the message says how they
    # came, in few long episodes (guest stalls) or in many short ones.
    failsafe_share = states.count(FAILSAFE) / len(states)
    runs = [len(list(g)) for state, g in itertools.groupby(states) if state == FAILSAFE]
    assert failsafe_share < 0.05, (
        f"{states.count(FAILSAFE)} FAILSAFE states of {len(states)} after start-up, in "
        f"{len(runs)} episodes, the longest {max(runs)} states"
    )
    # The commands that answered the plant's samples: those up to its last sensor frame (after
    # it the controller, still running, sends its safe command with the last echo on its own
    # deadline until the test stops it).
    last_sample = max(f.timestamp for f in frames if f.arbitration_id == sensor_id)
    answering = [f for f in commands if f.timestamp <= last_sample]
    echoes = {
        int(DB.db.decode_message(cmd_id, f.data, decode_choices=False)["EchoSensorCounter"])
        for f in answering[-300:]
    }
    assert len(echoes) == 16


def test_bench_record_log_reads_back_frame_for_frame(external_controller_run: Run) -> None:
    run = external_controller_run
    assert run.record_rc == 0, run.record_log
    logged = list(can.LogReader(str(run.record)))
    assert_same_frames(logged, run.frames())
