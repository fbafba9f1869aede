"""The full car's compiled lockstep (bench.sim.full_car_kernels) against the Python loop it
replaces in runs without events: every series and metric bit for bit, over every strategy,
per-corner laws, with and without quantization, noiseless and realistic sensors, a road that
lifts tires off, a switching schedule and non-default ECU channels; and the vectorized road grid
against the scalar samples, every road kind.

The Python loop is itself the lockstep's reference (tests/e2e lockstep tests hold the nodes over
a bus to it), so these tests carry the bit-identity from the nodes to the compiled loop.
"""

from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from bench.contract.dbc import load_database
from bench.sim import full_car_loop
from bench.sim.config import Schedule
from bench.sim.full_car_compiled import run_compiled
from bench.sim.full_car_config import FullCarSilConfig
from bench.sim.full_car_loop import (
    FullCarSilResult,
    run_full_car_sil,
    wheel_road_arrays,
    wheel_road_grid,
)
from controller.core import ControllerParams, SwitchingParams
from controller.full_car import FULL_CAR_STRATEGIES
from ecu_sim.driver import EcuParams
from rt_plant.road_wheels import make_wheel_roads

DB = load_database(vehicle="full")
SHORT = FullCarSilConfig(duration_s=1.5, settle_s=0.5)


def _bits(a: object) -> bytes:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64)).tobytes()


def _assert_identical(python: FullCarSilResult, compiled: FullCarSilResult) -> None:
    for name in (
        "time_s", "states", "road_m", "road_mps", "current_a", "body_accel", "corner_accel",
        "wheel_load_n", "spring_travel_m",
    ):  # fmt: skip
        assert _bits(getattr(python, name)) == _bits(getattr(compiled, name)), name
    for f in fields(python.metrics):
        a, b = getattr(python.metrics, f.name), getattr(compiled.metrics, f.name)
        assert repr(a) == repr(b), f.name


@pytest.fixture(autouse=True)
def compiled_calls(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Counts the runs of the compiled loop (so that a silent fallback to the Python loop
    cannot pass for it)."""
    calls: list[int] = []

    def counted(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        return run_compiled(*args, **kwargs)

    monkeypatch.setattr(full_car_loop, "run_compiled", counted)
    return calls


def _both(config: FullCarSilConfig, strategy: str | tuple[str, ...], calls: list[int]) -> None:
    python = run_full_car_sil(config, strategy, DB, compiled=False)
    assert not calls
    compiled = run_full_car_sil(config, strategy, DB)
    assert calls == [1]
    _assert_identical(python, compiled)


@pytest.mark.parametrize("strategy", FULL_CAR_STRATEGIES)
def test_every_strategy_runs_bit_for_bit_as_the_python_loop(
    strategy: str, compiled_calls: list[int]
) -> None:
    _both(SHORT, strategy, compiled_calls)


def test_four_laws_without_quantization_and_noiseless_sensors(compiled_calls: list[int]) -> None:
    config = replace(SHORT, quantize=False, sensors="ideal", seed=7)
    _both(config, ("skyhook_modal", "minimax", "hybrid", "skyhook_clipped"), compiled_calls)


def test_a_bump_that_lifts_the_tires_off(compiled_calls: list[int]) -> None:
    config = replace(SHORT, road="bump:height=0.12,length=0.6,speed=15,start=0.3")
    python = run_full_car_sil(config, "skyhook", DB, compiled=False)
    assert (python.wheel_load_n == 0.0).any()  # a tire off: the lifted-tire rows take part
    _assert_identical(python, run_full_car_sil(config, "skyhook", DB))
    assert compiled_calls == [1]


def test_a_switching_schedule_and_ecu_channels_of_their_own(compiled_calls: list[int]) -> None:
    schedule = SwitchingParams(schedule=((0.3, "minimax"), (0.9, "groundhook")))
    controller = replace(ControllerParams(), switching=schedule)
    ecu = (
        EcuParams(),
        EcuParams(mode="proportional"),
        EcuParams(dead_time_s=0.004),
        EcuParams(lag_tau_s=0.02, cmd_timeout_s=0.001),
    )
    config = replace(SHORT, controller=controller, ecu=ecu)
    _both(config, "switching", compiled_calls)


def test_a_different_run_is_told_apart() -> None:
    """The comparison sees one bit: another noise seed gives other states."""
    a = run_full_car_sil(SHORT, "skyhook", DB)
    b = run_full_car_sil(replace(SHORT, seed=2), "skyhook", DB)
    assert _bits(a.states) != _bits(b.states)


ROADS = [
    "iso:class=C,speed=20,seed=1",
    "iso:class=D,speed=15,seed=3,tracks=independent,fade=0.3",
    "iso:class=B,speed=25,seed=2,tracks=identical",
    "sine:amp=0.01,freq=1.3,speed=15,rear=delay",
    "sine:amp=0.02,freq=3,side=left",
    "bump:height=0.05,length=2,speed=10,start=0.2",
    "twist:height=0.03,time=0.2,rise=0.3",
    "chirp:f0=0.5,f1=20,duration=1,amp=0.005",
    "stepped:freqs=1;3;8,dwell=0.3,amp=0.004",
]


@pytest.mark.parametrize("spec", ROADS)
def test_the_vectorized_road_grid_is_the_scalar_one(spec: str) -> None:
    _same_grid(make_wheel_roads(spec, 2.7))


def test_the_vectorized_grid_of_a_four_column_csv(tmp_path: Path) -> None:
    path = tmp_path / "road4.csv"
    t = np.arange(0.0, 1.2, 0.01)
    rows = [f"{x:.3f},{0.01 * np.sin(x)},{0.0},{0.002 * x},{-0.01 * x * x}" for x in t]
    path.write_text("time_s,z_fl,z_fr,z_rl,z_rr\n" + "\n".join(rows) + "\n")
    _same_grid(make_wheel_roads(f"csv4:path={path}", 2.7))


def _same_grid(roads: object) -> None:
    schedule = SHORT.schedule(DB)
    assert isinstance(schedule, Schedule)
    z_lists, v_lists = wheel_road_grid(roads, schedule)  # type: ignore[arg-type]
    z, v = wheel_road_arrays(roads, schedule)  # type: ignore[arg-type]
    assert _bits(z_lists) == _bits(z)
    assert _bits(v_lists) == _bits(v)
