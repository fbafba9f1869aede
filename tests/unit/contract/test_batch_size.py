"""The one lane-count check of the batch models: an integer >= 1 passes as it is; zero, a
negative count, a bool, a float and a string are one ConfigError naming batch_size, in the
check and in each batch model that takes a lane count."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from bench.contract.errors import ConfigError, check_batch_size
from ecu_sim.batch import BatchEcu
from rt_plant.batch import BatchQuarterCar
from rt_plant.full_car_batch import BatchFullCar

BAD = [0, -3, True, False, 2.0, "4", None]
MODELS: dict[str, Callable[..., object]] = {
    "check": check_batch_size,
    "BatchEcu": lambda n: BatchEcu(batch_size=n),
    "BatchQuarterCar": BatchQuarterCar,
    "BatchFullCar": BatchFullCar,
}


@pytest.mark.parametrize("n", [1, 2, 1000])
def test_a_positive_integer_is_the_lane_count(n: int) -> None:
    assert check_batch_size(n) == n
    assert BatchEcu(batch_size=n).batch_size == n
    assert BatchQuarterCar(n).batch_size == n
    assert BatchFullCar(n).batch_size == n


@pytest.mark.parametrize("model", list(MODELS))
@pytest.mark.parametrize("n", BAD, ids=repr)
def test_every_other_count_is_one_config_error(model: str, n: object) -> None:
    with pytest.raises(ConfigError) as err:
        MODELS[model](n)
    assert str(err.value) == f"batch_size must be an integer >= 1, got {n!r}"
