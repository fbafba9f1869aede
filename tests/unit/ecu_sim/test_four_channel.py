"""The four-channel ECU: each channel is the one-channel driver with its own parameters, and
the batch twin equals it bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from bench.contract.errors import ConfigError
from bench.contract.signals import DamperState
from ecu_sim.driver import EcuDriver, EcuParams
from ecu_sim.four_channel import BatchFourChannelEcu, FourChannelEcu

PARAMS = (
    EcuParams(),
    EcuParams(lag_tau_s=0.012),
    EcuParams(dead_time_s=0.004),
    EcuParams(),
)


def test_each_channel_is_an_ecu_driver_with_its_own_parameters() -> None:
    ecu = FourChannelEcu(PARAMS)
    refs = [EcuDriver(p) for p in PARAMS]
    rng = np.random.default_rng(0)
    for tick in range(400):
        duties = None if tick % 2 else [float(d) for d in rng.choice([0.0, 100.0], 4)]
        got = ecu.step_currents_a(duties)
        want = [r.step_current_a(None if duties is None else duties[i]) for i, r in enumerate(refs)]
        assert got == want
    assert len({round(c, 9) for c in got}) > 1  # the channels' lags and dead times differ


def test_a_silent_channel_fails_safe_alone() -> None:
    ecu = FourChannelEcu()
    for _ in range(10):
        ecu.step_currents_a([100.0] * 4)
    for _ in range(30):
        ecu.step_currents_a([100.0, None, 100.0, 100.0])
    states = [s.state for s in ecu.status()]
    assert states[1] == DamperState.FAILSAFE and states[0] != DamperState.FAILSAFE
    assert ecu.status()[1].fault_bits & 1


def test_batch_equals_the_scalar_unit_bit_for_bit() -> None:
    cars = 5
    batch = BatchFourChannelEcu(PARAMS, cars)
    scalars = [FourChannelEcu(PARAMS) for _ in range(cars)]
    rng = np.random.default_rng(1)
    for tick in range(300):
        duties = None if tick % 2 else rng.choice([0.0, 100.0, 50.0, 120.0], (4, cars))
        got = batch.step(duties)
        for b, unit in enumerate(scalars):
            want = unit.step_currents_a(None if duties is None else list(duties[:, b]))
            assert list(got[:, b]) == want


def test_channel_parameters_are_one_or_four() -> None:
    with pytest.raises(ConfigError):
        FourChannelEcu((EcuParams(),) * 3)
