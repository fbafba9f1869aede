"""The FMU map file: its shape (no FMU needed) and its binding to a model description."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from bench.contract.errors import BenchError, ConfigError
from rt_plant.fmu_errors import FmuMapError, FmuVariableError
from rt_plant.fmu_map import bind_map, load_map, parse_map_text

GOOD = """
[road]
source = "bench"

[inputs]
damper_current = "damper_current"
road_height = "road_z"
road_velocity = "road_v"

[outputs]
body_accel = "a_body"
wheel_accel = "a_wheel"
wheel_load = "F_tire"
spring_travel = "travel"
"""


def test_the_test_plant_map_parses(test_map: Path) -> None:
    fmap = load_map(test_map)
    assert fmap.vehicle == "quarter"
    assert (fmap.road_source, fmap.road_sample) == ("bench", "mid")
    road = fmap.input("road_height")
    assert road is not None and road.variable == "road_z"
    assert fmap.output("lifted_off") is not None


def test_a_signal_takes_a_name_or_a_table() -> None:
    fmap = parse_map_text(
        GOOD.replace('spring_travel = "travel"', 'spring_travel = { name = "travel_mm", '
                     'unit = "mm", scale = -1.0, offset = 0.0 }')
    )  # fmt: skip
    travel = fmap.output("spring_travel")
    assert travel is not None
    assert (travel.variable, travel.unit, travel.scale) == ("travel_mm", "mm", -1.0)


# Each malformed twin of GOOD and the start of the one line it must give.
MALFORMED = {
    "misspelt table": (GOOD.replace("[inputs]", "[input]"), "unknown key 'input'"),
    "no inputs table": (
        GOOD[: GOOD.index("[inputs]")] + GOOD[GOOD.index("[outputs]") :],
        "[inputs] is missing",
    ),
    "no outputs table": (GOOD[: GOOD.index("[outputs]")], "[outputs] is missing"),
    "missing required output": (
        GOOD.replace('wheel_load = "F_tire"\n', ""),
        "outputs.wheel_load is missing",
    ),
    "missing damper current": (
        GOOD.replace('damper_current = "damper_current"\n', ""),
        "inputs.damper_current is missing",
    ),
    "missing road with a bench road": (
        GOOD.replace('road_height = "road_z"\n', ""),
        "inputs.road_height is missing",
    ),
    "road input with an fmu road": (
        GOOD.replace('source = "bench"', 'source = "fmu"'),
        "inputs.road_height is mapped but road.source is fmu",
    ),
    "unknown road source": (GOOD.replace('source = "bench"', 'source = "bus"'), "road.source"),
    "wrong type of name": (GOOD.replace('"a_body"', "3"), "outputs.body_accel must be"),
    "wrong type of scale": (
        GOOD.replace('"a_body"', '{ name = "a_body", scale = "2" }'),
        "outputs.body_accel.scale must be a number, got a string",
    ),
    "zero scale": (
        GOOD.replace('"a_body"', '{ name = "a_body", scale = 0 }'),
        "outputs.body_accel.scale must not be 0",
    ),
    "unknown signal": (GOOD + 'pitch_rate = "q"\n', "outputs: unknown signal 'pitch_rate'"),
    "unknown key in a signal": (
        GOOD.replace('"a_body"', '{ name = "a_body", units = "g" }'),
        "outputs.body_accel: unknown key 'units'",
    ),
    "unknown top-level key": ("fmu = 1\n" + GOOD, "unknown key 'fmu'"),
    "unknown vehicle": ('vehicle = "tank"\n' + GOOD, "vehicle must be one of quarter"),
    "flag with a unit": (
        GOOD + 'lifted_off = { name = "lifted_off", unit = "N" }\n',
        "outputs.lifted_off is a flag",
    ),
    "mid without start": (
        GOOD.replace('road_height = "road_z"', 'road_height_mid = "road_z"'),
        "inputs.road_height is missing",
    ),
    "negative tolerance": (GOOD + "[experiment]\ntolerance = -1\n", "experiment.tolerance"),
    "array parameter": (GOOD + "[parameters]\nm_body = [1, 2]\n", "parameters.m_body must"),
    "not TOML": ("[inputs\n", "not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_a_malformed_map_is_one_line(case: str) -> None:
    text, message = MALFORMED[case]
    with pytest.raises(FmuMapError) as caught:
        parse_map_text(text, "twin.toml")
    line = str(caught.value)
    assert message in line
    assert "\n" not in line
    assert line.startswith("twin.toml")
    assert isinstance(caught.value, ConfigError) and isinstance(caught.value, BenchError)


def test_an_unreadable_map_file(tmp_path: Path) -> None:
    with pytest.raises(FmuMapError, match="cannot read FMU map"):
        load_map(tmp_path / "absent.toml")


# -- binding ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def description(test_fmu2: Path) -> Any:
    from fmpy import read_model_description

    return read_model_description(str(test_fmu2))


def test_binding_resolves_value_references_and_identity(description: Any) -> None:
    bound = bind_map(parse_map_text(GOOD), description)
    load = bound.output("wheel_load")
    assert load is not None and load.value_reference == 32 and load.identity


def test_units_from_the_fmu_and_from_the_map(description: Any) -> None:
    text = GOOD.replace(
        'spring_travel = "travel"', 'spring_travel = { name = "travel_mm", scale = -1.0 }'
    ).replace('wheel_load = "F_tire"', 'wheel_load = { name = "F_dyn", offset = 4031.91 }')
    bound = bind_map(parse_map_text(text), description)
    travel = bound.output("spring_travel")
    load = bound.output("wheel_load")
    assert travel is not None and load is not None
    # the FMU declares travel_mm in mm (its UnitDefinitions: factor 0.001), the map flips it
    assert travel.gain == pytest.approx(-1e-3) and travel.bias == 0.0
    assert travel.to_bench(-12.5) == pytest.approx(0.0125)
    assert (load.gain, load.bias) == (1.0, 4031.91)
    # an input in a map unit: the bench's SI value divided back
    mm = bind_map(
        parse_map_text(GOOD.replace('"road_v"', '{ name = "road_v", unit = "m/s" }')), description
    ).input("road_velocity")
    assert mm is not None and mm.identity


MALFORMED_BINDING = {
    "missing variable": (
        GOOD.replace('"F_tire"', '"F_tyre"'),
        FmuVariableError,
        "outputs.wheel_load: the FMU QuarterCarTest has no variable 'F_tyre' (its outputs: ",
    ),
    "output mapped as input": (
        GOOD.replace('road_height = "road_z"', 'road_height = "travel"'),
        FmuVariableError,
        "'travel' has causality output, not input",
    ),
    "boolean as a number": (
        GOOD.replace('"a_body"', '"lifted_off"'),
        FmuVariableError,
        "'lifted_off' is Boolean, not Real/Float64",
    ),
    "unknown unit": (
        GOOD.replace('"travel"', '{ name = "travel", unit = "furlong" }'),
        FmuMapError,
        "unknown unit 'furlong' for a length",
    ),
    "unit of another dimension": (
        GOOD.replace('"a_body"', '{ name = "a_body", unit = "N" }'),
        FmuMapError,
        "unknown unit 'N' for an acceleration",
    ),
    "unit against the declared one": (
        GOOD.replace('"travel"', '{ name = "travel", unit = "mm" }'),
        FmuMapError,
        "the map says unit 'mm', the FMU declares 'm'",
    ),
    "missing parameter": (
        GOOD + "[parameters]\nh_intern = 0.001\n",
        FmuVariableError,
        "parameters.h_intern: the FMU QuarterCarTest has no variable",
    ),
    "parameter of the wrong type": (
        GOOD + '[parameters]\nh_internal = "fast"\n',
        FmuMapError,
        "'h_internal' is Real, got a string",
    ),
    "output as a parameter": (
        GOOD + "[parameters]\na_body = 1.0\n",
        FmuVariableError,
        "it cannot be given a start value",
    ),
}


@pytest.mark.parametrize("case", sorted(MALFORMED_BINDING))
def test_a_map_that_does_not_fit_the_fmu_is_one_line(description: Any, case: str) -> None:
    text, error, message = MALFORMED_BINDING[case]
    with pytest.raises(error) as caught:
        bind_map(parse_map_text(text, "twin.toml"), description)
    assert message in str(caught.value)
    assert "\n" not in str(caught.value)
    assert isinstance(caught.value, ConfigError)
