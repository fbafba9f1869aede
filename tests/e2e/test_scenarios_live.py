"""Scenarios and parameter sets on the live bench (real node processes over udp_multicast):
`bench run --live` drives the schedule over the bus and its report (from the recording's
PLANT_TRUTH frames) agrees with the SIL figures of the same scenario; `bench params save/load`
round-trips the running parameters and the change is in the recording."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

from bench.analysis.loading import load_runs
from bench.analysis.runs import run_from_sil
from bench.analysis.segments import segments
from bench.contract.dbc import load_database
from bench.scenario.format import load_scenario
from bench.scenario.runner import run_scenario_sil
from tests.e2e.conftest import ROOT, run_bench, run_live_scenario, start_bench, wait_until_up

pytestmark = pytest.mark.e2e
DB = load_database()

LIVE_VS_SIL_REL = {"skyhook": 0.025, "minimax": 0.045}
"""Tolerance of the live report against SIL per segment, for RMS and Wk RMS body acceleration
and wheel-load std (spring travel, which hard fail-safe episodes shrink most, is not compared);
was 5 % for both. Measured, 3 runs on 2 loaded cores (no fail-safe in any): skyhook within
0.26 % (RMS), 1.11 % (Wk RMS), 0.47 % (wheel load); MiniMax within 2.67 %, 2.75 % and 2.39 %
(one run 2.4-2.7 % low, two 0.5-1.3 % high). Margins: 2.25x and 1.6x over the worst run.
Nearest wrong behaviour in SIL: in the skyhook segment passive_hard, 6.6 % off in Wk RMS
(2.3 % RMS, 2.0 % wheel load), fails; in the MiniMax segment the minimax.lead_s change not
applied, 6.0-6.5 % off in all three, fails. The hybrid strategy comes within 3.9 % of MiniMax
(0.4-0.5 % in two figures) and would pass these figures: the strategy read back from
CTRL_STATUS is what catches it."""


def test_live_scenario_report_agrees_with_sil(tmp_path: Path, bus_args: list[str]) -> None:
    path = ROOT / "scenarios" / "live_short.toml"
    out = tmp_path / "live"
    # Default scheduling, as the bounds below were measured (no fail-safe in any run). A run
    # in which the ECU went to fail-safe is run once more (run_live_scenario), and that run
    # must be clean and agree. (SCHED_FIFO did not help: with every process at FIFO 10 runs
    # failed more often, and with only the nodes at FIFO 10, `--node-arg=--rt-priority=10`,
    # the controller's acknowledgements reached bench run after its 2 s timeout.)
    result = run_live_scenario(path, out, bus_args)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "metrics from plant truth (PLANT_TRUTH frames)" in result.stdout
    assert "bench run: all 3 criteria passed" in result.stdout
    report = json.loads((out / "report.json").read_text())
    live = {s["strategy"]: s for s in report["segments"]}
    assert list(live) == ["skyhook", "minimax"]
    changes = [(c["kind"], c["name"]) for c in report["runs"][0]["changes"]]
    assert changes == [("param", "minimax.lead_s"), ("strategy", "strategy")]
    switch_s = live["minimax"]["start_s"]
    assert switch_s == pytest.approx(7.0, abs=0.15)  # driven at plant time 7 s

    scenario = load_scenario(path)
    sil = {
        s.strategy: s
        for s in segments(
            run_from_sil(run_scenario_sil(scenario)), scenario.settle_s, scenario.switch_settle_s
        )
    }
    for strategy in ("skyhook", "minimax"):
        failsafe = live[strategy]["metrics"]["failsafe_share"]
        assert failsafe == 0.0, f"ECU fail-safe {failsafe:.1%} of the live {strategy} segment"
        for key in ("body_accel_rms_mps2", "body_accel_wk_rms_mps2", "wheel_load_std_n"):
            got = live[strategy]["metrics"][key]
            want = sil[strategy].metrics[key]
            assert got == pytest.approx(want, rel=LIVE_VS_SIL_REL[strategy]), (
                strategy, key, got, want, f"ECU fail-safe {failsafe:.1%} of the live segment"
            )  # fmt: skip
    assert (out / "report.md").exists() and (out / "psd_body_accel.png").exists()

    # The strategy read back from the controller's own status (CTRL_STATUS page 2, every
    # 0.8 s), not from the commands the report's segments come from: skyhook, then MiniMax,
    # switched at plant time 7 s (the pages bracket the switch).
    (recording,) = load_runs(out / "run.log")[0]
    pages = [(t, int(v["Strategy"])) for t, v in recording.status["CTRL"] if int(v["Page"]) == 2]
    names = {i: n for n, i in DB.strategy_ids.items()}
    order = [
        names.get(sid, sid) for i, (_, sid) in enumerate(pages) if i == 0 or pages[i - 1][1] != sid
    ]
    assert order == ["skyhook", "minimax"], pages
    last_skyhook = max(t for t, sid in pages if sid == DB.strategy_ids["skyhook"])
    first_minimax = min(t for t, sid in pages if sid == DB.strategy_ids["minimax"])
    assert last_skyhook <= 7.15 and first_minimax >= 6.85, (last_skyhook, first_minimax)


def test_params_save_load_round_trip_is_recorded(tmp_path: Path, bus_args: list[str]) -> None:
    log = tmp_path / "run.log"
    bench = start_bench(
        ["up", "--duration", "60", "--quiet", "--record", str(log), "--log-dir", str(tmp_path),
         *bus_args],
        tmp_path / "up.out",
    )  # fmt: skip
    saved = tmp_path / "params.toml"
    try:
        wait_until_up(bus_args)
        result = run_bench(["params", "save", str(saved), *bus_args], timeout_s=60)
        assert result.returncode == 0, result.stderr
        text = saved.read_text()
        assert '"minimax.lead_s" = 0.01' in text and '"road.frequency_hz" = 1.3' in text
        saved.write_text(text.replace('"minimax.lead_s" = 0.01', '"minimax.lead_s" = 0.03'))
        result = run_bench(["params", "load", str(saved), *bus_args], timeout_s=60)
        assert result.returncode == 0, result.stderr
        assert "CTRL acknowledged minimax.lead_s=0.03" in result.stdout
        assert "1 of 14 parameters set" in result.stdout
        got = run_bench(["get", "minimax.lead_s", *bus_args], timeout_s=30)
        assert "minimax.lead_s = 0.03" in got.stdout
        bad = tmp_path / "bad.toml"
        bad.write_text('[params]\n"minimax.lead" = 1\n')
        result = run_bench(["params", "load", str(bad), *bus_args], timeout_s=30)
        assert result.returncode == 2 and "line 2: unknown parameter" in result.stderr
        bench.send_signal(signal.SIGINT)
        assert bench.wait(timeout=60) == 0, (tmp_path / "up.out").read_text()
    finally:
        if bench.poll() is None:
            bench.kill()
    report = run_bench(["report", str(log), "--no-plots", "--out", str(tmp_path / "rep")])
    assert report.returncode == 0, report.stderr
    assert "param    minimax.lead_s = 0.03" in report.stdout
