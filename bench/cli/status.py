"""`bench status`: whether a bench runs on the bus and in which state its nodes are, from their
heartbeats (bench.rig.probe): about one heartbeat period when one runs, "no bench" within 0.3 s
otherwise. Exit code 0 when a bench (or any of its nodes) was heard, 1 when none was."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    from bench.runtime.bus import add_bus_arguments

    p = sub.add_parser(
        "status",
        help="is a bench running on the bus, and its nodes' states",
        description="Listen for the heartbeats of the nodes and of bench up for at most "
        "0.25 s; print whether a bench runs and each node's state. Exit 0 when one runs, "
        "1 when no heartbeat was heard.",
    )
    p.add_argument("--dbc", help="DBC file (default: dbc/suspension.dbc or $BENCH_DBC)")
    add_bus_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from bench.contract.dbc import load_database
    from bench.rig.probe import probe_bench
    from bench.runtime.bus import bus_config_from_args, open_bus

    db = load_database(args.dbc)
    config = bus_config_from_args(args)
    bus = open_bus(config)
    try:
        status = probe_bench(bus, db)
    finally:
        bus.shutdown()
    print("\n".join(status.lines(config.name())))
    return 0 if status.running else 1
