"""The live view of `bench up` in a terminal: a block of rows that fits 100 columns.

On a TTY the block is drawn in place: the first time below the start-up lines, then redrawn
over itself (cursor up, erase each line), so the start-up lines and the scroll-back stay; a
message from the bench (a warning, a restart) erases the block, goes above it, and the next
update draws the block again under it. Rows are cut to the terminal's width so that none wraps
(a wrapped row would break the redraw).

Not a TTY (piped, as in scripts/run.sh): one compact line of at most 100 characters per update
(`bench up --view-every S`, 5 s by default there), or nothing with --quiet.

Rows (`rows`): the run (time, strategy, frames), a header, one row per node (process, state,
step rate, overruns, lateness max/p99, turnaround p50/p99, receive errors, E2E), and one of key
signals. A rate not yet measured (it needs two heartbeats 0.9 s apart) reads "-", not 0.0.
"""

from __future__ import annotations

import shutil
from collections.abc import Mapping
from enum import IntEnum
from typing import TYPE_CHECKING, TextIO

from bench.contract.protocol import NODES, Flag

if TYPE_CHECKING:
    from bench.rig.status_view import BusView, NodeView

WIDTH = 100
"""The widest row, in columns."""
PIPED_EVERY_S = 5.0
"""Default period of the compact line when the output is not a TTY."""
TTY_EVERY_S = 1.0
"""Default refresh on a TTY."""

NODE_HEADER = (
    f"{'node':<5} {'process':<8} {'state':<9} {'rate':>9} {'overruns':>8} "
    f"{'late max/p99 us':>15} {'turn p50/p99 ms':>15} {'rx err':>6}  E2E"
)


def enum_name(enum: type[IntEnum], value: float, unknown: str) -> str:
    """The enum member's name of a decoded signal value, else `unknown` (or the number)."""
    try:
        return enum(int(value)).name
    except ValueError:
        return unknown or str(int(value))


def e2e_text(flags: int) -> str:
    """What a node's Flags say about its inputs: "stale" (a deadline missed), "errors" (a frame
    failed E2E since the last status frame), or "ok"."""
    if flags & Flag.STALE_INPUT:
        return "stale"
    if flags & Flag.E2E_ERROR:
        return "errors"
    return "ok"


def node_row(name: str, process: str, nv: NodeView, now_s: float) -> str:
    """One node's row (at most WIDTH columns with a process text of up to 8 characters)."""
    from bench.contract.signals import NodeState

    if nv.last_seen_s is None:
        return f"{name:<5} {process:<8} no heartbeat yet"
    if process not in ("alive", "external"):
        ago = now_s - nv.last_seen_s
        return f"{name:<5} dead: {process}; last heartbeat {ago:.1f} s ago"[:WIDTH]
    rate = f"{nv.rate_hz:.1f} Hz" if nv.rate_hz > 0 else "-"
    late = f"{nv.text('LatenessMax')}/{nv.text('LatenessP99')}"
    turn = f"{nv.value('TurnaroundP50'):.1f}/{nv.value('TurnaroundP99'):.1f}"
    state = enum_name(NodeState, nv.value("NodeState"), "?")
    return (
        f"{name:<5} {process:<8} {state:<9} {rate:>9} {nv.text('Overruns'):>8} "
        f"{late:>15} {turn:>15} {nv.text('RxErrors'):>6}  {e2e_text(int(nv.value('Flags')))}"
    )


def signals_row(view: BusView) -> str:
    from bench.contract.signals import DamperState

    state = enum_name(DamperState, view.damper_state, "-") if view.damper_state >= 0 else "-"
    return (
        f"signals  a_B {view.body_accel.last:7.3f} m/s2  F_z {view.wheel_load.last:7.1f} N  "
        f"travel {view.spring_travel.last * 1e3:6.2f} mm  I {view.current.last:5.3f} A  {state}"
    )


def rows(view: BusView, processes: Mapping[str, str], elapsed_s: float, now_s: float) -> list[str]:
    """The view's rows; processes: node name -> "alive", "external" or how it ended."""
    head = f"bench up  t={elapsed_s:7.1f} s  strategy {view.strategy()}  frames {view.frames}"
    out = [head, NODE_HEADER]
    for name in NODES:
        out.append(node_row(name, processes.get(name, "external"), view.nodes[name], now_s))
    out.append(signals_row(view))
    return out


def compact_line(view: BusView, elapsed_s: float) -> str:
    """One line for a pipe: time, strategy, each node's state, rate and overruns, and two
    signals when they fit in WIDTH columns."""
    from bench.contract.signals import NodeState

    parts = [f"t={elapsed_s:.0f}s {view.strategy()}:"]
    for name in NODES:
        nv = view.nodes[name]
        if nv.last_seen_s is None:
            parts.append(f"{name} -")
            continue
        state = enum_name(NodeState, nv.value("NodeState"), "?")
        rate = f"{nv.rate_hz:.0f}Hz" if nv.rate_hz > 0 else "-"
        parts.append(f"{name} {state} {rate} {nv.text('Overruns')}ovr")
    line = " ".join(parts)
    signals = f" a_B {view.body_accel.last:.2f} F_z {view.wheel_load.last:.0f}"
    if len(line) + len(signals) <= WIDTH:  # the signals when they fit (the nodes come first)
        line += signals
    return line[:WIDTH]


class TerminalView:
    """Draws rows on a stream: in place on a TTY, one compact line otherwise."""

    def __init__(self, stream: TextIO, tty: bool) -> None:
        self.stream = stream
        self.tty = tty
        self._drawn = 0
        """Rows of the block now on the screen (0: none)."""

    def width(self) -> int:
        return min(WIDTH, shutil.get_terminal_size((WIDTH, 24)).columns)

    def show(self, block: list[str], line: str) -> None:
        """An update: the block on a TTY, else the compact line."""
        if not self.tty:
            self.stream.write(line + "\n")
            self.stream.flush()
            return
        width = self.width()
        text = "".join(f"\x1b[2K{row[:width]}\n" for row in block)
        up = f"\x1b[{self._drawn}F" if self._drawn else ""
        self.stream.write(up + text)
        self.stream.flush()
        self._drawn = len(block)

    def clear(self) -> None:
        """Erase the block (before a message or the summary goes where it was)."""
        if self.tty and self._drawn:
            self.stream.write(f"\x1b[{self._drawn}F\x1b[J")
            self.stream.flush()
            self._drawn = 0
