"""Helpers of the README-claim tests (tests/e2e/test_readme_claims_*.py): a running `bench up`
on a test-private udp_multicast bus, and a decoded recording."""

from __future__ import annotations

import signal
import subprocess
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

from bench.contract import signals
from bench.contract.dbc import load_database
from bench.contract.e2e import E2EChecker, E2EState
from tests.e2e.conftest import start_bench, wait_until_up

DB = load_database()
ID = {m.name: m.frame_id for m in DB.db.messages}


RECOVERED_RUN = 100
"""Recovered: a run of this many consecutive healthy frames (200 ms at 2 ms) before the next
fault. Not "every frame": on a loaded host a node that stalls for over 20 ms catches up its
ticks back to back and may time out once on its own (counted, and recovered as well)."""


def recovered(frames: Iterable[Any], healthy: Callable[[dict[str, float]], bool]) -> bool:
    """True when ``frames`` (each with decoded ``values``) hold RECOVERED_RUN healthy ones in
    a row (tests/e2e/test_faults.py, test_full_car_faults.py)."""
    longest = streak = 0
    for f in frames:
        streak = streak + 1 if healthy(f.values) else 0
        longest = max(longest, streak)
    return longest >= RECOVERED_RUN


@contextmanager
def running_bench(args: list[str], bus_args: list[str], tmp: Path) -> Iterator[Path]:
    """`bench up ARGS` in the background until every node answers; stopped with SIGINT (exit
    0 required) when the block ends. Yields the path of its output."""
    out = tmp / "up.out"
    proc: subprocess.Popen[bytes] = start_bench(
        ["up", "--duration", "120", "--quiet", "--log-dir", str(tmp / "logs"), *args, *bus_args],
        out,
    )
    try:
        wait_until_up(bus_args)
        yield out
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 0, out.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@dataclass
class Frame:
    t: float
    msg: can.Message
    values: dict[str, float]


class Recording:
    """Every frame of a recording, decoded where it decodes (a corrupted frame may not)."""

    def __init__(self, path: Path) -> None:
        self.frames: dict[int, list[Frame]] = defaultdict(list)
        known = set(ID.values())
        for msg in can.LogReader(str(path)):
            values: dict[str, float] = {}
            if msg.arbitration_id in known and not msg.is_error_frame:
                try:
                    values = DB.db.decode_message(  # type: ignore[assignment]
                        msg.arbitration_id, msg.data, decode_choices=False
                    )
                except Exception:
                    values = {}
            self.frames[msg.arbitration_id].append(Frame(msg.timestamp, msg, values))

    def of(self, name: str, t0: float = -1e18, t1: float = 1e18) -> list[Frame]:
        return [f for f in self.frames[ID[name]] if t0 <= f.t < t1]

    def status(self, node: str, page: int, t0: float = -1e18, t1: float = 1e18) -> list[Frame]:
        """The status frames of `node` of one page in [t0, t1)."""
        name = signals.STATUS_MESSAGE_OF_NODE[node]
        return [f for f in self.of(name, t0, t1) if int(f.values.get("Page", -1)) == page]

    def e2e_states(self, name: str, t0: float = -1e18, t1: float = 1e18) -> list[E2EState]:
        """Per frame of `name` in [t0, t1): its receiver's E2E check (replayed over the
        recording from its start)."""
        check = E2EChecker(name, ID[name], DB.e2e_data_id(name), DB.message(name).length, 10**18)
        out = []
        for f in self.of(name):
            state = check.check(f.msg.data, 0)
            if t0 <= f.t < t1:
                out.append(state)
        return out
