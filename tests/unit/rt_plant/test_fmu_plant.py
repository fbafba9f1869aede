"""rt_plant.fmu_plant.FmuPlant on the C test plant: the QuarterCar interface, FMI 2.0 and 3.0,
unit conversion through the map, and each start-up or run-time error with its malformed twin."""

from __future__ import annotations

import dataclasses
import math
import zipfile
from pathlib import Path

import pytest

from bench.contract.errors import BenchError, ConfigError
from rt_plant.fmu_errors import (
    FmuConfigError,
    FmuInterfaceError,
    FmuStepError,
    FmuStepSizeError,
    FmuVariableError,
)
from rt_plant.fmu_map import load_map, parse_map_text
from rt_plant.fmu_plant import FmuPlant
from rt_plant.model import PlantOutputs

STATIC_N = (380.0 + 31.0) * 9.81


def _sine(t_s: float, amp_m: float = 0.01, freq_hz: float = 1.3) -> tuple[float, float]:
    w = 2 * math.pi * freq_hz
    return amp_m * math.sin(w * t_s), amp_m * w * math.cos(w * t_s)


def _run(plant: FmuPlant, n_steps: int, current_a: float = 1.6) -> list[PlantOutputs]:
    h = plant.step_s
    out = []
    for n in range(n_steps):
        z0, v0 = _sine(n * h)
        zm, vm = _sine((n + 0.5) * h)
        out.append(plant.outputs(current_a, z0, v0))
        plant.step(current_a, zm, vm, z0, v0)
    return out


@pytest.fixture(params=["2.0", "3.0"])
def fmu(request: pytest.FixtureRequest, test_fmu2: Path, test_fmu3: Path) -> Path:
    return test_fmu2 if request.param == "2.0" else test_fmu3


def test_the_test_plant_is_a_valid_fmu(fmu: Path) -> None:
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu)) == []


def test_starts_at_rest_with_the_static_load(fmu: Path, test_map: Path) -> None:
    with FmuPlant(fmu, test_map) as plant:
        assert plant.static_wheel_load_n == pytest.approx(STATIC_N, rel=1e-12)
        out = plant.outputs(0.0, 0.0, 0.0)
        assert out.wheel_load_n == pytest.approx(STATIC_N, rel=1e-12)
        assert abs(out.body_accel_mps2) < 1e-9 and abs(out.spring_travel_m) < 1e-12
        assert out.lifted_off is False
        assert plant.time_s == 0.0


def test_fmi2_and_fmi3_builds_step_alike(test_fmu2: Path, test_fmu3: Path, test_map: Path) -> None:
    with FmuPlant(test_fmu2, test_map) as p2, FmuPlant(test_fmu3, test_map) as p3:
        assert _run(p2, 500) == _run(p3, 500)  # one C model behind two interfaces
        assert p2.time_s == pytest.approx(0.5)


def test_outputs_follow_the_inputs_of_the_instant(test_fmu2: Path, test_map: Path) -> None:
    """Direct feedthrough: the tire force responds to the road set for outputs()."""
    with FmuPlant(test_fmu2, test_map) as plant:
        flat = plant.outputs(0.0, 0.0, 0.0)
        up = plant.outputs(0.0, 0.001, 0.0)
        assert up.wheel_load_n - flat.wheel_load_n == pytest.approx(228.0, rel=1e-9)
        soft = plant.outputs(1.6, 0.0, 0.0)
        assert soft == flat  # at rest the damper carries nothing


def test_the_sign_conventions_of_the_bench(test_fmu2: Path, test_map: Path) -> None:
    """Road up: the wheel is pushed up first, so the spring is compressed (travel < 0) and the
    relative velocity is negative (compression); the wheel load rises."""
    with FmuPlant(test_fmu2, test_map) as plant:
        for _ in range(20):
            plant.outputs(0.0, 0.01, 0.0)
            plant.step(0.0, 0.01, 0.0, 0.01, 0.0)
        out = plant.outputs(0.0, 0.01, 0.0)
        assert out.spring_travel_m < 0 and out.relative_velocity_mps < 0
        assert out.wheel_load_n > STATIC_N
        assert out.body_accel_mps2 > 0  # the compressed spring pushes the body up


def test_a_map_with_units_offsets_and_signs_gives_the_same_signals(
    test_fmu2: Path, test_map: Path
) -> None:
    """travel_mm (mm, > 0 in compression) with scale -1, the dynamic load with the static load
    as offset: the same bench signals as the plain map, to rounding."""
    plain = load_map(test_map)
    text = test_map.read_text()
    text = text.replace('spring_travel = "travel"', 'spring_travel = { name = "travel_mm", '
                        'scale = -1.0 }')  # fmt: skip
    text = text.replace('wheel_load = "F_tire"', f'wheel_load = {{ name = "F_dyn", offset = '
                        f"{STATIC_N!r} }}")  # fmt: skip
    converted = parse_map_text(text, "converted.toml")
    assert converted.output("spring_travel") != plain.output("spring_travel")
    with FmuPlant(test_fmu2, plain) as a, FmuPlant(test_fmu2, converted) as b:
        for x, y in zip(_run(a, 300), _run(b, 300), strict=True):
            assert y.spring_travel_m == pytest.approx(x.spring_travel_m, rel=1e-12, abs=1e-15)
            assert y.wheel_load_n == pytest.approx(x.wheel_load_n, rel=1e-12)
            assert y.body_accel_mps2 == x.body_accel_mps2


def test_parameters_from_the_map_reach_the_fmu(test_fmu2: Path, test_map: Path) -> None:
    heavy = dataclasses.replace(load_map(test_map), parameters=(("m_body", 480.0),))
    with FmuPlant(test_fmu2, heavy) as plant:
        assert plant.static_wheel_load_n == pytest.approx((480.0 + 31.0) * 9.81, rel=1e-12)


def test_without_velocity_outputs_the_relative_velocity_is_nan(
    test_fmu2: Path, test_map: Path
) -> None:
    text = "\n".join(
        line for line in test_map.read_text().splitlines() if "velocity" not in line
        or line.startswith("road_velocity")
    )  # fmt: skip
    with FmuPlant(test_fmu2, parse_map_text(text)) as plant:
        out = plant.outputs(0.0, 0.0, 0.0)
        assert math.isnan(out.relative_velocity_mps)
        with pytest.raises(FmuConfigError, match="ideal-state mode needs"):
            plant.velocities()


def test_reset_starts_over(test_fmu2: Path, test_map: Path) -> None:
    with FmuPlant(test_fmu2, test_map) as plant:
        first = _run(plant, 200)
        plant.reset()
        assert plant.time_s == 0.0
        assert _run(plant, 200) == first


def test_close_removes_the_extracted_fmu(test_fmu2: Path, test_map: Path) -> None:
    plant = FmuPlant(test_fmu2, test_map)
    unzipped = Path(plant._unzip_dir)
    assert (unzipped / "modelDescription.xml").is_file()
    plant.close()
    plant.close()  # idempotent
    assert not unzipped.exists()


# -- start-up errors, each with its malformed twin -------------------------------------------


def _one_line(error: BaseException) -> str:
    text = str(error)
    assert "\n" not in text and "Traceback" not in text
    assert isinstance(error, BenchError)
    return text


def test_not_co_simulation(test_fmu_me: Path, test_fmu2: Path, test_map: Path) -> None:
    FmuPlant(test_fmu2, test_map).close()  # the twin with Co-Simulation starts
    with pytest.raises(FmuInterfaceError) as caught:
        FmuPlant(test_fmu_me, test_map)
    assert "is not a co-simulation FMU (it offers Model Exchange)" in _one_line(caught.value)
    assert isinstance(caught.value, ConfigError)


def test_a_mapped_variable_the_fmu_lacks(test_fmu2: Path, test_map: Path) -> None:
    twin = parse_map_text(test_map.read_text().replace('"a_wheel"', '"a_tyre"'), "twin.toml")
    with pytest.raises(FmuVariableError) as caught:
        FmuPlant(test_fmu2, twin)
    assert "outputs.wheel_accel: the FMU QuarterCarTest has no variable 'a_tyre'" in _one_line(
        caught.value
    )


def test_a_step_the_fmu2_refuses_fails_at_start_up(test_fmu2: Path, test_map: Path) -> None:
    """FMI 2.0 cannot declare a fixed step: the start-up probe finds it. The test plant takes
    multiples of its 0.25 ms internal step: 1 ms runs, 0.3 ms does not."""
    FmuPlant(test_fmu2, test_map, step_s=0.001).close()
    with pytest.raises(FmuStepSizeError) as caught:
        FmuPlant(test_fmu2, test_map, step_s=0.0003)
    line = _one_line(caught.value)
    assert "cannot take the plant step of 0.3 ms: its first doStep returned ERROR" in line
    assert "not a multiple of the internal step" in line  # the FMU's own log message


def test_a_step_the_fmu3_declares_it_cannot_take(test_fmu3: Path, test_map: Path) -> None:
    """FMI 3.0 declares fixedInternalStepSize (0.25 ms): checked before any instance."""
    FmuPlant(test_fmu3, test_map, step_s=0.0005).close()
    with pytest.raises(FmuStepSizeError) as caught:
        FmuPlant(test_fmu3, test_map, step_s=0.0003)
    assert "fixed internal step of 0.25 ms; the plant step of 0.3 ms" in _one_line(caught.value)


def test_a_parameter_the_fmu_rejects_at_initialization(test_fmu2: Path, test_map: Path) -> None:
    twin = dataclasses.replace(load_map(test_map), parameters=(("m_wheel", -31.0),))
    with pytest.raises(FmuConfigError) as caught:
        FmuPlant(test_fmu2, twin)
    assert "failed to initialize" in _one_line(caught.value)
    assert "must be > 0" in str(caught.value)


def test_not_an_fmu(tmp_path: Path, test_map: Path) -> None:
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"not a zip")
    with pytest.raises(FmuInterfaceError, match="not a readable FMU"):
        FmuPlant(junk, test_map)
    with pytest.raises(FmuInterfaceError, match="no FMU file"):
        FmuPlant(tmp_path / "absent.fmu", test_map)


def test_no_binary_for_this_platform(tmp_path: Path, test_fmu2: Path, test_map: Path) -> None:
    stripped = tmp_path / "sources_only.fmu"
    with zipfile.ZipFile(test_fmu2) as src, zipfile.ZipFile(stripped, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    with pytest.raises(FmuInterfaceError) as caught:
        FmuPlant(stripped, test_map)
    line = _one_line(caught.value)
    assert "has no binary for linux64 (binaries for: none); it has C sources: `fmpy compile" in line


def test_no_map_and_none_inside(test_fmu2: Path) -> None:
    with pytest.raises(FmuConfigError, match="no map given and the FMU carries none"):
        FmuPlant(test_fmu2)


# -- doStep failures while running ------------------------------------------------------------


def test_a_failing_do_step_raises_a_step_error_and_stays_failed(
    test_fmu2: Path, test_fmu3: Path, test_map: Path
) -> None:
    """The twin fails its step past 0.1 s (parameter fail_at); the plain plant runs on."""
    for fmu in (test_fmu2, test_fmu3):
        with FmuPlant(fmu, test_map) as healthy:
            _run(healthy, 200)
            assert healthy.failure is None
        twin = dataclasses.replace(load_map(test_map), parameters=(("fail_at", 0.1),))
        with FmuPlant(fmu, twin) as plant:
            with pytest.raises(FmuStepError) as caught:
                _run(plant, 200)
            error = caught.value
            line = _one_line(error)
            assert "doStep from t = 0.100000 s over 1 ms returned ERROR" in line
            assert "injected failure" in line and "injected failure" in error.fmu_message
            assert error.time_s == pytest.approx(0.1) and error.status == "ERROR"
            assert not isinstance(error, ConfigError)  # a run-time fault, not a start-up one
            assert plant.failure is error
            assert plant.time_s == pytest.approx(0.1)  # 100 good steps
            with pytest.raises(FmuStepError) as again:  # every later call: the same error
                plant.outputs(0.0, 0.0, 0.0)
            assert again.value is error
            with pytest.raises(FmuStepError):
                plant.step(0.0, 0.0, 0.0, 0.0, 0.0)
            plant.reset()  # a fresh instance runs again until the same time
            assert plant.failure is None and plant.outputs(0.0, 0.0, 0.0).wheel_load_n > 0


def test_a_non_finite_input_makes_do_step_fail(test_fmu2: Path, test_map: Path) -> None:
    with FmuPlant(test_fmu2, test_map) as plant:
        _run(plant, 10)
        with pytest.raises(FmuStepError) as caught:
            plant.step(1.6, math.nan, 0.0, 0.0, 0.0)
        assert "the state is not finite" in _one_line(caught.value)


def test_a_non_finite_output_is_a_step_error(test_fmu2: Path, test_map: Path) -> None:
    with FmuPlant(test_fmu2, test_map) as plant:
        with pytest.raises(FmuStepError) as caught:
            plant.outputs(1.6, math.inf, 0.0)  # the tire force of an infinite road
        assert "an output is not finite at t = 0.000000 s" in _one_line(caught.value)


def test_an_fmu_that_makes_its_own_road(test_fmu2: Path, test_map: Path) -> None:
    """road.source = "fmu": only the current is set; the bench's road arguments are ignored
    (the test plant's road inputs keep their start value 0: a flat road)."""
    text = test_map.read_text().replace('source = "bench"', 'source = "fmu"')
    text = text.replace('sample = "mid"\n', "")
    text = "\n".join(line for line in text.splitlines() if not line.startswith("road_"))
    with FmuPlant(test_fmu2, parse_map_text(text, "own_road.toml")) as plant:
        for _ in range(100):
            plant.step(1.6, 0.05, 1.0, 0.05, 1.0)  # a road the FMU never sees
        out = plant.outputs(1.6, 0.05, 1.0)
        assert out.wheel_load_n == pytest.approx(STATIC_N, rel=1e-9)
        assert abs(out.spring_travel_m) < 1e-12
