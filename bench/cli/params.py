"""`bench params list | save FILE | load FILE`: the runtime parameters with owner, unit, range
and default (and their current values when a bench runs), and the running nodes' strategy and
parameters to a TOML file and back, over the bus (bench.rig.params, format there).

Loading sends SET_STRATEGY / SET_PARAM only for what differs from the running bench (``--all``:
everything), so each change is a BENCH_CTRL frame on the bus: a recording (`bench up --record`,
`bench record`) has it, and `bench report` lists it; what is already in place is said so.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    from bench.rig.client import add_client_arguments

    p = sub.add_parser(
        "params",
        help="list the runtime parameters; save the running ones to a file, or load them back",
        description="bench params list [--offline] | bench params save FILE | "
        "bench params load FILE [--all]",
    )
    p.add_argument("action", choices=("list", "save", "load"), help="list, save or load")
    p.add_argument("file", type=Path, nargs="?", metavar="FILE", help="parameter file (TOML)")
    p.add_argument("--all", action="store_true", help="load: set every value, changed or not")
    p.add_argument("--offline", action="store_true", help="list: do not look for a running bench")
    add_client_arguments(p, "answer wait")
    p.set_defaults(run=run)


def _list(args: argparse.Namespace) -> int:
    from bench.contract.dbc import load_database
    from bench.rig.client import BenchClient
    from bench.rig.params import current_values, params_table
    from bench.rig.probe import probe_bench
    from bench.runtime.bus import bus_config_from_args, open_bus

    if args.offline:
        print("\n".join(params_table(None)))
        return 0
    db = load_database(args.dbc)
    config = bus_config_from_args(args)
    bus = open_bus(config)
    try:
        running = set(probe_bench(bus, db).nodes) - {"BENCH"}
        current = current_values(BenchClient(bus, db), running, args.timeout) if running else None
    finally:
        bus.shutdown()
    print("\n".join(params_table(current)))
    if current is None:
        print(f"(no bench on {config.name()}: no current values)")
    return 0


def run(args: argparse.Namespace) -> int:
    from bench.contract.dbc import load_database
    from bench.contract.errors import ConfigError
    from bench.rig.client import BenchClient
    from bench.rig.params import ParamsFile, load_params, read_params_file, save_params
    from bench.runtime.bus import bus_config_from_args, open_bus

    if args.action == "list":
        if args.file is not None:
            raise ConfigError(f"params list takes no FILE (got {args.file})")
        return _list(args)
    if args.file is None:
        raise ConfigError(f"params {args.action} needs a FILE")
    db = load_database(args.dbc)
    config = bus_config_from_args(args)
    wanted = ParamsFile(None, {})
    if args.action == "load":
        wanted = read_params_file(args.file, list(db.param_ids), list(db.strategy_ids))
    bus = open_bus(config)
    try:
        client = BenchClient(bus, db)
        if args.action == "save":
            saved = save_params(client, args.file, config.describe(), args.timeout)
            print(f"saved the strategy and {saved} parameters to {args.file}")
            return 0
        changed = in_place = 0
        strategy = ""
        for item in load_params(client, wanted, args.timeout, every=args.all):
            shown = item.value if isinstance(item.value, str) else f"{item.value:g}"
            if item.name == "strategy":
                strategy = f"; strategy {shown} {'set' if item.changed else 'already in place'}"
            elif item.changed:
                changed += 1
            else:
                in_place += 1
            if item.changed:
                print(f"{item.owner} acknowledged {item.name}={shown}")
        print(
            f"loaded {args.file}: {changed} of {len(wanted.values)} parameters set, "
            f"{in_place} already in place{strategy}"
        )
    finally:
        bus.shutdown()
    return 0
