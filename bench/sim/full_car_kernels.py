"""The full car's lockstep as one compiled loop (numba): plant, sensors, the four-corner
controller and the four-channel ECU of :func:`bench.sim.full_car_loop.run_full_car_sil`,
period by period, bit for bit what the Python objects compute.

Bit for bit because the loop runs the same arithmetic in the same order:

* the nodes' own plain functions are compiled as they are (``register_jitable``: the laws of
  :mod:`controller.strategies`, :func:`rt_plant.full_car.full_car_outputs`,
  :func:`rt_plant.sensors.lowpass_step`, :func:`ecu_sim.driver.lag_step` and
  :func:`ecu_sim.driver.silent_tick`); numba keeps IEEE double arithmetic (no fast-math, so
  no fused multiply-add and no reassociation), ``round`` rounds half to even as Python's;
* what lives in methods (the estimators' updates, ControllerCore.step, EcuDriver's tick, the
  sensor bank's measure, the fixed-order action step of :mod:`rt_plant.full_car_action`) is
  written here once more, statement for statement, and held to the Python objects by
  tests/unit/sim/test_full_car_compiled.py over every strategy, with and without
  quantization, on roads that lift tires off.

State and constants travel as flat float64 arrays whose slots are named by the constants
below (:mod:`bench.sim.full_car_compiled` fills them from the Python objects).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numba import njit
from numba.extending import register_jitable

import controller.strategies as law
import ecu_sim.driver as ecu_driver
import rt_plant.full_car as full_car
import rt_plant.sensors as sensors
from rt_plant.full_car import N_DOF, N_STATES

__all__ = ["loop_is_cached", "run_periods"]

for _function in (
    law.select,
    law.duty_from_hard,
    law.passive_soft,
    law.passive_hard,
    law.skyhook,
    law.groundhook,
    law.add,
    law.sh_add,
    law._clipped_duty,
    law.skyhook_clipped,
    law.hybrid,
    law.minimax,
    law.minimax_request,
    law.override_request,
    law.safety_exceeded,
    law.hold_remaining,
    law.switching_law_id,
    full_car._corner_motion,
    full_car._tire,
    full_car.point_acceleration,
    full_car.full_car_outputs,
    sensors.lowpass_step,
    ecu_driver.lag_step,
    ecu_driver.silent_tick,
):
    register_jitable(_function)

# -- controller constants per corner (row of ``corner_k``) ---------------------------------
C_STRATEGY, C_DEADBAND, C_CROSSOVER, C_HYBRID_ALPHA, C_HYBRID_GAIN, C_C_SKY = range(6)
C_STATIC_N, C_MM_DEADBAND, C_THRESHOLD, C_HOLD_STEPS, C_LEAD_S = range(6, 11)
C_BODY_B0, C_BODY_B2, C_BODY_A1, C_BODY_A2, C_REL_B0, C_REL_A1, C_LOAD_B0, C_LOAD_A1 = range(11, 19)
C_MODAL, N_CORNER_K = 19, 20
# -- controller state per corner (row of ``corner_s``) -------------------------------------
S_BODY_S1, S_BODY_S2, S_REL_X1, S_REL_Y1, S_REL_PRIMED = range(5)
S_LOAD_X1, S_LOAD_Y1, S_LOAD_PRIMED, S_INTERNAL, S_REMAINING, S_N, S_V_REL = range(5, 12)
N_CORNER_S = 12
# -- ECU constants per channel (row of ``ecu_k``) and state (row of ``ecu_s``) --------------
E_ALPHA, E_PROPORTIONAL, E_SOFT_A, E_THRESHOLD, E_TIMEOUT, E_RECOVER = range(6)
N_ECU_K = 6
Q_CURRENT, Q_TARGET, Q_FAILSAFE, Q_SINCE, Q_STREAK, Q_TIMEOUT_FAULT, Q_HEAD = range(7)
N_ECU_S = 7
# -- quantizers: rows of (scale, offset, minimum, maximum) ----------------------------------


@njit(cache=True, inline="always")
def _quantize(q: Any, i: int, value: float) -> float:
    """bench.contract.quantize's rule for row i of q (its two closures, branch for branch)."""
    scale, offset, lo, hi = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
    if not value >= lo:
        value = lo
    elif value > hi:
        value = hi
    if offset == 0.0 and scale > 0.0:
        return round(value / scale) * scale
    return round((value - offset) / scale) * scale + offset


@njit(cache=True, inline="always")
def _derivative(s: Any, x_slot: int, y_slot: int, primed_slot: int, b0: float, a1: float,
                x: float) -> float:  # fmt: skip
    """controller.estimators.FilteredDerivative.update on a state row."""
    if s[primed_slot] == 0.0:
        s[x_slot] = x
        s[primed_slot] = 1.0
    y = b0 * (x - s[x_slot]) - a1 * s[y_slot]
    s[x_slot] = x
    s[y_slot] = y
    return y


@njit(cache=True, inline="always")
def _body_velocity(s: Any, s1: int, s2: int, b0: float, b2: float, a1: float, a2: float,
                   a: float) -> float:  # fmt: skip
    """controller.estimators.BodyVelocityEstimator.update on a state row."""
    y = b0 * a + s[s1]
    s[s1] = s[s2] - a1 * y
    s[s2] = b2 * a - a2 * y
    return y


@njit(cache=True)
def _law_duty(lid: int, v_body: float, v_rel: float, v_wheel: float, a_body: float,
              request: float, k: Any) -> float:  # fmt: skip
    """controller.strategies.law_duty with the gains of a constants row."""
    if lid == law.SKYHOOK:
        return law.skyhook(v_body, v_rel, k[C_DEADBAND])
    if lid == law.MINIMAX:
        return law.minimax(v_rel, request)
    if lid == law.PASSIVE_SOFT:
        return law.passive_soft(v_rel)
    if lid == law.PASSIVE_HARD:
        return law.passive_hard(v_rel)
    if lid == law.GROUNDHOOK:
        return law.groundhook(v_wheel, v_rel)
    if lid == law.ADD:
        return law.add(a_body, v_rel)
    if lid == law.SH_ADD:
        return law.sh_add(v_body, v_rel, a_body, k[C_CROSSOVER])
    if lid == law.HYBRID:
        return law.hybrid(v_body, v_wheel, v_rel, k[C_HYBRID_ALPHA], k[C_HYBRID_GAIN])
    return law.skyhook_clipped(v_body, v_rel, k[C_C_SKY])


@njit(cache=True)
def _core_step(k: Any, s: Any, schedule: Any, a_body: float, load_n: float,
               travel_m: float) -> float:  # fmt: skip
    """controller.core.ControllerCore.step (sensor estimates, no external request)."""
    v_body = _body_velocity(
        s, S_BODY_S1, S_BODY_S2, k[C_BODY_B0], k[C_BODY_B2], k[C_BODY_A1], k[C_BODY_A2], a_body
    )
    v_rel = _derivative(s, S_REL_X1, S_REL_Y1, S_REL_PRIMED, k[C_REL_B0], k[C_REL_A1], travel_m)
    v_wheel = v_body - v_rel
    s[S_V_REL] = v_rel
    static_n = k[C_STATIC_N]
    rate = _derivative(s, S_LOAD_X1, S_LOAD_Y1, S_LOAD_PRIMED, k[C_LOAD_B0], k[C_LOAD_A1], load_n)
    load_lead_n = load_n + k[C_LEAD_S] * rate
    internal = law.minimax_request(load_lead_n, s[S_INTERNAL], static_n, k[C_MM_DEADBAND])
    s[S_INTERNAL] = internal
    request = law.override_request(internal, 0)
    exceeded = law.safety_exceeded(load_n, static_n, k[C_THRESHOLD])
    remaining = law.hold_remaining(exceeded, s[S_REMAINING], k[C_HOLD_STEPS])
    s[S_REMAINING] = remaining
    n = int(s[S_N])
    s[S_N] = n + 1
    lid = int(k[C_STRATEGY])
    if lid == law.SWITCHING:
        if schedule.shape[0] > 0:  # controller.strategies.scheduled_law_id
            lid = law.SKYHOOK
            for e in range(schedule.shape[0]):
                if schedule[e, 0] <= n:
                    lid = int(schedule[e, 1])
        else:
            lid = law.switching_law_id(exceeded, remaining)
    return _law_duty(lid, v_body, v_rel, v_wheel, a_body, request, k)


@njit(cache=True)
def _ecu_tick(k: Any, s: Any, delay: Any, duty: float, has_duty: bool) -> float:
    """ecu_sim.driver.EcuDriver.step_current_a with an E2E-valid command or none (the
    statistics counters and the deviation fault bit, which the current does not read, left
    out)."""
    if has_duty and 0.0 <= duty <= 100.0:
        s[Q_SINCE] = 0.0
        if s[Q_FAILSAFE] != 0.0:
            s[Q_STREAK] += 1.0
            if s[Q_STREAK] >= k[E_RECOVER]:
                s[Q_FAILSAFE] = 0.0
                s[Q_TIMEOUT_FAULT] = 0.0
        if s[Q_FAILSAFE] == 0.0:
            if k[E_PROPORTIONAL] != 0.0:
                target = duty / 100.0 * k[E_SOFT_A]
            else:
                target = k[E_SOFT_A] * (duty >= k[E_THRESHOLD])
            if target != s[Q_TARGET]:
                s[Q_TARGET] = target
    else:
        if has_duty:  # an E2E-valid command with its duty out of range
            s[Q_STREAK] = 0.0
        since, timed_out, fires = ecu_driver.silent_tick(
            int(s[Q_SINCE]), int(k[E_TIMEOUT]), s[Q_TIMEOUT_FAULT] != 0.0
        )
        s[Q_SINCE] = since
        if timed_out:
            s[Q_STREAK] = 0.0
            if fires:
                s[Q_TIMEOUT_FAULT] = 1.0
                if s[Q_FAILSAFE] == 0.0:
                    s[Q_FAILSAFE] = 1.0
                if s[Q_TARGET] != 0.0:
                    s[Q_TARGET] = 0.0
    # The delay line: dead_time_ticks + 1 entries, the oldest at the head.
    length = delay.shape[0]
    head = int(s[Q_HEAD])
    delay[head] = s[Q_TARGET]
    head = (head + 1) % length
    s[Q_HEAD] = head
    current = ecu_driver.lag_step(s[Q_CURRENT], delay[head], k[E_ALPHA])
    s[Q_CURRENT] = current
    return current


@njit(cache=True)
def _action_step(x: Any, out: Any, scales: Any, any_lifted: bool, z_mid: Any, v_mid: Any,
                 lifted: Any, first: Any, operators: Any, columns: Any, gain_z: Any,
                 gain_v: Any, lift_gain: Any, w: Any, r: Any, big: Any) -> None:  # fmt: skip
    """rt_plant.full_car_action.ActionStep: every sum from its first term in ascending order,
    each coefficient K_i o_ij rounded before it multiplies."""
    n = N_STATES + 8 if any_lifted else N_STATES + 4
    for i in range(n):
        ki = scales[i]
        acc = (first[i, 0] * ki) * x[0]
        for j in range(1, N_STATES):
            acc = acc + (first[i, j] * ki) * x[j]
        w[i] = acc
    for i in range(N_DOF + 3):
        w[i] += 0.0
    for i in range(4):
        road = z_mid[i] * gain_z[i]
        road += v_mid[i] * gain_v[i]
        if lifted[i]:
            road = lift_gain[i]
        w[N_DOF + 3 + i] += road
    for i in range(n):
        r[i] = w[i]
    for m in range(operators.shape[0]):
        for i in range(n):
            ki = scales[i]
            acc = (operators[m, i, 0] * ki) * r[0]
            for j in range(1, n):
                acc = acc + (operators[m, i, j] * ki) * r[j]
            big[i] = acc
        for i in range(n):
            r[i] = big[i] + w[i]
    for i in range(N_STATES):
        out[i] = x[i] + r[i]
    for i in range(N_DOF):
        acc = columns[i, 0] * r[N_STATES]
        for j in range(1, n - N_STATES):
            acc = acc + columns[i, j] * r[N_STATES + j]
        out[N_DOF + i] += acc


@njit(cache=True)
def _damping(tables: Any, resolution: Any, top: Any, current: Any, k_out: Any) -> None:
    """rt_plant.model.DamperMap: level round(i / resolution) saturated to 0..top, its k_B."""
    for i in range(4):
        level = round(current[i] / resolution[i])
        level = 0 if level < 0 else top[i] if level > top[i] else level
        k_out[i] = tables[i, level]


@njit(cache=True)
def control_period(
    first: bool, x: Any, k_b: Any, z_row: Any, v_row: Any, constants: Any,
    sensor_a: Any, sensor_b: Any, noise_row: Any, load_lo: int, load_hi: int,
    body_corners: Any, corner_m: Any, modal_t: Any, weights: Any, modal_deadband: float,
    corner_k: Any, schedules: Any, modal_k: Any, ecu_k: Any, delay_len: Any, ecu_div: int,
    quantize: bool, q_sensor: Any, q_duty: Any, q_current: Any,
    y: Any, corner_s: Any, modal_s: Any, ecu_s: Any, delays: Any, current: Any,
    true: Any, measured: Any, duties: Any,
) -> None:  # fmt: skip
    """One sensor period of one car up to the plant: the outputs now (with the dampers k_b in
    force), the sensors, the controller, the ECU's ticks and the quantizers; ``current`` (4,)
    becomes the period's currents. The rest of the arguments: run_periods's."""
    out = full_car.full_car_outputs(constants, x[:N_DOF], x[N_DOF:], k_b, z_row, v_row)
    for i in range(3):
        true[i] = out.corner_accel[body_corners[i]]
    for i in range(4):
        true[3 + i] = out.wheel_accel[i]
        true[7 + i] = out.spring_travel[i]
        true[11 + i] = out.wheel_load[i]
    # rt_plant.full_car_sensors.FullCarSensorBank.measure
    if first:
        for i in range(15):
            y[i] = true[i]
    else:
        for i in range(15):
            y[i] = sensors.lowpass_step(sensor_a[i], sensor_b[i], y[i], true[i])
    for i in range(15):
        measured[i] = y[i] + noise_row[i]
    for i in range(load_lo, load_hi):
        if measured[i] < 0.0:
            measured[i] = 0.0
    if quantize:
        for i in range(15):
            measured[i] = _quantize(q_sensor, i, measured[i])
    # controller.full_car.FullCarController.step
    a0, a1, a2 = measured[0], measured[1], measured[2]
    for i in range(4):
        acc = corner_m[i, 0] * a0
        acc += corner_m[i, 1] * a1
        acc += corner_m[i, 2] * a2
        duties[i] = _core_step(
            corner_k[i], corner_s[i], schedules[i], acc, measured[11 + i], measured[7 + i]
        )
    v0 = _body_velocity(modal_s[0], 0, 1, modal_k[0, 0], modal_k[0, 1], modal_k[0, 2],
                        modal_k[0, 3], a0)  # fmt: skip
    v1 = _body_velocity(modal_s[1], 0, 1, modal_k[1, 0], modal_k[1, 1], modal_k[1, 2],
                        modal_k[1, 3], a1)  # fmt: skip
    v2 = _body_velocity(modal_s[2], 0, 1, modal_k[2, 0], modal_k[2, 1], modal_k[2, 2],
                        modal_k[2, 3], a2)  # fmt: skip
    m0 = modal_t[0, 0] * v0
    m0 += modal_t[0, 1] * v1
    m0 += modal_t[0, 2] * v2
    m1 = modal_t[1, 0] * v0
    m1 += modal_t[1, 1] * v1
    m1 += modal_t[1, 2] * v2
    m2 = modal_t[2, 0] * v0
    m2 += modal_t[2, 1] * v1
    m2 += modal_t[2, 2] * v2
    for i in range(4):
        if corner_k[i, C_MODAL] != 0.0:
            v_sky = weights[i, 0] * m0
            v_sky += weights[i, 1] * m1
            v_sky += weights[i, 2] * m2
            duties[i] = law.skyhook(v_sky, corner_s[i, S_V_REL], modal_deadband)
    if quantize:
        for i in range(4):
            duties[i] = _quantize(q_duty, i, duties[i])
    # ecu_sim.four_channel.FourChannelEcu: this period's command, then the silent ticks
    for i in range(4):
        current[i] = _ecu_tick(ecu_k[i], ecu_s[i], delays[i, : int(delay_len[i])], duties[i],
                               True)  # fmt: skip
    if quantize:
        for i in range(4):
            current[i] = _quantize(q_current, i, current[i])
    for _ in range(ecu_div - 1):
        for i in range(4):
            _ecu_tick(ecu_k[i], ecu_s[i], delays[i, : int(delay_len[i])], 0.0, False)


@njit(cache=True, inline="always")
def _tire_lifted(constants: Any, x: Any, z: Any, v: Any, i: int) -> bool:
    """rt_plant.full_car_zoh.FullCar.lifted for corner i: its tire force would be < 0."""
    tire = constants.static_wheel_load_n[i]
    tire += constants.tire_stiffness_n_per_m[i] * (z[i] - x[3 + i])
    tire += constants.tire_damping_ns_per_m[i] * (v[i] - x[N_DOF + 3 + i])
    return tire < 0.0


@njit(cache=True)
def run_periods(
    n_periods: int, div: int, ecu_div: int,
    z_grid: Any, v_grid: Any,
    constants: Any, first: Any, operators: Any, columns: Any, gain_z: Any, gain_v: Any,
    lift_gain: Any, tables: Any, resolution: Any, top: Any,
    sensor_a: Any, sensor_b: Any, noise: Any, load_lo: int, load_hi: int, body_corners: Any,
    corner_m: Any, modal_t: Any, weights: Any, modal_deadband: float, corner_k: Any,
    schedules: Any, modal_k: Any,
    ecu_k: Any, delay_len: Any,
    quantize: bool, q_sensor: Any, q_duty: Any, q_current: Any,
    states: Any, currents: Any,
) -> None:  # fmt: skip
    """The lockstep of :func:`bench.sim.full_car_loop._loop` without events: ``states`` (n, 14)
    the plant state at every step start, ``currents`` (n_periods, 4) each period's currents.
    ``constants``: rt_plant.full_car.FullCarConstants; ``first``, ``operators``, ``columns``:
    rt_plant.full_car_action.ActionOperators'; ``noise`` (n_periods, 15) the sensor bank's
    noise terms; ``corner_k`` (4, N_CORNER_K) and ``modal_k`` (3, 4) (b0, b2, a1, a2) of the
    modal body estimators; ``schedules`` (4, e, 2) the switching schedules (start sample, law
    id; e may be 0); ``ecu_k`` (4, N_ECU_K)."""
    x: Any = np.zeros(N_STATES)
    nxt: Any = np.zeros(N_STATES)
    w = np.empty(N_STATES + 8)
    r = np.empty(N_STATES + 8)
    big = np.empty(N_STATES + 8)
    scales = np.ones(N_STATES + 8)
    lifted = np.zeros(4, dtype=np.bool_)
    k_b: Any = np.zeros(4)
    current = np.zeros(4)
    y = np.zeros(15)
    measured = np.zeros(15)
    duties = np.zeros(4)
    true = np.zeros(15)
    corner_s = np.zeros((4, N_CORNER_S))
    modal_s = np.zeros((3, 2))
    ecu_s = np.zeros((4, N_ECU_S))
    ecu_s[:, Q_FAILSAFE] = 1.0
    delays = np.zeros((4, max(1, int(delay_len.max()))))
    step = 0
    for period in range(n_periods):
        g = 2 * step
        _damping(tables, resolution, top, current, k_b)
        control_period(
            period == 0, x, k_b, z_grid[g], v_grid[g], constants, sensor_a, sensor_b,
            noise[period], load_lo, load_hi, body_corners, corner_m, modal_t, weights,
            modal_deadband, corner_k, schedules, modal_k, ecu_k, delay_len, ecu_div, quantize,
            q_sensor, q_duty, q_current, y, corner_s, modal_s, ecu_s, delays, current, true,
            measured, duties,
        )  # fmt: skip
        for i in range(4):
            currents[period, i] = current[i]
        _damping(tables, resolution, top, current, k_b)
        for i in range(4):
            scales[N_STATES + i] = k_b[i]
        for _ in range(div):
            for i in range(N_STATES):
                states[step, i] = x[i]
            g = 2 * step
            any_lifted = False
            for i in range(4):
                lifted[i] = _tire_lifted(constants, x, z_grid[g], v_grid[g], i)
                any_lifted |= lifted[i]
                scales[N_STATES + 4 + i] = 1.0 if lifted[i] else 0.0
            _action_step(
                x, nxt, scales, any_lifted, z_grid[g + 1], v_grid[g + 1], lifted, first,
                operators, columns, gain_z, gain_v, lift_gain, w, r, big,
            )  # fmt: skip
            x, nxt = nxt, x
            step += 1


def loop_is_cached() -> bool:
    """Whether numba's cache holds the compiled loop (its index file is there); if not, the
    next run compiles it first (about 9 s, once per machine and numba version)."""
    cache_file = getattr(getattr(run_periods, "_cache", None), "_cache_file", None)
    index = getattr(cache_file, "_index_path", None)  # numba's own, not a public API
    return isinstance(index, str) and os.path.exists(index)
