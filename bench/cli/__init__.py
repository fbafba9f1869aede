"""`bench`: the command line of the suspension HIL bench.

One module per subcommand in bench/cli, listed in COMMANDS (cantools' style). Every
BenchError becomes one line on stderr and exit code 2; --debug shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence

from bench.contract.errors import BenchError
from bench.runtime import deferred_mf4
from bench.runtime.args import OneLineArgumentParser

COMMANDS = (
    "up",
    "set",
    "get",
    "sil",
    "dbc",
    "monitor",
    "record",
    "latency",
    "busload",
    "report",
    "run",
    "sweep",
    "params",
    "fault",
    "fmu",
    "a2l",
    "status",
    "replay",
    "ui",
)
"""Subcommand modules in bench/cli, each with register(subparsers) and run(args) -> int."""


def chosen_command(argv: Sequence[str]) -> str | None:
    """The subcommand that argv names: its first argument other than --debug (the only
    top-level option besides -h), when that is one of COMMANDS; else None."""
    for arg in argv:
        if arg != "--debug":
            return arg if arg in COMMANDS else None
    return None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser with every registered subcommand, or with ``only`` that one: a run of one
    subcommand then loads neither the other subcommands' modules nor what their register()
    imports (`bench status`'s parser alone took 0.14-0.19 s here, the full one 0.39-0.54 s, on
    a loaded host). Help, usage errors and an unknown subcommand get the full parser, so they
    list every subcommand."""
    parser = OneLineArgumentParser(
        prog="bench",
        description="Hardware-in-the-loop bench for semi-active suspension control over CAN.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks and debug logs")
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", parser_class=OneLineArgumentParser
    )
    sub.required = True
    for name in (only,) if only is not None else COMMANDS:
        module = importlib.import_module(f"bench.cli.{name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `bench` console script."""
    deferred_mf4.install()  # before the subcommands import python-can (see its docstring)
    arguments = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(chosen_command(arguments)).parse_args(arguments)
    logging.basicConfig(
        level=logging.DEBUG if args.debug else logging.INFO,
        format="%(name)s: %(message)s",
    )
    try:
        return int(args.run(args))
    except BenchError as exc:
        if args.debug:
            raise
        print(f"bench {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader went away (`bench sil | head -1`): end quietly, as cat does. Point stdout
        # at /dev/null so that Python's flush at exit does not raise again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
