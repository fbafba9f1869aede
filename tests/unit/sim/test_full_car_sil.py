"""The full car's SIL: deterministic scalar runs (a lockstep over a bus must reproduce them bit
for bit), the batch against the scalar loop, the bus table and the metrics.

Bounds: the batch's plant evaluates the scalar plant's Taylor polynomial as an action instead of
a matrix, so states agree to rounding (measured 3e-15 relative over 3 s, asserted 1e-12) and the
metrics to summation rounding (measured 5e-14, asserted 1e-9).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bench.analysis.iso2631 import wk_sos
from bench.contract.dbc import FULL_CAR_DBC_PATHS, load_database
from bench.contract.errors import ConfigError, DbcError
from bench.sim.full_car_batch import FullCarScenario, run_full_car_sil_batch
from bench.sim.full_car_config import FULL_CAR_BUS_SIGNALS, FullCarSilConfig, bus_signal
from bench.sim.full_car_loop import run_full_car_sil
from bench.sim.full_car_metrics import metrics_table
from ecu_sim.driver import EcuParams

DB = load_database(vehicle="full")
WK = wk_sos(1000.0)
SHORT = FullCarSilConfig(duration_s=1.0, settle_s=0.4)


def _close(a: float, b: float, rel: float) -> bool:
    return abs(a - b) <= rel * max(abs(a), abs(b), 1e-12)


@pytest.mark.parametrize("profile", ["fd", "classic"])
def test_every_bus_signal_is_in_both_dbc_profiles(profile: str) -> None:
    db = load_database(FULL_CAR_DBC_PATHS[profile], vehicle="full")
    assert len(FULL_CAR_BUS_SIGNALS) == 15 + 4 + 4
    quarter = load_database(vehicle="quarter")
    kinds = {
        "BodyAccel": ("SENS_ACCEL", "BodyAccel"),
        "WheelAccel": ("SENS_ACCEL", "WheelAccel"),
        "SpringTravel": ("SENS_LOAD_TRAVEL", "SpringTravel"),
        "WheelLoad": ("SENS_LOAD_TRAVEL", "WheelLoad"),
        "PwmDuty": ("DAMPER_CMD", "PwmDuty"),
        "Current": ("DAMPER_STATE", "Current"),
    }
    for name in FULL_CAR_BUS_SIGNALS:
        message, signal = bus_signal(db, name)
        # A corner's quantization is the quarter car's (the same scale and range).
        assert db.quantizer(message, signal) == quarter.quantizer(*kinds[signal[:-2]])
    period_ms = {"fd": 2, "classic": 4}[profile]
    assert SHORT.schedule(db).sensor_period_s == pytest.approx(period_ms / 1000)


def test_a_quarter_car_dbc_is_refused_in_one_line() -> None:
    with pytest.raises(DbcError, match="describes the quarter car, not the full car"):
        run_full_car_sil(SHORT, "skyhook", load_database(vehicle="quarter"))


def test_the_scalar_run_is_deterministic() -> None:
    a = run_full_car_sil(SHORT, "minimax", DB)
    b = run_full_car_sil(SHORT, "minimax", DB)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.current_a, b.current_a)


@pytest.mark.parametrize(
    "config",
    [
        SHORT,
        replace(SHORT, road="sine:amp=0.03,freq=14,side=left", sensors="ideal"),
        replace(
            SHORT,
            ideal_state=True,
            sensors="ideal",
            ecu=(EcuParams(), EcuParams(lag_tau_s=0.012), EcuParams(), EcuParams()),
        ),
    ],
    ids=["iso C realistic", "lift-off", "ideal state, channels differ"],
)
def test_batch_agrees_with_the_scalar_loop(config: FullCarSilConfig) -> None:
    strategies: list[str | tuple[str, ...]] = [
        "passive_soft",
        "skyhook_modal",
        "switching",
        ("skyhook", "minimax", "groundhook", "hybrid"),
    ]
    batch = run_full_car_sil_batch(
        config, [FullCarScenario(s) for s in strategies], DB, weighting=WK, keep_states=True
    )
    assert batch.states is not None
    for i, strategy in enumerate(strategies):
        scalar = run_full_car_sil(config, strategy, DB, weighting=WK)
        scale = np.abs(scalar.states).max()
        assert np.abs(batch.states[i] - scalar.states).max() <= 1e-12 * scale
        for mine, theirs in zip(batch.metrics[i].corners, scalar.metrics.corners, strict=True):
            assert all(_close(mine[k], theirs[k], 1e-9) for k in theirs)
        assert all(
            _close(batch.metrics[i].body[k], v, 1e-9) for k, v in scalar.metrics.body.items()
        )
    if config.road.endswith("side=left"):
        assert max(m.corners[0]["liftoff_share"] for m in batch.metrics) > 0.0


def test_metrics_cover_the_corners_and_the_body() -> None:
    result = run_full_car_sil(SHORT, "skyhook", DB, weighting=WK)
    assert set(result.metrics.body) == {
        "heave_rms_mps2",
        "pitch_rms_radps2",
        "roll_rms_radps2",
        "heave_wk_rms_mps2",
    }
    assert len(result.metrics.corners) == 4
    table = metrics_table(result.metrics)
    assert table.splitlines()[1].startswith("FL") and "heave_wk_rms_mps2" in table
    # Without a weighting there is no weighted figure.
    plain = run_full_car_sil(SHORT, "skyhook", DB)
    assert "body_accel_wk_rms_mps2" not in plain.metrics.corners[0]


def test_a_bad_strategy_is_one_config_error() -> None:
    with pytest.raises(ConfigError, match="unknown strategy"):
        run_full_car_sil(SHORT, "flyhook", DB)
    with pytest.raises(ConfigError, match="one strategy or four"):
        FullCarScenario(("skyhook", "minimax"))
