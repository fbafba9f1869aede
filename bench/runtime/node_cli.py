"""The command line every node process shares (`python -m rt_plant`, `-m ecu_sim`,
`-m controller`): python-can's bus options, the DBC, lockstep, duration, real-time options.
BenchErrors become one line on stderr and exit code 2; SIGINT and SIGTERM stop the node
gracefully (exit 0).

The real-time options (bench/rt.py: --rt, --rt-priority, --cpu, --mlock, --gc-freeze, --spin-us)
are applied before the bus is opened and the node is built, so memory locking and the scheduling
class cover the whole process; ``args.spin_us`` holds the resolved spin window (us) when the
node is built, and the GC is frozen around the node's loop only."""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import can

from bench.contract import signals
from bench.contract.dbc import VEHICLES, BenchDatabase, load_database
from bench.contract.errors import BenchError, BusError, ConfigError
from bench.contract.protocol import NODE_OF_OPTION
from bench.runtime import stop_signal
from bench.runtime.args import OneLineArgumentParser, positive_float
from bench.runtime.bus import (
    BusConfig,
    add_bus_arguments,
    bus_config_from_args,
    for_fd,
    open_bus,
    require_fd,
)
from bench.runtime.presence import heard_heartbeats, listen_window_s
from bench.runtime.receive import Receiver
from bench.runtime.rt import GcFreeze, RtOptions, add_rt_arguments, apply_rt, resolve

LOG = logging.getLogger(__name__)


class RunnableNode(Protocol):
    def run(self, stop: threading.Event, duration_s: float | None) -> None: ...

    def summary(self) -> str: ...

    def totals(self) -> dict[str, object]: ...

    def close(self) -> None: ...


def node_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """Parser with the options every node takes; the node adds its own."""
    parser = OneLineArgumentParser(prog=prog, description=description)
    parser.add_argument("--dbc", help="DBC file (default: dbc/suspension.dbc or $BENCH_DBC)")
    parser.add_argument(
        "--vehicle",
        choices=VEHICLES,
        help="the vehicle the DBC must describe (default: the DBC's BenchVehicle); full "
        "without --dbc: dbc/full_car_fd.dbc",
    )
    parser.add_argument(
        "--lockstep",
        action="store_true",
        help="advance only when the answer to the previous sample arrived (deterministic)",
    )
    parser.add_argument(
        "--duration", type=positive_float, help="stop after this many seconds (default: run)"
    )
    parser.add_argument(
        "--overrun",
        choices=("skip", "catch_up"),
        default="catch_up",
        help="after a late tick: catch up the missed steps back to back, keeping simulated "
        "time on wall time (default), or skip them (time stretches); overruns are counted",
    )
    parser.add_argument(
        "--allow-real-bus",
        action="store_true",
        help="let a plant or ECU emulator transmit on a non-virtual interface",
    )
    parser.add_argument(
        "--exit-report",
        metavar="FILE",
        help="write every counter in full to this JSON file at exit (bench up reads it)",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="start even when this node's heartbeat is already heard on the bus",
    )
    parser.add_argument("--debug", action="store_true", help="debug logs and tracebacks")
    add_rt_arguments(parser)
    add_bus_arguments(parser)
    return parser


STALE_FLUSH_MAX_FRAMES = 1_000_000
STALE_FLUSH_MAX_S = 5.0


def discard_pending(bus: can.BusABC) -> int:
    """Drop every frame already waiting on ``bus``; return how many.

    The bus is opened before the node is built, and building can take a while (the plant
    discretizes its model for every damper current): the frames the other nodes sent meanwhile
    would otherwise all be handled in the first tick, a stall counted as overruns, and an old
    DAMPER_STATE would be paired with a sample not yet sent. Bounded in frames and time.
    """
    import time

    end = time.monotonic() + STALE_FLUSH_MAX_S
    count = 0
    receiver = Receiver(bus, "start-up")
    while count < STALE_FLUSH_MAX_FRAMES and receiver.recv(0.0) is not None:
        count += 1
        if count % 1024 == 0 and time.monotonic() > end:
            break
    return count


def _refuse_a_twin(bus: can.BusABC, db: BenchDatabase, prog: str, config: BusConfig) -> None:
    """BusError when another instance of this node is heard on the bus (its heartbeat)."""
    name = NODE_OF_OPTION[prog]
    window_s = listen_window_s(db)
    heard = heard_heartbeats(bus, db, [name], window_s)
    if heard:
        status_id = db.message(signals.STATUS_MESSAGE_OF_NODE[name]).frame_id
        raise BusError(
            f"another {name} is running on {config.describe()}: its heartbeat 0x{status_id:03X} "
            f"was heard {heard[name]} times in {window_s:.2f} s; stop it, use another channel, "
            "or pass --force"
        )


def _write_exit_report(path: Path, node: RunnableNode) -> None:
    """The node's totals as JSON (atomically, so a reader never sees half a file)."""
    tmp = path.with_suffix(path.suffix + ".tmp")
    try:
        tmp.write_text(json.dumps(node.totals(), indent=1))
        os.replace(tmp, path)
    except OSError as exc:
        LOG.warning("cannot write the exit report %s: %s", path, exc.strerror or exc)


def run_node(
    parser: argparse.ArgumentParser,
    argv: Sequence[str] | None,
    build: Callable[[argparse.Namespace, BenchDatabase, can.BusABC], RunnableNode],
    emulator: bool,
    fixed_rate: bool | None = None,
) -> int:
    """Parse, apply the real-time options, open the bus, build the node and run it until
    stopped. Returns the exit code.

    ``fixed_rate``: the node sleeps to deadlines, so ``--rt auto`` may give it a spin window
    (default: ``emulator``, i.e. the plant and the ECU; the controller is event-driven).
    """
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.debug else logging.INFO,
        format=f"{parser.prog}: %(message)s",
    )
    stop = stop_signal.install()  # already installed by the node's __main__, if run so
    bus: can.BusABC | None = None
    node: RunnableNode | None = None
    try:
        db = load_database(args.dbc, vehicle=args.vehicle)
        config: BusConfig = for_fd(bus_config_from_args(args), db.is_fd)
        if emulator and not config.is_virtual and not args.allow_real_bus:
            raise ConfigError(
                f"{parser.prog} emulates a node and refuses to transmit on {config.describe()}; "
                "pass --allow-real-bus if this is really wanted"
            )
        rt = apply_rt(
            resolve(RtOptions.from_args(args), emulator if fixed_rate is None else fixed_rate),
            name=parser.prog,
        )
        args.spin_us = rt.spin_us
        bus = open_bus(config)
        if db.is_fd:
            require_fd(bus, config, db.path.name)
        if not args.force:
            _refuse_a_twin(bus, db, parser.prog, config)
        node = build(args, db, bus)
        LOG.debug("on %s; real time: %s", config.describe(), rt.describe())
        stale = discard_pending(bus)
        if stale:
            LOG.debug("discarded %d frames received before the loop started", stale)
        with GcFreeze(rt.plan.gc_freeze) as frozen:
            node.run(stop, args.duration)
        print(node.summary(), file=sys.stderr)
        if args.exit_report:
            _write_exit_report(Path(args.exit_report), node)
        print(
            f"{parser.prog}: real time: {rt.describe()}"
            + (f"; {frozen.collected_at_exit} objects left to the GC" if frozen.enabled else ""),
            file=sys.stderr,
        )
        return 0
    except BenchError as exc:
        if args.debug:
            raise
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.close()
        if bus is not None:
            bus.shutdown()
