#!/usr/bin/env python
"""The classic-CAN profile's cost in control quality, measured in SIL (a measurement, not a
test): the full car closed over dbc/full_car_classic.dbc (the loop at 4 ms, so that the worst
case fits in 60 % of a 500 kbit/s bus) against dbc/full_car_fd.dbc (the loop at 2 ms on CAN FD).

Both profiles quantize every signal alike (the quarter car's scales), so the difference is the
loop period alone: the sensor sample, the controller and the command every 4 ms instead of
2 ms (the ECU still ticks and the plant still steps at 1 ms). Per strategy, over ISO 8608 roads
(coherent left and right tracks, the rear following at the wheelbase delay) with one seed each
for road and sensor noise, the means over the seeds of: the ISO 2631 Wk weighted body heave RMS,
the body acceleration RMS over the corners (mean of the four) and the relative wheel-load
standard deviation (mean of the four); then the ratio classic / FD of each (> 1: the classic
profile is worse).

Usage: python scripts/full_car_classic_cost.py [--seeds N] [--duration S] [--road-class C]
       [--speed V] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import numpy as np  # noqa: E402

from bench.analysis.iso2631 import wk_sos  # noqa: E402
from bench.contract.dbc import FULL_CAR_DBC_PATHS, load_database  # noqa: E402
from bench.sim.full_car_batch import FullCarScenario, run_full_car_sil_batch  # noqa: E402
from bench.sim.full_car_config import FullCarSilConfig  # noqa: E402
from bench.sim.full_car_metrics import FullCarMetrics  # noqa: E402

STRATEGIES = ("skyhook", "skyhook_modal", "minimax", "groundhook", "hybrid")
FIGURES = ("heave_wk_rms_mps2", "corner_accel_rms_mps2", "wheel_load_std_rel")


def figures(m: FullCarMetrics) -> dict[str, float]:
    """The three figures of one run."""
    return {
        "heave_wk_rms_mps2": m.body["heave_wk_rms_mps2"],
        "corner_accel_rms_mps2": float(np.mean([c["body_accel_rms_mps2"] for c in m.corners])),
        "wheel_load_std_rel": float(np.mean([c["wheel_load_std_rel"] for c in m.corners])),
    }


def measure(
    strategies: Sequence[str],
    seeds: int,
    duration_s: float,
    road_class: str = "C",
    speed_mps: float = 20.0,
) -> dict[str, dict[str, dict[str, float]]]:
    """strategy -> {"fd": figures, "classic": figures, "ratio": classic / fd}, the figures
    the means over the seeds."""
    config = FullCarSilConfig(duration_s=duration_s, settle_s=min(3.0, duration_s / 2))
    weighting = wk_sos(1.0 / config.plant_step_s)
    scenarios = [
        FullCarScenario(
            s, f"iso:class={road_class},speed={speed_mps:g},seed={seed},tracks=coherent", seed
        )
        for s in strategies
        for seed in range(1, seeds + 1)
    ]
    means: dict[str, dict[str, dict[str, float]]] = {s: {} for s in strategies}
    for profile in ("fd", "classic"):
        db = load_database(FULL_CAR_DBC_PATHS[profile], vehicle="full")
        result = run_full_car_sil_batch(config, scenarios, db, weighting=weighting)
        for i, s in enumerate(strategies):
            runs = [figures(m) for m in result.metrics[i * seeds : (i + 1) * seeds]]
            means[s][profile] = {k: float(np.mean([r[k] for r in runs])) for k in FIGURES}
    for s in strategies:
        fd, classic = means[s]["fd"], means[s]["classic"]
        means[s]["ratio"] = {k: classic[k] / fd[k] for k in FIGURES}
    return means


def format_table(means: dict[str, dict[str, dict[str, float]]]) -> str:
    """A row per strategy: each figure on FD and classic and the ratio."""
    head = f"{'strategy':<15}" + "".join(
        f"{k + ' FD':>26}{'classic':>9}{'ratio':>7}" for k in FIGURES
    )
    lines = [head, "-" * len(head)]
    for s, m in means.items():
        cells = "".join(
            f"{m['fd'][k]:>26.4f}{m['classic'][k]:>9.4f}{m['ratio'][k]:>7.3f}" for k in FIGURES
        )
        lines.append(f"{s:<15}{cells}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8, help="roads (and noise seeds) (8)")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds per run (20)")
    parser.add_argument("--road-class", default="C", help="ISO 8608 class (C)")
    parser.add_argument("--speed", type=float, default=20.0, help="vehicle speed m/s (20)")
    parser.add_argument("--strategies", default=",".join(STRATEGIES), help="comma-separated")
    parser.add_argument("--json", type=Path, help="also write the figures as JSON")
    args = parser.parse_args(argv)
    if args.seeds < 1 or not args.duration > 0:
        parser.error("--seeds must be >= 1 and --duration > 0")
    strategies = [s for s in args.strategies.split(",") if s]
    means = measure(strategies, args.seeds, args.duration, args.road_class, args.speed)
    print(
        f"full car, ISO 8608 class {args.road_class} at {args.speed:g} m/s, coherent tracks, "
        f"{args.seeds} seeds x {args.duration:g} s; classic CAN loop 4 ms / CAN FD loop 2 ms"
    )
    print(format_table(means))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(means, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
