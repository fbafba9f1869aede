"""The paper's claims as tests on `bench sil` results with its 1 cm sine.

Baselines (README, "The paper's claims"): comfort is compared with passive soft (1500 Ns/m, the
comfort setting a semi-active damper replaces); wheel load with passive soft too. Passive hard
beats every switching law on wheel-load variation near wheel hop; the README says so."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bench.sim.config import SilConfig
from bench.sim.loop import run_sil
from ecu_sim.driver import EcuDriver, EcuParams
from rt_plant.model import QuarterCar
from rt_plant.road import make_road

BODY_RESONANCE_HZ = 1.3
WHEEL_RESONANCE_HZ = 14.0


def metrics(config: SilConfig, strategy: str) -> dict[str, float]:
    return run_sil(config, strategy).metrics


REALISTIC = SilConfig(duration_s=10.0, settle_s=3.0)
"""Sensors with noise and bias, estimators, the ECU's 8 ms lag and 2 ms dead time."""
PAPER_IDEAL = replace(
    REALISTIC,
    sensors="ideal",
    ideal_state=True,
    ecu=EcuParams(lag_tau_s=0.0, dead_time_s=0.0),
)
"""The paper's Simulink SILS: true states, no valve dynamics."""


@pytest.mark.parametrize("config", [REALISTIC, PAPER_IDEAL], ids=["realistic", "paper_ideal"])
def test_skyhook_gives_the_lowest_body_acceleration_near_body_resonance(config: SilConfig) -> None:
    cfg = replace(config, road=f"sine:amp=0.01,freq={BODY_RESONANCE_HZ}")
    sky = metrics(cfg, "skyhook")["body_accel_rms_mps2"]
    assert sky < 0.6 * metrics(cfg, "passive_soft")["body_accel_rms_mps2"]
    assert sky < metrics(cfg, "minimax")["body_accel_rms_mps2"]


@pytest.mark.parametrize("config", [REALISTIC, PAPER_IDEAL], ids=["realistic", "paper_ideal"])
def test_minimax_lowers_wheel_load_variation_against_passive_soft_near_wheel_hop(
    config: SilConfig,
) -> None:
    cfg = replace(config, road=f"sine:amp=0.01,freq={WHEEL_RESONANCE_HZ}")
    minimax = metrics(cfg, "minimax")["wheel_load_std_n"]
    assert minimax < 0.9 * metrics(cfg, "passive_soft")["wheel_load_std_n"]


def test_minimax_beats_skyhook_on_wheel_load_in_the_papers_ideal_setting() -> None:
    cfg = replace(PAPER_IDEAL, road=f"sine:amp=0.01,freq={WHEEL_RESONANCE_HZ}")
    assert metrics(cfg, "minimax")["wheel_load_std_n"] < metrics(cfg, "skyhook")["wheel_load_std_n"]


STEP_S = 0.001
"""Plant step and ECU tick (the bench's defaults); a command every 2 ms, as the controller."""
SETTLE_S = 3.0
WINDOW_S = 0.040
"""How long after a switch the wheel loads of the two twins are compared."""


def closed_loop(before_pct: float, after_pct: float, stroke: str) -> tuple[np.ndarray, int]:
    """Plant (1.3 Hz, 1 cm sine) and the ECU (8 ms lag, 2 ms dead time) closed by a command
    law that holds before_pct and, at the first 2 ms command mid-stroke after SETTLE_S (the
    relative velocity past half its peak in that direction and still growing: compression
    v_B - v_W < 0, rebound > 0), sends after_pct from then on. Returns the wheel load (N) at
    every 1 ms step and the step of the switching command."""
    plant = QuarterCar()
    plant.precompute()
    ecu = EcuDriver(EcuParams())
    road = make_road("sine:amp=0.01,freq=1.3")
    sign = -1.0 if stroke == "compression" else 1.0
    n = round((SETTLE_S + 1.0) / STEP_S)
    loads = np.empty(n)
    peak = 0.0
    duty, switched_at, last_rel = before_pct, -1, 0.0
    current = 0.0
    for i in range(n):
        t = i * STEP_S
        z0, v0 = road.sample(t)
        zm, vm = road.sample(t + STEP_S / 2)
        rel = plant.x[2] - plant.x[3]
        if i % 2 == 0:  # the controller's period: one command
            if t < SETTLE_S:
                peak = max(peak, sign * rel)
            elif switched_at < 0 and sign * rel > 0.5 * peak and sign * rel > sign * last_rel:
                duty, switched_at = after_pct, i
            current = ecu.step_current_a(duty)
        else:
            current = ecu.step_current_a(None)
        last_rel = rel
        loads[i] = plant.outputs(current, z0, v0).wheel_load_n
        plant.step(current, zm, vm, z0, v0)
    assert switched_at > 0
    return loads, switched_at


DEAD_STEPS = 2
"""The ECU's dead time: for this many steps after the switching command the valve current,
and so the wheel load, is the same in both twins."""


@pytest.mark.parametrize(
    ("stroke", "before", "after", "raises"),
    [("compression", 100.0, 0.0, True), ("compression", 0.0, 100.0, False),
     ("rebound", 100.0, 0.0, False), ("rebound", 0.0, 100.0, True)],
)  # fmt: skip
def test_table_ii_through_the_closed_loop(
    stroke: str, before: float, after: float, raises: bool
) -> None:
    """Table II of the paper, switched mid-stroke through the ECU: in compression soft -> hard
    raises the wheel load and hard -> soft lowers it; in rebound the reverse. Against the twin
    run that keeps its command (identical up to the switch): the same wheel load through the
    ECU's dead time, then the documented sign at every step of the next 40 ms (the stroke
    still runs that way: 1.3 Hz has a 385 ms half period), growing to at least 20 N (measured
    peaks 330 N soft -> hard and 140 N hard -> soft; it starts at 0.2-0.8 N on the first step
    after the dead time)."""
    switched, at = closed_loop(before, after, stroke)
    kept, at_kept = closed_loop(before, before, stroke)
    assert at_kept == at  # the twin passes the same point (and sends the same command)
    np.testing.assert_array_equal(switched[: at + DEAD_STEPS + 1], kept[: at + DEAD_STEPS + 1])
    window = slice(at + DEAD_STEPS + 2, at + round(WINDOW_S / STEP_S))
    change = (switched - kept)[window] * (1.0 if raises else -1.0)
    assert np.all(change > 0), change[:10]
    assert change.max() > 20.0, change.max()
