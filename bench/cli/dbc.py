"""`bench dbc`: the DBC's messages, rates and the bus load they make at a bitrate; CAN FD frames
(VFrameFormat *CAN_FD) counted as FD frames with their data phase at the data bitrate."""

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
        help="nominal (arbitration) bitrate in bit/s (default 500000)",
    )
    p.add_argument(
        "--data-bitrate",
        type=positive_int,
        help="CAN FD data-phase bitrate in bit/s (default: the DBC's "
        "BaudrateCANFD, else 2000000); only frames with a bit-rate switch use it",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    db = load_database(args.dbc)
    data_bps = int(args.data_bitrate or db.data_bitrate_bps)
    head = f"{db.path}  bitrate {args.bitrate} bit/s"
    if db.is_fd:
        head += f", CAN FD data phase {data_bps} bit/s"
    print(head + ("  (full car)" if db.vehicle == "full" else ""))
    frame_column = f" {'frame':<6}" if db.is_fd else ""  # only a DBC with FD frames has two kinds
    print(
        f"{'id':>6} {'message':<20}{frame_column} {'dlc':>3} {'cycle':>8} {'rate':>8} "
        f"{'bits':>9} {'load':>13}"
    )
    for ml in db.message_loads():
        nominal = ml.load(args.bitrate, data_bps, "none")
        worst = ml.load(args.bitrate, data_bps, "worst")
        kind = ("FD+BRS" if ml.brs else "FD") if ml.fd else "CAN"
        frame = f" {kind:<6}" if db.is_fd else ""
        print(
            f"0x{ml.frame_id:03X} {ml.name:<20}{frame} {ml.dlc:>3} "
            f"{ml.cycle_time_s * 1e3:>6.1f}ms {ml.rate_hz:>6.0f}Hz "
            f"{ml.bits_nominal:>4}/{ml.bits_worst:<4} {nominal:>6.1%}/{worst:<6.1%}"
            + ("  on demand" if ml.optional else "")
        )
    for m in db.db.messages:
        if not m.cycle_time and m.name not in signals.XCP_MESSAGES:
            print(f"0x{m.frame_id:03X} {m.name:<20} {m.length:>3}    event  (not in the load)")
    xcp = xcp_lines(db)
    for line in xcp:
        print(line)
    nominal = db.bus_load(args.bitrate, stuffing="none", data_bitrate_bps=data_bps)
    worst = db.bus_load(args.bitrate, stuffing="worst", data_bitrate_bps=data_bps)
    print(
        f"bus load, default profile: {nominal:.1%} nominal, "
        f"{worst:.1%} worst case with bit stuffing"
    )
    with_optional = db.bus_load(
        args.bitrate, stuffing="worst", include_optional=True, data_bitrate_bps=data_bps
    )
    line = f"bus load with the on-demand messages too: {with_optional:.1%} worst case"
    if xcp:  # a DBC without XCP frames has no XCP to add
        line += "; XCP comes on top as its master configures it (a DAQ list's frames per event)"
    print(line)
    return 0
