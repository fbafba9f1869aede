"""The batch full car's compiled step (rt_plant.full_car_batch_kernel) against the scalar
plant's exact matrices, lane by lane: lane counts below, at and across the kernel's lane block,
random states and dampers, tires lifted on some lanes and not others; and the kernel leaves
the lanes' inputs alone."""

from __future__ import annotations

import numpy as np
import pytest

from rt_plant.full_car import FullCarParams
from rt_plant.full_car_batch import BatchFullCar
from rt_plant.full_car_batch_kernel import LANE_BLOCK
from rt_plant.full_car_zoh import FullCar, StepMatrices, mode_index, zoh_parts

H = 0.001
PARAMS = FullCarParams(anti_roll_front_n_per_m=20000.0)


def _scalar_steps(
    x: np.ndarray, damping: np.ndarray, lifted: np.ndarray, z: np.ndarray, v: np.ndarray
) -> np.ndarray:
    """One exact step per lane with the scalar plant's [Phi | Gamma]."""
    matrices = StepMatrices(zoh_parts(PARAMS, H))
    out = np.empty_like(x)
    for b in range(x.shape[1]):
        m = matrices.matrix(tuple(damping[:, b]), mode_index(list(lifted[:, b])))
        out[:, b] = m @ np.concatenate((x[:, b], z[:, b], v[:, b], [1.0]))
    return out


@pytest.mark.parametrize("lanes", [1, LANE_BLOCK - 1, LANE_BLOCK, 2 * LANE_BLOCK + 3])
@pytest.mark.parametrize("lift", [False, True], ids=["all in contact", "some lifted"])
def test_each_lane_is_the_scalar_step_to_rounding(lanes: int, lift: bool) -> None:
    rng = np.random.default_rng(lanes)
    car = BatchFullCar(lanes, PARAMS, H)
    x = rng.normal(0.0, 0.02, (14, lanes))
    damping = rng.uniform(400.0, 6000.0, (4, lanes))
    z, v = rng.normal(0.0, 0.02, (4, lanes)), rng.normal(0.0, 0.3, (4, lanes))
    lifted = rng.random((4, lanes)) < 0.3 if lift else np.zeros((4, lanes), dtype=bool)
    car.state[:] = x
    car.set_dampers(damping)
    car.step(z, v, lifted)
    want = _scalar_steps(x, damping, lifted, z, v)
    assert np.abs(car.state - want).max() <= 1e-14 * np.abs(want).max()
    assert np.array_equal(car._damping, damping)  # the inputs are not touched


def test_steps_from_the_scalar_plant_agree_over_a_second() -> None:
    """A few lanes over 1000 steps of a road that lifts wheels off, against FullCar."""
    lanes = LANE_BLOCK + 2
    car = BatchFullCar(lanes, PARAMS, H)
    scalar = FullCar(PARAMS, H)
    rng = np.random.default_rng(5)
    states = [[0.0] * 14 for _ in range(lanes)]
    worst = 0.0
    for j in range(1000):
        currents = rng.uniform(0.0, 1.6, (4, lanes))
        z = 0.04 * np.sin(2 * np.pi * 14 * j * H + np.arange(lanes))[None, :].repeat(4, 0)
        v = 0.04 * 2 * np.pi * 14 * np.cos(2 * np.pi * 14 * j * H + np.arange(lanes))
        v = v[None, :].repeat(4, 0)
        car.set_dampers(car.damping_ns_per_m(currents))
        car.step(z, v, car.lifted(z, v))
        for b in (0, LANE_BLOCK - 1, LANE_BLOCK, lanes - 1):
            scalar.reset(states[b])
            zb, vb = list(z[:, b]), list(v[:, b])
            scalar.step(list(currents[:, b]), zb, vb, zb, vb)
            states[b] = scalar.x
            worst = max(worst, float(np.abs(np.array(scalar.x) - car.state[:, b]).max()))
    scale = max(float(np.abs(np.array(states[b])).max()) for b in (0, lanes - 1))
    assert worst <= 1e-12 * scale
