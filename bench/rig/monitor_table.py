"""The fixed table of `bench monitor --table` (as cantools monitor has one): one row per
message seen, in id order, with its count, rate, period jitter and last decoded values, redrawn
in place on a terminal (bench.rig.live_view.TerminalView: at most 100 columns, the scroll-back
kept); piped, the whole table every few seconds.

Per frame the work is one dict look-up and a deque append; the last frame of each message is
decoded only when the table is drawn, so the table keeps up with a full bus. Rate and jitter
come from the arrival times of the last JITTER_FRAMES frames (rate: frames per second over
them; jitter: the standard deviation of the gaps between them, in ms). A message not heard for
STALE_S shows "stale" instead of a rate. Unknown ids have a row of their own ("?? unknown");
error and remote frames are counted in the header line. The E2E items (Crc, Counter) are left
out of the values: rate and jitter say what they would.
"""

from __future__ import annotations

import itertools
import math
import statistics
import time
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TextIO

from bench.rig.listen import Listener, stop_on_signals
from bench.rig.live_view import WIDTH, TerminalView

if TYPE_CHECKING:
    import can

    from bench.rig.monitor import FrameFormatter

JITTER_FRAMES = 200
"""Arrival times kept per message for its rate and jitter."""
STALE_S = 2.0
"""A message not heard for this long shows "stale" instead of a rate."""
TTY_EVERY_S = 0.5
PIPED_EVERY_S = 5.0


@dataclass
class _Row:
    """One message (or one unknown id) of the table."""

    id_text: str
    name: str
    sender: str
    count: int = 0
    last: can.Message | None = None
    arrivals: deque[float] = field(default_factory=lambda: deque(maxlen=JITTER_FRAMES))


def rate_and_jitter(arrivals: deque[float] | list[float]) -> tuple[float, float]:
    """(frames per second, standard deviation of the gaps in ms) of arrival times; NaN for
    fewer than three, or when they all came at one time."""
    if len(arrivals) < 3:
        return math.nan, math.nan
    first, last = arrivals[0], arrivals[-1]
    if last <= first:
        return math.nan, math.nan
    gaps = [b - a for a, b in itertools.pairwise(arrivals)]
    return len(gaps) / (last - first), statistics.pstdev(gaps) * 1e3


class MessageTable:
    """The rows of the table, fed frame by frame; filters and decoding as bench monitor's."""

    def __init__(self, formatter: FrameFormatter) -> None:
        self.formatter = formatter
        self.rows: dict[tuple[int, bool], _Row] = {}
        self.error_frames = 0
        self.remote_frames = 0
        self.received = 0

    def feed(self, msg: can.Message) -> None:
        """One frame: counted in its row (created at its first frame), or in the header."""
        self.received += 1
        if msg.is_error_frame:
            self.error_frames += 1
            return
        if msg.is_remote_frame:
            self.remote_frames += 1
            return
        key = (msg.arbitration_id, msg.is_extended_id)
        row = self.rows.get(key)
        if row is None:
            row = self._new_row(msg)
            if row is None:
                self.rows[key] = _HIDDEN
                return
            self.rows[key] = row
        if row is _HIDDEN:
            return
        row.count += 1
        row.last = msg
        row.arrivals.append(msg.timestamp)

    def _new_row(self, msg: can.Message) -> _Row | None:
        entry = self.formatter.entry_of(msg)
        ext = msg.is_extended_id
        id_text = f"{msg.arbitration_id:08X}" if ext else f"{msg.arbitration_id:03X}"
        if entry is None:
            return None if self.formatter.filtered else _Row(id_text, "?? unknown", "-")
        if not entry.shown:
            return None
        return _Row(id_text, entry.message.name, ",".join(entry.message.senders) or "-")

    def lines(self, now_s: float, width: int = WIDTH) -> list[str]:
        """The table: a header line, the column heads, one row per message, each cut to width
        (the values last)."""
        shown = [r for r in self.rows.values() if r is not _HIDDEN]
        head = (
            f"bench monitor --table: {len(shown)} messages, {self.received} frames, "
            f"{self.error_frames} error frames, {self.remote_frames} remote frames"
        )
        columns = f"{'id':>8} {'message':<18} {'node':<5}{'count':>8}{'Hz':>8}{'jit ms':>7}  values"
        out = [head[:width], columns[:width]]
        for key in sorted(self.rows, key=lambda k: (k[1], k[0])):
            row = self.rows[key]
            if row is _HIDDEN or row.last is None:
                continue
            rate, jitter = rate_and_jitter(row.arrivals)
            stale = now_s - row.arrivals[-1] > STALE_S
            rate_text = "stale" if stale else ("-" if math.isnan(rate) else f"{rate:.1f}")
            jitter_text = "-" if math.isnan(jitter) else f"{jitter:.2f}"
            values = (
                _without_e2e(self.formatter.values_text(row.last)[0])
                if row.name != "?? unknown"
                else row.last.data.hex(" ").upper()
            )
            line = (
                f"{row.id_text:>8} {row.name[:18]:<18} {row.sender[:5]:<5}{row.count:>8}"
                f"{rate_text:>8}{jitter_text:>7}  {values}"
            )
            out.append(line if len(line) <= width else line[: width - 1] + "…")
        return out


def _without_e2e(values: str) -> str:
    """The values of a row without the E2E items (Crc=, Counter=): rate and jitter say what
    they would, and the columns are better spent on the signals."""
    return " ".join(v for v in values.split(" ") if not v.startswith(E2E_ITEMS))


E2E_ITEMS = ("Crc=", "Counter=")
_HIDDEN = _Row("", "", "")
"""The row of an id that the filters hide (kept, so its look-up is done once)."""


def monitor_table(
    bus: can.BusABC,
    table: MessageTable,
    out: TextIO,
    *,
    tty: bool,
    every_s: float | None = None,
    duration_s: float | None = None,
    bus_name: str = "bus",
) -> str:
    """Feed the table from `bus` and draw it every every_s (in place on a TTY, whole blocks
    otherwise) until duration_s passes or a stop signal; the last table stays. Returns why it
    stopped."""
    view = TerminalView(out, tty)
    period = every_s or (TTY_EVERY_S if tty else PIPED_EVERY_S)
    next_draw = time.monotonic() + (0.2 if tty else period)
    reason = ""

    def draw() -> None:
        lines = table.lines(time.time(), view.width())
        if tty:
            view.show(lines, "")
        else:
            out.write("\n".join(lines) + "\n\n")
            out.flush()

    with stop_on_signals() as stop:
        listener = Listener(bus, stop, duration_s, bus_name)
        while not reason:
            reason = listener.why_stopped()
            if reason:
                break
            msg = listener.recv(min(listener.timeout_s(), 0.05))
            if msg is not None:
                table.feed(msg)
            now = time.monotonic()
            if now >= next_draw:
                draw()
                next_draw = now + period
        draw()
    return reason
