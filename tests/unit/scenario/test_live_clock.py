"""Which frame times a live scenario (bench.scenario.live._clock_frame): the plant's truth frame,
so that a fault on the sensor frame does not stop the runner's clock (a SENS_CAR drop once made
`bench run --live` wait until killed); the sensor frame when the truth frame is faulted; both
faulted is one line, before anything starts."""

from __future__ import annotations

import pytest

from bench.contract.dbc import load_database
from bench.contract.errors import ConfigError
from bench.scenario.live import _clock_frame
from tests.unit.scenario.scenario_text import parse

QUARTER = 'duration_s = 6.0\nsettle_s = 1.0\nstrategy = "skyhook"\n[road]\nspec = "sine"\n'
FULL = 'vehicle = "full"\n' + QUARTER
FAULT = '\n[[faults]]\nat_s = 2.0\nduration_s = 0.5\nmessage = "{}"\nkind = "DROP"\n'


@pytest.mark.parametrize(
    ("text", "faulted", "clock"),
    [
        (QUARTER, (), "PLANT_TRUTH"),
        (QUARTER, ("SENS_ACCEL",), "PLANT_TRUTH"),
        (FULL, ("SENS_CAR",), "PLANT_TRUTH4"),
        (FULL, ("PLANT_TRUTH4",), "SENS_CAR"),
    ],
)
def test_the_clock_frame_is_one_the_scenario_does_not_fault(
    text: str, faulted: tuple[str, ...], clock: str
) -> None:
    scenario = parse(text + "".join(FAULT.format(m) for m in faulted))
    db = load_database(vehicle=scenario.vehicle if scenario.vehicle == "full" else None)
    assert _clock_frame(scenario, db)[0] == clock


def test_faulting_both_clock_frames_is_one_line() -> None:
    scenario = parse(FULL + FAULT.format("SENS_CAR") + FAULT.format("PLANT_TRUTH4"))
    with pytest.raises(ConfigError) as info:
        _clock_frame(scenario, load_database(vehicle="full"))
    message = str(info.value)
    assert "PLANT_TRUTH4 or SENS_CAR" in message and "\n" not in message
