"""The full car's SIL lockstep run by the compiled loop of :mod:`bench.sim.full_car_kernels`:
the constants and start states of the Python objects that
:func:`bench.sim.full_car_loop.run_full_car_sil` builds, packed into the loop's arrays.

The packing reads what each object computed for itself (filter coefficients, damper tables,
ECU gains, quantizer constants), never a formula of its own, so the compiled loop starts from
the very numbers the Python loop uses. It runs without events and without the
ideal-state mode (the Python loop runs those, see :func:`compiled_loop_applies`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from bench.contract.quantize import Quantizer
from bench.sim.config import Schedule
from bench.sim.full_car_config import FullCarQuantizers
from controller.full_car import FullCarController
from ecu_sim.four_channel import FourChannelEcu
from rt_plant.full_car import N_STATES
from rt_plant.full_car_sensors import BODY_SENSOR_CORNERS, LOAD_CHANNELS, FullCarSensorBank
from rt_plant.full_car_zoh import FullCar
from rt_plant.sensors import NoiseStream, noise_terms

__all__ = [
    "compiled_loop_applies",
    "controller_arrays",
    "ecu_arrays",
    "plant_arrays",
    "quantizer_rows",
    "run_compiled",
]

FloatArray = npt.NDArray[np.float64]


def quantizer_rows(quantizers: tuple[Quantizer, ...]) -> FloatArray:
    """(scale, offset, minimum, maximum) per quantizer."""
    return np.array([[q.scale, q.offset, q.minimum, q.maximum] for q in quantizers])


def controller_arrays(
    ctrl: FullCarController,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, float]:
    """corner_k (4, N_CORNER_K), schedules (4, e, 2), modal_k (3, 4), corner_m, modal_t,
    weights and the modal dead band, read from the controller's cores and estimators."""
    from bench.sim import full_car_kernels as kk

    corner_k = np.zeros((4, kk.N_CORNER_K))
    schedules = []
    modal = set(ctrl._modal)
    for i, core in enumerate(ctrl.cores):
        k = corner_k[i]
        g = core._gains
        k[kk.C_STRATEGY] = core.strategy_id
        k[kk.C_DEADBAND] = g.deadband_mps
        k[kk.C_CROSSOVER] = g.crossover_rad_per_s
        k[kk.C_HYBRID_ALPHA] = g.hybrid_alpha
        k[kk.C_HYBRID_GAIN] = g.hybrid_gain_ns_per_m
        k[kk.C_C_SKY] = g.c_sky_ns_per_m
        k[kk.C_STATIC_N] = core._static_load_n
        k[kk.C_MM_DEADBAND] = core._mm_deadband_frac
        k[kk.C_THRESHOLD] = core._threshold_frac
        k[kk.C_HOLD_STEPS] = core._hold_steps
        k[kk.C_LEAD_S] = core._lead.lead_s
        body, rel, load = core._body, core._rel, core._lead._derivative
        k[kk.C_BODY_B0], k[kk.C_BODY_B2] = body._b0, body._b2
        k[kk.C_BODY_A1], k[kk.C_BODY_A2] = body._a1, body._a2
        k[kk.C_REL_B0], k[kk.C_REL_A1] = rel._b0, rel._a1
        k[kk.C_LOAD_B0], k[kk.C_LOAD_A1] = load._b0, load._a1
        k[kk.C_MODAL] = 1.0 if i in modal else 0.0
        schedules.append(list(zip(core._schedule_steps, core._schedule_ids, strict=True)))
    table = np.array(schedules, dtype=np.float64).reshape(4, -1, 2)  # one length (caller)
    modal_k = np.array([[e._b0, e._b2, e._a1, e._a2] for e in ctrl._body])
    return (
        corner_k,
        table,
        modal_k,
        np.array(ctrl._corner_m),
        np.array(ctrl._modal_t),
        np.array(ctrl._weights),
        float(ctrl._deadband),
    )


def ecu_arrays(ecu: FourChannelEcu) -> tuple[FloatArray, FloatArray]:
    """ecu_k (4, N_ECU_K) and each channel's delay-line length."""
    from bench.sim import full_car_kernels as kk

    rows = np.zeros((4, kk.N_ECU_K))
    lengths = np.zeros(4)
    for i, c in enumerate(ecu.channels):
        p = c.params
        r = rows[i]
        r[kk.E_ALPHA] = c._alpha
        r[kk.E_PROPORTIONAL] = 1.0 if p.mode == "proportional" else 0.0
        r[kk.E_SOFT_A] = c._soft_a
        r[kk.E_THRESHOLD] = p.duty_threshold_pct
        r[kk.E_TIMEOUT] = c._timeout_ticks
        r[kk.E_RECOVER] = c._recover
        lengths[i] = p.dead_time_ticks + 1
    return rows, lengths


def plant_arrays(plant: FullCar) -> tuple[Any, ...]:
    """The plant's constants (FullCarConstants), action operators (first, operators, columns:
    rt_plant.full_car_action.ActionOperators), tire gains (gain_z, gain_v, lift_gain), damper
    tables (4, levels), resolutions and top levels."""
    ops = plant._action.ops
    dampers = plant.dampers
    tables = np.zeros((4, max(d.top_level for d in dampers) + 1))
    for i, d in enumerate(dampers):
        tables[i, : d.top_level + 1] = d.damping_array
    resolution = np.array([d.resolution_a for d in dampers])
    top = np.array([d.top_level for d in dampers], dtype=np.int64)
    gains = (ops.tire_gain_z, ops.tire_gain_v, ops.lift_gain)
    operators = (ops.first, ops.operators, ops.columns)
    return plant._constants, operators, gains, tables, resolution, top


def compiled_loop_applies(ctrl: FullCarController) -> bool:
    """Whether the compiled loop models this controller: every corner's switching schedule
    the same length (none, or each its own of one length)."""
    lengths = {len(c._schedule_steps) for c in ctrl.cores}
    return len(lengths) == 1


def run_compiled(
    schedule: Schedule,
    z_grid: FloatArray,
    v_grid: FloatArray,
    plant: FullCar,
    bank: FullCarSensorBank,
    ctrl: FullCarController,
    ecu: FourChannelEcu,
    quantizers: FullCarQuantizers | None,
) -> tuple[FloatArray, FloatArray]:
    """The plant states (n_steps, 14) at every step start and the currents (n_periods, 4) of
    the lockstep, from fresh objects (as constructed); z_grid, v_grid (2 n_steps, 4)."""
    from bench.sim.full_car_kernels import run_periods

    n_periods = schedule.n_periods
    constants, operators, gains, tables, resolution, top = plant_arrays(plant)
    normals = NoiseStream(bank.seed).draw(n_periods, out=np.empty((n_periods, 15)))
    noise = np.ascontiguousarray(noise_terms(bank._bias, bank._std, normals))
    corner_k, schedules, modal_k, corner_m, modal_t, weights, deadband = controller_arrays(ctrl)
    ecu_k, delay_len = ecu_arrays(ecu)
    quantize = quantizers is not None
    empty = np.zeros((1, 4))
    q_sensor = quantizer_rows(quantizers.sensors) if quantizers else empty
    q_duty = quantizer_rows(quantizers.duties) if quantizers else empty
    q_current = quantizer_rows(quantizers.currents) if quantizers else empty
    states = np.empty((schedule.n_steps, N_STATES))
    currents = np.empty((n_periods, 4))
    run_periods(
        n_periods, schedule.div, schedule.ecu_div,
        np.ascontiguousarray(z_grid), np.ascontiguousarray(v_grid),
        constants, operators[0], operators[1], operators[2], gains[0], gains[1], gains[2],
        tables, resolution, top,
        np.array(bank._a), np.array(bank._b), noise, LOAD_CHANNELS.start, LOAD_CHANNELS.stop,
        np.array(BODY_SENSOR_CORNERS, dtype=np.int64),
        corner_m, modal_t, weights, deadband, corner_k, schedules, modal_k,
        ecu_k, delay_len,
        quantize, q_sensor, q_duty, q_current,
        states, currents,
    )  # fmt: skip
    return states, currents
