"""`bench up` with three node processes on vcan0, observed by can-utils and python-can:
closed loop and summary, candump + `cantools decode`, a strategy switch by cansend, and a
`bench record` BLF log read back frame for frame."""

from __future__ import annotations

import re
import subprocess
import sys
from collections import defaultdict

import can
import pytest

from bench.contract.dbc import load_database
from tests.socketcan.conftest import DBC, ROOT, Frame, Run

pytestmark = pytest.mark.socketcan
DB = load_database()
STATIC_WHEEL_LOAD_N = 4032.0


def ids_of(*names: str) -> set[int]:
    return {DB.message(name).frame_id for name in names}


def decode(frame: Frame) -> dict[str, float]:
    return DB.db.decode_message(frame.arbitration_id, frame.data, decode_choices=False)  # type: ignore[return-value]


def by_id(frames: list[Frame]) -> dict[int, list[Frame]]:
    out: dict[int, list[Frame]] = defaultdict(list)
    for f in frames:
        out[f.arbitration_id].append(f)
    return out


def test_bench_up_closed_loop_heartbeats_and_summary(rest_run: Run) -> None:
    assert rest_run.bench is not None
    assert rest_run.bench.returncode == 0, rest_run.bench_log
    summary = rest_run.bench_log
    assert "bench up summary: duration" in summary, summary
    assert "bus socketcan vcan0" in summary, summary
    # Given no bus, bench up and bench record found vcan0 by themselves (the embedded default).
    # (fd=True: vcan0 has the CAN FD MTU, scripts/setup_vcan.sh sets it.)
    assert re.search(r"bus socketcan vcan0 (fd=True )?\(default: vcan0\)", summary), summary
    assert re.search(r"record: socketcan vcan0 (fd=True )?\(default: vcan0\)", rest_run.record_log)
    for node in ("PLANT", "ECU", "CTRL"):
        assert re.search(rf"{node}\s+exit 0\s+steps [1-9]\d*, ", summary), summary
    frames = by_id(rest_run.frames())
    for name in ("PLANT_STATUS", "ECU_STATUS", "CTRL_STATUS", "BENCH_STATUS"):
        assert len(frames[DB.message(name).frame_id]) >= 5, f"too few {name} heartbeats"
    # Closed loop: the controller's commands answer the plant's samples (echoed counters) and
    # the ECU applies them.
    commands = frames[DB.message("DAMPER_CMD").frame_id]
    states = frames[DB.message("DAMPER_STATE").frame_id]
    assert len(commands) > 100 and len(states) > 100
    echoes = {int(decode(f)["EchoSensorCounter"]) for f in commands[-300:]}
    assert len(echoes) == 16


def test_candump_capture_decodes_with_cantools(rest_run: Run) -> None:
    wanted = ids_of("SENS_ACCEL", "SENS_LOAD_TRAVEL", "DAMPER_CMD", "DAMPER_STATE", "CTRL_STATUS")
    lines = rest_run.capture.read_text().splitlines()
    # The second half of the run (steady state); a subset keeps the emulated decode short.
    steady = [line for line in lines[len(lines) // 2 :] if int(line.split()[2][:3], 16) in wanted]
    sample = "\n".join(steady[-3000:]) + "\n"
    result = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", "--single-line", str(DBC)],
        input=sample, capture_output=True, text=True, timeout=300, cwd=str(ROOT), check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    decoded = [line for line in result.stdout.splitlines() if " :: " in line]
    assert len(decoded) > 1000, result.stdout[-2000:]
    seen = {line.split(" :: ")[1].split("(")[0] for line in decoded}
    assert {"SENS_ACCEL", "SENS_LOAD_TRAVEL", "DAMPER_CMD", "DAMPER_STATE"} <= seen, seen
    for line in decoded[:200]:
        name = line.split(" :: ")[1].split("(")[0]
        for signal in DB.message(name).signals:
            if not signal.multiplexer_ids:
                assert f"{signal.name}: " in line, (signal.name, line)
    loads = [
        float(m[1])
        for line in decoded
        if (m := re.search(r"SENS_LOAD_TRAVEL\(.*WheelLoad: ([-0-9.]+) N", line))
    ]
    assert len(loads) > 200
    mean = sum(loads) / len(loads)
    assert mean == pytest.approx(STATIC_WHEEL_LOAD_N, rel=0.03), mean
    travel = [
        float(m[1]) for line in decoded if (m := re.search(r"SpringTravel: ([-0-9.e]+) m", line))
    ]
    assert max(abs(t) for t in travel) < 0.01  # at rest: near the static equilibrium


def test_cansend_switches_the_running_controllers_strategy(rest_run: Run) -> None:
    sent_at = rest_run.extras["cansend_time"]
    assert isinstance(sent_at, float)
    frames = rest_run.frames()
    ctrl_ctrl = [f for f in frames if f.arbitration_id == 0x080]
    assert [f"080#{f.data.hex().upper()}" for f in ctrl_ctrl] == [rest_run.extras["cansend_frame"]]
    page2 = [
        (f.timestamp, decode(f))
        for f in frames
        if f.arbitration_id == DB.message("CTRL_STATUS").frame_id and f.data[1] >> 4 == 2
    ]
    before = [v for t, v in page2 if t < ctrl_ctrl[0].timestamp]
    after = [v for t, v in page2 if t > ctrl_ctrl[0].timestamp + 0.3]
    assert before and after, "no CTRL_STATUS page 2 before and after the cansend frame"
    assert int(before[-1]["Strategy"]) == DB.strategy_ids["skyhook"]
    last = after[-1]
    assert int(last["Strategy"]) == DB.strategy_ids["minimax"], last
    assert int(last["AckCounter"]) == 5 and int(last["AckResult"]) == 1, last
    commands = [
        decode(f)
        for f in frames
        if f.arbitration_id == DB.message("DAMPER_CMD").frame_id
        and f.timestamp > ctrl_ctrl[0].timestamp + 0.3
    ]
    assert commands and int(commands[-1]["Strategy"]) == DB.strategy_ids["minimax"]


def assert_same_frames(logged: list[can.Message], captured: list[Frame]) -> None:
    """The recorder's frames are candump's capture over the same span, frame for frame.

    Frames are matched by id, data and kernel receive timestamp (within 10 us: candump prints
    microseconds, python-can keeps nanoseconds in a float), not by file position: on a
    multi-CPU vcan two frames sent at the same moment by processes on different CPUs can reach
    two receiving sockets in either order, but each carries one kernel timestamp for all
    sockets. Every frame candump saw in the recorder's span must be in the recording, and the
    frames of each id must keep their order. A frame only the recorder has means candump lost it
    (its socket overflowed while the emulated guest was busy): allowed below 1 %."""
    import bisect
    from collections import defaultdict

    assert len(logged) > 500, f"only {len(logged)} frames recorded"
    assert all(not m.is_extended_id and m.dlc == len(m.data) for m in logged)
    t_first, t_last = logged[0].timestamp - 0.0005, logged[-1].timestamp + 0.0005
    window = [f for f in captured if t_first <= f.timestamp <= t_last]
    recorded: dict[tuple[int, bytes], list[float]] = defaultdict(list)
    for m in logged:
        recorded[(m.arbitration_id, bytes(m.data))].append(m.timestamp)
    for times in recorded.values():
        times.sort()
    used: set[tuple[tuple[int, bytes], int]] = set()
    lost_by_recorder = 0
    for f in window:
        times = recorded.get((f.arbitration_id, f.data), [])
        i = bisect.bisect_left(times, f.timestamp - 10e-6)
        while i < len(times) and ((f.arbitration_id, f.data), i) in used:
            i += 1
        if i < len(times) and abs(times[i] - f.timestamp) <= 10e-6:
            used.add(((f.arbitration_id, f.data), i))
        else:
            lost_by_recorder += 1
    lost_by_candump = len(logged) - len(used)
    assert lost_by_recorder == 0, (
        f"{lost_by_recorder} of {len(window)} frames candump saw are not in the recording "
        f"(and {lost_by_candump} recorded frames candump did not see)"
    )
    assert lost_by_candump < 0.01 * len(logged), f"candump lost {lost_by_candump} frames"
    # Frames of one id come from one sender and must keep their order in the recording. (Across
    # senders the kernel stamps frames when they are sent, and an emulated guest can stall a
    # sender between stamp and delivery: timestamps of different ids need not be monotonic.)
    last_by_id: dict[int, float] = {}
    for m in logged:
        previous = last_by_id.get(m.arbitration_id)
        assert previous is None or m.timestamp >= previous, (hex(m.arbitration_id), m.timestamp)
        last_by_id[m.arbitration_id] = m.timestamp


def test_bench_record_blf_reads_back_frame_for_frame(rest_run: Run) -> None:
    assert rest_run.record_rc == 0, rest_run.record_log
    assert "frames written" in rest_run.record_log, rest_run.record_log
    logged = list(can.LogReader(str(rest_run.record)))
    assert_same_frames(logged, rest_run.frames())
