"""The frames of a full-car DBC that carry one set of signals, as one unit: encode the values
into their frames, and put the received frames back together.

A full-car DBC names its loop's signals (BodyAccelFL, PwmDutyRR, CurrentFL, ...; each in
exactly one cyclic frame, BenchDatabase.signal_message), and its two profiles pack them
differently: the FD profile's fifteen sensors are one frame (SENS_CAR), the classic profile's
five (SENS_BODY, SENS_FL .. SENS_RR). A FrameGroup hides that: ``encode`` gives every frame of
the group its share of the values (a signal a frame lacks is not written), ``feed`` collects
decoded frames until every frame of the group has arrived with the same value of the group's
key signal (the sample counter, or the echo of it), then gives the merged values once.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import can

from bench.contract.codec import FrameCodec
from bench.contract.dbc import BenchDatabase

_PROTECTION = frozenset({"Crc", "Counter"})


class FrameGroup:
    """The frames carrying ``signal_names`` in a full-car DBC, in the order the signals come."""

    __slots__ = ("_parts", "_written", "codecs", "key", "names")

    def __init__(
        self,
        db: BenchDatabase,
        signal_names: Iterable[str],
        key: str,
        messages: Iterable[str] | None = None,
    ) -> None:
        """``messages``: the frames by name, for signals outside the loop (the on-demand
        PLANT_TRUTH frames carry the loop's names again); otherwise the frames that carry
        ``signal_names`` (BenchDatabase.signal_message)."""
        if messages is not None:
            messages = list(messages)
        else:
            messages = []
            for name in signal_names:
                message = db.signal_message(name)
                if message not in messages:
                    messages.append(message)
        self.names = tuple(messages)
        self.codecs = tuple(FrameCodec(db, m) for m in messages)
        self.key = key
        """The signal every frame of one sample carries with the same value (Counter,
        EchoSensorCounter)."""
        self._written = {
            c.frame_id: frozenset(s.name for s in c.message.signals) - _PROTECTION
            for c in self.codecs
        }
        self._parts: dict[int, dict[str, float]] = {}

    @property
    def frame_ids(self) -> tuple[int, ...]:
        return tuple(c.frame_id for c in self.codecs)

    def encode(self, values: Mapping[str, float], counter: int | None = None) -> list[can.Message]:
        """The group's frames with these physical values (each frame takes the signals it
        has); counter None: each frame's own alive counter."""
        frames = []
        for codec in self.codecs:
            written = self._written[codec.frame_id]
            frames.append(codec.encode({k: v for k, v in values.items() if k in written}, counter))
        return frames

    def codec(self, frame_id: int) -> FrameCodec:
        """The codec of one of the group's frames."""
        return self.codecs[self.frame_ids.index(frame_id)]

    def feed(self, frame_id: int, values: dict[str, float]) -> dict[str, float] | None:
        """One decoded frame of the group; the merged values of every frame once all of them
        have arrived with the same key value, else None (a frame with another key replaces
        the older part of its id, so a lost frame costs that one sample only)."""
        parts = self._parts
        parts[frame_id] = values
        if len(parts) < len(self.codecs):
            return None
        key = values[self.key]
        if any(p[self.key] != key for p in parts.values()):
            return None
        merged: dict[str, float] = {}
        for part in parts.values():
            merged.update(part)
        parts.clear()
        return merged
