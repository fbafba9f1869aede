"""`bench up --vehicle full`'s set-up warnings from a short full-car SIL preview (bench.cli.up,
bench.sim.full_car_check): none for the default set-up, one line each for a road that lifts a
wheel off and for a wheel road above half the plant rate, for both profiles; a bad strategy or
road gives no warning here (the rig's own check refuses it in one line, exit 2)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bench.cli.up import _full_car_preview, _SetupWarnings
from bench.contract.dbc import FULL_CAR_DBC_PATHS

LIFTING_ROAD = "sine:amp=0.05,freq=14"


def _args(**given: object) -> argparse.Namespace:
    args = {"strategy": "skyhook", "duration": 2.0, "road": None, "sensors": "realistic",
            "seed": 1, "dbc": None, "vehicle": "full", "fmu": None}  # fmt: skip
    args.update(given)
    return argparse.Namespace(**args)


@pytest.mark.parametrize("profile", ["fd", "classic"])
def test_the_default_set_up_gives_no_warning(profile: str) -> None:
    assert _full_car_preview(_args(dbc=str(FULL_CAR_DBC_PATHS[profile]))) == []


@pytest.mark.parametrize("profile", ["fd", "classic"])
def test_a_road_that_lifts_a_wheel_off_is_one_line(profile: str) -> None:
    warnings = _full_car_preview(_args(road=LIFTING_ROAD, dbc=str(FULL_CAR_DBC_PATHS[profile])))
    lifts = [w for w in warnings if "lifts off" in w]
    assert len(lifts) == 1, warnings
    assert lifts[0].startswith("a wheel lifts off ")
    assert "(skyhook, " in lifts[0]


def test_four_laws_are_previewed_too() -> None:
    warnings = _full_car_preview(_args(road=LIFTING_ROAD, strategy="skyhook/minimax/add/hybrid"))
    assert any("lifts off" in w for w in warnings)


def test_a_road_above_half_the_plant_rate_aliases() -> None:
    warnings = _full_car_preview(_args(road="sine:amp=0.0001,freq=600", duration=0.5))
    assert "road at 600 Hz, above half the plant rate (500 Hz): it aliases" in warnings


@pytest.mark.parametrize(
    "given", [{"strategy": "bogus"}, {"strategy": "skyhook/minimax"}, {"road": "sine:amp=x"}]
)
def test_a_bad_strategy_or_road_is_left_to_the_rig(
    given: dict[str, object], capsys: pytest.CaptureFixture[str]
) -> None:
    _SetupWarnings(_args(**given)).print()
    assert capsys.readouterr().err == ""


def test_the_warning_line_names_bench_up(capsys: pytest.CaptureFixture[str]) -> None:
    _SetupWarnings(_args(road=LIFTING_ROAD)).print()
    lines = capsys.readouterr().err.splitlines()
    assert lines and all(line.startswith("bench up: warning: ") for line in lines)
    assert all(len(line) <= 100 for line in lines)


def test_a_rig_refused_before_it_starts_prints_its_one_line_and_no_warning() -> None:
    """The preview runs beside run_rig's checks (bench.cli.up._SetupWarnings) and prints only
    when the nodes are about to start: a refused rig says one line, not a warning first."""
    import subprocess
    import sys

    result = subprocess.run(
        [sys.executable, "-m", "bench", "up", "--vehicle", "full", "--road", LIFTING_ROAD,
         "--duration", "1", "--fault", "drop:NO_SUCH_FRAME:0.5@1s"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "NO_SUCH_FRAME" in lines[0], result.stderr


def test_the_preview_neither_imports_numba_nor_compiles(tmp_path: Path) -> None:
    """bench up's preview runs the Python loop: no numba import (0.3-0.5 s), no compilation
    (about 10 s on a machine without numba's cache, minutes in the tier's emulated VM)."""
    code = (
        "import sys, argparse\n"
        "from bench.cli.up import _full_car_preview\n"
        "args = argparse.Namespace(strategy='skyhook', duration=2.0, road=None,\n"
        "    sensors='realistic', seed=1, dbc=None, vehicle='full', fmu=None)\n"
        "assert _full_car_preview(args) == []\n"
        "print('numba' in sys.modules)\n"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty")}
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120,
        cwd=Path(__file__).resolve().parents[2],
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"
