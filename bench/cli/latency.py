"""`bench latency`: this machine's scheduling floor, measured as cyclictest does, against the
plant loop's lateness at its rate, in the same run (bench.analysis.latency). The plant drives
the rig's default road; both loops run with the real-time options given (bench/runtime/rt.py),
applied to this process."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    from bench.analysis.latency import DEFAULT_BLOCK_S
    from bench.runtime.args import positive_float
    from bench.runtime.rt import add_rt_arguments

    p = sub.add_parser(
        "latency",
        help="scheduling floor of this machine (as cyclictest) vs the plant loop's lateness",
        description="Measure wake-up latency of an empty fixed-rate loop (the floor, as "
        "cyclictest does) and the lateness of the real plant loop at the same rate, "
        "interleaved in one run; print p50/p99/max of both and their ratio, and cyclictest's "
        "figures where it is installed.",
    )
    p.add_argument(
        "--duration", type=positive_float, default=10.0, help="total seconds, both loops (10)"
    )
    p.add_argument("--rate", type=positive_float, default=1000.0, help="loop rate in Hz (1000)")
    p.add_argument(
        "--block", type=positive_float, default=DEFAULT_BLOCK_S, help="seconds per block (0.5)"
    )
    p.add_argument("--dbc", help="DBC of the plant (its sensor period; default: the bench's)")
    p.add_argument("--no-cyclictest", action="store_true", help="do not run cyclictest")
    p.add_argument("--json", type=Path, metavar="FILE", help="also write the figures as JSON")
    p.add_argument(
        "--fmu",
        type=Path,
        metavar="FILE.fmu",
        help="also measure the plant loop with this FMU as its plant (interleaved, same run)",
    )
    p.add_argument(
        "--fmu-map", type=Path, metavar="MAP.toml", help="the FMU's map (default: its own)"
    )
    add_rt_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from bench.analysis.latency import format_report, measure, run_cyclictest
    from bench.rig.session import DEFAULT_ROAD
    from bench.runtime.rt import GcFreeze, RtOptions, apply_rt, resolve

    if args.fmu_map is not None and args.fmu is None:
        from bench.contract.errors import ConfigError

        raise ConfigError("--fmu-map needs --fmu")
    rt = apply_rt(resolve(RtOptions.from_args(args), fixed_rate=True), name="bench latency")
    with GcFreeze(rt.plan.gc_freeze):
        result = measure(
            args.duration, args.rate, DEFAULT_ROAD, rt.spin_us, args.dbc, args.block,
            fmu=None if args.fmu is None else str(args.fmu),
            fmu_map=None if args.fmu_map is None else str(args.fmu_map),
        )  # fmt: skip
    result["rt"] = rt.describe()
    result["rt_warnings"] = rt.warnings
    if not args.no_cyclictest:
        result["cyclictest"] = run_cyclictest(
            result["floor"]["count"],
            max(1, round(1e6 / result["rate_hz"])),
            rt.priority or None,
            rt.cpus,
        )
    print(format_report(result))
    if args.json is not None:
        try:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(result, indent=2, allow_nan=True) + "\n")
        except OSError as exc:
            print(f"bench latency: error: cannot write {args.json}: {exc}", file=sys.stderr)
            return 2
    return 0
