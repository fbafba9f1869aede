"""Software-in-the-loop of the full car: plant, four-channel ECU and the full car's controller
in one process, in the quarter car's lockstep (:mod:`bench.sim.full_car_config`).

The road is sampled with the scalar ``WheelRoads.sample`` on the plant's half-step grid
t = i h / 2 (as the quarter car's road_grid does, so that a lockstep over a bus can reproduce
the run bit for bit). Time series are kept per plant step; the metrics
(:mod:`bench.sim.full_car_metrics`) skip the first settle_s seconds.

Timed events (:mod:`bench.sim.events`, the scenario runner's schedule) apply as in the quarter
car's loop, at the start of a sensor period: a strategy change puts one law on all four
corners, a controller parameter goes to every corner (FullCarController.set_param), an ECU
parameter to every channel, a road parameter to every wheel's road from that period on
(WheelRoads.with_param, as the plant node applies it). Faults on the profile's sensor frames
and on the command frame DAMPER_CMD4 apply as the controller node and the ECU node receive
them, the controller's 20 ms deadline and safe commands included
(:mod:`bench.sim.full_car_link`); faults on the full car's status, state and truth frames run
on the rig only (``bench up --vehicle full --fault``, or ``bench run --live``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
import numpy.typing as npt
from numpy._core._multiarray_umath import __cpu_features__ as _cpu_features

from bench.contract.dbc import BenchDatabase, load_database
from bench.contract.errors import ConfigError
from bench.contract.signals import IdealState
from bench.sim.config import Schedule
from bench.sim.events import (
    FULL_CAR_SIL_FAULT_TARGETS,
    ParamChange,
    SilEvent,
    SilFault,
    Timeline,
)
from bench.sim.full_car_compiled import compiled_loop_applies, run_compiled
from bench.sim.full_car_config import (
    FullCarSilConfig,
    check_strategy,
    full_car_controller_params,
    full_car_quantizers,
)
from bench.sim.full_car_link import FullCarLink, check_full_car_faults
from bench.sim.full_car_metrics import FullCarMetrics, full_car_metrics
from controller.full_car import FULL_CAR_STRATEGIES, FullCarController, FullCarIdeal
from ecu_sim.four_channel import FourChannelEcu
from rt_plant.full_car import (
    N_DOF,
    N_STATES,
    FullCarConstants,
    FullCarOutputs,
    full_car_outputs,
)
from rt_plant.full_car_sensors import BODY_SENSOR_CORNERS, FullCarSensorBank
from rt_plant.full_car_zoh import FullCar
from rt_plant.road_wheels import WheelRoads, make_wheel_roads
from rt_plant.sensors import sensor_profile

__all__ = ["FullCarSilResult", "run_full_car_sil", "wheel_road_arrays", "wheel_road_grid"]

FloatArray = npt.NDArray[np.float64]
_NUMPY_TRIG_IS_LIBM = not _cpu_features.get("AVX512_SKX", False)


@dataclass
class FullCarSilResult:
    """Series at plant-step resolution and the metrics of one run.

    states (n, 14): the plant state at each step start; road_m, road_mps (4, n) there;
    current_a (4, n); body_accel (3, n) heave, pitch, roll; corner_accel, wheel_load_n,
    spring_travel_m (4, n).
    """

    strategy: str | tuple[str, ...]
    config: FullCarSilConfig
    time_s: FloatArray
    states: FloatArray
    road_m: FloatArray
    road_mps: FloatArray
    current_a: FloatArray
    body_accel: FloatArray
    corner_accel: FloatArray
    wheel_load_n: FloatArray
    spring_travel_m: FloatArray
    metrics: FullCarMetrics
    strategy_id: npt.NDArray[np.int64] | None = None
    """With events: the strategy of all four corners per plant step, as its index in
    FULL_CAR_STRATEGIES (the DBC Strategy id: the quarter car's, then skyhook_modal 10); None
    when the corners' laws differ or there were no events."""
    damper_state: npt.NDArray[np.int64] | None = None
    """With events: each channel's DamperState per plant step (4, n)."""
    events: tuple[SilEvent, ...] = ()


def wheel_road_grid(
    roads: WheelRoads, schedule: Schedule, changes: Sequence[tuple[int, ParamChange]] = ()
) -> tuple[list[list[float]], list[list[float]]]:
    """Heights (m) and rates (m/s) of the four wheels at every point i < 2 n_steps of the
    half-step grid t = i (h / 2), from the scalar ``WheelRoads.sample``. ``changes``: (grid
    index, road parameter change) in order, applied from their index on at that time (as
    the quarter car's road_grid)."""
    half_s = schedule.half_step_s
    n_points = 2 * schedule.n_steps
    z: list[list[float]] = []
    v: list[list[float]] = []
    bounds = [(index, change) for index, change in changes if index < n_points]
    start = 0
    for end, change in [*bounds, (n_points, None)]:
        sample = roads.sample
        for i in range(start, end):
            zi, vi = sample(i * half_s)
            z.append(zi)
            v.append(vi)
        if change is not None:
            roads = roads.with_param(change.name, change.value, at_s=(end // 2) * schedule.step_s)
        start = end
    return z, v


def wheel_road_arrays(roads: WheelRoads, schedule: Schedule) -> tuple[FloatArray, FloatArray]:
    """:func:`wheel_road_grid` without changes as arrays (2 n_steps, 4), from the vectorized
    ``WheelRoads.samples`` where numpy's float64 sin, cos and exp are the C library's (as the
    scalar ``sample`` calls them through ``math``): numpy dispatches them to its own SIMD
    kernels only on AVX512_SKX processors, where the scalar samples are taken instead.
    Equal bit for bit (tests/unit/sim/test_full_car_compiled.py, every road kind)."""
    if _NUMPY_TRIG_IS_LIBM:
        t = np.asarray(np.arange(2 * schedule.n_steps) * schedule.half_step_s, np.float64)
        z, v = roads.samples(t)
        return np.ascontiguousarray(z.T), np.ascontiguousarray(v.T)
    z_lists, v_lists = wheel_road_grid(roads, schedule)
    return np.array(z_lists), np.array(v_lists)


def run_full_car_sil(
    config: FullCarSilConfig,
    strategy: str | tuple[str, ...],
    db: BenchDatabase | None = None,
    roads: WheelRoads | None = None,
    *,
    weighting: FloatArray | None = None,
    events: Sequence[SilEvent] = (),
    compiled: bool = True,
) -> FullCarSilResult:
    """Run one strategy (or four, FL, FR, RL, RR) through the full car's closed loop.

    ``weighting``: second-order sections at the plant's step rate for the weighted figures
    (ISO 2631 Wk: ``bench.analysis.iso2631.wk_sos(1 / config.plant_step_s)``). ``events``:
    strategy and parameter changes and faults on the sensor frames and DAMPER_CMD4 at given
    times (module docstring); they also record the strategy and each channel's DamperState
    per step in the result. ``compiled``: a run without events and without the ideal-state
    mode runs the compiled lockstep (:mod:`bench.sim.full_car_kernels`, bit for bit this
    loop's results, measured by tests/unit/sim/test_full_car_compiled.py); False runs the
    Python loop, which runs every other case.
    """
    check_strategy(strategy)
    for e in events:
        if isinstance(e, SilFault) and not e.full_car:
            raise ConfigError(
                f"a fault on {e.message} is not modelled in the full car's SIL (it models "
                f"{', '.join(FULL_CAR_SIL_FAULT_TARGETS)}); run it on the rig "
                "(bench up --vehicle full --fault ..., or bench run --live)"
            )
    db = db or load_database(vehicle="full")
    schedule = config.schedule(db)
    faults = [e for e in events if isinstance(e, SilFault)]
    if faults:
        check_full_car_faults(db, faults)
    timeline = Timeline(events, schedule)
    roads = roads or make_wheel_roads(config.road, config.vehicle.wheelbase_m)

    plant = FullCar(config.vehicle, schedule.step_s)
    q = full_car_quantizers(db)
    sensors = FullCarSensorBank(
        sensor_profile(config.sensors),
        schedule.sensor_period_s,
        config.seed,
        [x.function() for x in q.sensors] if config.quantize else None,
    )
    ctrl = FullCarController(full_car_controller_params(config, schedule, strategy))
    ecu = FourChannelEcu(config.ecu_channels())
    q_duty = [x.function() for x in q.duties] if config.quantize else None
    q_current = [x.function() for x in q.currents] if config.quantize else None
    trace = _Trace(timeline, ctrl, ecu) if events else None
    link = FullCarLink(db, schedule.sensor_period_s, config.quantize) if trace else None
    if compiled and not events and not config.ideal_state and compiled_loop_applies(ctrl):
        z_grid, v_grid = wheel_road_arrays(roads, schedule)
        xs, currents = run_compiled(
            schedule, z_grid, v_grid, plant, sensors, ctrl, ecu, q if config.quantize else None
        )
    else:
        z_lists, v_lists = wheel_road_grid(roads, schedule, timeline.road_changes())
        state_list, current_list = _loop(
            schedule, z_lists, v_lists, plant, sensors, ctrl, ecu, q_duty, q_current,
            config.ideal_state, trace, link,
        )  # fmt: skip
        xs = np.array(state_list).reshape(-1, N_STATES)
        currents, z_grid, v_grid = np.array(current_list), np.array(z_lists), np.array(v_lists)

    div = schedule.div
    current_a = np.repeat(currents.T, div, axis=1)
    z0 = z_grid[0::2].T
    v0 = v_grid[0::2].T
    out = series_outputs(plant, xs, current_a, z0, v0)
    time_s = schedule.step_times_s()
    body = np.array(out.body_accel)
    corner, load, travel = (
        np.array(getattr(out, k)) for k in ("corner_accel", "wheel_load", "spring_travel")
    )
    metrics = full_car_metrics(
        time_s,
        body,
        corner,
        load,
        travel,
        current_a,
        config.vehicle.static_wheel_loads_n,
        config.settle_s,
        weighting,
    )
    result = FullCarSilResult(
        strategy, config, time_s, xs, z0, v0, current_a, body, corner, load, travel, metrics
    )
    if trace is not None:
        result.strategy_id, result.damper_state = trace.series(div)
        result.events = timeline.events
    return result


class _Trace:
    """The events of a run applied period by period, and what they leave per period: the
    strategy (an index in FULL_CAR_STRATEGIES, -1 while the corners' laws differ) and each
    channel's DamperState after the period's first ECU tick; ``faults``: those acting now."""

    def __init__(self, timeline: Timeline, ctrl: FullCarController, ecu: FourChannelEcu) -> None:
        self.timeline, self.ctrl, self.ecu = timeline, ctrl, ecu
        self.due = timeline.next_period()
        self.strategy: list[int] = []
        self.states: list[list[int]] = []
        self.faults: tuple[SilFault, ...] = ()

    def before(self, period: int) -> None:
        """Apply the events due at the start of ``period``."""
        if period >= self.due:
            self.faults = self.timeline.apply(period, self.ctrl, self.ecu)
            self.due = self.timeline.next_period(period)

    def after_tick(self) -> None:
        """Record the period's strategy and damper states."""
        p = self.ctrl.params
        same = p.corner_strategies is None or len(set(p.corner_strategies)) == 1
        name = p.strategy if p.corner_strategies is None else p.corner_strategies[0]
        self.strategy.append(FULL_CAR_STRATEGIES.index(name) if same else -1)
        self.states.append([int(s.state) for s in self.ecu.status()])

    def series(self, div: int) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """Both per plant step: strategy (n,), damper states (4, n)."""
        strategy = np.repeat(np.array(self.strategy, dtype=np.int64), div)
        states = np.repeat(np.array(self.states, dtype=np.int64).T, div, axis=1)
        return strategy, states


def series_outputs(
    plant: FullCar, xs: FloatArray, current_a: FloatArray, z0: FloatArray, v0: FloatArray
) -> FullCarOutputs:
    """full_car_outputs over recorded states xs (n, 14) with the currents (4, n) and the road
    (4, n): the plant's kernel and damper maps on arrays."""
    k = [d.damping_at(current_a[i]) for i, d in enumerate(plant.dampers)]
    c = FullCarConstants.of(plant.params)
    return full_car_outputs(c, list(xs[:, :N_DOF].T), list(xs[:, N_DOF:].T), k, list(z0), list(v0))


def _loop(
    schedule: Schedule,
    z_grid: list[list[float]],
    v_grid: list[list[float]],
    plant: FullCar,
    sensors: FullCarSensorBank,
    ctrl: FullCarController,
    ecu: FourChannelEcu,
    q_duty: list[Callable[[float], float]] | None,
    q_current: list[Callable[[float], float]] | None,
    ideal_mode: bool,
    trace: _Trace | None = None,
    link: FullCarLink | None = None,
) -> tuple[list[float], list[list[float]]]:
    """The lockstep, period by period: the plant states (flat, 14 per step) and the four
    currents per period. Periods without a fault at work (nearly all) give the controller the
    sample and the ECU its duties straight."""
    states: list[float] = []
    currents: list[list[float]] = []
    keep_state = states.extend
    step = plant.step
    measure = sensors.measure
    ctrl_step = ctrl.step
    ecu_step = ecu.step_currents_a
    ecu_rest = range(schedule.ecu_div - 1)
    plant_steps = range(schedule.div)
    s0, s1, s2 = BODY_SENSOR_CORNERS
    current = [0.0, 0.0, 0.0, 0.0]
    n = 0

    def control(sample: list[float], ideal: FullCarIdeal | None) -> list[float]:
        """The controller's step on a sample and the duties it sends (quantized)."""
        duties = ctrl_step(sample, ideal)
        if q_duty is not None:
            duties = [q(d) for q, d in zip(q_duty, duties, strict=True)]
        return duties

    for k in range(schedule.n_periods):
        if trace is not None:
            trace.before(k)
        z0, v0 = z_grid[2 * n], v_grid[2 * n]
        out = plant.outputs(current, z0, v0)
        corner = out.corner_accel
        measured = measure(
            [
                corner[s0],
                corner[s1],
                corner[s2],
                *out.wheel_accel,
                *out.spring_travel,
                *out.wheel_load,
            ]
        )
        ideal = _ideal(plant, out) if ideal_mode else None
        if trace is not None and link is not None and (trace.faults or link.active):
            command, valid = link.period(k, measured, trace.faults, partial(control, ideal=ideal))
            current = ecu_step(command, valid)
        else:
            current = ecu_step(control(measured, ideal))
        if trace is not None:
            trace.after_tick()
        if q_current is not None:
            current = [q(c) for q, c in zip(q_current, current, strict=True)]
        for _ in ecu_rest:
            ecu_step(None)
        currents.append(current)
        for _ in plant_steps:
            keep_state(plant.x)
            i = 2 * n
            step(current, z_grid[i + 1], v_grid[i + 1], z_grid[i], v_grid[i])
            n += 1
    return states, currents


def _ideal(plant: FullCar, out: FullCarOutputs) -> FullCarIdeal:
    """The true states the ideal-state mode feeds the controller."""
    x = plant.x
    geometry = plant.params.positions_m
    corners = []
    for i, (px, py) in enumerate(geometry):
        v_body = x[N_DOF] - px * x[N_DOF + 1] + py * x[N_DOF + 2]
        v_wheel = x[N_DOF + 3 + i]
        corners.append(
            IdealState(
                v_body,
                v_wheel,
                out.relative_velocity[i],
                out.corner_accel[i],
                out.wheel_load[i],
            )
        )
    return FullCarIdeal(corners, (x[N_DOF], x[N_DOF + 1], x[N_DOF + 2]))
