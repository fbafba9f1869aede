"""The full car's fifteen sensors: the quarter car's channel models per channel, and the batch
twin bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from bench.contract.errors import ConfigError
from rt_plant.full_car_sensors import (
    FULL_CAR_SENSOR_CHANNELS,
    N_SENSOR_CHANNELS,
    BatchFullCarSensorBank,
    FullCarSensorBank,
)
from rt_plant.sensors import sensor_profile


def test_fifteen_channels_three_of_them_on_the_body() -> None:
    assert N_SENSOR_CHANNELS == 15
    assert FULL_CAR_SENSOR_CHANNELS[:3] == ("body_accel_fl", "body_accel_fr", "body_accel_rl")


def test_ideal_sensors_pass_the_true_values_and_loads_never_pull() -> None:
    bank = FullCarSensorBank(sensor_profile("ideal"))
    values = [float(i) for i in range(15)]
    assert bank.measure(values) == values
    values[12] = -5.0
    assert bank.measure(values)[12] == 0.0


def test_realistic_noise_and_bias_per_channel() -> None:
    bank = FullCarSensorBank(sensor_profile("realistic"), seed=3)
    samples = np.array([bank.measure([0.0] * 11 + [4000.0] * 4) for _ in range(4000)])
    assert samples[:, 0].std() == pytest.approx(0.02, rel=0.1)  # body accelerometer
    assert samples[:, 4].std() == pytest.approx(0.2, rel=0.1)  # wheel accelerometer
    assert samples[:, 12].mean() == pytest.approx(4010.0, abs=1.0)  # load cell bias 10 N


@pytest.mark.parametrize("profile", ["ideal", "realistic"])
def test_batch_equals_scalar_banks_bit_for_bit(profile: str) -> None:
    seeds = [1, 2, 1, 5]
    batch = BatchFullCarSensorBank(sensor_profile(profile), seeds=seeds, chunk_samples=7)
    banks = [FullCarSensorBank(sensor_profile(profile), seed=s) for s in seeds]
    rng = np.random.default_rng(0)
    for _ in range(40):
        truth = rng.normal(size=(15, len(seeds))) * 100.0
        got = batch.measure_block(truth)
        for b, bank in enumerate(banks):
            assert list(got[:, b]) == bank.measure(list(truth[:, b]))


def test_quantizers_are_fifteen() -> None:
    with pytest.raises(ConfigError):
        FullCarSensorBank(sensor_profile("ideal"), quantizers=[float] * 4)
