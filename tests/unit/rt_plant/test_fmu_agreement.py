"""Two implementations agreeing: the C test plant (absolute heights, gravity written out, RK4 at
0.25 ms; tests/fmu/quarter_car) stepped through FmuPlant against the bench's QuarterCar (exact
zero-order hold), passive dampers on the paper's 1 cm sine, 10 s, metrics after 3 s.

The issue asks for agreement within 0.5 %. Measured (this file's runs): 2e-10 to 2e-8 relative
without lift-off (both hold the road sampled at mid-step, so only RK4's truncation error is
left), and 1e-4 to 9e-4 with the tire lifting off 20-46 % of the time (the bench decides the
tire mode at each step start; the RK4 plant clamps inside its sub-steps). The bounds below are
those figures with a margin of 50x (no lift-off) and 5x (lift-off), so a plant that is off by
less than the issue's 0.5 % still fails; the negative control shows that a 3 % softer damper
is seen.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from rt_plant.fmu_map import FmuMap, load_map
from rt_plant.fmu_plant import FmuPlant
from rt_plant.model import QuarterCar
from rt_plant.road import Road, make_road

DURATION_S = 10.0
SETTLE_S = 3.0
NO_LIFTOFF_BOUND = 1e-6
"""Measured at most 1.6e-8 (body accel, hard, 14 Hz); margin 50x and more."""
LIFTOFF_BOUND = 5e-3
"""Measured at most 9.3e-4 (body accel, soft, 3 cm at 14 Hz); margin 5x: the issue's 0.5 %."""


def metrics(plant: QuarterCar | FmuPlant, road: Road, current_a: float) -> dict[str, float]:
    """RMS body acceleration, wheel-load std, RMS spring travel and lift-off share after
    SETTLE_S, on the bench's time grid (road at the step start for the outputs, at mid-step for
    the step)."""
    h = plant.step_s
    half = h * 0.5
    n = round(DURATION_S / h)
    body, load, travel, lifted = (np.empty(n) for _ in range(4))
    for k in range(n):
        z0, v0 = road.sample((2 * k) * half)
        zm, vm = road.sample((2 * k + 1) * half)
        out = plant.outputs(current_a, z0, v0)
        body[k], load[k], travel[k], lifted[k] = out[0], out[2], out[3], out[5]
        plant.step(current_a, zm, vm, z0, v0)
    keep = np.arange(n) * h >= SETTLE_S
    return {
        "body_accel_rms": float(np.sqrt(np.mean(body[keep] ** 2))),
        "wheel_load_std": float(np.std(load[keep])),
        "travel_rms": float(np.sqrt(np.mean(travel[keep] ** 2))),
        "liftoff_share": float(np.mean(lifted[keep])),
    }


def compare(fmu: Path, fmap: FmuMap | Path, road_spec: str, current_a: float) -> dict[str, float]:
    road = make_road(road_spec)
    reference = QuarterCar()
    reference.precompute()
    with FmuPlant(fmu, fmap) as plant:
        got = metrics(plant, road, current_a)
    want = metrics(reference, road, current_a)
    rel = {name: abs(got[name] / want[name] - 1.0) for name in want if name != "liftoff_share"}
    rel["liftoff_share"] = abs(got["liftoff_share"] - want["liftoff_share"])
    rel["reference_body_accel_rms"] = want["body_accel_rms"]
    return rel


@pytest.mark.parametrize("freq_hz", [1.3, 14.0])
@pytest.mark.parametrize("current_a", [1.6, 0.0], ids=["soft", "hard"])
def test_the_c_plant_agrees_with_the_bench_plant(
    test_fmu2: Path, test_map: Path, freq_hz: float, current_a: float
) -> None:
    rel = compare(test_fmu2, test_map, f"sine:amp=0.01,freq={freq_hz}", current_a)
    for name in ("body_accel_rms", "wheel_load_std", "travel_rms"):
        assert rel[name] < NO_LIFTOFF_BOUND, (name, rel[name])
    assert rel["liftoff_share"] == 0.0


@pytest.mark.parametrize("current_a", [1.6, 0.0], ids=["soft", "hard"])
def test_they_agree_with_the_tire_lifting_off(
    test_fmu2: Path, test_map: Path, current_a: float
) -> None:
    rel = compare(test_fmu2, test_map, "sine:amp=0.03,freq=14", current_a)
    for name in ("body_accel_rms", "wheel_load_std", "travel_rms"):
        assert rel[name] < LIFTOFF_BOUND, (name, rel[name])
    assert rel["liftoff_share"] < 0.005  # measured 0.000 (shares 0.46 soft, 0.37 hard)


def test_the_paper_figures_come_out_of_the_c_plant(test_fmu3: Path, test_map: Path) -> None:
    """The FMI 3.0 build gives README's passive figures (1.3 Hz: soft 1.38, hard 0.62 m/s2)."""
    road = make_road("sine:amp=0.01,freq=1.3")
    with FmuPlant(test_fmu3, test_map) as plant:
        soft = metrics(plant, road, 1.6)
        plant.reset()
        hard = metrics(plant, road, 0.0)
    assert soft["body_accel_rms"] == pytest.approx(1.3768, abs=5e-5)
    assert soft["wheel_load_std"] == pytest.approx(534.34, abs=0.01)
    assert hard["body_accel_rms"] == pytest.approx(0.6225, abs=5e-5)


def test_negative_control_a_3_percent_softer_damper_is_seen(
    test_fmu2: Path, test_map: Path
) -> None:
    """The comparison can fail: the C plant with k_soft 1455 instead of 1500 N.s/m differs
    by 2.5-3.1 % (measured), far outside both bounds."""
    off = dataclasses.replace(load_map(test_map), parameters=(("k_soft", 1455.0),))
    rel = compare(test_fmu2, off, "sine:amp=0.01,freq=1.3", 1.6)
    assert max(rel["body_accel_rms"], rel["wheel_load_std"], rel["travel_rms"]) > 5e-3
