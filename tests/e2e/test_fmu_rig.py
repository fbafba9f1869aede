"""`bench up --fmu` with three real processes over udp_multicast: the C test plant
(tests/fmu/quarter_car) as the plant node's plant in real time and in lockstep (equal to
`bench sil --fmu` bit for bit), the node's fail-safe when the FMU's doStep fails, and road
parameters refused while the FMU makes its own road."""

from __future__ import annotations

import re
import signal
import time
from pathlib import Path

import can
import numpy as np
import pytest

from bench.contract.dbc import load_database
from bench.contract.signals import NodeState
from bench.sim.config import SilConfig
from bench.sim.loop import run_sil
from tests.e2e.conftest import one_line_error, run_bench, start_bench

pytestmark = pytest.mark.e2e
DB = load_database()
ID = {m.name: m.frame_id for m in DB.db.messages}


def _decode(msg: can.Message) -> dict[str, float]:
    return DB.db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)  # type: ignore[return-value]


def _frames(path: Path, name: str) -> list[can.Message]:
    return [m for m in can.LogReader(str(path)) if m.arbitration_id == ID[name]]


def _own_road_map(test_map: Path, tmp_path: Path) -> Path:
    text = test_map.read_text().replace('source = "bench"', 'source = "fmu"')
    text = text.replace('sample = "mid"\n', "")
    text = "\n".join(line for line in text.splitlines() if not line.startswith("road_"))
    path = tmp_path / "own_road.toml"
    path.write_text(text + "\n")
    return path


def _wait_for(bus_args: list[str], names: list[str], timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if run_bench(["get", *names, "--timeout", "1", *bus_args], timeout_s=30).returncode == 0:
            return
        time.sleep(0.5)
    raise AssertionError("the bench did not come up")


def test_bench_up_steps_the_c_fmu_in_real_time(
    tmp_path: Path, bus_args: list[str], test_fmu2: Path, test_map: Path
) -> None:
    """The rig with the FMU plant: sensor frames at their DBC rate, a closed loop, the road
    parameter taken (the twin of the own-road refusal below), a clean summary."""
    log = tmp_path / "run.log"
    out = tmp_path / "up.out"
    bench = start_bench(
        ["up", "--duration", "8", "--quiet", "--fmu", str(test_fmu2), "--fmu-map", str(test_map),
         "--record", str(log), "--log-dir", str(tmp_path), *bus_args],
        out,
    )  # fmt: skip
    try:
        _wait_for(bus_args, ["road.frequency_hz", "ecu.lag_tau_s", "minimax.lead_s"])
        got = run_bench(["set", "road.frequency_hz", "2", *bus_args], timeout_s=30)
        assert got.returncode == 0, got.stderr
        assert "PLANT acknowledged road.frequency_hz=2" in got.stdout
        assert bench.wait(timeout=90) == 0, out.read_text()
    finally:
        if bench.poll() is None:
            bench.kill()
    summary = out.read_text()
    assert re.search(r"PLANT\s+exit 0\s+steps \d+", summary), summary
    assert "FAILSAFE since" not in summary
    sens = _frames(log, "SENS_ACCEL")
    times = np.array([m.timestamp for m in sens])
    window = times[(times > times[0] + 1.0) & (times < times[-1] - 0.5)]
    # Kept at 10 %: measured 3 runs on 2 loaded cores, 0.002 %, 0.05 % and 5.3 % slow (the FMU
    # plant, 2.5x the built-in one's cost per step, fell behind by more than the 20-tick
    # catch-up); margin 1.9x over that run. This bound does not tell a 5 % frame drop; the
    # built-in plant's rates are checked at 2.5 % in test_bench_up.py.
    assert (len(window) - 1) / (window[-1] - window[0]) == pytest.approx(500.0, rel=0.1)
    loads = [_decode(m)["WheelLoad"] for m in _frames(log, "SENS_LOAD_TRAVEL")[-1000:]]
    assert 3000 < min(loads) < max(loads) < 5000  # the 1 cm sine around the static 4032 N
    states = {int(_decode(m)["DamperState"]) for m in _frames(log, "DAMPER_STATE")[-1000:]}
    assert {0, 1} <= states  # skyhook switches HARD and SOFT on the FMU's signals


@pytest.mark.no_timing
@pytest.mark.parametrize("sensors", ["ideal", "realistic"])
def test_lockstep_with_the_fmu_equals_bench_sil_fmu_bit_for_bit(
    tmp_path: Path, bus_args: list[str], test_fmu2: Path, test_map: Path, sensors: str
) -> None:
    trace = tmp_path / "trace.csv"
    fmu = ["--fmu", str(test_fmu2), "--fmu-map", str(test_map)]
    result = run_bench(
        ["up", "--lockstep", "--duration", "3", "--quiet", "--strategy", "minimax", *fmu,
         "--road", "sine:amp=0.01,freq=14", "--sensors", sensors, "--seed", "5",
         "--trace", str(trace), "--log-dir", str(tmp_path), *bus_args]
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    got = np.genfromtxt(trace, delimiter=",", names=True)
    sil = run_sil(
        SilConfig(
            road="sine:amp=0.01,freq=14", duration_s=3.0, settle_s=0.0, sensors=sensors, seed=5,
            fmu=str(test_fmu2), fmu_map=str(test_map),
        ),
        "minimax",
    )  # fmt: skip
    assert len(got) == len(sil.body_accel_mps2) == 3000
    for column, series in (
        ("body_accel_mps2", sil.body_accel_mps2),
        ("wheel_accel_mps2", sil.wheel_accel_mps2),
        ("wheel_load_n", sil.wheel_load_n),
        ("spring_travel_m", sil.spring_travel_m),
        ("current_a", sil.current_a),
    ):
        np.testing.assert_array_equal(got[column], series, err_msg=column)
    assert len(set(sil.current_a)) > 2  # the loop switched: the comparison is not trivial


def test_a_failing_fmu_puts_the_plant_node_in_its_fail_safe(
    tmp_path: Path, bus_args: list[str], test_fmu2: Path, test_map: Path
) -> None:
    """doStep fails at 3 s of plant time: from then on PLANT_STATUS says FAILSAFE and keeps
    coming, no sensor frame is sent, the controller goes DEGRADED and commands 0 % (hard), and
    the summary of bench up names the FMU's reason. Before the failure the same run is the
    healthy twin: sensors flowing, the plant in RUN, the controller commanding both ways."""
    failing = tmp_path / "fail.toml"
    failing.write_text(test_map.read_text() + "\n[parameters]\nfail_at = 3.0\n")
    log = tmp_path / "run.log"
    result = run_bench(
        ["up", "--duration", "7", "--quiet", "--strategy", "skyhook", "--fmu", str(test_fmu2),
         "--fmu-map", str(failing), "--record", str(log), "--log-dir", str(tmp_path), *bus_args]
    )  # fmt: skip
    assert result.returncode == 0, result.stderr + result.stdout
    row = re.search(r"^  PLANT .*?(?=^  ECU )", result.stdout, re.S | re.M)  # with its lines
    assert row and "exit 0" in row[0], result.stdout
    assert "FAILSAFE since t = 3.000 s: FMU QuarterCarTest: doStep from t = 3.000000 s" in row[0]
    assert "injected failure" in row[0]
    logged = (tmp_path / "plant.log").read_text()
    assert logged.count("stopped stepping and sending sensor frames") == 1

    status = [(m.timestamp, _decode(m)) for m in _frames(log, "PLANT_STATUS")]
    failed = [t for t, s in status if int(s["NodeState"]) == NodeState.FAILSAFE]
    assert failed, "no PLANT_STATUS with NodeState FAILSAFE"
    t_fail = failed[0]
    before = [s for t, s in status if t < t_fail - 0.5]
    running = [int(s["NodeState"]) == NodeState.RUN for s in before]
    assert len(running) > 10 and np.mean(running) > 0.8  # (a stall may make it DEGRADED)
    assert all(int(s["NodeState"]) != NodeState.FAILSAFE for s in before)
    after = [(t, s) for t, s in status if t >= t_fail]
    stopping = int(NodeState.STOPPING)
    assert all(int(s["NodeState"]) in (NodeState.FAILSAFE, stopping) for _t, s in after)
    assert after[-1][0] - t_fail > 2.5  # the heartbeat went on to the end of the run
    assert len(after) > 20
    for name in ("SENS_ACCEL", "SENS_LOAD_TRAVEL"):
        times = [m.timestamp for m in _frames(log, name)]
        assert sum(t < t_fail for t in times) > 1000  # the twin: flowing before
        assert all(t < t_fail for t in times), name  # none after the failure
    ctrl = [(m.timestamp, _decode(m)) for m in _frames(log, "CTRL_STATUS")]
    assert any(int(s["NodeState"]) == NodeState.DEGRADED for t, s in ctrl if t > t_fail + 0.1)
    duties_after = [_decode(m)["PwmDuty"] for m in _frames(log, "DAMPER_CMD")
                    if m.timestamp > t_fail + 0.1]  # fmt: skip
    duties_before = [_decode(m)["PwmDuty"] for m in _frames(log, "DAMPER_CMD")
                     if t_fail - 2.0 < m.timestamp < t_fail]  # fmt: skip
    assert len(duties_after) > 500 and set(duties_after) == {0.0}  # hard, every 2 ms
    assert len(set(duties_before)) > 1  # the twin: skyhook commanding both ways


def test_a_road_parameter_is_refused_while_the_fmu_makes_its_own_road(
    tmp_path: Path, bus_args: list[str], test_fmu2: Path, test_map: Path
) -> None:
    own = _own_road_map(test_map, tmp_path)
    out = tmp_path / "up.out"
    bench = start_bench(
        ["up", "--duration", "60", "--quiet", "--fmu", str(test_fmu2), "--fmu-map", str(own),
         "--log-dir", str(tmp_path), *bus_args],
        out,
    )  # fmt: skip
    try:
        _wait_for(bus_args, ["ecu.lag_tau_s", "minimax.lead_s"])
        refused = run_bench(["set", "road.frequency_hz", "5", *bus_args], timeout_s=30)
        one_line_error(refused, "PLANT refused road.frequency_hz=5: bad value")
        got = run_bench(["get", "road.amplitude_m", *bus_args], timeout_s=30)
        missing = "road.amplitude_m = not in the running model (PLANT)"
        assert got.returncode == 0 and missing in got.stdout, got.stderr
        bench.send_signal(signal.SIGINT)
        assert bench.wait(timeout=60) == 0, out.read_text()
    finally:
        if bench.poll() is None:
            bench.kill()
    log = (tmp_path / "plant.log").read_text()
    assert "road.frequency_hz does not apply: the FMU QuarterCarTest makes its own road" in log
    assert re.search(r"PLANT\s+exit 0", out.read_text())
