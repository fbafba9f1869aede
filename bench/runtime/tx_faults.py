"""The faults a node applies to its own transmit path (drop, delay, jitter, freeze, skip,
corrupt, substitute; grammar and wire form in bench.contract.faults), by frame id."""

from __future__ import annotations

import heapq
import math
import random
import time
from collections.abc import Callable
from typing import Any

import can

from bench.contract.dbc import BenchDatabase
from bench.contract.e2e import COUNTER_MODULO, frame_crc
from bench.contract.faults import ALL_FRAMES, MAX_DELAY_MS, MAX_DELAYED_FRAMES, FaultKind


class _FrameFaults:
    """Active faults on one frame id of this node."""

    __slots__ = (
        "corrupt",
        "delay_ns",
        "drop",
        "freeze",
        "frozen",
        "jitter_ns",
        "skip",
        "skip_offset",
        "substitute",
    )

    def __init__(self) -> None:
        self.drop = 0.0
        self.corrupt = 0.0
        self.delay_ns = 0
        self.jitter_ns = 0
        self.freeze = False
        self.frozen: int | None = None
        self.skip = 0
        self.skip_offset = 0
        self.substitute: dict[int, float] = {}


class TxFaults:
    """The faults a node applies to its own transmit path, by frame id.

    `apply` takes a frame about to be sent and returns the frames to send now (none when it is
    dropped or held); `due` returns held frames whose time has come. Counters: ``dropped``,
    ``corrupted``, ``delayed``, ``overflow`` (held frames dropped beyond MAX_DELAYED_FRAMES).
    """

    def __init__(
        self,
        db: BenchDatabase,
        own_frame_ids: set[int],
        seed: int = 0,
        clock_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.db = db
        self.own = own_frame_ids
        self.frames: dict[int, _FrameFaults] = {}
        self._rng = random.Random(seed)
        self._clock_ns = clock_ns
        self._held: list[tuple[int, int, can.Message]] = []
        self._seq = 0
        self._messages = {m.frame_id: m for m in db.db.messages}
        self._data_ids = {m.frame_id: db.e2e_data_id(m.name) for m in db.db.messages}
        self.dropped = 0
        self.corrupted = 0
        self.delayed = 0
        self.overflow = 0

    @property
    def active(self) -> bool:
        """True while any own frame has a fault."""
        return bool(self.frames)

    @property
    def held(self) -> int:
        """Frames held for delay or jitter now."""
        return len(self._held)

    def set_fault(self, kind: int, frame_id: int, signal_index: int, amount: float) -> bool:
        """Apply one BENCH_FAULT (kinds 0-7); False when it is not for this node or is invalid.

        Amounts are checked as the grammar does (a frame from another tool may carry anything).
        """
        if kind == FaultKind.CLEAR:
            if frame_id == ALL_FRAMES:
                self.frames.clear()
                return True
            if frame_id in self.own:
                self.frames.pop(frame_id, None)
                return True
            return False
        if frame_id not in self.own or not FaultKind.DROP <= kind <= FaultKind.SUBSTITUTE:
            return False
        if not math.isfinite(amount):
            return False
        f = self.frames.get(frame_id) or _FrameFaults()
        if kind == FaultKind.DROP or kind == FaultKind.CORRUPT_CRC:
            if not 0 < amount <= 1:
                return False
            if kind == FaultKind.DROP:
                f.drop = amount
            else:
                f.corrupt = amount
        elif kind == FaultKind.DELAY or kind == FaultKind.JITTER:
            if not 0 < amount <= MAX_DELAY_MS:
                return False
            if kind == FaultKind.DELAY:
                f.delay_ns = round(amount * 1e6)
            else:
                f.jitter_ns = round(amount * 1e6)
        elif kind == FaultKind.FREEZE_COUNTER:
            f.freeze, f.frozen = True, None
        elif kind == FaultKind.SKIP_COUNTER:
            if amount != int(amount) or not 1 <= amount < COUNTER_MODULO - 1:
                return False
            f.skip, f.skip_offset = int(amount), 0
        else:
            message = self._messages.get(frame_id)
            if message is None or not 0 <= signal_index < len(message.signals):
                return False
            if message.signals[signal_index].name in ("Crc", "Counter"):
                return False
            f.substitute[signal_index] = amount
        self.frames[frame_id] = f
        return True

    def apply(self, msg: can.Message) -> list[can.Message]:
        """The frames to send now in place of msg (see the class docstring)."""
        f = self.frames.get(msg.arbitration_id)
        if f is None:
            return [msg]
        rng = self._rng
        if f.drop and (f.drop >= 1.0 or rng.random() < f.drop):
            self.dropped += 1
            return []
        data = bytearray(msg.data)
        changed = False
        if f.substitute and len(data) > 1:
            data = self._substitute(msg.arbitration_id, data, f.substitute)
            changed = True
        if (f.freeze or f.skip) and len(data) > 1:
            counter = data[1] & 0x0F
            if f.freeze:
                if f.frozen is None:
                    f.frozen = counter
                counter = f.frozen
            else:
                f.skip_offset = (f.skip_offset + f.skip) % COUNTER_MODULO
                counter = (counter + f.skip_offset) % COUNTER_MODULO
            data[1] = (data[1] & 0xF0) | counter
            changed = True
        if changed and data:
            data[0] = frame_crc(self._data_ids.get(msg.arbitration_id, msg.arbitration_id), data)
        if f.corrupt and data and (f.corrupt >= 1.0 or rng.random() < f.corrupt):
            data[0] ^= 0xFF
            self.corrupted += 1
            changed = True
        if changed:
            msg = can.Message(
                arbitration_id=msg.arbitration_id,
                data=data,
                is_extended_id=msg.is_extended_id,
                is_fd=msg.is_fd,
                bitrate_switch=msg.bitrate_switch,
            )
        hold_ns = f.delay_ns + (rng.randrange(f.jitter_ns + 1) if f.jitter_ns else 0)
        if hold_ns:
            if len(self._held) >= MAX_DELAYED_FRAMES:
                self.overflow += 1
                return []
            self._seq += 1
            heapq.heappush(self._held, (self._clock_ns() + hold_ns, self._seq, msg))
            self.delayed += 1
            return []
        return [msg]

    def _substitute(self, frame_id: int, data: bytearray, values: dict[int, float]) -> bytearray:
        message = self._messages[frame_id]
        try:
            decoded = message.decode(bytes(data), decode_choices=False, scaling=False)
        except Exception:  # cantools raises several error types; send the frame unchanged
            return data
        if not isinstance(decoded, dict):
            return data
        raw: dict[str, Any] = dict(decoded)
        for index, value in values.items():
            s = message.signals[index]
            if s.name not in raw:
                continue  # another multiplexer page
            if s.is_float:
                raw[s.name] = value
                continue
            lo, hi = (-(1 << (s.length - 1)), (1 << (s.length - 1)) - 1) if s.is_signed else (
                0, (1 << s.length) - 1)  # fmt: skip
            raw[s.name] = min(hi, max(lo, round((value - float(s.offset)) / float(s.scale))))
        try:
            encoded = message.encode(raw, scaling=False, padding=False, strict=False)
        except Exception:  # cantools raises several error types
            return data
        return bytearray(encoded)

    def due(self, now_ns: int | None = None) -> list[can.Message]:
        """Held frames whose release time has come, oldest first."""
        held = self._held
        if not held:
            return []
        now_ns = self._clock_ns() if now_ns is None else now_ns
        out = []
        while held and held[0][0] <= now_ns:
            out.append(heapq.heappop(held)[2])
        return out

    def time_to_next_ns(self, now_ns: int | None = None) -> int | None:
        """ns until the next held frame is due (None when none is held)."""
        if not self._held:
            return None
        now_ns = self._clock_ns() if now_ns is None else now_ns
        return max(0, self._held[0][0] - now_ns)
