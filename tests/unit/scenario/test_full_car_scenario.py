"""Full-car scenarios (vehicle = "full"): the full car's SIL applies strategy and parameter
events at their period, on all four corners; each criterion is judged at the corners it names;
a malformed full-car file is one line naming its line; `bench run` prints a 100-column table
with a line per corner."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bench.cli import main
from bench.contract.errors import ConfigError
from bench.contract.signals import DamperState
from bench.sim.events import ParamChange, SilFault, StrategyChange
from bench.sim.full_car_config import FullCarSilConfig
from bench.sim.full_car_loop import run_full_car_sil
from controller.full_car import FULL_CAR_STRATEGIES
from ecu_sim.driver import EcuParams
from tests.unit.scenario.scenario_text import error_of, parse

ROOT = Path(__file__).resolve().parents[3]
EXAMPLE = ROOT / "scenarios" / "full_car_comfort_1p3hz.toml"
SINE = "sine:amp=0.01,freq=1.3"
CONFIG = FullCarSilConfig(road=SINE, duration_s=4.0, settle_s=1.0)

FULL = """\
vehicle = "full"
duration_s = 8.0
settle_s = 2.0
strategy = "passive_soft"

[road]
spec = "sine:amp=0.01,freq=1.3"

[[schedule]]
at_s = 4.0
strategy = "skyhook_modal"

[[criteria]]
segment = "skyhook_modal"
metric = "body_accel_rms_mps2"
less_than = "passive_soft"
factor = {factor}
corner = "{corner}"
name = "modal comfort"
"""


# --------------------------------------------------------------------------- the SIL's events


def test_an_event_after_the_end_leaves_the_run_bit_for_bit() -> None:
    """The traced loop (events given) steps the same car as the plain one."""
    plain = run_full_car_sil(CONFIG, "skyhook")
    traced = run_full_car_sil(CONFIG, "skyhook", events=[StrategyChange(4.0, "minimax")])
    np.testing.assert_array_equal(traced.states, plain.states)
    np.testing.assert_array_equal(traced.current_a, plain.current_a)
    assert traced.strategy_id is not None and set(traced.strategy_id) == {
        FULL_CAR_STRATEGIES.index("skyhook")
    }


def test_a_strategy_change_reaches_all_four_channels_at_its_period() -> None:
    result = run_full_car_sil(CONFIG, "passive_soft", events=[StrategyChange(2.0, "passive_hard")])
    t = result.time_s
    assert result.strategy_id is not None and result.damper_state is not None
    sid = result.strategy_id
    assert set(sid[t < 2.0]) == {FULL_CAR_STRATEGIES.index("passive_soft")}
    assert set(sid[t >= 2.0]) == {FULL_CAR_STRATEGIES.index("passive_hard")}
    settled = (t > 1.0) & (t < 2.0)
    np.testing.assert_array_equal(result.current_a[:, settled], 1.6)
    np.testing.assert_array_equal(result.current_a[:, t > 2.2], 0.0)  # after the valve's lag
    assert (result.damper_state[:, t > 2.2] == int(DamperState.HARD)).all()
    assert (result.damper_state[:, settled] == int(DamperState.SOFT)).all()


def test_road_and_ecu_parameters_apply_from_their_period() -> None:
    events = [ParamChange(2.0, "road.amplitude_m", 0.02)]
    base = run_full_car_sil(CONFIG, "passive_soft")
    doubled = run_full_car_sil(CONFIG, "passive_soft", events=events)
    t = base.time_s
    np.testing.assert_array_equal(doubled.road_m[:, t < 2.0], base.road_m[:, t < 2.0])
    late = t >= 2.0
    np.testing.assert_allclose(doubled.road_m[:, late], 2.0 * base.road_m[:, late], rtol=1e-12)
    # The ECU's command timeout below one sensor period: every channel fails safe.
    timeout = run_full_car_sil(
        CONFIG, "passive_soft", events=[ParamChange(2.0, "ecu.cmd_timeout_s", 0.0005)]
    )
    assert timeout.damper_state is not None
    assert (timeout.damper_state[:, t > 2.1] == int(DamperState.FAILSAFE)).all()
    assert EcuParams().cmd_timeout_s > 0.0005


def test_a_quarter_car_fault_is_refused_in_the_full_cars_sil() -> None:
    fault = SilFault(at_s=1.0, message="DAMPER_CMD", kind="DROP", duration_s=0.1)
    with pytest.raises(ConfigError, match="not modelled in the full car's SIL"):
        run_full_car_sil(CONFIG, "skyhook", events=[fault])


# --------------------------------------------------------------------------- the file


def test_the_full_car_file_parses_with_its_strategies_and_corners() -> None:
    s = parse(FULL.format(factor=0.6, corner="RR"))
    assert s.vehicle == "full" and s.strategy == "passive_soft"
    assert s.schedule == (StrategyChange(4.0, "skyhook_modal"),)
    assert s.criteria[0].corner == "RR" and s.criteria[0].name == "modal comfort"
    unnamed = parse(FULL.format(factor=0.6, corner="RR").replace('name = "modal comfort"\n', ""))
    assert unnamed.criteria[0].name.startswith("RR skyhook_modal: body_accel_rms_mps2")
    assert s.full_car_config().road == SINE


@pytest.mark.parametrize(
    ("replace", "by", "words"),
    [
        ('vehicle = "full"', 'vehicle = "truck"', "line 1: vehicle must be quarter or full"),
        ('corner = "RR"', 'corner = "XX"', "line 18: corner must be one of FL, FR, RL, RR, all"),
        ('strategy = "skyhook_modal"', 'strategy = "flyhook"', "line 11: unknown strategy"),
        ('spec = "sine:amp=0.01,freq=1.3"', 'spec = "twist:height=0.03,tilt=1"', "line 7:"),
        ('spec = "sine:amp=0.01,freq=1.3"', 'spec = "csv4:speed=3"', "line 7: "),
    ],
)
def test_a_malformed_full_car_file_names_its_line(replace: str, by: str, words: str) -> None:
    text = FULL.format(factor=0.6, corner="RR")
    assert replace in text
    assert words in error_of(text.replace(replace, by))


def test_the_full_cars_laws_and_corners_stay_with_the_full_car() -> None:
    quarter = FULL.format(factor=0.6, corner="RR").replace('vehicle = "full"\n', "")
    assert "line 10: unknown strategy 'skyhook_modal'" in error_of(quarter)
    no_modal = quarter.replace("skyhook_modal", "skyhook")
    assert 'line 17: corner applies to vehicle = "full" only' in error_of(no_modal)


FAULT = '\n[[faults]]\nat_s = 5.0\nduration_s = 0.1\nmessage = "{message}"\nkind = "{kind}"\n'


def test_a_full_car_fault_names_a_frame_of_the_full_car() -> None:
    """On DAMPER_CMD4 and the sensor frame SENS_CAR it is a SIL event (the full car's SIL
    models them); on another frame of the full car (the ECU's DAMPER_STATE4) a rig fault."""
    text = FULL.format(factor=0.6, corner="all")
    s = parse(text + FAULT.format(message="DAMPER_CMD4", kind="drop"))
    assert s.rig_faults == ()
    (fault,) = (e for e in s.events if isinstance(e, SilFault))
    assert (fault.message, fault.kind, fault.duration_s) == ("DAMPER_CMD4", "DROP", 0.1)
    sub = (
        text
        + FAULT.format(message="DAMPER_CMD4", kind="SUBSTITUTE")
        + ('signal = "PwmDutyRR"\namount = 102.3\n')
    )
    assert [e.signal for e in parse(sub).events if isinstance(e, SilFault)] == ["PwmDutyRR"]
    sensors = parse(text + FAULT.format(message="SENS_CAR", kind="drop"))
    assert sensors.rig_faults == ()
    (fault,) = (e for e in sensors.events if isinstance(e, SilFault))
    assert (fault.message, fault.kind) == ("SENS_CAR", "DROP")
    state = parse(text + FAULT.format(message="DAMPER_STATE4", kind="drop"))
    assert state.events == state.schedule  # not a SIL event
    assert [(f.message, f.kind) for f in state.rig_faults] == [("DAMPER_STATE4", "DROP")]


@pytest.mark.parametrize(
    ("message", "kind", "words"),
    [
        ("DAMPER_CMD", "DROP", "line 24: fault 'drop:DAMPER_CMD': unknown message"),
        ("DAMPER_CMD4", "EXPLODE", "line 25: fault kind 'EXPLODE'"),
        ("DAMPER_CMD4", "SUBSTITUTE", "line 24: fault 'substitute:DAMPER_CMD4.:0': substitute"),
    ],
)
def test_a_bad_full_car_fault_names_its_line(message: str, kind: str, words: str) -> None:
    text = FULL.format(factor=0.6, corner="all") + FAULT.format(message=message, kind=kind)
    assert words in error_of(text)


def test_full_car_faults_in_sil_are_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "s.toml"
    path.write_text(
        FULL.format(factor=0.6, corner="all") + FAULT.format(message="DAMPER_STATE4", kind="DROP")
    )
    assert main(["run", str(path), "--no-plots", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "faults on DAMPER_STATE4 run on the rig only" in err[0], err
    assert "--live" in err[0], err


def test_a_command_fault_of_a_full_car_file_runs_in_sil(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An out-of-range RR duty for 1 s: RR alone fails safe, in the share of the run its fault
    and the timeout and recovery give (bench run without --live)."""
    path = tmp_path / "s.toml"
    fault = FAULT.format(message="DAMPER_CMD4", kind="SUBSTITUTE").replace(
        "duration_s = 0.1", "duration_s = 1.0"
    )
    path.write_text(
        FULL.format(factor=0.6, corner="all") + fault + 'signal = "PwmDutyRR"\namount = 102.3\n'
    )
    out = tmp_path / "out"
    assert main(["run", str(path), "--no-plots", "--out", str(out)]) == 0
    assert "SIL s RR" in capsys.readouterr().out

    report = json.loads((out / "report.json").read_text())
    shares = {
        s["run"][-2:]: s["metrics"]["failsafe_share"]
        for s in report["segments"]
        if s["strategy"] == "skyhook_modal"
    }
    # the segment from 4 s (+1 s switch settle) to 8 s: 3 s; RR in FAILSAFE from 5.02 s to
    # about 6.01 s
    assert shares["FL"] == shares["FR"] == shares["RL"] == 0.0, shares
    assert shares["RR"] == pytest.approx((1.0 - 0.02 + 0.01) / 3.0, abs=0.004), shares


# --------------------------------------------------------------------------- bench run


def test_the_example_passes_at_every_corner_in_100_columns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["run", str(EXAMPLE), "--no-plots", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    # Lines that carry a path are as long as the user's path (CI checks out under a deeper
    # folder than a laptop does); every other line fits 100 columns.
    paths = (str(tmp_path), str(EXAMPLE))
    assert max(len(line) for line in lines if not any(p in line for p in paths)) <= 100
    for corner in ("FL", "FR", "RL", "RR"):
        assert f"SIL full-car-comfort-1.3Hz {corner}" in lines
        assert (tmp_path / f"timeseries_scenario_{corner}.csv").exists()
    assert "bench run: all 6 criteria passed" in out
    assert (
        "PASS  MiniMax below passive soft on the rear right (RMS body acceleration): RR #3" in out
    )


@pytest.mark.parametrize(("corner", "judged"), [("all", ["FL", "FR", "RL", "RR"]), ("FL", ["FL"])])
def test_a_criterion_fails_where_any_corner_it_names_fails(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], corner: str, judged: list[str]
) -> None:
    """skyhook_modal is 0.44-0.47 of passive soft at 1.3 Hz at every corner: 0.3 fails there."""
    path = tmp_path / "s.toml"
    path.write_text(FULL.format(factor=0.3, corner=corner))
    assert main(["run", str(path), "--no-plots", "--out", str(tmp_path / "out")]) == 1
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("FAIL"))
    verdict = lines[first]
    for line in lines[first + 1 :]:
        if not line.startswith("      "):
            break
        verdict += " " + line.strip()  # the verdict's continuation lines
    detail = verdict.split("modal comfort: ", 1)[1]
    assert [part.split()[0] for part in detail.split("; ")] == judged
    assert "FAILED 1 of 1 criteria" in captured.err
