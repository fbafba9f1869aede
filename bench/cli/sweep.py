"""`bench sweep`: stepped-sine frequency response (transmissibility) of the closed loop for
several strategies, on local worker processes or a Dask distributed cluster; the quarter car,
or the full car's heave, pitch and roll (--vehicle full)."""

from __future__ import annotations

import argparse
import textwrap
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bench.runtime.args import SEED, non_negative_float, positive_float, positive_int

QUARTER_DEFAULT = "passive_soft,passive_hard,skyhook,minimax"
FULL_DEFAULT = "passive_soft,passive_hard,skyhook,skyhook_modal,minimax"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="stepped-sine frequency response per strategy (transmissibility plots)",
        description="One sine dwell per frequency (settle, then a window of whole periods) "
        "through the batch SIL: gain of body acceleration and of dynamic wheel load per metre "
        "of road (and per m/s of road velocity), the body resonance and wheel hop per "
        "strategy, CSV/JSON and a PNG. --vehicle full: the four wheels driven in heave, "
        "pitch or roll (a shaker rig), the transmissibility of each body mode. Local worker "
        "processes by default; --scheduler ADDRESS runs the tasks on a Dask distributed "
        "cluster.",
    )
    p.add_argument(
        "--vehicle",
        choices=("quarter", "full"),
        default="quarter",
        help="quarter: the paper's corner (default); full: the 7-DOF car's heave, pitch, roll",
    )
    p.add_argument(
        "--strategies",
        help=f"comma-separated strategies (default {QUARTER_DEFAULT}; full car: {FULL_DEFAULT})",
    )
    p.add_argument(
        "--modes",
        help="full car: the body modes driven, comma-separated (default heave,pitch,roll)",
    )
    p.add_argument("--fmin", type=positive_float, default=0.5, help="lowest frequency, Hz (0.5)")
    p.add_argument("--fmax", type=positive_float, default=25.0, help="highest frequency, Hz (25)")
    p.add_argument("--count", type=positive_int, default=50, help="log-spaced frequencies (50)")
    exc = p.add_mutually_exclusive_group()
    exc.add_argument(
        "--amp", type=positive_float, default=0.01, help="constant road amplitude, m (0.01)"
    )
    exc.add_argument(
        "--vel", type=positive_float, help="constant road-velocity amplitude, m/s, instead"
    )
    p.add_argument(
        "--settle", type=non_negative_float, default=3.0, help="transient per dwell, s (3)"
    )
    p.add_argument(
        "--window",
        type=positive_float,
        default=8.0,
        help="measurement window per dwell, s (8); frequencies snap to multiples of 1/window",
    )
    p.add_argument("--sensors", default="realistic", help="sensor profile: realistic or ideal")
    p.add_argument("--seed", type=SEED, default=1, help="sensor noise seed, >= 0 (1)")
    p.add_argument("--ideal-state", action="store_true", help="controller sees the true states")
    p.add_argument("--workers", type=positive_int, help="local worker processes (CPU count)")
    p.add_argument("--tasks", type=positive_int, help="number of task chunks (2 x workers)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler, e.g. tcp://host:8786")
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="progress bar on stderr (default: when it is a terminal)",
    )
    p.add_argument("--out", type=Path, default=Path("sweep-results"), help="output folder")
    p.add_argument("--no-plots", action="store_true", help="write no PNG plot")
    p.add_argument(
        "--fmu",
        metavar="FILE.fmu",
        help="not supported: the sweep runs the vectorized batch SIL, which steps the built-in "
        "plant only (an FMU runs in bench sil --fmu, e.g. with --road stepped:...)",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from bench.analysis.sweep import SweepSpec, format_peaks, run_sweep, write_sweep

    if args.fmu is not None:
        from bench.contract.errors import ConfigError

        raise ConfigError(
            "--fmu: the sweep runs the vectorized batch SIL, which steps the built-in plant "
            "only; run an FMU plant with bench sil --fmu (one run per strategy, any --road)"
        )
    names = args.strategies or (FULL_DEFAULT if args.vehicle == "full" else QUARTER_DEFAULT)
    strategies = tuple(s.strip() for s in names.split(",") if s.strip())
    if args.vehicle == "full":
        return _run_full_car(args, strategies)
    if args.modes is not None:
        from bench.contract.errors import ConfigError

        raise ConfigError("--modes drives the full car's body modes; add --vehicle full")
    spec = SweepSpec(strategies=strategies, **_dwells(args))
    title = (
        f"sweep: {len(spec.frequencies_hz)} frequencies {spec.frequencies_hz[0]:g}.."
        f"{spec.frequencies_hz[-1]:g} Hz x {len(strategies)} strategies, {spec.mode}"
    )
    legend = (
        "body peak: maximum of body acceleration per metre of road up to 2 Hz (* on the band "
        "edge: no resonant peak); wheel hop: peak of dynamic wheel load per m/s of road "
        "velocity above 4 Hz (per metre of road its peak sits higher: last columns)"
    )
    return _execute(args, spec, title, legend, run_sweep, format_peaks, write_sweep)


def _run_full_car(args: argparse.Namespace, strategies: tuple[str, ...]) -> int:
    from bench.analysis.full_car_sweep import (
        FullCarSweepSpec,
        format_full_car_peaks,
        run_full_car_sweep,
        write_full_car_sweep,
    )

    modes = tuple(m.strip().lower() for m in (args.modes or "heave,pitch,roll").split(",") if m)
    spec = FullCarSweepSpec(strategies=strategies, modes=modes, **_dwells(args))
    title = (
        f"sweep (full car): {len(spec.frequencies_hz)} frequencies {spec.frequencies_hz[0]:g}.."
        f"{spec.frequencies_hz[-1]:g} Hz x {len(strategies)} strategies x {', '.join(modes)}, "
        f"{spec.mode}"
    )
    legend = (
        "body peak: maximum up to 3 Hz of the mode's transmissibility T (body acceleration "
        "per road input over w^2, dimensionless; * on the band edge), gain: the acceleration "
        "per road input there ((m/s2)/m, (rad/s2)/rad); wheel hop: peak of the corners' mean "
        "dynamic wheel load per m/s of road velocity above 4 Hz"
    )
    return _execute(
        args, spec, title, legend, run_full_car_sweep, format_full_car_peaks, write_full_car_sweep
    )


def _dwells(args: argparse.Namespace) -> dict[str, Any]:
    """The options of the dwells both vehicles' sweep specs take."""
    from bench.analysis.sweep import sweep_frequencies

    return {
        "frequencies_hz": sweep_frequencies(args.fmin, args.fmax, args.count, args.window),
        "amplitude_m": args.amp,
        "velocity_mps": args.vel,
        "settle_s": args.settle,
        "window_s": args.window,
        "sensors": args.sensors,
        "seed": args.seed,
        "ideal_state": args.ideal_state,
    }


def _execute(
    args: argparse.Namespace,
    spec: Any,
    title: str,
    legend: str,
    sweep: Callable[..., Any],
    table: Callable[[Any], str],
    write: Callable[..., list[Path]],
) -> int:
    """Run a sweep on the chosen executor, print its title, table and legend (prose wrapped to
    100 columns), write its files."""
    where = f"Dask scheduler {args.scheduler}" if args.scheduler else "local processes"
    say(f"{title}, on {where}")
    t0 = time.perf_counter()
    result = sweep(
        spec, scheduler=args.scheduler, workers=args.workers, tasks=args.tasks,
        progress=args.progress,
    )  # fmt: skip
    print(table(result))
    say(legend)
    files = write(result, args.out, plots=not args.no_plots)
    say(f"{time.perf_counter() - t0:.1f} s; wrote {len(files)} files to {args.out}/")
    return 0


def say(text: str) -> None:
    """Print prose wrapped to 100 columns."""
    print(
        textwrap.fill(
            text, width=100, subsequent_indent="  ", break_long_words=False, break_on_hyphens=False
        )
    )
