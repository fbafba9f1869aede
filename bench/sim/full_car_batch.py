"""Batch SIL of the full car: many scenarios through the lockstep of
:mod:`bench.sim.full_car_config` at once, wired from the cores' batch twins.

A scenario is a strategy (or four, one per corner), a wheel road and a sensor-noise seed
(:class:`FullCarScenario`); everything else is shared and comes from one
:class:`bench.sim.full_car_config.FullCarSilConfig`.

Agreement with :func:`bench.sim.full_car_loop.run_full_car_sil`: the sensors, the controller
and the ECU are bit-for-bit twins of the scalar cores; the plant evaluates the same Taylor
polynomial as the action on the lanes' states instead of as a matrix (rt_plant.full_car_batch),
and its outputs by products over the four corners, so its states and outputs agree with the
scalar plant's to rounding (about 1e-15 relative per step), and the road comes from
``WheelRoads.samples`` (within 1e-12 m of ``sample``). In closed loop a rounding
difference can flip an on-off decision whose argument is within rounding of zero, so series
may part after such a flip; the metrics agree to a fraction of a per cent (measured in
tests/unit/sim/test_full_car_sil.py).

Metrics are streamed (:class:`bench.sim.full_car_metrics.RunningFullCarMetrics`): memory O(B)
plus the road chunks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from bench.contract.dbc import BenchDatabase, load_database
from bench.contract.errors import ConfigError
from bench.contract.quantize import ArrayQuantizer
from bench.sim.config import Schedule
from bench.sim.full_car_config import (
    FullCarSilConfig,
    check_strategy,
    full_car_controller_params,
    full_car_quantizers,
)
from bench.sim.full_car_metrics import FullCarMetrics, RunningFullCarMetrics
from controller.batch import BatchIdealState
from controller.full_car import BatchFullCarController
from ecu_sim.four_channel import BatchFourChannelEcu
from rt_plant.full_car import N_DOF, N_STATES, FullCarOutputs
from rt_plant.full_car_batch import BatchFullCar
from rt_plant.full_car_sensors import BODY_SENSOR_CORNERS, BatchFullCarSensorBank
from rt_plant.road_wheels import WheelRoads, make_wheel_roads
from rt_plant.sensors import sensor_profile

__all__ = ["FullCarBatchResult", "FullCarScenario", "run_full_car_sil_batch"]

FloatArray = npt.NDArray[np.float64]
_CHUNK_LANE_STEPS = 8192
"""About this many lane-steps (plant steps times cars) per chunk of outputs and metrics: a
speed knob (a chunk's arrays should stay in the cache), the results do not depend on it."""


@dataclass(frozen=True)
class FullCarScenario:
    """One car of a batch: strategy (a FULL_CAR_STRATEGIES name or four), a wheel-road spec or
    WheelRoads (None: the config's), a sensor-noise seed (None: the config's), a label."""

    strategy: str | tuple[str, ...] = "skyhook"
    road: str | WheelRoads | None = None
    seed: int | None = None
    label: str = ""

    def __post_init__(self) -> None:
        check_strategy(self.strategy)


@dataclass
class FullCarBatchResult:
    """The metrics per scenario (and, with keep_states, the plant states (B, n_steps, 14))."""

    config: FullCarSilConfig
    scenarios: tuple[FullCarScenario, ...]
    metrics: list[FullCarMetrics]
    states: FloatArray | None = None


class _RoadFeed:
    """Wheel heights (m) and rates (m/s) on the half-step grid in chunks of steps: arrays
    (rows, 4, 1 or B), row 2 n the start of step n, 2 n + 1 its middle."""

    def __init__(self, roads: Sequence[WheelRoads], keys: Sequence[object], schedule: Schedule):
        unique = list(dict.fromkeys(keys))
        self._roads = [roads[list(keys).index(k)] for k in unique]
        self._index = np.array([unique.index(k) for k in keys], dtype=np.intp)
        self._half_s = schedule.half_step_s
        self._n_steps = schedule.n_steps
        div = schedule.div
        per_step = 2 * 2 * 4 * 8 * max(len(keys) if len(unique) > 1 else 1, len(unique))
        self._chunk = min(self._n_steps, max(div, (64 * 2**20 // per_step) // div * div))
        self._start = -1
        self._z: FloatArray = np.empty((0, 4, 1))
        self._v: FloatArray = np.empty((0, 4, 1))

    def rows(self, step: int) -> tuple[FloatArray, FloatArray, int]:
        if self._start < 0 or step >= self._start + self._chunk:
            last = min(self._n_steps, step + self._chunk)
            t = np.arange(2 * step, 2 * last + 1, dtype=np.float64) * self._half_s
            zs, vs = zip(*(r.samples(t) for r in self._roads), strict=True)
            z = np.stack(zs).transpose(2, 1, 0)  # (rows, 4, unique)
            v = np.stack(vs).transpose(2, 1, 0)
            if len(self._roads) > 1:
                z, v = z[:, :, self._index], v[:, :, self._index]
            self._z, self._v = np.ascontiguousarray(z), np.ascontiguousarray(v)
            self._start = step
        return self._z, self._v, 2 * (step - self._start)


def run_full_car_sil_batch(
    config: FullCarSilConfig,
    scenarios: Sequence[FullCarScenario | str],
    db: BenchDatabase | None = None,
    *,
    weighting: FloatArray | None = None,
    block_size: int = 2000,
    keep_states: bool = False,
) -> FullCarBatchResult:
    """Run every scenario through the full car's lockstep; the metrics per scenario.

    ``weighting``: as run_full_car_sil's. ``block_size``: cars simulated together (a speed
    knob; the results do not depend on it). ``keep_states``: also return every plant state
    (memory O(B n_steps)).
    """
    items = tuple(FullCarScenario(s) if isinstance(s, str) else s for s in scenarios)
    if not items:
        raise ConfigError("run_full_car_sil_batch needs at least one scenario")
    if block_size < 1:
        raise ConfigError(f"block_size must be >= 1, got {block_size}")
    db = db or load_database(vehicle="full")
    schedule = config.schedule(db)
    cache: dict[object, WheelRoads] = {}
    keys: list[object] = []
    for s in items:
        spec = config.road if s.road is None else s.road
        key: object = spec if isinstance(spec, str) else id(spec)
        if key not in cache:
            cache[key] = (
                make_wheel_roads(spec, config.vehicle.wheelbase_m)
                if isinstance(spec, str)
                else spec
            )
        keys.append(key)
    metrics: list[FullCarMetrics] = []
    states = []
    for start in range(0, len(items), block_size):
        idx = range(start, min(len(items), start + block_size))
        block = _Block(config, db, schedule, [items[i] for i in idx], weighting, keep_states)
        feed = _RoadFeed([cache[keys[i]] for i in idx], [keys[i] for i in idx], schedule)
        m, st = block.run(feed)
        metrics += m
        if st is not None:
            states.append(st)
    kept = np.concatenate(states) if keep_states else None
    return FullCarBatchResult(config, items, metrics, kept)


class _Block:
    """One block of cars: the batch twins wired into the lockstep."""

    def __init__(
        self,
        config: FullCarSilConfig,
        db: BenchDatabase,
        schedule: Schedule,
        scenarios: Sequence[FullCarScenario],
        weighting: FloatArray | None,
        keep_states: bool,
    ) -> None:
        size = len(scenarios)
        self.config, self.schedule, self.size = config, schedule, size
        self.plant = BatchFullCar(size, config.vehicle, schedule.step_s)
        params = {
            s.strategy: full_car_controller_params(config, schedule, s.strategy) for s in scenarios
        }
        self.ctrl = BatchFullCarController([params[s.strategy] for s in scenarios])
        self.ecu = BatchFourChannelEcu(config.ecu_channels(), size)
        q = full_car_quantizers(db)
        on = config.quantize
        self.sensors = BatchFullCarSensorBank(
            sensor_profile(config.sensors),
            schedule.sensor_period_s,
            [config.seed if s.seed is None else s.seed for s in scenarios],
            ArrayQuantizer(q.sensors) if on else None,
        )
        self.q_duty = ArrayQuantizer(q.duties) if on else None
        self.q_current = ArrayQuantizer(q.currents) if on else None
        self.metrics = RunningFullCarMetrics(config.vehicle.static_wheel_loads_n, size, weighting)
        self.keep_states = keep_states
        self.weighted = weighting is not None

    def run(self, feed: _RoadFeed) -> tuple[list[FullCarMetrics], FloatArray | None]:
        schedule, plant, ecu, size = self.schedule, self.plant, self.ecu, self.size
        div = schedule.div
        kept = np.flatnonzero(schedule.step_times_s() >= self.config.settle_s)
        kept_from = int(kept[0]) if kept.size else schedule.n_steps
        record = np.empty((schedule.n_steps, N_STATES, size)) if self.keep_states else None
        chunk = _OutputChunk(plant, self.metrics, div, kept_from, self.weighted)
        true_values = np.empty((15, size))
        s0, s1, s2 = BODY_SENSOR_CORNERS
        k_b = plant.damping_ns_per_m(np.zeros((4, size)))
        positions = self.config.vehicle.positions_m
        for k in range(schedule.n_periods):
            n = k * div
            z, v, row = feed.rows(n)
            out = plant.outputs(k_b, z[row], v[row])
            c = out.corner_accel
            rows = (c[s0], c[s1], c[s2], *out.wheel_accel, *out.spring_travel, *out.wheel_load)
            for i, r in enumerate(rows):
                true_values[i] = r
            measured = self.sensors.measure_block(true_values)
            ideal = _ideal(plant.state, out, positions) if self.config.ideal_state else None
            duty = self.ctrl.step(measured, ideal)
            if self.q_duty is not None:
                duty = self.q_duty(duty, out=duty)
            current = ecu.step(duty)
            if self.q_current is not None:
                current = self.q_current(current, out=current)
            for _ in range(schedule.ecu_div - 1):
                ecu.step(None)
            k_b = plant.damping_ns_per_m(current)
            plant.set_dampers(k_b)
            lifted = np.array(out.lifted_off)
            period = chunk.slot()
            for j in range(div):
                r = row + 2 * j
                if j:
                    lifted = plant.lifted(z[r], v[r])
                period[j] = plant.state
                plant.step(z[r + 1], v[r + 1], lifted)
            if record is not None:
                record[n : n + div] = period
            rs = slice(row, row + 2 * div, 2)
            chunk.add(n, k_b, current, z[rs], v[rs])
        chunk.flush()
        states = None if record is None else record.transpose(2, 0, 1)
        return self.metrics.result(), states


class _OutputChunk:
    """The plant's outputs at every step start and the metrics of them, computed a chunk of
    sensor periods at a time (fewer and larger array operations than one period at a time):
    per period the caller fills :meth:`slot` with the states at its steps and passes the
    period's dampers, currents and road to :meth:`add`; :meth:`flush` after the last period."""

    def __init__(
        self,
        plant: BatchFullCar,
        metrics: RunningFullCarMetrics,
        div: int,
        kept_from: int,
        weighted: bool,
    ) -> None:
        size = plant.batch_size
        periods = max(1, min(64, _CHUNK_LANE_STEPS // (div * size)))
        self.plant, self.metrics, self.div = plant, metrics, div
        self.kept_from, self.weighted = kept_from, weighted
        self.states = np.empty((periods, div, N_STATES, size))
        self.dampers = np.empty((periods, div, 4, size))
        self.currents = np.empty((periods, 1, 4, size))
        self.roads: tuple[FloatArray, FloatArray] | None = None  # (periods, div, 4, 1 or B)
        self.count = 0
        self.first_step = 0

    def slot(self) -> FloatArray:
        """The (div, 14, B) buffer of the next period's states."""
        slot: FloatArray = self.states[self.count]
        return slot

    def add(
        self, step: int, k_b: FloatArray, current: FloatArray, z: FloatArray, v: FloatArray
    ) -> None:
        """The period from plant step ``step`` is in its slot: its k_B and currents (4, B) and
        the road at its step starts (div, 4, 1 or B)."""
        if self.roads is None:
            self.roads = (
                np.empty((len(self.states), *z.shape)),
                np.empty((len(self.states), *v.shape)),
            )
        if self.count == 0:
            self.first_step = step
        i = self.count
        self.dampers[i] = k_b
        self.currents[i, 0] = current
        self.roads[0][i] = z
        self.roads[1][i] = v
        self.count += 1
        if self.count == len(self.states):
            self.flush()

    def flush(self) -> None:
        """The outputs and metrics of the periods held (the weighting filter runs from t = 0,
        the other figures from the settle time)."""
        n, self.count = self.count, 0
        last_step = self.first_step + n * self.div
        if n == 0 or self.roads is None or (last_step <= self.kept_from and not self.weighted):
            return
        rows, size = n * self.div, self.plant.batch_size
        z, v = (r[:n].reshape(rows, 4, -1) for r in self.roads)
        out = self.plant.output_kernel(
            self.states[:n].reshape(rows, N_STATES, size),
            self.dampers[:n].reshape(rows, 4, size),
            z,
            v,
        )
        current = np.broadcast_to(self.currents[:n], (n, self.div, 4, size))
        self.metrics.add(
            out, current.reshape(rows, 4, size), max(self.kept_from - self.first_step, 0)
        )


def _ideal(
    x: FloatArray, out: FullCarOutputs, positions: tuple[tuple[float, float], ...]
) -> tuple[BatchIdealState, FloatArray]:
    """The true states for the ideal-state mode: corner lanes (4 B,) and the modal rates."""
    v_body = np.stack([x[N_DOF] - px * x[N_DOF + 1] + py * x[N_DOF + 2] for px, py in positions])
    v_wheel = x[N_DOF + 3 : N_DOF + 7]
    lanes = BatchIdealState(
        v_body.reshape(-1),
        v_wheel.reshape(-1).copy(),
        np.stack(out.relative_velocity).reshape(-1),
        np.stack(out.corner_accel).reshape(-1),
        np.stack(out.wheel_load).reshape(-1),
    )
    return lanes, x[N_DOF : N_DOF + 3].copy()
