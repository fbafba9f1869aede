"""`bench ui`: a local web dashboard of a running bench (attaches to its bus as `bench monitor`
does).

Serves http://127.0.0.1:8766/ (--port, 0 for any free port; --host for another address, only
when asked, since the page drives the bench). The page shows live strip charts of the key
signals over 10 s (min/max per pixel column, so no peak is lost), the nodes' health and the bus
load, and has controls for the strategy, the runtime parameters (with units and ranges; the
owning node's acknowledgement or refusal shown), fault injection (`bench fault`'s grammar) and
a recording to a file. The first line on stdout is the address. --timeout is the wait for each
node's answer (2 s). Ctrl-C or SIGTERM stops; --duration S stops after S seconds.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import ipaddress
import signal
import sys
from typing import TYPE_CHECKING

from bench.runtime.args import positive_float

if TYPE_CHECKING:
    from bench.rig.dashboard_bus import DashboardBus
    from bench.rig.dashboard_server import DashboardServer

RECEIVE_BUFFER_BYTES = 1024 * 1024
"""The dashboard's receive buffer: about a second of frames. Starved by a loaded host, the kernel
drops what arrives while it is full (gaps in the charts) rather than queueing seconds of the bus
in front of the answers to the page's requests (bench up's nodes and recorders keep 4 MB)."""
NO_FRAMES_NOTICE_S = 3.0
"""With no frame heard this long after start, one line says so (is a bench up on this bus?)."""


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port must be 0..65535, got {port}")
    return port


def register(sub: argparse._SubParsersAction) -> None:
    from bench.runtime.bus import add_bus_arguments

    p = sub.add_parser(
        "ui",
        help="local web dashboard: live charts, node health, strategy, parameters, faults",
        description="Serve a web dashboard of the bench running on the bus: live charts, node "
        "health and bus load, strategy, parameters, faults and recording. Listens on "
        "127.0.0.1 unless --host says otherwise.",
    )
    p.add_argument("--port", type=_port, default=8766, help="TCP port (8766; 0: any free port)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to serve on (127.0.0.1); another one makes the controls reachable from "
        "the network",
    )
    p.add_argument("--duration", type=positive_float, metavar="S", help="stop after S seconds")
    p.add_argument(
        "--timeout", type=positive_float, default=2.0, help="wait for each node's answer, s (2)"
    )
    p.add_argument("--dbc", help="DBC file (default: dbc/suspension.dbc or $BENCH_DBC)")
    add_bus_arguments(p)
    p.set_defaults(run=run)


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def run(args: argparse.Namespace) -> int:
    import importlib.util

    from bench.contract.errors import ConfigError

    if importlib.util.find_spec("aiohttp") is None:
        raise ConfigError(
            "bench ui needs aiohttp: pip install 'suspension-hil-bench[ui]' (or aiohttp>=3.9)"
        )
    from bench.contract.dbc import load_database
    from bench.rig.dashboard_bus import DashboardBus
    from bench.rig.dashboard_data import DashboardData
    from bench.rig.dashboard_server import DashboardServer
    from bench.runtime.bus import (
        bus_config_from_args,
        for_fd,
        limit_receive_buffer,
        open_bus,
        require_fd,
    )

    db = load_database(args.dbc)
    config = for_fd(bus_config_from_args(args), db.is_fd)
    bus = open_bus(config)
    try:
        if db.is_fd:
            require_fd(bus, config, db.path.name)
        limit_receive_buffer(bus, RECEIVE_BUFFER_BYTES)
        data = DashboardData(db)
        thread = DashboardBus(bus, db, data)
        server = DashboardServer(db, data, thread, config.name(), args.timeout)
        return asyncio.run(_serve(args, server, thread, config.describe()))
    finally:
        bus.shutdown()


async def _serve(
    args: argparse.Namespace, server: DashboardServer, thread: DashboardBus, bus: str
) -> int:
    from bench.rig.dashboard_server import bound_port, serve

    runner = await serve(server, args.host, args.port)
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(signum, stop.set)
    thread.start()
    try:
        port = bound_port(runner)
        host = f"[{args.host}]" if ":" in args.host else args.host
        print(f"ui: http://{host}:{port}/ on {bus}", flush=True)
        if not _is_loopback(args.host):
            print(
                f"ui: warning: serving on {args.host}: anyone who reaches this address can "
                "drive the bench",
                file=sys.stderr,
                flush=True,
            )
        start = loop.time()
        deadline = None if args.duration is None else start + args.duration
        notice_at: float | None = start + NO_FRAMES_NOTICE_S
        while not stop.is_set():
            now = loop.time()
            if deadline is not None and now >= deadline:
                break
            if notice_at is not None and now >= notice_at:
                notice_at = None
                if server.data.frames == 0:
                    print(
                        f"ui: no frames on {bus} in {NO_FRAMES_NOTICE_S:g} s: is a bench up "
                        "on this bus (same --interface/--channel/--bus-kwargs)?",
                        file=sys.stderr,
                        flush=True,
                    )
            wakes = [t for t in (deadline, notice_at) if t is not None]
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), min(wakes) - now if wakes else None)
    finally:
        await runner.cleanup()
        thread.stop()
    if server.data.bus_error:
        print(f"ui: {server.data.bus_error}", file=sys.stderr)
    return 0
