"""The SIL with an FMU as the plant (SilConfig.fmu): the C test plant (tests/fmu/quarter_car,
written apart from the bench's model) agrees with the built-in plant, the bench's own exported
plant equals it bit for bit (in the SIL and run by fmpy.simulate_fmu), and what an FMU cannot
do in the SIL is one line."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from bench.contract.errors import BenchError, ConfigError
from bench.sim.batch import run_sil_batch
from bench.sim.config import SilConfig
from bench.sim.events import ParamChange
from bench.sim.loop import FMU_OWN_ROAD, SilResult, run_sil
from rt_plant.fmu_errors import FmuConfigError, FmuStepError

SERIES = ("body_accel_mps2", "wheel_accel_mps2", "wheel_load_n", "spring_travel_m", "current_a")
AGREEMENT = 5e-3
"""The issue's 0.5 %. Measured on the passive runs below: 5e-11 to 1.6e-8 relative (both
plants hold the road sampled at mid-step; only RK4's truncation error is left); the bound
is the issue's, a plant error below it is caught by the plant-level tests
(tests/unit/rt_plant/test_fmu_agreement.py, bound 1e-6)."""


def _own_road_map(test_map: Path, tmp_path: Path) -> Path:
    """The test plant's map with road.source = "fmu" (its road inputs stay at 0: flat)."""
    text = test_map.read_text().replace('source = "bench"', 'source = "fmu"')
    text = text.replace('sample = "mid"\n', "")
    text = "\n".join(line for line in text.splitlines() if not line.startswith("road_"))
    path = tmp_path / "own_road.toml"
    path.write_text(text + "\n")
    return path


def _without_velocities(test_map: Path, tmp_path: Path) -> Path:
    text = "\n".join(
        line
        for line in test_map.read_text().splitlines()
        if not line.startswith(("body_velocity", "wheel_velocity"))
    )
    path = tmp_path / "no_velocities.toml"
    path.write_text(text + "\n")
    return path


def _relative(got: SilResult, want: SilResult, name: str) -> float:
    return abs(got.metrics[name] / want.metrics[name] - 1.0)


@pytest.mark.parametrize("freq_hz", [1.3, 14.0])
@pytest.mark.parametrize("strategy", ["passive_soft", "passive_hard"])
def test_passive_dampers_on_a_sine_agree_with_the_built_in_plant(
    test_fmu2: Path, test_map: Path, freq_hz: float, strategy: str
) -> None:
    """The closed loop (realistic sensors, ECU, DBC quantization) around two implementations
    of the quarter car: the paper's metrics within 0.5 %."""
    config = SilConfig(road=f"sine:amp=0.01,freq={freq_hz}")
    want = run_sil(config, strategy)
    got = run_sil(dataclasses.replace(config, fmu=str(test_fmu2), fmu_map=str(test_map)), strategy)
    for name in ("body_accel_rms_mps2", "wheel_load_std_n", "spring_travel_rms_m"):
        assert _relative(got, want, name) < AGREEMENT, (name, got.metrics[name])
    assert got.metrics["hard_share"] == want.metrics["hard_share"]
    np.testing.assert_allclose(got.wheel_load_n, want.wheel_load_n, rtol=1e-6)


def test_the_fmi3_build_runs_in_the_sil_alike(
    test_fmu2: Path, test_fmu3: Path, test_map: Path
) -> None:
    config = SilConfig(duration_s=4.0, settle_s=1.0, fmu=str(test_fmu2), fmu_map=str(test_map))
    two = run_sil(config, "skyhook")
    three = run_sil(dataclasses.replace(config, fmu=str(test_fmu3)), "skyhook")
    for name in SERIES:
        np.testing.assert_array_equal(getattr(two, name), getattr(three, name))


@pytest.mark.parametrize(
    ("strategy", "sensors", "ideal_state"),
    [("skyhook", "realistic", False), ("minimax", "ideal", True)],
)
def test_the_exported_plant_in_the_sil_equals_the_built_in_bit_for_bit(
    exported_fmu: Path, strategy: str, sensors: str, ideal_state: bool
) -> None:
    """`bench sil --fmu` on `bench fmu export`'s FMU (its own map): every series and metric
    equal to `bench sil`'s, with the 14 Hz sine lifting the tire off."""
    config = SilConfig(
        road="sine:amp=0.03,freq=14", duration_s=3.0, settle_s=0.5, sensors=sensors,
        ideal_state=ideal_state,
    )  # fmt: skip
    want = run_sil(config, strategy)
    got = run_sil(dataclasses.replace(config, fmu=str(exported_fmu)), strategy)
    assert want.metrics["liftoff_share"] > 0.1
    for name in SERIES:
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    assert got.metrics == want.metrics


def test_the_export_run_by_fmpy_simulate_fmu_agrees_with_bench_sil(exported_fmu: Path) -> None:
    """fmpy.simulate_fmu, given the damper current and the road of a `bench sil` run (skyhook,
    realistic sensors) as its input table, retraces the SIL: the spring travel (a state) equal
    at every step, the body acceleration equal wherever the current held over the step. FMPy
    samples the outputs after a step with that step's inputs still set (the SIL samples before
    the step with the inputs of the instant), so its wheel load sees the road of one step
    earlier: it differs from the SIL's by no more than the tire force of one step of road."""
    import fmpy

    from rt_plant.model import QuarterCarParams
    from rt_plant.road import make_road

    config = SilConfig(road="sine:amp=0.01,freq=1.3", duration_s=4.0, settle_s=1.0)
    sil = run_sil(config, "skyhook")
    n = sil.time_s.size
    road = make_road(config.road)
    names = ("damper_current", "road_height", "road_velocity", "road_height_mid",
             "road_velocity_mid")  # fmt: skip
    table = np.zeros(n + 1, dtype=[("time", "f8"), *((name, "f8") for name in names)])
    table["time"] = np.arange(n + 1) * 0.001
    table["damper_current"][:n] = sil.current_a
    table["damper_current"][n] = sil.current_a[-1]
    for k in range(n + 1):  # the SIL's grid: step start and mid-step, t = i * (h / 2)
        table["road_height"][k], table["road_velocity"][k] = road.sample((2 * k) * 0.0005)
        table["road_height_mid"][k], table["road_velocity_mid"][k] = road.sample(
            (2 * k + 1) * 0.0005
        )
    result = fmpy.simulate_fmu(
        str(exported_fmu), stop_time=n * 0.001, step_size=0.001, output_interval=0.001,
        input=table, start_values={"mid_step_road": True},
        output=["body_accel", "wheel_load", "spring_travel", "damper_current"],
    )  # fmt: skip
    assert result.size == n + 1
    # FMPy's sample j: the state after j steps (the SIL's sample j), inputs of step j - 1.
    np.testing.assert_array_equal(result["spring_travel"][:n], sil.spring_travel_m)
    held = np.flatnonzero(sil.current_a[1:] == sil.current_a[:-1]) + 1
    assert held.size > n // 2
    np.testing.assert_array_equal(result["body_accel"][held], sil.body_accel_mps2[held])
    p = QuarterCarParams()
    z0, v0 = table["road_height"][:n], table["road_velocity"][:n]
    one_step_n = p.tire_stiffness_n_per_m * np.abs(np.diff(z0)) + (
        p.tire_damping_ns_per_m * np.abs(np.diff(v0))
    )
    off = np.abs(result["wheel_load"][1:n] - sil.wheel_load_n[1:])
    assert np.all(off <= one_step_n * (1 + 1e-6) + 1e-9)
    assert sil.metrics["body_accel_rms_mps2"] == pytest.approx(
        float(np.sqrt(np.mean(result["body_accel"][1000:n] ** 2))), rel=AGREEMENT
    )


def test_the_ideal_state_mode_needs_the_velocities(
    test_fmu2: Path, test_map: Path, tmp_path: Path
) -> None:
    config = SilConfig(
        duration_s=3.0, settle_s=1.0, ideal_state=True, sensors="ideal", fmu=str(test_fmu2)
    )
    good = run_sil(dataclasses.replace(config, fmu_map=str(test_map)), "skyhook")  # the twin
    want = run_sil(dataclasses.replace(config, fmu=None), "skyhook")
    assert _relative(good, want, "body_accel_rms_mps2") < AGREEMENT
    bad = _without_velocities(test_map, tmp_path)
    with pytest.raises(FmuConfigError) as caught:
        run_sil(dataclasses.replace(config, fmu_map=str(bad)), "skyhook")
    text = str(caught.value)
    assert "ideal-state mode needs the true body and wheel velocities" in text
    assert "outputs.body_velocity and outputs.wheel_velocity" in text and "\n" not in text
    # without the ideal-state mode the same map runs
    run_sil(dataclasses.replace(config, fmu_map=str(bad), ideal_state=False), "skyhook")


def test_an_fmu_that_makes_its_own_road(test_fmu2: Path, test_map: Path, tmp_path: Path) -> None:
    """Its road is the FMU's (the test plant's road inputs stay 0: it rests), the bench's road
    samples are NaN, and a road parameter change or a road given is refused in one line."""
    own = _own_road_map(test_map, tmp_path)
    config = SilConfig(road=FMU_OWN_ROAD, duration_s=2.0, settle_s=0.5, sensors="ideal",
                       fmu=str(test_fmu2), fmu_map=str(own))  # fmt: skip
    result = run_sil(config, "passive_soft")
    assert np.isnan(result.road_m).all()
    assert np.max(np.abs(result.spring_travel_m)) < 1e-9
    assert result.metrics["wheel_load_min_n"] == pytest.approx(4031.91, abs=0.01)
    change = ParamChange(1.0, "road.frequency_hz", 5.0)
    with pytest.raises(ConfigError) as caught:
        run_sil(config, "passive_soft", events=[change])
    assert "road.frequency_hz does not apply: the FMU QuarterCarTest makes its own road" in str(
        caught.value
    )
    # the twin with the bench's road takes the same change
    bench_road = dataclasses.replace(config, road="sine", fmu_map=str(test_map))
    assert run_sil(bench_road, "passive_soft", events=[change]).metrics["body_accel_rms_mps2"] > 0
    from rt_plant.road import make_road

    with pytest.raises(ConfigError, match="a road was given, but the FMU QuarterCarTest makes"):
        run_sil(config, "passive_soft", road=make_road("sine"))


def test_the_batch_sil_refuses_an_fmu(test_fmu2: Path, test_map: Path) -> None:
    config = SilConfig(duration_s=1.0, settle_s=0.0)
    run_sil_batch(config, ["skyhook"])  # the twin
    with pytest.raises(ConfigError) as caught:
        run_sil_batch(dataclasses.replace(config, fmu=str(test_fmu2)), ["skyhook"])
    assert "the batch SIL (and bench sweep) steps the built-in plant only" in str(caught.value)


def test_a_failing_step_ends_the_sil_run_with_the_fmus_reason(
    test_fmu2: Path, test_map: Path, tmp_path: Path
) -> None:
    failing = tmp_path / "fail.toml"
    failing.write_text(test_map.read_text() + "\n[parameters]\nfail_at = 0.5\n")
    config = SilConfig(duration_s=1.0, settle_s=0.0, fmu=str(test_fmu2), fmu_map=str(failing))
    with pytest.raises(FmuStepError) as caught:
        run_sil(config, "skyhook")
    text = str(caught.value)
    assert "doStep from t = 0.500000 s over 1 ms returned ERROR" in text
    assert "injected failure" in text and "\n" not in text
    assert isinstance(caught.value, BenchError) and not isinstance(caught.value, ConfigError)
    run_sil(dataclasses.replace(config, fmu_map=str(test_map)), "skyhook")  # the twin


def test_an_fmu_map_without_an_fmu_is_refused() -> None:
    with pytest.raises(ConfigError, match="needs an FMU"):
        SilConfig(fmu_map="map.toml")
