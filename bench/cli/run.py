"""`bench run SCENARIO`: run a scenario file in SIL (default) or on the live bench (--live),
print a verdict per criterion, write the report. Exit 0 when every criterion passes, 1 when
one fails (named on stdout and stderr), 2 for a malformed scenario (one line naming its line).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    from bench.runtime.bus import add_bus_arguments

    p = sub.add_parser(
        "run",
        help="run a scenario file (SIL or --live) and judge its pass/fail criteria",
        description="Run a scenario (TOML: road, duration, strategy schedule, parameter "
        "changes, faults, criteria; see scenarios/) through the SIL, or with --live on the "
        "rig (`bench up --record --publish-truth`, schedule driven over the bus). Prints a "
        "verdict per criterion and writes the report; exit 0 all pass, 1 a criterion failed.",
    )
    p.add_argument("scenario", type=Path, metavar="SCENARIO", help="scenario .toml file")
    p.add_argument("--live", action="store_true", help="run on the live bench instead of SIL")
    p.add_argument(
        "--out", type=Path, help="output folder (default scenario-results/<scenario name>)"
    )
    p.add_argument("--no-plots", action="store_true", help="write no PNG plots")
    p.add_argument(
        "--startup-timeout", type=float, default=60.0, help="live: bench up start wait, s (60)"
    )
    p.add_argument(
        "--node-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="live: extra argument for every node process, as with bench up, e.g. "
        "--node-arg=--rt-priority=10 on a loaded machine",
    )
    add_bus_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from bench.analysis.report import format_segments
    from bench.contract.errors import ConfigError
    from bench.runtime.bus import bus_config_from_args
    from bench.scenario.format import load_scenario
    from bench.scenario.judge import format_verdicts
    from bench.scenario.runner import default_out_dir, mode_name, run_scenario, scenario_warnings

    if args.node_arg and not args.live:
        raise ConfigError("--node-arg is for the live bench: add --live")
    scenario = load_scenario(args.scenario)
    for warning in scenario_warnings(scenario):
        print(f"bench run: warning: {warning}", file=sys.stderr)
    out: Path = args.out or default_out_dir(scenario)
    mode = mode_name(args.live)
    print(f"scenario {scenario.name} ({scenario.path}): {scenario.duration_s:g} s on {mode}")
    result = run_scenario(
        scenario, out, live=bus_config_from_args(args) if args.live else None,
        startup_timeout_s=args.startup_timeout, plots=not args.no_plots, log=sys.stderr,
        node_args=tuple(args.node_arg),
    )  # fmt: skip
    print(f"metrics from {result.run.source}")
    print(format_segments(result.report.segments))
    wholes = [w for w in result.wholes if w is not None]
    if wholes:
        print("\n".join(format_segments(wholes).splitlines()[3:]))
    print(format_verdicts(result.verdicts))
    print(f"report: {result.report.summary_path}")
    failed = result.failed
    if failed:
        names = ", ".join(repr(v.criterion.name) for v in failed)
        print(f"bench run: FAILED {len(failed)} of {len(result.verdicts)} criteria: {names}",
              file=sys.stderr)  # fmt: skip
        return 1
    print(f"bench run: all {len(result.verdicts)} criteria passed")
    return 0
