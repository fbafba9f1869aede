"""`bench get PARAM...`: read runtime parameters from the running nodes (BENCH_CTRL GET_PARAM,
answered in status page 4); one line each with the value, its unit and the owning node, e.g.
``minimax.lead_s = 0.01 s (CTRL)``."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    from bench.rig.client import add_client_arguments

    p = sub.add_parser("get", help="read runtime parameters of the running bench")
    p.add_argument("names", nargs="+", metavar="PARAM", help="parameter names (DBC ParamId)")
    add_client_arguments(p, "answer wait")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from bench.contract.dbc import load_database
    from bench.contract.errors import ConfigError
    from bench.contract.params import param_spec
    from bench.rig.client import BenchClient
    from bench.runtime.bus import bus_config_from_args, open_bus

    db = load_database(args.dbc)
    unknown = [n for n in args.names if n not in db.param_ids]
    if unknown:
        raise ConfigError(
            f"unknown parameter {unknown[0]!r}; choose from {', '.join(db.param_ids)}"
        )
    bus = open_bus(bus_config_from_args(args))
    try:
        client = BenchClient(bus, db)
        for name in args.names:
            spec = param_spec(name)
            value = client.get_param(name, args.timeout)
            unit = f" {spec.unit}" if spec.unit else ""
            shown = "not in the running model" if value != value else f"{value:.7g}{unit}"
            print(f"{name} = {shown} ({spec.owner})")
    finally:
        bus.shutdown()
    return 0
