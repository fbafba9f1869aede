"""Batch software-in-the-loop: many scenarios through the lockstep of :mod:`bench.sim.config`
at once, wired from the cores' batch twins.

A scenario is a strategy, a road, controller parameter overrides, ECU parameter overrides and a
sensor-noise seed (:class:`BatchScenario`). Everything else is shared and comes from one
:class:`bench.sim.config.SilConfig`: duration, settle time, plant step, sensor period, ECU tick,
sensor profile, quantization, ideal-state mode and the plant parameters.

The twins (rt_plant.batch.BatchQuarterCar, rt_plant.sensors.BatchSensorBank,
controller.batch.BatchController, ecu_sim.batch.BatchEcu, bench.contract.quantize.ArrayQuantizer)
do the scalar cores' IEEE operations in the same order through the same kernels, and each
scenario draws its sensor noise from its own seed's stream, so a batch scenario equals
``run_sil`` for the same scenario to the last bit in its time series.

Metrics (bench.sim.metrics.METRIC_KEYS) are accumulated as running sums, minima and maxima after
``settle_s`` (bench.sim.metrics.RunningMetrics), so memory is O(B) whatever the duration,
unless the time series are requested (``keep_series``; then the metrics are computed from them
exactly as ``run_sil`` does).

Scenarios run in blocks of ``block_size`` (one batch of arrays per block; a block's working set
then stays in cache) and in groups of equal ECU parameters (the batch ECU shares its
parameters across lanes); a block is sorted by strategy, so that each of the controller's
strategy groups is one slice.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from bench.contract.dbc import BenchDatabase, load_database
from bench.contract.errors import ConfigError
from bench.contract.quantize import ArrayQuantizer
from bench.sim.config import Schedule, SilConfig, bus_quantizers, controller_params, ecu_params
from bench.sim.loop import SilResult
from bench.sim.metrics import RunningMetrics, compute_metrics, series_outputs
from controller.batch import BatchController, BatchIdealState, params_with
from controller.core import ControllerParams
from controller.strategies import STRATEGY_IDS, STRATEGY_NAMES
from ecu_sim.batch import BatchEcu
from ecu_sim.driver import EcuParams
from rt_plant.batch import BatchQuarterCar
from rt_plant.road import Road, make_road
from rt_plant.sensors import DEFAULT_NOISE_MEMORY_BYTES, BatchSensorBank, sensor_profile

__all__ = [
    "DEFAULT_BLOCK_SIZE",
    "DEFAULT_NOISE_MEMORY_BYTES",
    "DEFAULT_ROAD_MEMORY_BYTES",
    "SERIES_KEYS",
    "BatchScenario",
    "BatchSilResult",
    "run_sil_batch",
    "scenario_grid",
]

FloatArray = npt.NDArray[np.float64]

SERIES_KEYS: tuple[str, ...] = (
    "road_m",
    "body_accel_mps2",
    "wheel_accel_mps2",
    "wheel_load_n",
    "spring_travel_m",
    "current_a",
)
"""Time series of a SilResult, each (B, n_steps) in a BatchSilResult."""

DEFAULT_BLOCK_SIZE = 10_000
"""Scenarios per block. numpy's per-call cost (about 1 us, some 250 calls per sensor period)
is amortized over the block; on the reference machine (one core, 4 MiB L2) 10000 measured
faster than 2500 or 5000. Results do not depend on it."""

DEFAULT_ROAD_MEMORY_BYTES = 128 * 2**20
"""Budget for the road inputs of one block (half-step grid, z and dz): all at once when they
fit, else in chunks of time."""


@dataclass(frozen=True)
class BatchScenario:
    """One scenario of a batch.

    strategy: a name of controller.strategies.STRATEGY_NAMES.
    road: a road spec (``make_road`` grammar), a Road, or None for the SilConfig's road.
    seed: sensor-noise seed, None for the SilConfig's seed.
    controller: per-scenario controller parameters, "section.field" -> value (as
        controller.batch.params_with, e.g. {"minimax.lead_s": 0.02}).
    ecu: per-scenario ECU parameters, EcuParams field -> value (e.g. {"lag_tau_s": 0.012});
        scenarios with different ECU parameters run in separate groups.
    label: free text carried into the result.
    """

    strategy: str = "skyhook"
    road: str | Road | None = None
    seed: int | None = None
    controller: Mapping[str, float] = field(default_factory=dict)
    ecu: Mapping[str, Any] = field(default_factory=dict)
    label: str = ""

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGY_NAMES:
            raise ConfigError(
                f"unknown strategy {self.strategy!r}; choose from {', '.join(STRATEGY_NAMES)}"
            )


def scenario_grid(
    strategies: Iterable[str],
    roads: Iterable[str | Road | None] = (None,),
    seeds: Iterable[int | None] = (None,),
    controller: Mapping[str, Iterable[float]] | None = None,
) -> list[BatchScenario]:
    """The Cartesian product strategies x roads x seeds x controller values.

    ``controller`` maps "section.field" names to the values to sweep; every combination of
    them is taken. Order: strategies outermost, controller values innermost.
    """
    names = list((controller or {}).keys())
    value_lists = [list(v) for v in (controller or {}).values()]
    combos: list[tuple[float, ...]] = [()]
    for values in value_lists:
        combos = [(*c, v) for c in combos for v in values]
    road_list, seed_list = list(roads), list(seeds)
    return [
        BatchScenario(strategy=s, road=r, seed=seed, controller=dict(zip(names, c, strict=True)))
        for s in strategies
        for r in road_list
        for seed in seed_list
        for c in combos
    ]


@dataclass
class BatchSilResult:
    """Metrics per scenario and, when requested, the time series of every scenario.

    metrics[b] has the keys of bench.sim.metrics.METRIC_KEYS. time_s (n_steps,) and series
    (SERIES_KEYS -> (B, n_steps) arrays) are None unless the run kept the time series.
    """

    config: SilConfig
    scenarios: tuple[BatchScenario, ...]
    metrics: list[dict[str, float]]
    time_s: FloatArray | None = None
    series: dict[str, FloatArray] | None = None

    def metric(self, name: str) -> FloatArray:
        """One metric over all scenarios, shape (B,)."""
        return np.array([m[name] for m in self.metrics])

    def result(self, index: int) -> SilResult:
        """Scenario ``index`` as a bench.sim.loop.SilResult (needs the time series). Its config
        is the shared one with the scenario's road (when given as a spec) and seed."""
        if self.series is None or self.time_s is None:
            raise ConfigError("this batch kept no time series (run with keep_series=True)")
        s = self.series
        scenario = self.scenarios[index]
        config = self.config
        if isinstance(scenario.road, str):
            config = replace(config, road=scenario.road)
        if scenario.seed is not None:
            config = replace(config, seed=scenario.seed)
        return SilResult(
            strategy=scenario.strategy,
            config=config,
            time_s=self.time_s,
            road_m=s["road_m"][index],
            body_accel_mps2=s["body_accel_mps2"][index],
            wheel_accel_mps2=s["wheel_accel_mps2"][index],
            wheel_load_n=s["wheel_load_n"][index],
            spring_travel_m=s["spring_travel_m"][index],
            current_a=s["current_a"][index],
            metrics=self.metrics[index],
        )


class _RoadFeed:
    """Road height (m) and rate (m/s) of a block on the half-step grid, in chunks of steps:
    rows 2 n (step starts) and 2 n + 1 (mid-steps) of the grid of bench.sim.config, one column
    per scenario, or one column when they all share one road."""

    def __init__(
        self, roads: Sequence[Road], keys: Sequence[object], schedule: Schedule, memory_bytes: int
    ) -> None:
        unique = list(dict.fromkeys(keys))
        position = {key: i for i, key in enumerate(unique)}
        self._roads = [roads[keys.index(key)] for key in unique]
        self._index = np.array([position[key] for key in keys], dtype=np.intp)
        self._half_s = schedule.half_step_s
        self._n_steps = schedule.n_steps
        cols = 1 if len(self._roads) == 1 else self._index.size
        per_step = 2 * 2 * 8 * max(cols, len(self._roads))
        div = schedule.div
        self._chunk_steps = min(self._n_steps, max(div, (memory_bytes // per_step) // div * div))
        self._start = -1
        self._z: FloatArray = np.empty((0, cols))
        self._v: FloatArray = np.empty((0, cols))

    def rows(self, step: int) -> tuple[FloatArray, FloatArray, int]:
        """Heights, rates and the row of step ``step``'s start in them; the rows of the rest of
        its sensor period follow."""
        if self._start < 0 or step >= self._start + self._chunk_steps:
            self._load(step)
        return self._z, self._v, 2 * (step - self._start)

    def _load(self, first_step: int) -> None:
        last = min(self._n_steps, first_step + self._chunk_steps)
        t = np.arange(2 * first_step, 2 * last + 1, dtype=np.float64) * self._half_s
        zs, vs = zip(*(road.samples(t) for road in self._roads), strict=True)
        if len(self._roads) == 1:
            self._z, self._v = zs[0][:, None], vs[0][:, None]
        else:
            self._z = np.stack(zs, axis=1)[:, self._index]
            self._v = np.stack(vs, axis=1)[:, self._index]
        self._start = first_step


def _as_scenario(item: BatchScenario | str) -> BatchScenario:
    return BatchScenario(strategy=item) if isinstance(item, str) else item


def run_sil_batch(
    config: SilConfig,
    scenarios: Sequence[BatchScenario | str],
    db: BenchDatabase | None = None,
    *,
    keep_series: bool = False,
    block_size: int = DEFAULT_BLOCK_SIZE,
    road_memory_bytes: int = DEFAULT_ROAD_MEMORY_BYTES,
    noise_memory_bytes: int = DEFAULT_NOISE_MEMORY_BYTES,
) -> BatchSilResult:
    """Run every scenario through the lockstep; metrics per scenario (and series).

    ``scenarios``: BatchScenario objects or bare strategy names. ``config`` gives everything
    the scenarios share (its road and seed are the defaults of scenarios that set none).
    ``keep_series``: also return the time series (memory O(B n_steps)); without it memory is
    O(B) plus the road and noise chunks (``road_memory_bytes``, ``noise_memory_bytes`` per
    block). ``block_size``: scenarios simulated together (a speed knob only; results do not
    depend on it).
    """
    if config.fmu is not None:
        raise ConfigError(
            "the batch SIL (and bench sweep) steps the built-in plant only, vectorized; an FMU "
            "plant runs in the scalar loop: bench sil --fmu, one run per strategy"
        )
    items = tuple(_as_scenario(s) for s in scenarios)
    if not items:
        raise ConfigError("run_sil_batch needs at least one scenario")
    if block_size < 1:
        raise ConfigError(f"block_size must be >= 1, got {block_size}")
    db = db or load_database()
    schedule = Schedule.of(config, db)

    road_cache: dict[object, Road] = {}
    road_keys: list[object] = []
    for s in items:
        spec = config.road if s.road is None else s.road
        key: object = spec if isinstance(spec, str) else id(spec)
        if key not in road_cache:
            road_cache[key] = make_road(spec) if isinstance(spec, str) else spec
        road_keys.append(key)

    groups: dict[EcuParams, list[int]] = {}
    ecu_cache: dict[tuple[tuple[str, Any], ...], EcuParams] = {}
    for i, s in enumerate(items):
        ecu_key = tuple(sorted(s.ecu.items()))
        ecu = ecu_cache.get(ecu_key)
        if ecu is None:
            try:
                ecu = ecu_params(config, **dict(ecu_key))
            except ConfigError as exc:
                raise ConfigError(f"scenario {i}: {exc}") from None
            ecu_cache[ecu_key] = ecu
        groups.setdefault(ecu, []).append(i)

    metrics: list[dict[str, float]] = [{} for _ in items]
    series: dict[str, FloatArray] = {}
    if keep_series:
        series = {k: np.empty((len(items), schedule.n_steps)) for k in SERIES_KEYS}
    for ecu, unsorted in groups.items():
        members = sorted(unsorted, key=lambda i: STRATEGY_IDS[items[i].strategy])
        for start in range(0, len(members), block_size):
            idx = members[start : start + block_size]
            block = _Block(config, db, schedule, [items[i] for i in idx], ecu, noise_memory_bytes)
            feed = _RoadFeed(
                [road_cache[road_keys[i]] for i in idx],
                [road_keys[i] for i in idx],
                schedule,
                road_memory_bytes,
            )
            block_metrics, block_series = block.run(feed, keep_series)
            for i, m in zip(idx, block_metrics, strict=True):
                metrics[i] = m
            for key, values in block_series.items():
                series[key][idx] = values
    if not keep_series:
        return BatchSilResult(config, items, metrics)
    return BatchSilResult(config, items, metrics, schedule.step_times_s(), series)


class _Block:
    """One block of scenarios with shared ECU parameters: the batch twins of the cores, wired
    into the lockstep of bench.sim.config."""

    def __init__(
        self,
        config: SilConfig,
        db: BenchDatabase,
        schedule: Schedule,
        scenarios: Sequence[BatchScenario],
        ecu: EcuParams,
        noise_memory_bytes: int,
    ) -> None:
        size = len(scenarios)
        self.config = config
        self.schedule = schedule
        self.plant = BatchQuarterCar(size, config.plant, schedule.step_s)
        self.ctrl = BatchController(_controller_params(config, schedule, scenarios))
        self.ecu = BatchEcu(ecu, size)
        q_sensors, q_duty, q_current = bus_quantizers(db)
        quantize = config.quantize
        self.sensors = BatchSensorBank(
            sensor_profile(config.sensors),
            schedule.sensor_period_s,
            [config.seed if s.seed is None else s.seed for s in scenarios],
            ArrayQuantizer(q_sensors) if quantize else None,
            noise_memory_bytes=noise_memory_bytes,
            max_samples=schedule.n_periods,
        )
        self.q_duty = ArrayQuantizer([q_duty]) if quantize else None
        self.q_current = ArrayQuantizer([q_current]) if quantize else None
        # Where the duty quantization maps 0 and 100 % to themselves, on-off laws need none.
        ends = np.array([0.0, 100.0])
        exact = self.q_duty is not None and np.array_equal(self.q_duty(ends), ends)
        self.duty_groups: list[Any] = self.ctrl.continuous_groups if exact else [slice(None)]

    def run(
        self, feed: _RoadFeed, keep_series: bool
    ) -> tuple[list[dict[str, float]], dict[str, FloatArray]]:
        """The whole duration: the metrics per scenario and, with ``keep_series``, the time
        series (SERIES_KEYS -> (B, n_steps))."""
        schedule, plant, ecu = self.schedule, self.plant, self.ecu
        size, div = plant.batch_size, schedule.div
        kept = np.flatnonzero(schedule.step_times_s() >= self.config.settle_s)
        kept_from = int(kept[0]) if kept.size else schedule.n_steps  # the first step kept
        running = None if keep_series else RunningMetrics(plant.params, size, div)
        record = _Recording(schedule.n_steps, size) if keep_series else None
        ecu_rest = range(schedule.ecu_div - 1)
        states = np.zeros((div + 1, 4, size))  # the state at the start of each step of a period
        true_values = np.empty((4, size))  # what the sensors see, reused every period
        plant.state = states[0]
        current: FloatArray = np.zeros(size)
        k_b = plant.damping_ns_per_m(plant.current_level(current))
        for k in range(schedule.n_periods):
            n = k * div
            z, v, row = feed.rows(n)
            outs = plant.outputs_with(k_b, z[row], v[row])
            measured = self.sensors.measure_block(np.stack(outs[:4], out=true_values))
            ideal = None
            if self.config.ideal_state:
                x = plant.state
                ideal = BatchIdealState(x[2].copy(), x[3].copy(), x[2] - x[3], outs[0], outs[2])
            duty = self.ctrl.step(measured[0], measured[1], measured[2], measured[3], ideal=ideal)
            if self.q_duty is not None:
                for g in self.duty_groups:
                    duty[g] = self.q_duty(duty[g])
            current = ecu.step(duty)
            if self.q_current is not None:
                current = self.q_current(current)
            for _ in ecu_rest:
                ecu.step(None)
            level = plant.current_level(current)
            k_b = plant.damping_ns_per_m(level)

            for j in range(div):  # the tire mode at each step start, then the step
                r = row + 2 * j
                airborne = outs[5] if j == 0 else plant.tire_force_n(z[r], v[r]) < 0.0
                if j:
                    plant.select_mode(airborne)
                else:
                    plant.select(level, airborne)
                plant.propagate(z[r + 1], v[r + 1], out=states[j + 1])
            rows = slice(row, row + 2 * div, 2)
            if record is not None:
                record.add(n, states[:div], z[rows], v[rows], current)
            elif n + div > kept_from:
                assert running is not None
                first = max(kept_from - n, 0)
                running.add(states[:div], z[rows], v[rows], k_b, current, first)
            states[0] = states[div]
            plant.state = states[0]
        if running is not None:
            return running.result(), {}
        assert record is not None
        return record.result(plant, schedule, self.config.settle_s)


class _Recording:
    """The time series of a block, per plant step."""

    def __init__(self, n_steps: int, size: int) -> None:
        self.states = np.empty((n_steps, 4, size))
        self.current_a = np.empty((n_steps, size))
        self.road_m = np.empty((n_steps, size))
        self.road_mps = np.empty((n_steps, size))

    def add(
        self,
        first_step: int,
        states: FloatArray,
        z0_m: FloatArray,
        v0_mps: FloatArray,
        current_a: FloatArray,
    ) -> None:
        """One period: states (div, 4, B) at its step starts, the road there, the current."""
        steps = slice(first_step, first_step + states.shape[0])
        self.states[steps] = states
        self.road_m[steps] = z0_m
        self.road_mps[steps] = v0_mps
        self.current_a[steps] = current_a

    def result(
        self, plant: BatchQuarterCar, schedule: Schedule, settle_s: float
    ) -> tuple[list[dict[str, float]], dict[str, FloatArray]]:
        """Metrics per scenario from the series, as run_sil computes them, and the series."""
        out = series_outputs(
            plant.params, plant.damper, self.states, self.current_a, self.road_m, self.road_mps
        )
        time_s = schedule.step_times_s()
        static = plant.params.static_wheel_load_n
        metrics = []
        for b in range(plant.batch_size):
            columns = {key: np.ascontiguousarray(value[:, b]) for key, value in out.items()}
            metrics.append(
                compute_metrics(
                    time_s,
                    columns["body_accel_mps2"],
                    columns["wheel_load_n"],
                    columns["spring_travel_m"],
                    np.ascontiguousarray(self.current_a[:, b]),
                    static,
                    settle_s,
                )
            )
        series = {key: value.T for key, value in out.items()}
        series["road_m"] = self.road_m.T
        series["current_a"] = self.current_a.T
        return metrics, series


def _controller_params(
    config: SilConfig, schedule: Schedule, scenarios: Sequence[BatchScenario]
) -> list[ControllerParams]:
    """run_sil's ControllerParams per scenario (bench.sim.config.controller_params), plus the
    scenario's overrides."""
    cache: dict[tuple[object, ...], ControllerParams] = {}
    out = []
    for s in scenarios:
        key = (s.strategy, *sorted(s.controller.items()))
        p = cache.get(key)
        if p is None:
            p = controller_params(config, schedule, s.strategy)
            for name, value in s.controller.items():
                p = params_with(p, name, value)
            cache[key] = p
        out.append(p)
    return out
