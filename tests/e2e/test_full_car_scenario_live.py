"""A full-car scenario on the live bench (real node processes over udp_multicast, CAN FD):
`bench run --live` starts `bench up --vehicle full`, drives the schedule and the parameter
change over the bus, and its report per corner (from the recording's PLANT_TRUTH4 frames)
agrees with the SIL of the same scenario; the controller's own CTRL_STATUS shows the change."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bench.analysis.loading import load_runs
from bench.analysis.runs import runs_from_full_car_sil
from bench.analysis.segments import segments
from bench.contract.dbc import load_database
from bench.scenario.format import load_scenario
from bench.scenario.runner import run_full_car_scenario_sil
from tests.e2e.conftest import ROOT, run_bench, run_live_scenario

pytestmark = pytest.mark.e2e
DB = load_database(vehicle="full")
PATH = ROOT / "scenarios" / "full_car_live_short.toml"
CORNERS = ("FL", "FR", "RL", "RR")

LIVE_VS_SIL_REL = {"skyhook_modal": 0.025, "minimax": 0.045}
RR_SHARE_BOUND = 0.0009
"""The rear-right fail-safe share of the faulted scenario, live against SIL: 3 sensor periods
(6 ms) of its 7 s. Measured: equal (0.141429, 990 of 7000 samples) in 2 of 2 runs; a SIL
without the ECU's recovery (5 good commands, 10 ms: 0.0014) or its command timeout (20 ms:
0.0029) falls outside."""
"""Live against SIL per corner and segment (RMS and Wk RMS body acceleration over the corner,
wheel-load std): the quarter car's bounds (tests/e2e/test_scenarios_live.py), as each corner
runs the quarter car's loop timing. Measured in two runs: skyhook_modal within 0.34 % and 0.30 %,
MiniMax within 1.0 % and 0.62 % (every corner, every figure). Nearest wrong behaviour, in
SIL: the minimax.lead_s change not applied, 5.0-6.2 % off in all three figures at every
corner, fails; passive_hard in place of the modal skyhook, 4.1-9.1 % off in Wk RMS, fails;
the per-corner skyhook comes within 0.1 % of the modal one and would pass: the strategy read
back from CTRL_STATUS catches it."""


def test_live_full_car_scenario_agrees_with_sil_at_every_corner(
    tmp_path: Path, bus_args: list[str]
) -> None:
    out = tmp_path / "live"
    result = run_live_scenario(PATH, out, bus_args)  # once more after a fail-safe stall
    assert result.returncode == 0, result.stdout + result.stderr
    assert "bench run: all 2 criteria passed" in result.stdout, result.stdout
    report = json.loads((out / "report.json").read_text())
    live: dict[str, dict[str, dict]] = {c: {} for c in CORNERS}  # type: ignore[type-arg]
    for s in report["segments"]:
        live[s["run"].rsplit(" ", 1)[-1]][s["strategy"]] = s
    scenario = load_scenario(PATH)
    sil_runs = runs_from_full_car_sil(run_full_car_scenario_sil(scenario))
    for corner, run in zip(CORNERS, sil_runs, strict=True):
        assert list(live[corner]) == ["skyhook_modal", "minimax"], (corner, live[corner])
        assert live[corner]["minimax"]["start_s"] == pytest.approx(7.0, abs=0.15)
        sil = {s.strategy: s for s in segments(run, scenario.settle_s, scenario.switch_settle_s)}
        for strategy, rel in LIVE_VS_SIL_REL.items():
            failsafe = live[corner][strategy]["metrics"]["failsafe_share"]
            assert failsafe == 0.0, f"ECU fail-safe {failsafe:.1%} at {corner} {strategy}"
            for key in ("body_accel_rms_mps2", "body_accel_wk_rms_mps2", "wheel_load_std_n"):
                got = live[corner][strategy]["metrics"][key]
                want = sil[strategy].metrics[key]
                print(f"{corner} {strategy} {key}: live/SIL - 1 = {got / want - 1:+.4%}")
                assert got == pytest.approx(want, rel=rel), (corner, strategy, key, got, want)
    changes = [(c["kind"], c["name"]) for c in report["runs"][0]["changes"]]
    assert changes == [("param", "minimax.lead_s"), ("strategy", "strategy")]

    # The strategy from the controller's own status pages: the modal skyhook, then MiniMax.
    recording = load_runs(out / "run.log", DB)[0][0]
    pages = [(t, int(v["Strategy"])) for t, v in recording.status["CTRL"] if int(v["Page"]) == 2]
    names = {i: n for n, i in DB.strategy_ids.items()}
    order = [
        names.get(sid, sid) for i, (_, sid) in enumerate(pages) if i == 0 or pages[i - 1][1] != sid
    ]
    assert order == ["skyhook_modal", "minimax"], pages


FAULTED = """\
name = "full-car-rr-duty-fault"
vehicle = "full"
duration_s = 9.0
settle_s = 2.0
strategy = "skyhook"

[road]
spec = "sine:amp=0.01,freq=1.3"

[[faults]]
at_s = 4.0
duration_s = 1.0
message = "DAMPER_CMD4"
kind = "SUBSTITUTE"
signal = "PwmDutyRR"
amount = 102.3

[[criteria]]
name = "RR fails safe during the fault (about 1 s of 7)"
segment = "run"
metric = "failsafe_share"
corner = "RR"
min = 0.1

[[criteria]]
name = "... and recovers (at most 1.3 s of 7)"
segment = "run"
metric = "failsafe_share"
corner = "RR"
max = 0.19

[[criteria]]
name = "FL never fails safe"
segment = "run"
metric = "failsafe_share"
corner = "FL"
max = 0.0

[[criteria]]
name = "FR never fails safe"
segment = "run"
metric = "failsafe_share"
corner = "FR"
max = 0.0

[[criteria]]
name = "RL never fails safe"
segment = "run"
metric = "failsafe_share"
corner = "RL"
max = 0.0
"""


def test_a_rig_fault_of_a_full_car_scenario_fails_one_channel_safe(
    tmp_path: Path, bus_args: list[str]
) -> None:
    """A full-car scenario's fault runs on the rig as a BENCH_FAULT: an out-of-range rear-right
    duty for 1 s puts that channel alone in FAILSAFE (its fault window, about 1/7 of the run
    after settle_s) and it recovers; the same file in SIL (bench.sim.full_car_link) passes the
    same criteria with the same share."""
    path = tmp_path / "faulted.toml"
    path.write_text(FAULTED)
    result = run_bench(["run", str(path), "--live", "--out", str(tmp_path / "out"), *bus_args],
                       timeout_s=180)  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert "bench run: all 5 criteria passed" in result.stdout, result.stdout
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    changes = [(c["kind"], c["name"]) for c in report["runs"][0]["changes"]]
    assert changes == [("fault", "SUBSTITUTE DAMPER_CMD4"), ("fault", "CLEAR DAMPER_CMD4")]
    shares = {s["run"][-2:]: s["metrics"]["failsafe_share"] for s in report["segments"]}
    print(f"fail-safe share per corner: {shares}")
    assert shares["RR"] > 0.1 and shares["FL"] == shares["FR"] == shares["RL"] == 0.0, shares
    sil = run_bench(["run", str(path), "--no-plots", "--out", str(tmp_path / "sil")])
    assert sil.returncode == 0 and "all 5 criteria passed" in sil.stdout, sil.stdout + sil.stderr
    offline = json.loads((tmp_path / "sil" / "report.json").read_text())
    sil_shares = {s["run"][-2:]: s["metrics"]["failsafe_share"] for s in offline["segments"]}
    print(f"fail-safe share per corner in SIL: {sil_shares}")
    assert sil_shares["FL"] == sil_shares["FR"] == sil_shares["RL"] == 0.0, sil_shares
    # SIL: RR fails safe from 4.02 s (the 20 ms command timeout) to 5.01 s (5 good commands):
    # 0.99 s of the 7 s; live the same (RR_SHARE_BOUND)
    assert abs(shares["RR"] - sil_shares["RR"]) <= RR_SHARE_BOUND, (shares, sil_shares)


DROP_PATH = ROOT / "scenarios" / "full_car_sensor_drop.toml"
HARD_SHARE_BOUND = 0.02
"""The hard share per corner of the sensor-drop example, live against SIL (of its 7 s).
Measured in two runs: at most 0.0042 and 0.0089 apart (every corner). Nearest wrong behaviour:
a SIL that ignores the drop, 0.54 (0.06 off); one without the controller's safe commands lets
every channel time out instead, which the example's fail-safe criterion (at most 0.002; such a
SIL: 0.14) refuses, live and in SIL."""
FAILSAFE_SHARE_BOUND = 0.002
"""Live against SIL, fail-safe share per corner: one recovery (5 good commands, 10 ms) of the
race between the controller's deadline and the ECU's timeout. Measured: 0 live and in SIL."""


def test_a_lost_sensor_frame_degrades_the_controller_live_as_in_sil(
    tmp_path: Path, bus_args: list[str]
) -> None:
    """The example's SENS_CAR drop (1 s) as a BENCH_FAULT on the rig: the controller node goes
    DEGRADED and commands hard on all four corners, as the SIL's model of it
    (bench.sim.full_car_link) does, in the same share of the run."""
    out = tmp_path / "live"
    result = run_live_scenario(DROP_PATH, out, bus_args)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "bench run: all 2 criteria passed" in result.stdout, result.stdout
    report = json.loads((out / "report.json").read_text())
    changes = [(c["kind"], c["name"]) for c in report["runs"][0]["changes"]]
    assert changes == [("fault", "DROP SENS_CAR"), ("fault", "CLEAR SENS_CAR")], changes
    live = {s["run"][-2:]: s["metrics"] for s in report["segments"]}
    sil = run_bench(["run", str(DROP_PATH), "--no-plots", "--out", str(tmp_path / "sil")])
    assert sil.returncode == 0, sil.stdout + sil.stderr
    offline = {
        s["run"][-2:]: s["metrics"]
        for s in json.loads((tmp_path / "sil" / "report.json").read_text())["segments"]
    }
    for corner in CORNERS:
        got, want = live[corner]["hard_share"], offline[corner]["hard_share"]
        shares = (live[corner]["failsafe_share"], offline[corner]["failsafe_share"])
        print(f"{corner} hard share live {got:.4f} SIL {want:.4f}; fail-safe live "
              f"{shares[0]:.4f} SIL {shares[1]:.4f}")  # fmt: skip
        assert abs(got - want) <= HARD_SHARE_BOUND, (corner, got, want)
        assert abs(shares[0] - shares[1]) <= FAILSAFE_SHARE_BOUND, (corner, shares)
    # The controller's own status pages: DEGRADED (2) within the drop, RUN (1) before and after.
    recording = load_runs(out / "run.log", DB)[0][0]
    states = [(t, int(v["NodeState"])) for t, v in recording.status["CTRL"]]
    during = [state for t, state in states if 4.05 < t < 4.95]
    around = [state for t, state in states if 3.0 < t < 3.95 or 5.1 < t < 8.5]
    assert during and set(during) == {2}, states
    assert around and set(around) == {1}, states
