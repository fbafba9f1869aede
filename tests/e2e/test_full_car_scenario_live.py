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
from tests.e2e.conftest import ROOT, run_bench

pytestmark = pytest.mark.e2e
DB = load_database(vehicle="full")
PATH = ROOT / "scenarios" / "full_car_live_short.toml"
CORNERS = ("FL", "FR", "RL", "RR")

LIVE_VS_SIL_REL = {"skyhook_modal": 0.025, "minimax": 0.045}
"""Live against SIL per corner and segment (RMS and Wk RMS body acceleration over the corner,
wheel-load std): the quarter car's bounds (tests/e2e/test_scenarios_live.py), as each corner
runs the quarter car's loop timing. Measured in one run beside a loaded host: skyhook_modal
within 0.34 %, MiniMax within 1.0 % (every corner, every figure). Nearest wrong behaviour, in
SIL: the minimax.lead_s change not applied, 5.0-6.2 % off in all three figures at every
corner, fails; passive_hard in place of the modal skyhook, 4.1-9.1 % off in Wk RMS, fails;
the per-corner skyhook comes within 0.1 % of the modal one and would pass: the strategy read
back from CTRL_STATUS catches it."""


def test_live_full_car_scenario_agrees_with_sil_at_every_corner(
    tmp_path: Path, bus_args: list[str]
) -> None:
    out = tmp_path / "live"
    # As the quarter car's live scenario test: a run with ECU fail-safe (a host stall beyond
    # the 20 ms command timeout) is no comparison of the physics, so it runs once more.
    for attempt in (1, 2):
        result = run_bench(["run", str(PATH), "--live", "--out", str(out), *bus_args],
                           timeout_s=180)  # fmt: skip
        if result.returncode != 0 or attempt == 2:
            break
        shares = [s["metrics"]["failsafe_share"]
                  for s in json.loads((out / "report.json").read_text())["segments"]]  # fmt: skip
        if max(shares) == 0.0:
            break
        print(f"live run 1 had ECU fail-safe in {max(shares):.1%} of a segment: running again")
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
