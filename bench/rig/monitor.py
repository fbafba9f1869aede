"""The candump-style live view of `bench monitor`: frames decoded with the DBC, filtered and
counted, written in batches.

One line per frame: timestamp (seconds since the first frame, or absolute Unix time), the id in
hex, message name, sender node and the signals as Name=value[unit] (value-table entries by
name); raw adds "[dlc] data bytes". Frames the DBC does not know are shown raw after
"?? unknown"; frames that fail to decode (wrong length, multiplexer value without a page) are
shown raw after "!! undecodable: reason"; error frames show as ERRORFRAME and remote frames as
REMOTE [dlc]. XCP frames (as long as their packet, up to the DBC length) show their first byte
by its value table (command, or RES/ERR/EV/SERV/ODT number) and always the raw packet. Nothing
the bus delivers ends in a traceback.

Message and node filters select what is shown (both given: both must match); with a filter,
unknown ids and error frames are hidden, but still counted. :func:`monitor` stops after a count
of frames shown, after a duration, or on SIGINT/SIGTERM.

Per frame the work is a dict look-up by id (cached), one cantools decode and a string join;
lines are written in batches and flushed at least every FLUSH_INTERVAL_S, so the view keeps up
with a full bus (several thousand frames/s) even on a terminal.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TextIO, cast

from bench.contract.signals import XCP_MESSAGES
from bench.rig.listen import Listener, stop_on_signals

if TYPE_CHECKING:
    import can
    from cantools.database.can import Message, Signal

    from bench.contract.dbc import BenchDatabase

FLUSH_INTERVAL_S = 0.05
"""Longest time a decoded line waits in the output buffer."""
FLUSH_LINES = 512
"""Write the buffer out when it holds this many lines."""
EXTENDED_KEY = 1 << 31
"""Added to an extended arbitration id in the look-up cache, so 0x120 and 0x00000120 differ."""
NAME_WIDTH = 18
NODE_WIDTH = 5


@dataclass
class MonitorCounts:
    """What the monitor saw; `undecodable` counts shown frames only (others are not decoded)."""

    received: int = 0
    shown: int = 0
    undecodable: int = 0
    unknown: int = 0
    error_frames: int = 0
    remote_frames: int = 0
    receive_errors: int = 0

    def summary(self) -> str:
        """The one-line summary printed on stderr at the end."""
        text = (
            f"monitor: {self.received} frames received, {self.shown} shown, "
            f"{self.undecodable} undecodable, {self.unknown} unknown, "
            f"{self.error_frames} error frames, {self.remote_frames} remote frames"
        )
        if self.receive_errors:
            text += f", {self.receive_errors} receive errors"
        return text


def _decimals(signal: Signal) -> int | None:
    """Digits after the point that show a scaled signal exactly; None for IEEE float signals."""
    if signal.is_float:
        return None
    for digits in range(10):
        if all(
            abs(x * 10**digits - round(x * 10**digits)) < 1e-6
            for x in (float(signal.scale), float(signal.offset))
        ):
            return digits
    return 9


def _value_formatter(signal: Signal) -> Callable[[Any], str]:
    """A function value -> "Name=value[unit]" for one signal, prepared once per signal."""
    prefix = f"{signal.name}="
    suffix = f"[{signal.unit}]" if signal.unit else ""
    digits = _decimals(signal)
    float_spec = ".7g" if digits is None else f".{digits}f"

    def fmt(value: Any) -> str:
        if isinstance(value, float):
            return f"{prefix}{value:{float_spec}}{suffix}"
        # int, or a cantools NamedSignalValue whose str() is the value-table name
        return f"{prefix}{value}{suffix}"

    return fmt


@dataclass(slots=True)
class _Entry:
    """A DBC message as the monitor shows it, prepared once per arbitration id."""

    message: Message
    label: str
    shown: bool
    formatters: dict[str, Callable[[Any], str]] = field(default_factory=dict)
    packet: bool = False
    """An XCP message: frames carry one packet of up to the DBC length."""


def _raw(msg: can.Message) -> str:
    return f"[{msg.dlc}] {msg.data.hex(' ').upper()}" if msg.data else f"[{msg.dlc}]"


class FrameFormatter:
    """Turns received frames into monitor lines (or None when filtered out), counting them."""

    def __init__(
        self,
        db: BenchDatabase,
        *,
        messages: Iterable[str] | None = None,
        nodes: Iterable[str] | None = None,
        absolute: bool = False,
        raw: bool = False,
    ) -> None:
        self._db = db
        self._messages = set(messages) if messages else None
        self._nodes = set(nodes) if nodes else None
        self._filtered = self._messages is not None or self._nodes is not None
        self._absolute = absolute
        self._raw = raw
        self._t0: float | None = None
        self._cache: dict[int, _Entry | None] = {}
        self.counts = MonitorCounts()

    @property
    def filtered(self) -> bool:
        """A message or node filter is set (unknown ids and error frames are hidden)."""
        return self._filtered

    def _entry(self, key: int, arbitration_id: int, extended: bool) -> _Entry | None:
        try:
            message = self._db.db.get_message_by_frame_id(arbitration_id)
        except KeyError:
            message = None
        if message is None or bool(message.is_extended_frame) != extended:
            entry = None
        else:
            senders = ",".join(message.senders) or "-"
            shown = (self._messages is None or message.name in self._messages) and (
                self._nodes is None or any(s in self._nodes for s in message.senders)
            )
            entry = _Entry(
                message,
                f"{message.name:<{NAME_WIDTH}} {senders:<{NODE_WIDTH}}",
                shown,
                {s.name: _value_formatter(s) for s in message.signals},
                packet=message.name in XCP_MESSAGES,
            )
        self._cache[key] = entry
        return entry

    def _stamp(self, msg: can.Message) -> str:
        ts = msg.timestamp
        if self._absolute:
            return f"{ts:17.6f}"
        if self._t0 is None:
            self._t0 = ts
        return f"{ts - self._t0:11.6f}"

    def format(self, msg: can.Message) -> str | None:
        """The line for one frame, or None when the filters hide it."""
        counts = self.counts
        counts.received += 1
        if msg.is_error_frame:
            counts.error_frames += 1
            if self._filtered:
                return None
            counts.shown += 1
            return f"{self._stamp(msg)} {msg.arbitration_id:08X}  ERRORFRAME {_raw(msg)}"
        arbitration_id = msg.arbitration_id
        extended = msg.is_extended_id
        key = arbitration_id | EXTENDED_KEY if extended else arbitration_id
        try:
            entry = self._cache[key]
        except KeyError:
            entry = self._entry(key, arbitration_id, extended)
        id_text = f"{arbitration_id:08X}" if extended else f"     {arbitration_id:03X}"
        if entry is None:
            counts.unknown += 1
            if msg.is_remote_frame:
                counts.remote_frames += 1
            if self._filtered:
                return None
            counts.shown += 1
            kind = "REMOTE " if msg.is_remote_frame else ""
            return f"{self._stamp(msg)} {id_text}  ?? unknown {kind}{_raw(msg)}"
        if msg.is_remote_frame:
            counts.remote_frames += 1
            if not entry.shown:
                return None
            counts.shown += 1
            return f"{self._stamp(msg)} {id_text}  {entry.label} REMOTE [{msg.dlc}]"
        if not entry.shown:
            return None
        counts.shown += 1
        head = f"{self._stamp(msg)} {id_text}  {entry.label}"
        values, decodable = self._values(entry, msg)
        if not decodable:
            counts.undecodable += 1
        return f"{head} {values}"

    def entry_of(self, msg: can.Message) -> _Entry | None:
        """The DBC message of a (data) frame as prepared for display, None when unknown."""
        extended = msg.is_extended_id
        key = msg.arbitration_id | EXTENDED_KEY if extended else msg.arbitration_id
        try:
            return self._cache[key]
        except KeyError:
            return self._entry(key, msg.arbitration_id, extended)

    def values_text(self, msg: can.Message) -> tuple[str, bool]:
        """What a monitor line shows after the message label: the decoded Name=value[unit]
        items (raw bytes with --raw), or "!! undecodable: ..."; and whether it decoded. Counts
        nothing; for a frame of a known id (see entry_of)."""
        entry = self.entry_of(msg)
        if entry is None:
            return f"?? unknown {_raw(msg)}", False
        return self._values(entry, msg)

    def _values(self, entry: _Entry, msg: can.Message) -> tuple[str, bool]:
        data = msg.data
        message = entry.message
        if entry.packet and 0 < len(data) <= message.length:
            # Decode the first byte's signal; the rest of the packet is shown raw.
            padded = bytes(data) + bytes(message.length - len(data))
            decoded = cast("dict[str, Any]", message.decode(padded, decode_choices=True))
            values = " ".join(entry.formatters[name](value) for name, value in decoded.items())
            return f"{values} {_raw(msg)}", True
        if len(data) != message.length:
            return (
                f"!! undecodable: {len(data)} bytes, DBC says {message.length} {_raw(msg)}",
                False,
            )
        try:
            decoded = cast("dict[str, Any]", message.decode(bytes(data), decode_choices=True))
        except Exception as exc:  # cantools DecodeError and friends: never a traceback
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            return f"!! undecodable: {reason} {_raw(msg)}", False
        formatters = entry.formatters
        values = " ".join(formatters[name](value) for name, value in decoded.items())
        if self._raw:
            return f"{_raw(msg)}  {values}", True
        return values, True


def _names(values: list[str] | None) -> list[str]:
    """Repeated and comma-separated option values as one list."""
    return [part.strip() for v in values or () for part in v.split(",") if part.strip()]


def resolve_messages(db: BenchDatabase, values: list[str] | None) -> set[str] | None:
    """Message names of --message (exact, else case-insensitive); ConfigError listing valid ones."""
    from bench.contract.errors import ConfigError

    names = _names(values)
    if not names:
        return None
    known = {m.name: m.name for m in db.db.messages}
    folded = {m.name.lower(): m.name for m in db.db.messages}
    resolved, unknown = set(), []
    for name in names:
        match = known.get(name) or folded.get(name.lower())
        if match is None:
            unknown.append(name)
        else:
            resolved.add(match)
    if unknown:
        valid = ", ".join(sorted(known))
        raise ConfigError(f"unknown message {', '.join(unknown)}; valid names: {valid}")
    return resolved


def resolve_nodes(db: BenchDatabase, values: list[str] | None) -> set[str] | None:
    """Sender nodes of --node (case-insensitive); ConfigError listing the DBC's nodes."""
    from bench.contract.errors import ConfigError

    names = _names(values)
    if not names:
        return None
    nodes = {n.name.upper(): n.name for n in db.db.nodes}
    unknown = [n for n in names if n.upper() not in nodes]
    if unknown:
        raise ConfigError(f"unknown node {', '.join(unknown)}; valid nodes: {', '.join(nodes)}")
    return {nodes[n.upper()] for n in names}


def _write(out: TextIO, lines: list[str]) -> None:
    out.write("\n".join(lines))
    out.write("\n")
    out.flush()
    lines.clear()


def monitor(
    bus: can.BusABC,
    formatter: FrameFormatter,
    out: TextIO,
    *,
    count: int | None = None,
    duration_s: float | None = None,
    bus_name: str = "bus",
) -> str:
    """Print frames from `bus` until count frames are shown, duration_s passes or a stop signal.

    Returns why it stopped. A closed output (`| head`) stops it quietly.
    """
    counts = formatter.counts
    pending: list[str] = []
    last_flush = time.monotonic()
    reason = ""
    with stop_on_signals() as stop:
        listener = Listener(bus, stop, duration_s, bus_name)
        try:
            while not reason:
                reason = listener.why_stopped()
                if reason:
                    break
                timeout = listener.timeout_s()
                # Lines already pending must not wait behind a long recv().
                if pending:
                    timeout = min(
                        timeout, max(0.0, last_flush + FLUSH_INTERVAL_S - time.monotonic())
                    )
                msg = listener.recv(timeout)
                counts.receive_errors = listener.receive_errors
                if msg is not None:
                    line = formatter.format(msg)
                    if line is not None:
                        pending.append(line)
                        if count is not None and counts.shown >= count:
                            reason = f"{count} frames"
                if pending:
                    now = time.monotonic()
                    if (
                        reason
                        or len(pending) >= FLUSH_LINES
                        or now - last_flush >= FLUSH_INTERVAL_S
                    ):
                        _write(out, pending)
                        last_flush = now
            if pending:
                _write(out, pending)
        except BrokenPipeError:
            # The reader went away (`bench monitor | head`): stop quietly, and keep Python's
            # final flush of stdout from failing again.
            devnull = os.open(os.devnull, os.O_WRONLY)
            try:
                os.dup2(devnull, out.fileno())
            except (OSError, ValueError):
                pass
            finally:
                os.close(devnull)
            reason = "output closed"
    return reason
