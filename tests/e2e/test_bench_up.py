"""`bench up` with three real processes over udp_multicast: closed loop, rates, runtime
control, lockstep equality with `bench sil`, real time against SIL, a dead controller."""

from __future__ import annotations

import os
import re
import signal
import time
from collections import defaultdict
from pathlib import Path

import can
import numpy as np
import pytest

from bench.contract.dbc import load_database
from bench.sim.config import SilConfig
from bench.sim.loop import run_sil
from bench.sim.metrics import compute_metrics
from tests.e2e.conftest import run_bench, start_bench, wait_until_up

pytestmark = pytest.mark.e2e
DB = load_database()


def read_log(path: Path) -> list[can.Message]:
    return list(can.LogReader(str(path)))


def frames_by_name(frames: list[can.Message]) -> dict[str, list[can.Message]]:
    out: dict[str, list[can.Message]] = defaultdict(list)
    ids = {m.frame_id: m.name for m in DB.db.messages}
    for f in frames:
        if f.arbitration_id in ids:
            out[ids[f.arbitration_id]].append(f)
    return out


def decode(msg: can.Message) -> dict[str, float]:
    return DB.db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)  # type: ignore[return-value]


RATE_REL = 0.025
"""Each cyclic message's steady-state rate in the recording against the DBC's cycle time (was
10 %). Measured, 3 runs on 2 loaded cores: within 0.03 % for every message in two runs; in the
third SENS_ACCEL and SENS_LOAD_TRAVEL 1.14 % slow and DAMPER_CMD 0.35 % (samples lost to a
stall: after more than 20 overdue ticks the nodes drop the rest, as documented). Margin 2.2x
over that worst run; a sender dropping 5 % of its frames, or running at 2.1 instead of 2 ms,
fails."""


def ctrl_strategies(frames: list[can.Message]) -> list[int]:
    """The strategy the controller reports in its status page 2 (CTRL_STATUS), in order."""
    fid = DB.message("CTRL_STATUS").frame_id
    pages = (decode(m) for m in frames if m.arbitration_id == fid)
    return [int(v["Strategy"]) for v in pages if int(v["Page"]) == 2]


def test_bench_up_closed_loop_rates_and_summary(tmp_path: Path, bus_args: list[str]) -> None:
    log = tmp_path / "run.log"
    result = run_bench(
        ["up", "--duration", "6", "--quiet", "--record", str(log), "--log-dir", str(tmp_path),
         "--publish-truth", *bus_args]
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    summary = result.stdout
    for node in ("PLANT", "ECU", "CTRL"):
        assert re.search(rf"{node}\s+exit 0\s+steps \d+, overruns \d+", summary), summary
    frames = read_log(log)
    by_name = frames_by_name(frames)
    t0 = frames[0].timestamp
    for message in DB.cyclic_messages():
        if DB.is_optional(message.name) or message.name == "BENCH_STATUS":
            continue  # on-demand messages; bench up's own heartbeat is not on its recording
        seen = by_name[message.name]
        # Steady state: from 1 s after the first frame to 0.5 s before the end.
        times = np.array([f.timestamp - t0 for f in seen])
        window = times[(times > 1.0) & (times < times.max() - 0.5)]
        span = window.max() - window.min()
        rate = (len(window) - 1) / span
        expected = 1000.0 / message.cycle_time
        assert rate == pytest.approx(expected, rel=RATE_REL), (message.name, rate, expected)
    truth = by_name["PLANT_TRUTH"]
    assert abs(len(truth) - len(by_name["SENS_ACCEL"])) < 5  # one per sample when asked for
    # Closed loop: commands answer samples and the damper moves between its states.
    states = {int(decode(m)["DamperState"]) for m in by_name["DAMPER_STATE"][-1000:]}
    assert {0, 1} <= states  # skyhook switches HARD and SOFT
    echoes = [int(decode(m)["EchoSensorCounter"]) for m in by_name["DAMPER_CMD"][-200:]]
    assert len(set(echoes)) == 16


def damper_states(frames: list[can.Message], t_from: float, t_to: float) -> np.ndarray:
    values = [
        int(decode(m)["DamperState"])
        for m in frames
        if m.arbitration_id == DB.message("DAMPER_STATE").frame_id and t_from <= m.timestamp < t_to
    ]
    return np.array(values)


def test_bench_set_strategy_changes_the_damper_pattern(tmp_path: Path, bus_args: list[str]) -> None:
    log = tmp_path / "run.log"
    bench = start_bench(
        ["up", "--duration", "60", "--quiet", "--strategy", "passive_soft", "--record", str(log),
         "--log-dir", str(tmp_path), *bus_args],
        tmp_path / "up.out",
    )  # fmt: skip
    try:
        wait_until_up(bus_args)
        time.sleep(3.0)  # some seconds of passive soft after the ECU left its start-up fail-safe
        switched_at = time.time()
        result = run_bench(["set", "strategy", "passive_hard", *bus_args], timeout_s=30)
        assert result.returncode == 0, result.stderr
        assert "CTRL acknowledged strategy=passive_hard" in result.stdout
        acknowledged_at = time.time()
        param = run_bench(["set", "minimax.lead_s", "0.02", *bus_args], timeout_s=30)
        assert param.returncode == 0, param.stderr
        got = run_bench(["get", "minimax.lead_s", "road.frequency_hz", *bus_args], timeout_s=30)
        assert got.returncode == 0, got.stderr
        assert "minimax.lead_s = 0.02" in got.stdout and "road.frequency_hz = 1.3" in got.stdout
        bad = run_bench(["set", "minimax.lead_s", "-5", *bus_args], timeout_s=30)
        assert bad.returncode == 2 and "refused" in bad.stderr
        time.sleep(3.0)
        bench.send_signal(signal.SIGINT)  # Ctrl-C: graceful stop, exit 0
        assert bench.wait(timeout=60) == 0, (tmp_path / "up.out").read_text()
    finally:
        if bench.poll() is None:
            bench.kill()
    assert "bench up summary: interrupted" in (tmp_path / "up.out").read_text()
    frames = read_log(log)
    before = damper_states(frames, switched_at - 2.0, switched_at)
    after = damper_states(frames, acknowledged_at + 0.1, acknowledged_at + 2.1)
    assert len(before) > 500 and len(after) > 500
    assert np.mean(before == 1) > 0.95, np.unique(before, return_counts=True)  # SOFT
    assert np.mean(after == 0) > 0.95, np.unique(after, return_counts=True)  # HARD
    ctrl_status = [
        decode(m) for m in frames if m.arbitration_id == DB.message("CTRL_STATUS").frame_id
    ]
    strategies = {int(s["Strategy"]) for s in ctrl_status if int(s["Page"]) == 2}
    assert {DB.strategy_ids["passive_soft"], DB.strategy_ids["passive_hard"]} <= strategies


@pytest.mark.no_timing
@pytest.mark.parametrize("sensors", ["ideal", "realistic"])
def test_lockstep_equals_sil_sample_for_sample(
    tmp_path: Path, bus_args: list[str], sensors: str
) -> None:
    trace = tmp_path / "trace.csv"
    result = run_bench(
        ["up", "--lockstep", "--duration", "3", "--quiet", "--strategy", "minimax",
         "--road", "sine:amp=0.01,freq=14", "--sensors", sensors, "--seed", "5",
         "--trace", str(trace), "--log-dir", str(tmp_path), *bus_args]
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    got = np.genfromtxt(trace, delimiter=",", names=True)
    sil = run_sil(
        SilConfig(
            road="sine:amp=0.01,freq=14", duration_s=3.0, settle_s=0.0, sensors=sensors, seed=5
        ),
        "minimax",
    )
    assert len(got) == len(sil.body_accel_mps2) == 3000
    np.testing.assert_array_equal(got["body_accel_mps2"], sil.body_accel_mps2)
    np.testing.assert_array_equal(got["wheel_load_n"], sil.wheel_load_n)
    np.testing.assert_array_equal(got["current_a"], sil.current_a)


LIVE_VS_SIL_REL = 0.01
"""Real time against SIL, RMS body acceleration and wheel-load std of the default scenario
(skyhook, 1.3 Hz; was 5 %). Measured, 3 runs on 2 loaded cores (plant overruns 9-13 %):
0.11-0.18 % (body) and 0.10-0.17 % (wheel load) (issue 16 cites 0.034 %). Margin 5.7x
over the worst run. The nearest wrong strategy, passive_hard, differs from skyhook here by
2.9 % (body) and 2.5 % (wheel load) in SIL and fails; "switching" gives skyhook's figures
exactly in this scenario, which is why the strategy is also read back from CTRL_STATUS."""


def test_real_time_run_stays_close_to_sil(tmp_path: Path, bus_args: list[str]) -> None:
    trace, log = tmp_path / "trace.csv", tmp_path / "run.log"
    result = run_bench(
        ["up", "--duration", "20", "--quiet", "--trace", str(trace), "--record", str(log),
         "--log-dir", str(tmp_path), *bus_args]
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    # The strategy the rig ran, read back from the controller's status: skyhook all along.
    # (Needed besides the figures: in this scenario "switching" gives skyhook's figures
    # exactly, as its MiniMax threshold is never reached.)
    strategies = ctrl_strategies(read_log(log))
    assert len(strategies) >= 15, strategies  # page 2 comes every 0.8 s
    assert set(strategies) == {DB.strategy_ids["skyhook"]}, strategies
    got = np.genfromtxt(trace, delimiter=",", names=True)
    live = compute_metrics(
        got["time_s"], got["body_accel_mps2"], got["wheel_load_n"], got["spring_travel_m"],
        got["current_a"], 4031.91, 3.0,
    )  # fmt: skip
    sil = run_sil(SilConfig(duration_s=len(got) / 1000.0, settle_s=3.0), "skyhook").metrics
    for key in ("body_accel_rms_mps2", "wheel_load_std_n"):
        assert live[key] == pytest.approx(sil[key], rel=LIVE_VS_SIL_REL), (key, live[key], sil[key])


def test_killed_controller_is_reported_and_ecu_fails_safe(
    tmp_path: Path, bus_args: list[str]
) -> None:
    log = tmp_path / "run.log"
    out = tmp_path / "up.out"
    bench = start_bench(
        ["up", "--duration", "30", "--quiet", "--record", str(log), "--log-dir", str(tmp_path),
         *bus_args],
        out,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        pid = None
        while time.monotonic() < deadline and pid is None:
            time.sleep(0.2)
            found = re.search(r"CTRL \(pid (\d+)\)", out.read_text())
            if found and log.exists() and log.stat().st_size > 20_000:
                pid = int(found.group(1))
        assert pid is not None, out.read_text()
        time.sleep(1.0)
        killed_at = time.monotonic()
        os.kill(pid, signal.SIGKILL)
        reported_after = None
        while time.monotonic() - killed_at < 10:
            if "node CTRL died" in out.read_text():
                reported_after = time.monotonic() - killed_at
                break
            time.sleep(0.01)
        code = bench.wait(timeout=30)
    finally:
        if bench.poll() is None:
            bench.kill()
    text = out.read_text()
    assert code != 0
    assert "node CTRL died (killed by SIGKILL)" in text
    assert reported_after is not None and reported_after < 1.0, text
    frames = read_log(log)
    last_states = [
        decode(m) for m in frames if m.arbitration_id == DB.message("DAMPER_STATE").frame_id
    ][-20:]
    assert last_states and all(int(s["DamperState"]) == 3 for s in last_states)  # FAILSAFE
    assert all(s["Current"] < 0.01 for s in last_states[-5:])  # 0 A: hard
    assert all(int(s["FaultCmdTimeout"]) == 1 for s in last_states)
