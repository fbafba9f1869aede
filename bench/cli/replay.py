"""`bench replay FILE`: play a recording onto a bus with its original timing (bench.rig.replay).

--speed scales time (2: twice as fast), --loop plays the file again until Ctrl-C or --duration,
--message / --node keep only those frames (names from the DBC, as `bench monitor`). Like the
emulated nodes, it refuses a bus that is not virtual (vcan*, virtual, udp_multicast) unless
--allow-real-bus is given: frames of a recorded bench on a vehicle bus are someone's commands.
At the end one line counts the frames sent, filtered and skipped (error frames cannot be sent)
and how late they left against their recorded times (p50, p99, max). The real-time options of
the nodes apply (`--rt-priority 10`: SCHED_FIFO, where permitted, keeps the timing on a busy
host).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.runtime.args import bounded, positive_float


def register(sub: argparse._SubParsersAction) -> None:
    from bench.runtime.bus import add_bus_arguments
    from bench.runtime.rt import add_rt_arguments

    p = sub.add_parser(
        "replay",
        help="play a recording onto the bus with its original timing",
        description="Send the frames of FILE (.log .asc .blf .trc .csv .mf4 ...) at their "
        "recorded times. Refuses a non-virtual bus without --allow-real-bus.",
    )
    p.add_argument("file", type=Path, metavar="FILE", help="recording to play")
    p.add_argument("--dbc", help="DBC file for --message/--node (default: dbc/suspension.dbc)")
    p.add_argument(
        "--speed", type=bounded(0.0, 1000.0, "x", low_open=True), default=1.0,
        help="time scale: 2 plays twice as fast (1)",
    )  # fmt: skip
    p.add_argument("--loop", action="store_true", help="play again and again (Ctrl-C stops)")
    p.add_argument("--duration", type=positive_float, metavar="S", help="stop after S seconds")
    p.add_argument("-m", "--message", action="append", metavar="NAME", help="only this message")
    p.add_argument("--node", action="append", metavar="NODE", help="only frames sent by NODE")
    p.add_argument(
        "--allow-real-bus", action="store_true", help="play onto a bus that is not virtual"
    )
    add_bus_arguments(p)
    add_rt_arguments(p, spin=False)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from bench.contract.dbc import load_database
    from bench.contract.errors import ConfigError
    from bench.rig.listen import stop_on_signals
    from bench.rig.monitor import resolve_messages, resolve_nodes
    from bench.rig.replay import replay, selected_ids
    from bench.runtime.bus import bus_config_from_args, open_bus
    from bench.runtime.logs import iter_log
    from bench.runtime.rt import RtOptions, apply_rt, resolve

    db = load_database(args.dbc)
    ids = selected_ids(db, resolve_messages(db, args.message), resolve_nodes(db, args.node))
    config = bus_config_from_args(args)
    if not config.is_virtual and not args.allow_real_bus:
        raise ConfigError(
            f"bench replay refuses to play onto {config.describe()}, which is not a virtual "
            "bus; pass --allow-real-bus if this is really wanted"
        )
    next(iter_log(args.file), None)  # a missing or unreadable file: one line before the bus
    bus = open_bus(config)
    rt = apply_rt(resolve(RtOptions.from_args(args), fixed_rate=True), name="replay")
    for warning in rt.warnings:
        print(warning, file=sys.stderr)
    print(f"replay: {args.file} -> {config.describe()} at {args.speed:g}x", file=sys.stderr)
    print(f"replay: real time: {rt.describe()}", file=sys.stderr)
    try:
        with stop_on_signals() as stop:
            counts = replay(
                bus, args.file, speed=args.speed, loop=args.loop, ids=ids,
                duration_s=args.duration, stop=lambda: bool(stop),
            )  # fmt: skip
    finally:
        bus.shutdown()
    print(
        f"replay: {counts.sent} frames sent in {counts.passes} pass"
        f"{'es' if counts.passes != 1 else ''}, {counts.filtered} filtered out, "
        f"{counts.skipped_error} error frames skipped",
        file=sys.stderr,
    )
    print(
        f"replay: late against the recorded times: p50 {counts.late_ms(50):.3f} ms, "
        f"p99 {counts.late_ms(99):.3f} ms, max {counts.late_ms(100):.3f} ms",
        file=sys.stderr,
    )
    return 0
