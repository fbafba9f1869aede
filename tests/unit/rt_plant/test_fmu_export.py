"""The bench's own plant exported as an FMU (rt_plant.fmu_export): valid, complete, and equal to
the Python plant bit for bit, through fmpy.simulate_fmu and through FmuPlant."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from bench.contract.errors import ConfigError
from rt_plant.fmu_errors import FmuBuildError, FmuStepSizeError
from rt_plant.fmu_export import COMPILE_FLAGS, export_fmu, make_vehicle
from rt_plant.fmu_map import parse_map_text
from rt_plant.fmu_plant import FmuPlant
from rt_plant.model import QuarterCar, QuarterCarParams
from rt_plant.road import make_road

OUTPUTS = (
    "body_accel", "wheel_accel", "wheel_load", "spring_travel", "relative_velocity",
    "body_position", "wheel_position", "body_velocity", "wheel_velocity",
)  # fmt: skip
ROAD = "sine:amp=0.03,freq=14"  # the tire lifts off about 40 % of the time


def _inputs(n_steps: int, step_s: float = 0.001) -> np.ndarray:
    """FMPy's input table: current and road at t_k (mode, outputs) and at t_k + h/2 (the held
    road), on the bench's time grid; the current sweeps 0-1.6 A over many 1 mA levels."""
    road = make_road(ROAD)
    half = step_s * 0.5
    names = ("damper_current", "road_height", "road_velocity", "road_height_mid",
             "road_velocity_mid")  # fmt: skip
    table = np.zeros(n_steps + 1, dtype=[("time", "f8"), *((n, "f8") for n in names)])
    table["time"] = np.arange(n_steps + 1) * step_s
    table["damper_current"] = 0.8 + 0.8 * np.sin(2 * np.pi * 0.7 * table["time"])
    for k in range(n_steps + 1):
        table["road_height"][k], table["road_velocity"][k] = road.sample((2 * k) * half)
        table["road_height_mid"][k], table["road_velocity_mid"][k] = road.sample((2 * k + 1) * half)
    return table


def _python_reference(table: np.ndarray, mid: bool, step_s: float = 0.001) -> np.ndarray:
    """What FMPy records, from QuarterCar: at t_0 the outputs of the initial state; at t_k+1
    the outputs after step k with the inputs set at t_k (the master holds them)."""
    plant = QuarterCar(QuarterCarParams(), step_s)
    plant.precompute()
    rows = []

    def record(k: int) -> None:
        current = float(table["damper_current"][k])
        out = plant.outputs(current, float(table["road_height"][k]),
                            float(table["road_velocity"][k]))  # fmt: skip
        rows.append((*out[:5], plant.x[0], plant.x[1], plant.x[2], plant.x[3]))

    record(0)
    for k in range(len(table) - 1):
        z0, v0 = float(table["road_height"][k]), float(table["road_velocity"][k])
        zm, vm = (float(table["road_height_mid"][k]), float(table["road_velocity_mid"][k]))
        if not mid:
            zm, vm = z0, v0
        plant.step(float(table["damper_current"][k]), zm, vm, z0, v0)
        record(k)
    return np.array(rows)


def test_the_export_passes_fmpy_validation(exported_fmu: Path) -> None:
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(exported_fmu)) == []


def test_the_archive_is_self_contained(exported_fmu: Path) -> None:
    with zipfile.ZipFile(exported_fmu) as zf:
        names = set(zf.namelist())
        description = zf.read("modelDescription.xml").decode()
    assert "binaries/linux64/bench_quarter_car.so" in names
    assert {"sources/fmi2_cs.c", "sources/quarter_car.c", "sources/quarter_car_tables.h",
            "sources/fmu_config.h", "resources/bench-map.toml"} <= names  # fmt: skip
    assert '<File name="fmi2_cs.c"/>' in description and "<CoSimulation" in description
    assert "<ModelExchange" not in description


@pytest.mark.parametrize("mid", [True, False], ids=["mid-step road", "plain hold"])
def test_simulate_fmu_equals_the_python_plant_bit_for_bit(exported_fmu: Path, mid: bool) -> None:
    """fmpy.simulate_fmu over 3 s with lift-off and a current sweep: every output and the state
    equal to QuarterCar's, to the last bit (mid_step_road=false: the plain zero-order hold)."""
    import fmpy

    n = 3000
    table = _inputs(n)
    result = fmpy.simulate_fmu(
        str(exported_fmu), stop_time=n * 0.001, step_size=0.001, output_interval=0.001,
        input=table, start_values={"mid_step_road": mid}, output=[*OUTPUTS, "lifted_off"],
    )  # fmt: skip
    assert np.array_equal(result["time"], table["time"])
    got = np.column_stack([result[name] for name in OUTPUTS])
    want = _python_reference(table, mid)
    assert np.array_equal(got, want), np.max(np.abs(got - want), axis=0)
    assert 0.3 < np.mean(result["lifted_off"]) < 0.5  # the lift-off branch is exercised


def test_fmu_plant_on_the_export_equals_quarter_car_bit_for_bit(exported_fmu: Path) -> None:
    """The SIL's use: FmuPlant with the map the FMU carries, step and outputs alternating."""
    road = make_road(ROAD)
    reference = QuarterCar()
    reference.precompute()
    with FmuPlant(exported_fmu) as plant:
        assert plant.static_wheel_load_n == QuarterCarParams().static_wheel_load_n
        half = 0.0005
        for k in range(3000):
            current = 0.8 + 0.8 * np.sin(2 * np.pi * 0.7 * k * 0.001)
            z0, v0 = road.sample((2 * k) * half)
            zm, vm = road.sample((2 * k + 1) * half)
            assert plant.outputs(current, z0, v0) == reference.outputs(current, z0, v0), k
            assert plant.velocities() == (reference.x[2], reference.x[3])
            plant.step(current, zm, vm, z0, v0)
            reference.step(current, zm, vm, z0, v0)


def test_the_sources_rebuild_the_same_binary(tmp_path: Path, exported_fmu: Path) -> None:
    """An FMI tool can rebuild the FMU from sources/ alone (plus the standard FMI headers)."""
    import fmpy

    unzipped = tmp_path / "fmu"
    with zipfile.ZipFile(exported_fmu) as zf:
        zf.extractall(unzipped)
    library = unzipped / "binaries" / "linux64" / "bench_quarter_car.so"
    library.unlink()
    headers = Path(fmpy.__file__).parent / "c-code"
    sources = unzipped / "sources"
    subprocess.run(
        ["gcc", *COMPILE_FLAGS, "-I", str(headers), "-I", str(sources),
         str(sources / "fmi2_cs.c"), str(sources / "quarter_car.c"), "-o", str(library), "-lm"],
        check=True,
    )  # fmt: skip
    rebuilt = tmp_path / "rebuilt.fmu"
    shutil.make_archive(str(rebuilt.with_suffix("")), "zip", unzipped)
    rebuilt.with_suffix(".zip").rename(rebuilt)
    with FmuPlant(exported_fmu) as a, FmuPlant(rebuilt) as b:
        for k in range(500):
            z0 = 0.01 * np.sin(0.02 * k)
            assert a.outputs(1.0, z0, 0.0) == b.outputs(1.0, z0, 0.0)
            a.step(1.0, z0, 0.0, z0, 0.0)
            b.step(1.0, z0, 0.0, z0, 0.0)


def test_the_fmu_state_can_be_saved_and_restored(exported_fmu: Path) -> None:
    """canGetAndSetFMUstate and canSerializeFMUstate are declared: they work."""
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(exported_fmu))
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = __import__("fmpy").extract(str(exported_fmu))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                    modelIdentifier=md.coSimulation.modelIdentifier)  # fmt: skip
    try:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.setReal([vrs["road_height"]], [0.02])
        for k in range(50):
            fmu.doStep(k * 0.001, 0.001)
        saved = fmu.serializeFMUstate(fmu.getFMUstate())
        after = []
        for k in range(50, 100):
            fmu.doStep(k * 0.001, 0.001)
            after.append(fmu.getReal([vrs["wheel_load"], vrs["body_accel"]]))
        fmu.setFMUstate(fmu.deSerializeFMUstate(saved))
        again = []
        for k in range(50, 100):
            fmu.doStep(k * 0.001, 0.001)
            again.append(fmu.getReal([vrs["wheel_load"], vrs["body_accel"]]))
        assert again == after
        fmu.terminate()
    finally:
        fmu.freeInstance()
        shutil.rmtree(unzipped, ignore_errors=True)


def test_a_step_the_export_was_not_built_for_fails_at_start_up(exported_fmu: Path) -> None:
    with pytest.raises(FmuStepSizeError) as caught:
        FmuPlant(exported_fmu, step_s=0.0005)
    assert "not a multiple of the plant step 0.001 s" in str(caught.value)


def test_an_export_for_another_step(tmp_path: Path) -> None:
    """The matrices follow the step: a 0.5 ms export equals QuarterCar at 0.5 ms."""
    fmu = export_fmu(tmp_path / "half.fmu", step_s=0.0005)
    reference = QuarterCar(step_s=0.0005)
    reference.precompute()
    with FmuPlant(fmu, step_s=0.0005) as plant:
        for k in range(400):
            z0 = 0.02 * np.sin(0.05 * k)
            assert plant.outputs(0.3, z0, 0.0) == reference.outputs(0.3, z0, 0.0)
            plant.step(0.3, z0, 0.0, z0, 0.0)
            reference.step(0.3, z0, 0.0, z0, 0.0)
    with pytest.raises(FmuStepSizeError):  # 0.75 ms is no multiple of 0.5 ms
        FmuPlant(fmu, step_s=0.00075)


def test_vehicles_the_bench_has_not(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="the full vehicle has no plant in the bench yet"):
        make_vehicle("full", 0.001)
    with pytest.raises(ConfigError, match="unknown vehicle 'tank'; choose from quarter"):
        export_fmu(tmp_path / "x.fmu", "tank")
    with pytest.raises(ConfigError, match="plant step must be > 0"):
        export_fmu(tmp_path / "x.fmu", step_s=0.0)
    assert not (tmp_path / "x.fmu").exists()


def test_no_compiler_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(shutil, "which", lambda name: None)
    with pytest.raises(FmuBuildError) as caught:
        export_fmu(tmp_path / "x.fmu")
    assert "finds no compiler" in str(caught.value) and "apt-get install gcc" in str(caught.value)


def test_a_failing_compiler_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(FmuBuildError) as caught:
        export_fmu(tmp_path / "x.fmu", cc="false")
    assert str(caught.value).startswith("false failed")
    assert "\n" not in str(caught.value)
    assert not (tmp_path / "x.fmu").exists()


def test_a_plain_hold_map_equals_quarter_car_without_the_mid_step_road(
    exported_fmu: Path,
) -> None:
    """road.sample = "start" with only the step-start road mapped (mid_step_road false): the
    FMU holds the step-start road, as QuarterCar.step(I, z0, v0, z0, v0) does."""
    with zipfile.ZipFile(exported_fmu) as zf:
        embedded = zf.read("resources/bench-map.toml").decode()
    text = "\n".join(
        line for line in embedded.splitlines() if "_mid" not in line and "mid_step" not in line
    )
    fmap = parse_map_text('[road]\nsample = "start"\n' + text, "start.toml")
    road = make_road(ROAD)
    reference = QuarterCar()
    reference.precompute()
    with FmuPlant(exported_fmu, fmap) as plant:
        for k in range(2000):
            z0, v0 = road.sample(k * 0.001)
            assert plant.outputs(1.6, z0, v0) == reference.outputs(1.6, z0, v0), k
            plant.step(1.6, 99.0, 99.0, z0, v0)  # the mid-step road is not used
            reference.step(1.6, z0, v0, z0, v0)
