"""`bench monitor`: a candump-style live view of the bus, decoded with the DBC.

One line per frame: timestamp (seconds since the first frame, or --absolute Unix time), the
id in hex, message name, sender node and the signals as Name=value[unit] (value-table entries
by name); --raw adds "[dlc] data bytes". Frames the DBC does not know are shown raw after
"?? unknown"; frames that fail to decode (wrong length, multiplexer value without a page) are
shown raw after "!! undecodable: reason"; error frames show as ERRORFRAME and remote frames as
REMOTE [dlc]. Nothing the bus delivers ends in a traceback.

--message and --node select what is shown (both given: both must match); with a filter,
unknown ids and error frames are hidden, but still counted. --count stops after N frames shown,
--duration after S seconds, Ctrl-C or SIGTERM at once (exit 0). At the end one line on stderr
counts frames received and shown, undecodable frames (among the shown), unknown ids and error
frames.

Per frame the work is a dict look-up by id (cached), one cantools decode and a string join;
lines are written in batches and flushed at least every FLUSH_INTERVAL_S, so the view keeps up
with a full bus (several thousand frames/s) even on a terminal.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.runtime.args import positive_float, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    from bench.runtime.bus import add_bus_arguments

    p = sub.add_parser(
        "monitor",
        help="live candump-style view of the bus, decoded with the DBC",
        description="Print every frame on the bus decoded with the DBC: time, id, message, "
        "sender, Name=value[unit]. Unknown and undecodable frames are shown raw and counted. "
        "Ctrl-C stops and prints a count summary on stderr.",
    )
    p.add_argument("--dbc", help="DBC file (default: dbc/suspension.dbc or $BENCH_DBC)")
    p.add_argument(
        "-m",
        "--message",
        action="append",
        metavar="NAME",
        help="show only this message (repeatable, or a comma-separated list)",
    )
    p.add_argument(
        "--node",
        action="append",
        metavar="NODE",
        help="show only frames sent by this node: PLANT, ECU, CTRL or BENCH (repeatable)",
    )
    p.add_argument("--count", type=positive_int, metavar="N", help="stop after N frames shown")
    p.add_argument("--duration", type=positive_float, metavar="S", help="stop after S seconds")
    p.add_argument(
        "--absolute", action="store_true", help="Unix timestamps instead of seconds since start"
    )
    p.add_argument("--raw", action="store_true", help="show the data bytes of every frame too")
    p.add_argument(
        "--table",
        action="store_true",
        help="one row per message instead of a line per frame: count, rate, period jitter and "
        "the last decoded values, redrawn in place on a terminal (every 5 s when piped)",
    )
    p.add_argument(
        "--every",
        type=positive_float,
        metavar="S",
        help="--table: redraw period (0.5 s; 5 s piped)",
    )
    add_bus_arguments(p)
    p.set_defaults(run=run)


def _shown_path(path: Path) -> str:
    """The path relative to the working folder when it lies below it, else as it is."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def run(args: argparse.Namespace) -> int:
    from bench.contract.dbc import load_database
    from bench.contract.errors import ConfigError
    from bench.rig.monitor import FrameFormatter, monitor, resolve_messages, resolve_nodes
    from bench.rig.monitor_table import MessageTable, monitor_table
    from bench.runtime.bus import bus_config_from_args, for_fd, open_bus, require_fd

    if args.table and (args.count is not None or args.absolute):
        raise ConfigError("--count and --absolute are for the line view, not --table")
    if args.every is not None and not args.table:
        raise ConfigError("--every is for --table")
    db = load_database(args.dbc)
    formatter = FrameFormatter(
        db,
        messages=resolve_messages(db, args.message),
        nodes=resolve_nodes(db, args.node),
        absolute=args.absolute,
        raw=args.raw,
    )
    config = for_fd(bus_config_from_args(args), db.is_fd)
    bus = open_bus(config)
    try:
        if db.is_fd:
            require_fd(bus, config, db.path.name)
    except BaseException:
        bus.shutdown()
        raise
    # Two lines: bus and DBC path together passed 100 columns.
    print(f"monitor: {config.describe()}\nmonitor: DBC {_shown_path(db.path)}", file=sys.stderr,
          flush=True)  # fmt: skip
    if args.table:
        table = MessageTable(formatter)
        try:
            reason = monitor_table(
                bus, table, sys.stdout, tty=sys.stdout.isatty(), every_s=args.every,
                duration_s=args.duration, bus_name=config.describe(),
            )  # fmt: skip
        finally:
            bus.shutdown()
        print(f"monitor: {table.received} frames received ({reason})", file=sys.stderr)
        return 0
    try:
        reason = monitor(
            bus,
            formatter,
            sys.stdout,
            count=args.count,
            duration_s=args.duration,
            bus_name=config.describe(),
        )
    finally:
        bus.shutdown()
    summary = formatter.counts.summary()
    print(f"{summary} ({reason})" if reason else summary, file=sys.stderr)
    return 0
