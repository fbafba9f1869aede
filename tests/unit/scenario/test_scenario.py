"""Scenario files: parsing and validation with line numbers, criteria, the SIL events, and
`bench run` in SIL: the shipped examples pass (exit 0), an impossible limit fails (exit 1,
named), a malformed file is one line naming its line (exit 2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bench.analysis.runs import run_from_sil
from bench.analysis.segments import segments
from bench.cli import main
from bench.contract.signals import DamperState
from bench.scenario.format import load_scenario, parse_scenario
from bench.scenario.judge import judge, whole_run
from bench.scenario.runner import run_scenario_sil
from bench.sim.config import SilConfig
from bench.sim.events import ParamChange, SilFault, StrategyChange
from bench.sim.loop import run_sil
from controller.strategies import STRATEGY_IDS
from tests.unit.scenario.scenario_text import error_of

ROOT = Path(__file__).resolve().parents[3]
EXAMPLES = sorted((ROOT / "scenarios").glob("*.toml"))

MINIMAL = """\
duration_s = 8.0
settle_s = 2.0
strategy = "skyhook"

[road]
spec = "sine:amp=0.01,freq=1.3"

[[criteria]]
segment = "skyhook"
metric = "body_accel_rms_mps2"
max = {limit}
"""


# --------------------------------------------------------------------------- parsing


def test_examples_parse() -> None:
    assert len(EXAMPLES) >= 4
    for path in EXAMPLES:
        scenario = load_scenario(path)
        assert scenario.duration_s > scenario.settle_s
        assert scenario.criteria, path


def test_paper_example_has_its_schedule() -> None:
    s = load_scenario(ROOT / "scenarios" / "paper_comfort_1p3hz.toml")
    assert s.strategy == "passive_soft"
    assert [(e.at_s, e.strategy) for e in s.schedule] == [
        (10.0, "passive_hard"), (20.0, "skyhook"), (30.0, "minimax"),
    ]  # fmt: skip


def test_road_from_parts() -> None:
    s = load_scenario(ROOT / "scenarios" / "iso8608_drive.toml")
    assert s.road == "iso:class=C,speed=20,seed=1"


def test_toml_syntax_error_names_line_and_column() -> None:
    text = MINIMAL.format(limit="= 1")
    assert error_of(text).startswith("s.toml: line 11, column 7: bad TOML")


@pytest.mark.parametrize(
    ("replace", "by", "line", "words"),
    [
        ('metric = "body_accel_rms_mps2"', 'metric = "comfort"', 10, "unknown metric 'comfort'"),
        ('segment = "skyhook"', 'segment = "flyhook"', 9, "segment 'flyhook'"),
        ('strategy = "skyhook"', 'strategy = "flyhook"', 3, "unknown strategy 'flyhook'"),
        ("duration_s = 8.0", 'duration_s = "long"', 1, "duration_s must be a number"),
        ("settle_s = 2.0", "settle_s = 9.0", 2, "below duration_s"),
        ("settle_s = 2.0", "setle_s = 2.0", 2, "unknown key 'setle_s'"),
        ('spec = "sine:amp=0.01,freq=1.3"', 'spec = "sine:fre=1"', 6, "unknown key 'fre'"),
        ("max = 1", "maximum = 1", 11, "unknown key 'maximum' in [criteria]"),
    ],
)
def test_bad_values_name_their_line(replace: str, by: str, line: int, words: str) -> None:
    text = MINIMAL.format(limit="1").replace(replace, by)
    message = error_of(text)
    assert message.startswith(f"s.toml: line {line}: "), message
    assert words in message


def test_event_errors_name_their_entry_line() -> None:
    text = MINIMAL.format(limit="1") + (
        '\n[[schedule]]\nat_s = 3.0\nstrategy = "minimax"\n'
        '\n[[params]]\nat_s = 4.0\nname = "minimax.lead"\nvalue = 0.02\n'
    )
    message = error_of(text)
    assert message.startswith("s.toml: line 19: unknown parameter 'minimax.lead'"), message
    late = MINIMAL.format(limit="1") + '\n[[schedule]]\nat_s = 30.0\nstrategy = "minimax"\n'
    assert error_of(late).startswith("s.toml: line 14: at_s 30 is after the end")
    fault = MINIMAL.format(limit="1") + (
        '\n[[faults]]\nat_s = 3.0\nmessage = "DAMPER_CMD"\nkind = "SUBSTITUTE"\n'
    )
    assert "not modelled in SIL" in error_of(fault)


def test_a_criterion_needs_a_bound() -> None:
    text = MINIMAL.format(limit="1").replace("max = 1\n", "")
    assert "needs max, min or less_than" in error_of(text)


# --------------------------------------------------------------------------- judging


def test_judge_passes_and_fails_with_the_measured_value() -> None:
    scenario = parse_scenario(MINIMAL.format(limit="0.01"), Path("s.toml"))
    run = run_from_sil(run_scenario_sil(scenario))
    segs = segments(run, scenario.settle_s, scenario.switch_settle_s)
    verdicts = judge(scenario, segs, whole_run(run, 2.0))
    assert len(verdicts) == 1 and not verdicts[0].passed
    assert verdicts[0].criterion.name == "skyhook: body_accel_rms_mps2 <= 0.01"
    assert "#0 skyhook 0.60" in verdicts[0].detail


# --------------------------------------------------------------------------- SIL events


@pytest.mark.parametrize("strategy", ["skyhook", "minimax", "switching"])
def test_the_traced_loop_without_events_equals_the_plain_loop_bit_for_bit(strategy: str) -> None:
    config = SilConfig(road="sine:amp=0.01,freq=14", duration_s=2.0, settle_s=0.5, seed=5)
    plain = run_sil(config, strategy)
    traced = run_sil(config, strategy, trace_states=True)
    for key in ("body_accel_mps2", "wheel_load_n", "spring_travel_m", "current_a"):
        np.testing.assert_array_equal(getattr(plain, key), getattr(traced, key))
    assert plain.metrics == traced.metrics
    assert traced.damper_state is not None and traced.strategy_id is not None


def test_events_change_strategy_parameters_and_frames_at_their_period() -> None:
    config = SilConfig(duration_s=6.0, settle_s=1.0)
    result = run_sil(
        config,
        "passive_soft",
        events=[
            StrategyChange(2.0, "passive_hard"),
            ParamChange(3.0, "road.amplitude_m", 0.02),
            ParamChange(3.0, "ecu.lag_tau_s", 0.004),
            SilFault(4.0, "DAMPER_CMD", "DROP", duration_s=0.1),
        ],
    )
    sid, state = result.strategy_id, result.damper_state
    assert sid is not None and state is not None
    assert set(sid[:2000]) == {STRATEGY_IDS["passive_soft"]}
    assert set(sid[2000:]) == {STRATEGY_IDS["passive_hard"]}
    assert np.max(np.abs(result.road_m[:3000])) <= 0.01 + 1e-12
    assert np.max(np.abs(result.road_m[3000:])) == pytest.approx(0.02, rel=1e-3)
    failsafe = np.flatnonzero(state == DamperState.FAILSAFE)
    late = failsafe[failsafe > 100]
    # The 20 ms command timeout after the drop at 4 s, recovery 5 commands after it ends.
    assert late[0] == 4020 - 2 and 4100 < late[-1] < 4120


# --------------------------------------------------------------------------- bench run (SIL)


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_scenarios_pass(
    path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["run", str(path), "--out", str(tmp_path), "--no-plots"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "FAIL" not in out and "criteria passed" in out
    assert (tmp_path / "report.md").exists() and (tmp_path / "report.json").exists()


def test_impossible_limit_fails_with_exit_1_naming_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "impossible.toml"
    path.write_text(MINIMAL.format(limit="0.001"))
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--no-plots"])
    captured = capsys.readouterr()
    assert code == 1
    assert "FAIL  skyhook: body_accel_rms_mps2 <= 0.001" in captured.out
    assert "'skyhook: body_accel_rms_mps2 <= 0.001'" in captured.err


def test_malformed_file_is_one_line_with_its_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(MINIMAL.format(limit="1 1"))
    code = main(["run", str(path)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1
    assert err.startswith(f"bench run: error: {path}: line 11, column")


def test_unclosed_array_at_the_end_names_the_last_line() -> None:
    assert error_of(MINIMAL.format(limit="[1")).startswith("s.toml: line 11: bad TOML")
