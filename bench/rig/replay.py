"""Playing a recording back onto a bus with its original timing (`bench replay`).

The frames of any log python-can reads (bench.runtime.logs) are sent at their recorded time
relative to the first frame, measured from the moment the first frame is handed over (gaps over
SKIP_S are cut to SKIP_S); --speed scales the recorded times (2: twice as fast), --loop plays
the file again and again. (python-can's MessageSync does the same but starts its clock before
it reads the first frame from the file, so every later frame left 17-19 ms early here, the
time a log reader takes to open.) Error frames cannot be sent and are counted as skipped;
remote frames are sent as remote frames; CAN FD frames as FD frames. Message and node filters
use the DBC's names (as `bench monitor`); a frame of an id the DBC does not know passes only
without filters.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import can

from bench.contract.dbc import BenchDatabase
from bench.runtime.logs import iter_log


@dataclass
class ReplayCounts:
    """What a replay did, and how late each sent frame left against its time (s)."""

    sent: int = 0
    skipped_error: int = 0
    filtered: int = 0
    passes: int = 0
    late_s: list[float] = field(default_factory=list)

    def late_ms(self, percentile: float) -> float:
        """A percentile of the lateness (ms; 0 without frames)."""
        if not self.late_s:
            return 0.0
        ordered = sorted(self.late_s)
        return 1e3 * ordered[min(len(ordered) - 1, int(percentile / 100 * len(ordered)))]


def selected_ids(
    db: BenchDatabase, messages: set[str] | None, nodes: set[str] | None
) -> set[int] | None:
    """The frame ids to play (None: all) from message names and sender nodes (both: both)."""
    if messages is None and nodes is None:
        return None
    out = set()
    for m in db.db.messages:
        if messages is not None and m.name not in messages:
            continue
        if nodes is not None and not set(m.senders or ()) & nodes:
            continue
        out.add(m.frame_id)
    return out


SKIP_S = 60.0
"""A longer gap in the recording is played as this long."""


def timed(frames: Iterable[can.Message], speed: float) -> Iterator[tuple[can.Message, float]]:
    """Each frame with its due time (perf_counter) once that has come: its recorded time since
    the first frame / speed after the first frame was handed out (a gap longer than SKIP_S
    counts as SKIP_S)."""
    start = first = 0.0
    skipped = 0.0
    previous: float | None = None
    for msg in frames:
        if previous is None:
            first = previous = msg.timestamp
            start = time.perf_counter()  # the first frame goes now: the clock starts here
            yield msg, start
            continue
        gap = msg.timestamp - previous
        if gap > SKIP_S:
            skipped += gap - SKIP_S
        previous = msg.timestamp
        due = start + (msg.timestamp - first - skipped) / speed
        wait = due - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        yield msg, due


def replay(
    bus: can.BusABC,
    path: Path,
    *,
    speed: float = 1.0,
    loop: bool = False,
    ids: set[int] | None = None,
    duration_s: float | None = None,
    stop: Callable[[], bool] = lambda: False,
) -> ReplayCounts:
    """Play path onto bus (see the module docstring); until the file ends (or, with loop, for
    ever), duration_s passes, or stop() says so (a signal came)."""
    counts = ReplayCounts()
    end = None if duration_s is None else time.monotonic() + duration_s
    while not stop():
        counts.passes += 1
        for msg, due in timed(iter_log(path), speed):
            if stop() or (end is not None and time.monotonic() >= end):
                return counts
            if msg.is_error_frame:
                counts.skipped_error += 1
                continue
            if ids is not None and msg.arbitration_id not in ids:
                counts.filtered += 1
                continue
            bus.send(
                can.Message(
                    arbitration_id=msg.arbitration_id,
                    is_extended_id=msg.is_extended_id,
                    is_remote_frame=msg.is_remote_frame,
                    is_fd=msg.is_fd,
                    bitrate_switch=msg.bitrate_switch,
                    dlc=msg.dlc,
                    data=msg.data,
                )
            )
            counts.late_s.append(time.perf_counter() - due)
            counts.sent += 1
        if not loop:
            break
    return counts
