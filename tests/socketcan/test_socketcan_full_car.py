"""The full car on a real vcan0 with the CAN FD MTU: `bench up --vehicle full` over the FD
profile (its loop slowed to 10 ms, as every run of this tier), seen by candump and recorded by
`bench record --fd`: the loop frames are CAN FD frames with bit-rate switch and their DBC
lengths, each with a good E2E CRC, the loop is closed (echoed counters), the car at rest sits
on its static wheel loads, and the recording holds the same FD frames as candump."""

from __future__ import annotations

import re
from collections import defaultdict

import can
import pytest

from bench.contract import vehicle
from bench.contract.dbc import load_database
from bench.contract.e2e import crc_ok
from tests.socketcan.conftest import FULL_CAR_FD_DBC, Frame, Run
from tests.socketcan.test_socketcan_bench_up import assert_same_frames

pytestmark = pytest.mark.socketcan
DB = load_database(FULL_CAR_FD_DBC)
LOOP = ("SENS_CAR", "DAMPER_CMD4", "DAMPER_STATE4")
STATIC_N = {
    "FL": vehicle.STATIC_WHEEL_LOAD_FRONT_N,
    "FR": vehicle.STATIC_WHEEL_LOAD_FRONT_N,
    "RL": vehicle.STATIC_WHEEL_LOAD_REAR_N,
    "RR": vehicle.STATIC_WHEEL_LOAD_REAR_N,
}


def by_name(frames: list[Frame]) -> dict[str, list[Frame]]:
    names = {DB.message(n).frame_id: n for n in LOOP}
    out: dict[str, list[Frame]] = defaultdict(list)
    for f in frames:
        if f.arbitration_id in names:
            out[names[f.arbitration_id]].append(f)
    return out


def test_the_full_car_runs_on_fd_frames_with_good_e2e(full_car_run: Run) -> None:
    run = full_car_run
    assert run.bench is not None and run.bench.returncode == 0, run.bench_log
    for node in ("PLANT", "ECU", "CTRL"):
        assert re.search(rf"{node}\s+exit 0\s+steps [1-9]\d*, ", run.bench_log), run.bench_log
    frames = by_name(run.frames())
    for name in LOOP:
        message = DB.message(name)
        got = frames[name]
        assert len(got) > 200, (name, len(got))
        assert all(f.fd_flags is not None and f.fd_flags & 1 for f in got), name  # FD, BRS
        assert {len(f.data) for f in got} == {message.length}, name
        data_id = DB.e2e_data_id(name)
        assert all(crc_ok(data_id, f.data) for f in got), name
    # Closed loop: the commands echo the plant's samples, the states the commands.
    cmds = [DB.db.decode_message(DB.message("DAMPER_CMD4").frame_id, f.data)
            for f in frames["DAMPER_CMD4"][-200:]]  # fmt: skip
    assert len({int(c["EchoSensorCounter"]) for c in cmds}) == 16
    states = [DB.db.decode_message(DB.message("DAMPER_STATE4").frame_id, f.data)
              for f in frames["DAMPER_STATE4"][-200:]]  # fmt: skip
    assert len({int(s["EchoCmdCounter"]) for s in states}) == 16


def test_the_car_at_rest_sits_on_its_static_wheel_loads(full_car_run: Run) -> None:
    sens = by_name(full_car_run.frames())["SENS_CAR"]
    frame_id = DB.message("SENS_CAR").frame_id
    late = [DB.db.decode_message(frame_id, f.data) for f in sens[len(sens) // 2 :]]
    assert len(late) > 100
    for corner, static in STATIC_N.items():
        loads = [float(v[f"WheelLoad{corner}"]) for v in late]
        mean = sum(loads) / len(loads)
        assert abs(mean - static) < 0.01 * static, (corner, mean, static)


def test_bench_record_keeps_the_fd_frames_candump_saw(full_car_run: Run) -> None:
    run = full_car_run
    assert run.record_rc == 0, run.record_log
    logged = [m for m in can.LogReader(str(run.record)) if not m.is_error_frame]
    ids = {DB.message(n).frame_id for n in LOOP}
    loop = [m for m in logged if m.arbitration_id in ids]
    assert loop and all(m.is_fd and m.bitrate_switch for m in loop)
    assert_same_frames(logged, run.frames())  # FD and classic (status) frames alike
