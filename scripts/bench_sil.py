#!/usr/bin/env python
"""Benchmark of the SIL runners on one core (a benchmark, not a test).

(a) scalar ``bench.sim.loop.run_sil``: simulated seconds per wall second for one scenario (the
    default 1 cm sine at 1.3 Hz, realistic sensors and ECU, 1 kHz plant step), cold (first run
    in the process, the DBC already loaded) and warm (best of 3), for several strategies;
(b) batch ``bench.sim.batch.run_sil_batch``: scenario-steps per second (one scenario-step = one
    1 ms plant step of one scenario, full closed loop) for B in (1, 100, 1000, 10000) with
    mixed strategies, with the sensor noise seed shared (one stream) and per scenario
    (B streams), side by side with the scalar figure.

(c) the full car (issue 12), printed beside the quarter car's figures of the same run:
    ``bench.sim.full_car_loop.run_full_car_sil`` in simulated seconds per wall second (per-corner
    skyhook and modal skyhook, the ISO 8608 class C road at 20 m/s), and
    ``bench.sim.full_car_batch.run_full_car_sil_batch`` in vehicle-steps per second (one
    vehicle-step = one 1 ms step of one four-corner car) for B in (100, 1000). Targets: 100x
    real time scalar, 2.5 million vehicle-steps per second batch.

Prints the figures and writes them as JSON (--json, default bench-results/sil.json).
Usage: python scripts/bench_sil.py [--quick] [--json PATH]
"""

from __future__ import annotations

import os

# One core: set before numpy is imported anywhere.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import functools  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import numpy as np  # noqa: E402

from bench.contract.dbc import load_database  # noqa: E402
from bench.sim.batch import BatchScenario, run_sil_batch  # noqa: E402
from bench.sim.config import SilConfig  # noqa: E402
from bench.sim.full_car_batch import FullCarScenario, run_full_car_sil_batch  # noqa: E402
from bench.sim.full_car_config import FullCarSilConfig  # noqa: E402
from bench.sim.full_car_loop import run_full_car_sil  # noqa: E402
from bench.sim.loop import run_sil  # noqa: E402
from controller.strategies import STRATEGY_NAMES  # noqa: E402

SCALAR_TARGET_X = 200.0
BATCH_TARGET_STEPS_PER_S = 10e6
SCALAR_STRATEGIES = ("skyhook", "minimax", "passive_soft", "switching", "hybrid")
BATCH_SIZES = (1, 100, 1000, 10000)
FULL_SCALAR_TARGET_X = 100.0
FULL_BATCH_TARGET_STEPS_PER_S = 2.5e6
FULL_STRATEGIES = ("skyhook", "skyhook_modal")
FULL_BATCH_SIZES = (100, 1000)


def _timed(run: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Best wall time and best CPU time of this process (s) over ``repeats`` runs."""
    wall = cpu = float("inf")
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        run()
        wall = min(wall, time.perf_counter() - w0)
        cpu = min(cpu, time.process_time() - c0)
    return wall, cpu


def _scalar(duration_s: float, strategies: tuple[str, ...], repeats: int) -> dict[str, object]:
    """Simulated s per wall s (and per CPU s) of run_sil, cold (first call in the process, the
    DBC already loaded) and warm (best of ``repeats``), per strategy."""
    db = load_database()
    config = SilConfig(duration_s=duration_s, settle_s=min(3.0, duration_s / 2))
    cold_wall, cold_cpu = _timed(lambda: run_sil(config, strategies[0], db), 1)
    warm: dict[str, float] = {}
    warm_cpu: dict[str, float] = {}
    for strategy in strategies:
        wall, cpu = _timed(functools.partial(run_sil, config, strategy, db), repeats)
        warm[strategy] = duration_s / wall
        warm_cpu[strategy] = duration_s / cpu
    return {
        "duration_s": duration_s,
        "plant_step_s": config.plant_step_s,
        "cold_strategy": strategies[0],
        "cold_x_real_time": duration_s / cold_wall,
        "cold_x_real_time_cpu": duration_s / cold_cpu,
        "warm_x_real_time": warm,
        "warm_x_real_time_cpu": warm_cpu,
    }


def _batch(
    size: int, duration_s: float, per_scenario_seeds: bool, repeats: int
) -> tuple[float, float]:
    """Scenario-steps per wall s and per CPU s of run_sil_batch (best of ``repeats``, set-up
    included), mixed strategies."""
    config = SilConfig(duration_s=duration_s, settle_s=min(3.0, duration_s / 2))
    scenarios = [
        BatchScenario(
            STRATEGY_NAMES[i % len(STRATEGY_NAMES)], seed=i if per_scenario_seeds else None
        )
        for i in range(size)
    ]
    n_steps = round(duration_s / config.plant_step_s)
    wall, cpu = _timed(lambda: run_sil_batch(config, scenarios), repeats)
    return size * n_steps / wall, size * n_steps / cpu


def _full_car(duration_s: float, batch_s: float, repeats: int) -> dict[str, object]:
    """The full car: x real time of the scalar loop per strategy, vehicle-steps per s of the
    batch per size (mixed strategies, set-up included; best of ``repeats``)."""
    db = load_database(vehicle="full")
    config = FullCarSilConfig(duration_s=duration_s, settle_s=min(3.0, duration_s / 2))
    run_full_car_sil(config, FULL_STRATEGIES[0], db)  # warm caches
    scalar: dict[str, float] = {}
    scalar_cpu: dict[str, float] = {}
    for strategy in FULL_STRATEGIES:
        wall, cpu = _timed(functools.partial(run_full_car_sil, config, strategy, db), repeats)
        scalar[strategy] = config.duration_s / wall  # settle_s lies inside duration_s
        scalar_cpu[strategy] = config.duration_s / cpu
    bconfig = FullCarSilConfig(duration_s=batch_s, settle_s=0.0)
    n_steps = round(batch_s / bconfig.plant_step_s)
    # The first batch run of a process loads the compiled plant step from numba's cache (or
    # compiles it, the first time on a machine): timed apart, as the scalar loop's cold run.
    warm = FullCarSilConfig(duration_s=0.01, settle_s=0.0)
    first_s, _ = _timed(lambda: run_full_car_sil_batch(warm, [FullCarScenario("skyhook")], db), 1)
    batch: dict[str, float] = {}
    batch_cpu: dict[str, float] = {}
    for size in FULL_BATCH_SIZES:
        cars = [FullCarScenario(FULL_STRATEGIES[i % len(FULL_STRATEGIES)]) for i in range(size)]
        wall, cpu = _timed(functools.partial(run_full_car_sil_batch, bconfig, cars, db), repeats)
        batch[str(size)] = size * n_steps / wall
        batch_cpu[str(size)] = size * n_steps / cpu
    return {
        "road": config.road,
        "duration_s": duration_s,
        "settle_s": config.settle_s,
        "batch_duration_s": batch_s,
        "scalar_x_real_time": scalar,
        "scalar_x_real_time_cpu": scalar_cpu,
        "batch_vehicle_steps_per_s": batch,
        "batch_vehicle_steps_per_cpu_s": batch_cpu,
        "batch_first_run_s": first_s,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; exit code 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (about 30 s in all)")
    parser.add_argument(
        "--json", type=Path, default=REPO_ROOT / "bench-results" / "sil.json", help="output file"
    )
    args = parser.parse_args(argv)
    load_before = os.getloadavg()[0]

    strategies: tuple[str, ...]
    if args.quick:
        scalar_s, strategies, repeats = 5.0, SCALAR_STRATEGIES[:2], 2
        batch_s = {1: 2.0, 100: 2.0, 1000: 2.0, 10000: 1.0}
    else:
        scalar_s, strategies, repeats = 20.0, SCALAR_STRATEGIES, 3
        batch_s = {1: 20.0, 100: 20.0, 1000: 10.0, 10000: 5.0}

    scalar = _scalar(scalar_s, strategies, repeats)
    warm = scalar["warm_x_real_time"]
    warm_cpu = scalar["warm_x_real_time_cpu"]
    assert isinstance(warm, dict) and isinstance(warm_cpu, dict)
    sky_x, sky_x_cpu = float(warm["skyhook"]), float(warm_cpu["skyhook"])
    scalar_steps = sky_x / 0.001  # scenario-steps per second of one scalar run
    scalar_steps_cpu = sky_x_cpu / 0.001
    print(f"scalar run_sil, {scalar_s:g} s of sine 1 cm 1.3 Hz, realistic, 1 kHz (x real time):")
    print(
        f"  cold ({scalar['cold_strategy']}): {scalar['cold_x_real_time']:.0f} wall,"
        f" {scalar['cold_x_real_time_cpu']:.0f} cpu"
    )
    for name in warm:
        print(f"  warm {name:<14} {warm[name]:.0f} wall, {warm_cpu[name]:.0f} cpu")

    run_sil_batch(SilConfig(duration_s=0.2, settle_s=0.0), list(STRATEGY_NAMES))  # warm caches
    rows = []
    print("batch run_sil_batch, mixed strategies, scenario-steps/s (ratio to scalar skyhook):")
    print(f"  {'B':>6} {'shared seed, wall':>22} {'cpu':>10} {'seed per scenario, wall':>28}")
    for size in BATCH_SIZES:
        shared, shared_cpu = _batch(size, batch_s[size], False, 1 if args.quick else 2)
        own, own_cpu = _batch(size, batch_s[size], True, 1)
        rows.append(
            {
                "batch_size": size,
                "duration_s": batch_s[size],
                "shared_seed_steps_per_s": shared,
                "shared_seed_steps_per_cpu_s": shared_cpu,
                "per_scenario_seed_steps_per_s": own,
                "per_scenario_seed_steps_per_cpu_s": own_cpu,
                "ratio_shared_to_scalar": shared / scalar_steps,
                "ratio_shared_to_scalar_cpu": shared_cpu / scalar_steps_cpu,
                "ratio_per_scenario_to_scalar": own / scalar_steps,
            }
        )
        print(
            f"  {size:>6} {shared:>13.3e} ({shared / scalar_steps:>5.1f}x)"
            f" {shared_cpu:>10.3e} {own:>19.3e} ({own / scalar_steps:>5.1f}x)"
        )
    best = max(float(r["shared_seed_steps_per_s"]) for r in rows if r["batch_size"] == 10000)
    best_cpu = max(
        float(r["shared_seed_steps_per_cpu_s"]) for r in rows if r["batch_size"] == 10000
    )
    print(f"scalar: {sky_x:.0f} x real time (target 200x)  [per CPU second: {sky_x_cpu:.0f}]")
    print(f"batch: {best:.3g} scenario-steps/s (target 10e6)  [per CPU second: {best_cpu:.3g}]")

    full = _full_car(scalar_s, 2.0 if args.quick else 5.0, 1 if args.quick else 2)
    full_x = full["scalar_x_real_time"]
    full_b = full["batch_vehicle_steps_per_s"]
    assert isinstance(full_x, dict) and isinstance(full_b, dict)
    print(f"full car ({full['road']}), beside the quarter car of this run:")
    for name, x in full_x.items():
        print(f"  scalar {name:<14} {x:>7.1f} x real time ({x / sky_x:.2f} of the quarter car's "
              f"skyhook; target {FULL_SCALAR_TARGET_X:g}x)")  # fmt: skip
    quarter_b = {str(r["batch_size"]): float(r["shared_seed_steps_per_s"]) for r in rows}
    for size, steps in full_b.items():
        ratio = steps / quarter_b[size]
        print(f"  batch B={size:<6} {steps:.3g} vehicle-steps/s ({ratio:.2f} of the quarter "
              f"car's at that B; target {FULL_BATCH_TARGET_STEPS_PER_S:.2g})")  # fmt: skip
    print(f"  batch first run {full['batch_first_run_s']:.2f} s (loads the compiled plant "
          "step; the first on a machine compiles it, ~8 s)")  # fmt: skip

    result = {
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "processor": platform.processor() or platform.machine(),
            "threads": 1,
            "load_average_1m_before": load_before,
            "load_average_1m_after": os.getloadavg()[0],
        },
        "quick": args.quick,
        "scalar": scalar,
        "scalar_steps_per_s": scalar_steps,
        "scalar_steps_per_cpu_s": scalar_steps_cpu,
        "batch": rows,
        "full_car": full,
        "targets": {
            "full_car_scalar_x_real_time": FULL_SCALAR_TARGET_X,
            "full_car_batch_vehicle_steps_per_s": FULL_BATCH_TARGET_STEPS_PER_S,
            "full_car_scalar_met": min(full_x.values()) >= FULL_SCALAR_TARGET_X,
            "full_car_batch_met": max(full_b.values()) >= FULL_BATCH_TARGET_STEPS_PER_S,
            "scalar_x_real_time": SCALAR_TARGET_X,
            "batch_steps_per_s": BATCH_TARGET_STEPS_PER_S,
            "scalar_met": sky_x >= SCALAR_TARGET_X,
            "batch_met": best >= BATCH_TARGET_STEPS_PER_S,
        },
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    print(
        f"wrote {args.json} (1-min load average {load_before:.1f} before, "
        f"{os.getloadavg()[0]:.1f} after: other processes slow the figures down)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
