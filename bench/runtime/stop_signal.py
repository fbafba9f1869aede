"""The stop request of a node process, set by SIGINT or SIGTERM; and the stop handlers of a
supervising process (bench up: :func:`stop_on_signals`).

Installed first thing in `python -m rt_plant` (and the other nodes), before the heavy imports:
a supervisor that stops the bench while a node is still starting gets a graceful exit 0
instead of a KeyboardInterrupt in the middle of an import. This module imports nothing heavy.
"""

from __future__ import annotations

import signal
import threading

STOP = threading.Event()


def _request_stop(_signum: int, _frame: object) -> None:
    STOP.set()


def install() -> threading.Event:
    """Route SIGINT and SIGTERM to STOP (idempotent) and return it."""
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)
    return STOP


STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""What stops the rig gracefully. A background job of a non-interactive shell starts with
SIGINT ignored (and Python then installs no handler of its own), so bench up sets its
handlers explicitly: `bench up &` in a script still stops on kill -INT."""


def stop_on_signals() -> list[str]:
    """Install the stop handlers; the list gets the name of the signal that came first.

    The first signal raises KeyboardInterrupt in the watch loop; later ones are noted and
    otherwise ignored while the nodes are being stopped (stop_all escalates by itself)."""
    received: list[str] = []

    def _again(signum: int, _frame: object) -> None:
        received.append(signal.Signals(signum).name)

    def _stop(signum: int, _frame: object) -> None:
        received.append(signal.Signals(signum).name)
        for s in STOP_SIGNALS:
            signal.signal(s, _again)
        raise KeyboardInterrupt

    for s in STOP_SIGNALS:
        signal.signal(s, _stop)
    return received
