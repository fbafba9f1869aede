"""`bench dbc`: the DBC's messages, rates and the bus load they make at a bitrate."""

from __future__ import annotations

import argparse

from bench.analysis.busload import xcp_lines
from bench.contract import signals
from bench.contract.dbc import load_database
from bench.runtime.args import positive_int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dbc", help="print each message's rate and the bus load from the DBC")
    p.add_argument("--dbc", help="DBC file (default: dbc/suspension.dbc or $BENCH_DBC)")
    p.add_argument(
        "--bitrate",
        type=positive_int,
        default=500_000,
        help="nominal bitrate in bit/s (default 500000)",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    db = load_database(args.dbc)
    print(f"{db.path}  bitrate {args.bitrate} bit/s")
    print(f"{'id':>6} {'message':<20} {'dlc':>3} {'cycle':>8} {'rate':>8} {'bits':>9} {'load':>13}")
    for ml in db.message_loads():
        nominal = ml.bits_nominal * ml.rate_hz / args.bitrate
        worst = ml.bits_worst * ml.rate_hz / args.bitrate
        print(
            f"0x{ml.frame_id:03X} {ml.name:<20} {ml.dlc:>3} {ml.cycle_time_s * 1e3:>6.1f}ms"
            f" {ml.rate_hz:>6.0f}Hz {ml.bits_nominal:>4}/{ml.bits_worst:<4}"
            f" {nominal:>6.1%}/{worst:<6.1%}" + ("  on demand" if ml.optional else "")
        )
    for m in db.db.messages:
        if not m.cycle_time and m.name not in signals.XCP_MESSAGES:
            print(f"0x{m.frame_id:03X} {m.name:<20} {m.length:>3}    event  (not in the load)")
    for line in xcp_lines(db):
        print(line)
    print(
        f"bus load, default profile: {db.bus_load(args.bitrate, stuffing='none'):.1%} nominal, "
        f"{db.bus_load(args.bitrate, stuffing='worst'):.1%} worst case with bit stuffing"
    )
    with_optional = db.bus_load(args.bitrate, stuffing="worst", include_optional=True)
    print(
        f"bus load with the on-demand messages too: {with_optional:.1%} worst case; XCP comes "
        "on top as its master configures it (a DAQ list's frames per event)"
    )
    return 0
