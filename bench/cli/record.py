"""`bench record -o FILE`: record the bus to a log file in any format python-can writes.

The format follows the file extension (bench.rig.recorder: .asc .blf .csv .db .log .trc .txt,
.mf4 with asammdf, optionally .gz-compressed). It stops after --count frames, after --duration
seconds, or on Ctrl-C / SIGTERM, and always closes the file properly (a BLF or MF4 file is only
complete after that). At the end it prints the number of frames written.

Decoding a .log recording with cantools: python-can writes candump's -L format,
``(1700000000.000123) vcan0 120#0C03D204F6FF R``, which `cantools decode` reads as is::

    python -m cantools decode dbc/suspension.dbc < run.log

(add --single-line for one line per frame). Frames the DBC does not know are printed raw and
error frames are skipped by cantools. The file is flushed at least every 0.5 s, so a SIGKILL
loses at most that much; a full disk or an unwritable file is one line, exit 2
(`bench record: error: run.log: writing failed: No space left on device`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench.runtime.args import positive_float, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    from bench.runtime.bus import add_bus_arguments

    p = sub.add_parser(
        "record",
        help="record the bus to a log file (.blf .asc .log .csv .trc .mf4 ...)",
        description="Record every frame on the bus to FILE; the format follows its extension "
        "(python-can's writers: .asc .blf .csv .db .log .trc .txt, .mf4 with asammdf, "
        "optionally .gz-compressed). Stops after --count frames, --duration seconds, or on "
        "Ctrl-C/SIGTERM, and closes the file properly. A .log file is candump -L format: "
        "`python -m cantools decode dbc/suspension.dbc < FILE.log` decodes it.",
    )
    p.add_argument("-o", "--output", type=Path, required=True, metavar="FILE", help="log file")
    p.add_argument("--count", type=positive_int, metavar="N", help="stop after N frames")
    p.add_argument("--duration", type=positive_float, metavar="S", help="stop after S seconds")
    add_bus_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from bench.contract.errors import BenchError, BusError
    from bench.rig.recorder import (
        CANNOT_STORE_ERROR_REMOTE,
        RecordingError,
        RecordSink,
        check_output_path,
        record,
    )
    from bench.runtime.bus import bus_config_from_args, for_fd, open_bus

    path: Path = args.output
    fmt = check_output_path(path)
    # A SocketCAN socket opened for FD frames takes classic ones too: record them all (the
    # full car's FD profile included).
    config = for_fd(bus_config_from_args(args), True)
    existed = path.exists()
    sink = RecordSink(path)

    try:
        bus = open_bus(config)
    except BusError:
        sink.close()
        if not existed:
            path.unlink(missing_ok=True)
        raise
    print(f"record: {config.describe()} -> {path} ({fmt})", file=sys.stderr, flush=True)
    try:
        written, skipped, reason = record(
            bus,
            sink,
            args.count,
            args.duration,
            config.describe(),
            skip_error_remote=fmt in CANNOT_STORE_ERROR_REMOTE,
        )
    except BenchError:
        raise  # a BusError is an OSError too, but not a writing failure
    except OSError as exc:
        raise RecordingError(f"{path}: writing failed: {exc.strerror or exc}") from exc
    finally:
        bus.shutdown()
        sink.close()
    note = f"; {skipped} error/remote frames skipped, {fmt} cannot store them" if skipped else ""
    print(f"record: {written} frames written to {path} ({reason}{note})", file=sys.stderr)
    return 0
