"""Reading recordings: any log format python-can reads (.asc .blf .csv .log .trc .mf4 .db, also
gzipped), with one-line errors. Every reader of the bench (reports, bus load, replay) comes
through here, so a missing, unreadable or corrupt file is one ConfigError naming the file and
the reason, never a traceback from inside python-can's readers (which raise many types:
BLFParseError, struct.error, UnicodeDecodeError, zlib.error, ...)."""

from __future__ import annotations

from collections.abc import Generator
from pathlib import Path

import can

from bench.contract.errors import ConfigError
from bench.runtime import deferred_mf4


def _reason(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def iter_log(path: str | Path) -> Generator[can.Message, None, None]:
    """The frames of a log in file order; ConfigError (one line) when the file is missing, is
    not a log python-can reads, or breaks off in the middle (it says after how many frames)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{p}: no such log file")
    count = 0
    deferred_mf4.enable_for(p)
    try:
        reader = can.LogReader(str(p))
    except Exception as exc:  # python-can's readers raise any type for a bad header
        raise ConfigError(f"{p}: cannot read as a CAN log: {_reason(exc)}") from None
    try:
        with reader:
            for msg in reader:
                count += 1
                yield msg
    except ConfigError:
        raise
    except Exception as exc:  # a corrupt object in the middle of the file
        where = f"after {count} frame{'s' if count != 1 else ''}" if count else "at the start"
        raise ConfigError(f"{p}: corrupt CAN log {where}: {_reason(exc)}") from None


def read_log(path: str | Path) -> list[can.Message]:
    """Every frame of a log (see iter_log for the errors)."""
    return list(iter_log(path))
