"""Frames of one DBC message: physical values in, a protected can.Message out, and back.

Encoding saturates every integer-coded physical value to its DBC range first (a sensor beyond range
reads as the range end, as a real ADC would; IEEE-float signals pass unchanged), then cantools
encodes, then the alive counter and the CRC-8 (bench.contract.e2e) are written. Decoding never
raises: a frame of the wrong length or one that cantools cannot decode comes back as None, and the
caller counts it.
"""

from __future__ import annotations

import can
from cantools.database.can import Message

from bench.contract.dbc import BenchDatabase
from bench.contract.e2e import crc_ok, next_counter, protect
from bench.contract.quantize import Quantizer


class FrameCodec:
    """Encode and decode one message of the DBC with its alive counter and CRC."""

    __slots__ = (
        "_saturate",
        "brs",
        "counter",
        "data_id",
        "dlc",
        "frame_id",
        "is_fd",
        "message",
        "name",
    )

    def __init__(self, db: BenchDatabase, name: str) -> None:
        self.message: Message = db.message(name)
        self.name = name
        self.frame_id = int(self.message.frame_id)
        self.dlc = int(self.message.length)
        self.data_id = db.e2e_data_id(name)
        self.is_fd = bool(self.message.is_fd)
        """A CAN FD frame (VFrameFormat *CAN_FD); brs: with bit-rate switch (CANFD_BRS)."""
        self.brs = db.is_brs(self.message)
        self.counter = 0
        self._saturate: dict[str, Quantizer] = {
            s.name: db.quantizer(name, s.name)
            for s in self.message.signals
            if s.name not in ("Crc", "Counter") and not s.is_multiplexer and not s.is_float
        }

    def encode(self, values: dict[str, float], counter: int | None = None) -> can.Message:
        """A frame with these physical values; counter None uses and advances the own counter."""
        if counter is None:
            counter = self.counter
            self.counter = next_counter(counter)
        physical: dict[str, float] = {"Crc": 0, "Counter": counter}
        saturate = self._saturate
        for key, value in values.items():
            q = saturate.get(key)
            physical[key] = q(value) if q is not None else value
        data = bytearray(self.message.encode(physical, scaling=True, padding=False, strict=False))
        protect(self.data_id, data)
        return can.Message(
            arbitration_id=self.frame_id,
            data=data,
            is_extended_id=False,
            is_fd=self.is_fd,
            bitrate_switch=self.brs,
        )

    def decode(self, msg: can.Message) -> dict[str, float] | None:
        """Physical values (choices as numbers), or None when length or layout is wrong."""
        if msg.dlc != self.dlc or msg.is_remote_frame or msg.is_error_frame:
            return None
        try:
            decoded = self.message.decode(bytes(msg.data), decode_choices=False, scaling=True)
            return decoded  # type: ignore[return-value]
        except Exception:  # cantools raises several error types on bad multiplexer ids etc.
            return None

    def crc_ok(self, msg: can.Message) -> bool:
        """True when the frame's CRC byte matches its payload and this message's data id."""
        return crc_ok(self.data_id, msg.data)
