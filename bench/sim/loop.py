"""Software-in-the-loop: plant, ECU and controller cores in one process, in lockstep.

One scalar loop over the lockstep schedule of :mod:`bench.sim.config`, with the timed events of
:mod:`bench.sim.events` and, on request, a trace of the ECU's DamperState and the strategy per
period. Time series are kept per plant step; metrics (:mod:`bench.sim.metrics`) skip the first
settle_s seconds.

With ``SilConfig.fmu`` an FMI co-simulation FMU is the plant (rt_plant.fmu_plant.FmuPlant) in
the same schedule; an FMU has no state vector, so its outputs() are recorded at every plant
step (before the step, as the built-in plant's states are) instead, the static load is the
FMU's own, and the ideal-state mode reads the true velocities the map gives. An FMU that
makes its own road runs without the bench's road, and a road.* event is refused.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from bench.contract.dbc import BenchDatabase, load_database
from bench.contract.errors import ConfigError
from bench.contract.signals import IdealState, SensorSample
from bench.sim.config import (
    Schedule,
    SilConfig,
    bus_quantizers,
    controller_params,
    ecu_params,
)
from bench.sim.events import (
    SIL_FAULT_TARGETS,
    FaultedLink,
    ParamChange,
    SilEvent,
    SilFault,
    StrategyChange,
    Timeline,
)
from bench.sim.metrics import compute_metrics, series_outputs
from controller.core import ControllerCore
from controller.strategies import STRATEGY_NAMES
from ecu_sim.driver import EcuDriver
from rt_plant.fmu_plant import FmuOwnRoad, FmuPlant
from rt_plant.model import PlantOutputs, QuarterCar
from rt_plant.road import Road, make_road
from rt_plant.sensors import SensorBank, sensor_profile

FMU_OWN_ROAD = "fmu"
"""SilConfig.road of a run whose FMU makes its own road (a label: no road spec applies)."""


@dataclass
class SilResult:
    """Time series at plant-step resolution and the metrics of one strategy."""

    strategy: str
    config: SilConfig
    time_s: np.ndarray
    road_m: np.ndarray
    body_accel_mps2: np.ndarray
    wheel_accel_mps2: np.ndarray
    wheel_load_n: np.ndarray
    spring_travel_m: np.ndarray
    current_a: np.ndarray
    metrics: dict[str, float]
    damper_state: np.ndarray | None = None
    """DAMPER_STATE.DamperState per plant step (bench.contract.signals.DamperState values); only
    when the run had events or trace_states."""
    strategy_id: np.ndarray | None = None
    """The controller's strategy (DBC Strategy id) per plant step; only with events or
    trace_states."""
    events: tuple[SilEvent, ...] = ()


def road_grid(
    road: Road, schedule: Schedule, changes: Sequence[tuple[int, ParamChange]] = ()
) -> list[tuple[float, float]]:
    """(z_0 in m, dz_0/dt in m/s) at every point i of the half-step time grid t = i (h / 2),
    i < 2 n_steps, from the scalar ``Road.sample``, exactly as the plant node evaluates it (so
    that a lockstep run over the bus reproduces this one bit for bit). ``changes``: (grid
    index, road parameter change) in order, applied from their index on at that time."""
    half_s = schedule.half_step_s
    n_points = 2 * schedule.n_steps
    sample = road.sample
    grid: list[tuple[float, float]] = []
    start = 0
    for index, change in changes:
        if index >= n_points:
            break
        grid += [sample(i * half_s) for i in range(start, index)]
        road = road.with_param(change.name, change.value, at_s=(index // 2) * schedule.step_s)
        sample = road.sample
        start = index
    grid += [sample(i * half_s) for i in range(start, n_points)]
    return grid


def run_sil(
    config: SilConfig,
    strategy: str,
    db: BenchDatabase | None = None,
    road: Road | None = None,
    *,
    events: Sequence[SilEvent] = (),
    trace_states: bool = False,
) -> SilResult:
    """Run one strategy through the closed loop and return its time series and metrics.

    ``strategy`` is the strategy at t = 0; ``events`` change it, runtime parameters and frames
    at given times (bench.sim.events). ``trace_states`` (implied by events) also records the
    ECU's DamperState and the strategy per step in the result.
    """
    for name in (strategy, *(e.strategy for e in events if isinstance(e, StrategyChange))):
        if name not in STRATEGY_NAMES:
            raise ConfigError(
                f"unknown strategy {name!r} for the quarter car; choose from "
                f"{', '.join(STRATEGY_NAMES)}"
            )
    for e in events:
        if isinstance(e, SilFault) and e.full_car:
            raise ConfigError(
                f"{e.message} is the full car's frame; the quarter car's SIL faults apply to "
                f"{', '.join(SIL_FAULT_TARGETS)}"
            )
    db = db or load_database()
    schedule = Schedule.of(config, db)
    timeline = Timeline(events, schedule)
    if config.fmu is None:
        plant = QuarterCar(config.plant, schedule.step_s)
        plant.precompute()  # from the disk cache or once per process: no expm inside the loop
        grid = road_grid(road or make_road(config.road), schedule, timeline.road_changes())
        return _run(config, strategy, db, schedule, timeline, grid, plant, trace_states)
    fmu = FmuPlant(config.fmu, config.fmu_map, schedule.step_s)
    try:
        if config.ideal_state:
            fmu.require_velocities()
        if fmu.makes_own_road:
            if road is not None:
                raise ConfigError(
                    f"a road was given, but the FMU {fmu.name} makes its own road "
                    '(its map says road.source = "fmu")'
                )
            road = FmuOwnRoad(fmu.name)
        grid = road_grid(road or make_road(config.road), schedule, timeline.road_changes())
        return _run(config, strategy, db, schedule, timeline, grid, fmu, trace_states)
    finally:
        fmu.close()


def _run(
    config: SilConfig,
    strategy: str,
    db: BenchDatabase,
    schedule: Schedule,
    timeline: Timeline,
    grid: list[tuple[float, float]],
    plant: QuarterCar | FmuPlant,
    trace_states: bool,
) -> SilResult:
    q_sensors, q_duty, q_current = bus_quantizers(db)
    q_body, q_wheel, q_load, q_travel = (q.function() for q in q_sensors)
    sensors = SensorBank(
        sensor_profile(config.sensors),
        schedule.sensor_period_s,
        config.seed,
        (q_body, q_wheel, q_load, q_travel) if config.quantize else None,
    )
    ctrl = ControllerCore(controller_params(config, schedule, strategy))
    ecu = EcuDriver(ecu_params(config))
    quantize = config.quantize
    traced = bool(timeline.events) or trace_states
    states, outputs, currents, damper_states, strategy_ids = _loop(
        schedule,
        grid,
        plant,
        sensors,
        ctrl,
        ecu,
        q_duty.function() if quantize else _unchanged,
        q_current.function() if quantize else _unchanged,
        config.ideal_state,
        timeline,
        FaultedLink(schedule.sensor_period_s, db),
        traced,
    )

    div = schedule.div
    current_a = np.repeat(np.array(currents), div)
    z_start = np.array([z for z, _ in grid[0::2]])
    v_start = np.array([v for _, v in grid[0::2]])
    if isinstance(plant, QuarterCar):
        xs = np.array(states).reshape(-1, 4)
        out = series_outputs(plant.params, plant.damper, xs, current_a, z_start, v_start)
        static_load_n = plant.params.static_wheel_load_n
    else:  # the FMU's outputs as recorded, step by step
        columns = np.array(outputs, dtype=np.float64).reshape(-1, len(PlantOutputs._fields))
        out = {name: columns[:, i] for i, name in enumerate(PlantOutputs._fields)}
        static_load_n = plant.static_wheel_load_n
    time_s = schedule.step_times_s()
    result = SilResult(
        strategy=strategy,
        config=config,
        time_s=time_s,
        road_m=z_start,
        body_accel_mps2=out["body_accel_mps2"],
        wheel_accel_mps2=out["wheel_accel_mps2"],
        wheel_load_n=out["wheel_load_n"],
        spring_travel_m=out["spring_travel_m"],
        current_a=current_a,
        metrics=compute_metrics(
            time_s,
            out["body_accel_mps2"],
            out["wheel_load_n"],
            out["spring_travel_m"],
            current_a,
            static_load_n,
            config.settle_s,
        ),
    )
    if traced:
        result.damper_state = np.repeat(np.array(damper_states, dtype=np.int8), div)
        result.strategy_id = np.repeat(np.array(strategy_ids, dtype=np.int16), div)
        result.events = timeline.events
    return result


def _unchanged(value: float) -> float:
    """No bus quantization (SilConfig.quantize False)."""
    return value


def _loop(
    schedule: Schedule,
    grid: list[tuple[float, float]],
    plant: QuarterCar | FmuPlant,
    sensors: SensorBank,
    ctrl: ControllerCore,
    ecu: EcuDriver,
    quantize_duty: Callable[[float], float],
    quantize_current: Callable[[float], float],
    ideal_mode: bool,
    timeline: Timeline,
    link: FaultedLink,
    traced: bool,
) -> tuple[list[float], list[float], list[float], list[int], list[int]]:
    """The lockstep, period by period. Returns the plant states (flat [z_B, z_W, v_B, v_W] per
    step; the built-in plant) or its outputs (flat PlantOutputs per step, before the step; an
    FMU), the current per period and, when ``traced``, the DamperState and strategy id per
    period. Periods without an active fault (nearly all) take the plain path: sample,
    controller, ECU, plant, with nothing else in between."""
    states: list[float] = []  # flat: no per-step GC-tracked object
    recorded: list[float] = []
    keep_outputs = recorded.extend
    fmu = plant if isinstance(plant, FmuPlant) else None
    builtin = plant if isinstance(plant, QuarterCar) else None
    currents: list[float] = []
    damper_states: list[int] = []
    strategy_ids: list[int] = []
    keep_state = states.extend
    keep_current = currents.append
    step = plant.step
    outputs = plant.outputs
    measure = sensors.measure
    ctrl_step = ctrl.step
    ecu_step = ecu.step_current_a
    z_start = [z for z, _ in grid[0::2]]
    v_start = [v for _, v in grid[0::2]]
    z_mid = [z for z, _ in grid[1::2]]
    v_mid = [v for _, v in grid[1::2]]
    ecu_rest = range(schedule.ecu_div - 1)
    plant_steps = range(schedule.div)
    faults: tuple[SilFault, ...] = ()
    faulty = False
    next_change = timeline.next_period()
    current = 0.0
    n = 0
    for k in range(schedule.n_periods):
        if k == next_change:
            faults = timeline.apply(k, ctrl, ecu)
            next_change = timeline.next_period(k)
            faulty = bool(faults) or link.active
        out = outputs(current, z_start[n], v_start[n])
        sample = measure(out[0], out[1], out[2], out[3])  # quantized as on the bus
        ideal = None
        if ideal_mode:
            if builtin is not None:
                x = builtin.x
                vb, vw = x[2], x[3]
            else:
                vb, vw = fmu.velocities()  # type: ignore[union-attr]
            ideal = IdealState(vb, vw, vb - vw, out.body_accel_mps2, out.wheel_load_n)
        if faulty:

            def control(s: SensorSample, ideal: IdealState | None = ideal) -> float:
                return quantize_duty(ctrl_step(s, ideal))

            duty, valid = link.command(k, sample, faults, control)
            current = quantize_current(ecu_step(duty, valid))
            faulty = bool(faults) or link.active
        else:
            current = quantize_current(ecu_step(quantize_duty(ctrl_step(sample, ideal))))
        if traced:
            damper_states.append(int(ecu.state))  # as the DAMPER_STATE of that tick reports it
            strategy_ids.append(ctrl.strategy_id)
        for _ in ecu_rest:
            ecu_step(None)
        keep_current(current)
        if builtin is not None:
            for _ in plant_steps:
                keep_state(builtin.x)
                step(current, z_mid[n], v_mid[n], z_start[n], v_start[n])
                n += 1
        else:
            for _ in plant_steps:
                keep_outputs(outputs(current, z_start[n], v_start[n]))
                step(current, z_mid[n], v_mid[n], z_start[n], v_start[n])
                n += 1
    return states, recorded, currents, damper_states, strategy_ids
