#!/usr/bin/env python
"""Benchmark of the FMU plant backend against the built-in plant (a benchmark, not a test).

Per plant step the work the node and the SIL do: ``outputs(current, z0, v0)`` (set the
inputs of the instant, get the outputs) and ``step(current, z0_mid, v0_mid, z0, v0)`` (set the
inputs, doStep), on a precomputed 1 cm 1.3 Hz sine, for

* the built-in :class:`rt_plant.model.QuarterCar` (the baseline),
* :class:`rt_plant.fmu_plant.FmuPlant` on the C test plant (tests/fmu/quarter_car, built here
  with gcc) as FMI 2.0 and as FMI 3.0,
* FmuPlant on the bench's own plant exported as an FMU (rt_plant.fmu_export),
* FMPy's own Python API on the FMI 2.0 test plant (``setReal``, ``doStep``, ``getReal`` with
  lists), for reference: FmuPlant calls the FMI functions through prepared ctypes arguments.

The plants run side by side in the same process: interleaved blocks of steps, rotating through
the plants, so that a change of the machine's load hits all of them alike; each figure is the
median per-step cost over the blocks, and the ratio to QuarterCar is the median of the ratios
of adjacent blocks. Prints the figures and writes them as JSON (--json, default
bench-results/fmu.json).

Then the plant node's lateness with the FMU against this machine's floor, in one run: `bench
latency`'s measurement (bench.analysis.latency.measure) with the FMU, i.e. the floor (an empty
fixed-rate loop), the plant node with the built-in plant and the plant node with the FMU plant
(the C test plant FMI 2.0, or --fmu) interleaved in blocks of 0.5 s at 1 kHz.

Usage: python scripts/bench_fmu.py [--quick] [--fmu FILE.fmu --fmu-map MAP.toml]
       [--latency-duration S] [--json PATH]
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import json
import math
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

from bench.analysis.latency import format_report, measure  # noqa: E402
from bench.rig.session import DEFAULT_ROAD  # noqa: E402
from rt_plant.fmu_export import export_fmu  # noqa: E402
from rt_plant.fmu_plant import FmuPlant  # noqa: E402
from rt_plant.model import QuarterCar  # noqa: E402
from rt_plant.road import make_road  # noqa: E402

TEST_MAP = REPO_ROOT / "tests" / "fmu" / "maps" / "quarter_car_test.toml"
CURRENT_A = 1.6


def _build_helper() -> ModuleType:
    path = REPO_ROOT / "tests" / "fmu" / "fmu_build.py"
    spec = importlib.util.spec_from_file_location("fmu_build", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _road_table(n_steps: int, step_s: float) -> list[tuple[float, float, float, float]]:
    road = make_road("sine:amp=0.01,freq=1.3")
    half = step_s * 0.5
    return [
        (*road.sample((2 * k) * half), *road.sample((2 * k + 1) * half)) for k in range(n_steps)
    ]


Block = Callable[[list[tuple[float, float, float, float]]], None]


def _plant_block(plant: QuarterCar | FmuPlant, part: str) -> Block:
    """Run one block of steps on a plant: outputs + step, or one of them."""
    outputs, step = plant.outputs, plant.step
    current = CURRENT_A

    def both(road: list[tuple[float, float, float, float]]) -> None:
        for z0, v0, zm, vm in road:
            outputs(current, z0, v0)
            step(current, zm, vm, z0, v0)

    def step_only(road: list[tuple[float, float, float, float]]) -> None:
        for z0, v0, zm, vm in road:
            step(current, zm, vm, z0, v0)

    def outputs_only(road: list[tuple[float, float, float, float]]) -> None:
        for z0, v0, _zm, _vm in road:
            outputs(current, z0, v0)

    return {"both": both, "step": step_only, "outputs": outputs_only}[part]


class _FmpyApi:
    """The same work through FMPy's own FMU2Slave methods (lists in, lists out)."""

    def __init__(self, fmu_path: Path) -> None:
        import fmpy
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(fmu_path))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.unzipped = fmpy.extract(str(fmu_path))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzipped,
                             modelIdentifier=md.coSimulation.modelIdentifier)  # fmt: skip
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.inputs = [vr["damper_current"], vr["road_z"], vr["road_v"]]
        self.outputs = [vr[n] for n in ("a_body", "a_wheel", "F_tire", "travel")]
        self.t = 0.0

    def block(self, road: list[tuple[float, float, float, float]]) -> None:
        fmu, inputs, outputs, h = self.fmu, self.inputs, self.outputs, 0.001
        t = self.t
        for z0, v0, zm, vm in road:
            fmu.setReal(inputs, [CURRENT_A, z0, v0])
            fmu.getReal(outputs)
            fmu.setReal(inputs, [CURRENT_A, zm, vm])
            fmu.doStep(t, h)
            t += h
        self.t = t

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzipped, ignore_errors=True)


def _measure(
    blocks: dict[str, Block], road: list[tuple[float, float, float, float]], rounds: int
) -> dict[str, list[float]]:
    """Per-step cost (us) of each block per round, the blocks interleaved within a round."""
    costs: dict[str, list[float]] = {name: [] for name in blocks}
    for block in blocks.values():  # warm-up
        block(road[:200])
    for _ in range(rounds):
        for name, block in blocks.items():
            gc.collect()
            t0 = time.perf_counter()
            block(road)
            costs[name].append((time.perf_counter() - t0) / len(road) * 1e6)
    return costs


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; exit code 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer rounds (about 10 s)")
    parser.add_argument("--fmu", type=Path, help="also measure this FMU (needs --fmu-map)")
    parser.add_argument("--fmu-map", type=Path, help="map of --fmu")
    parser.add_argument(
        "--latency-duration",
        type=float,
        help="seconds of the lateness measurement, all three loops (30; quick 6)",
    )
    parser.add_argument(
        "--json", type=Path, default=REPO_ROOT / "bench-results" / "fmu.json", help="output file"
    )
    args = parser.parse_args(argv)
    latency_s = args.latency_duration or (6.0 if args.quick else 30.0)
    if (args.fmu is None) != (args.fmu_map is None):
        parser.error("--fmu and --fmu-map go together")
    rounds, block_steps = (5, 2000) if args.quick else (15, 4000)
    load_before = os.getloadavg()[0]

    work = Path(tempfile.mkdtemp(prefix="bench-fmu-"))
    helper = _build_helper()
    fmu2 = Path(helper.build_fmu(work, "2.0"))
    fmu3 = Path(helper.build_fmu(work, "3.0"))
    exported = export_fmu(work / "bench_quarter_car.fmu")

    builtin = QuarterCar()
    builtin.precompute()
    plants: dict[str, QuarterCar | FmuPlant] = {
        "QuarterCar (built-in)": builtin,
        "FmuPlant, C test plant FMI 2.0": FmuPlant(fmu2, TEST_MAP),
        "FmuPlant, C test plant FMI 3.0": FmuPlant(fmu3, TEST_MAP),
        "FmuPlant, exported bench plant": FmuPlant(exported),
    }
    if args.fmu is not None:
        plants[f"FmuPlant, {args.fmu.name}"] = FmuPlant(args.fmu, args.fmu_map)
    fmpy_api = _FmpyApi(fmu2)

    # Each plant's time runs on over the rounds; the road table repeats (the cost does not
    # depend on the values).
    road = _road_table(block_steps, 0.001)
    blocks: dict[str, Block] = {}
    for name, plant in plants.items():
        blocks[name] = _plant_block(plant, "both")
    blocks["FMPy FMU2Slave API, C test plant FMI 2.0"] = fmpy_api.block
    both = _measure(blocks, road, rounds)
    parts: dict[str, Block] = {}
    for name, plant in plants.items():
        parts[f"{name} | step"] = _plant_block(plant, "step")
        parts[f"{name} | outputs"] = _plant_block(plant, "outputs")
    split = _measure(parts, road, max(3, rounds // 3))

    base = "QuarterCar (built-in)"
    rows = []
    print(f"per-step cost, outputs + step (us), median of {rounds} interleaved blocks of "
          f"{block_steps} steps; ratio to {base} from adjacent blocks:")  # fmt: skip
    for name, costs in both.items():
        ratios = [c / b for c, b in zip(costs, both[base], strict=True)]
        step_us = outputs_us = math.nan
        if f"{name} | step" in split:
            step_us = statistics.median(split[f"{name} | step"])
            outputs_us = statistics.median(split[f"{name} | outputs"])
        row = {
            "plant": name,
            "us_per_step_median": statistics.median(costs),
            "us_per_step_min": min(costs),
            "ratio_to_builtin_median": statistics.median(ratios),
            "step_only_us_median": step_us,
            "outputs_only_us_median": outputs_us,
        }
        rows.append(row)
        print(
            f"  {name:<42} {row['us_per_step_median']:6.2f} (min {row['us_per_step_min']:5.2f})"
            f"  x{row['ratio_to_builtin_median']:5.2f}"
            + (
                f"   [step {step_us:5.2f}, outputs {outputs_us:5.2f}]"
                if not math.isnan(step_us)
                else ""
            )
        )
    print("  (a 1 ms plant step leaves 1000 us; the node also samples the road, the sensors and")
    print("   the bus around these figures)")

    for plant in plants.values():
        if isinstance(plant, FmuPlant):
            plant.close()
    fmpy_api.close()

    latency_fmu, latency_map = (args.fmu, args.fmu_map) if args.fmu else (fmu2, TEST_MAP)
    print(f"\nlateness of the plant node at 1 kHz with the FMU plant ({latency_fmu.name}) "
          f"against the floor, {latency_s:g} s in one run:")  # fmt: skip
    latency = measure(
        latency_s, 1000.0, DEFAULT_ROAD, fmu=str(latency_fmu), fmu_map=str(latency_map)
    )
    latency["rt"] = "none (default scheduling; see bench latency --help for the options)"
    print(format_report(latency))
    fmu_vs_builtin = {
        k: latency["fmu_plant"][f"{k}_us"] / latency["plant"][f"{k}_us"]
        for k in ("p50", "p99", "max")
    }
    print(
        "ratio FMU plant / built-in plant (lateness): "
        + ", ".join(f"{k} {v:.2f}" for k, v in fmu_vs_builtin.items())
    )
    result = {
        "machine": {
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
            "load_average_1m_before": load_before,
            "load_average_1m_after": os.getloadavg()[0],
        },
        "quick": args.quick,
        "rounds": rounds,
        "block_steps": block_steps,
        "plants": rows,
        "latency": latency,
        "latency_fmu_vs_builtin": fmu_vs_builtin,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2) + "\n")
    print(
        f"wrote {args.json} (1-min load average {load_before:.1f} before, "
        f"{os.getloadavg()[0]:.1f} after: other processes slow the figures down)"
    )
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
