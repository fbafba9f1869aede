"""Decoding many frames of one DBC message at once with numpy (the dashboard's charts: about
1,500 frames/s, where a cantools decode per frame cost most of the dashboard's CPU budget).

The layout comes from the cantools database, never by hand: each signal's start bit, length,
sign, scale and offset. Only Intel (little-endian) integer signals that are not multiplexed are
supported (every signal of the bench's DBCs is one); others are a DbcError at construction.
The frames' CRC byte is checked with the E2E CRC (bench.contract.e2e), vectorized; frames with
a wrong CRC and frames that repeat the previous frame's alive counter (no new data) are left
out and counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.contract.dbc import BenchDatabase
from bench.contract.e2e import crc8_sae_j1850
from bench.contract.errors import DbcError

_CRC_TABLE = np.array([crc8_sae_j1850(bytes([x]), initial=0) ^ 0xFF for x in range(256)], np.uint8)
"""CRC-8 SAE J1850 step table: crc' = table[crc ^ byte] (as bench.contract.e2e computes it)."""


@dataclass(frozen=True)
class _Layout:
    first_byte: int
    span: int
    shift: int
    mask: int
    signed: bool
    length: int
    scale: float
    offset: float


class FrameBatch:
    """Vectorized decoding of some signals of one message."""

    def __init__(self, db: BenchDatabase, message: str, signal_names: list[str]) -> None:
        msg = db.message(message)
        self.name = message
        self.frame_id = int(msg.frame_id)
        self.dlc = int(msg.length)
        self.data_id = db.e2e_data_id(message)
        self.crc_errors = 0
        self.repeated = 0
        self._counter = (
            msg.get_signal_by_name("Counter")
            if any(s.name == "Counter" for s in msg.signals)
            else None
        )
        self._last_counter = -1
        self.layouts: dict[str, _Layout] = {}
        for name in signal_names:
            s = msg.get_signal_by_name(name)
            if s.byte_order != "little_endian" or s.is_float or s.multiplexer_ids:
                raise DbcError(
                    f"{message}.{name}: only Intel integer signals outside a multiplexer can be "
                    "decoded in batches"
                )
            first, last = s.start // 8, (s.start + s.length - 1) // 8
            if last - first >= 8 or last >= self.dlc:
                raise DbcError(f"{message}.{name}: spans more than 8 bytes or the frame")
            self.layouts[name] = _Layout(
                first, last - first + 1, s.start % 8, (1 << s.length) - 1, bool(s.is_signed),
                s.length, float(s.scale), float(s.offset),
            )  # fmt: skip

    def _crc_ok(self, data: np.ndarray) -> np.ndarray:
        crc = np.full(data.shape[0], 0xFF, np.uint8)
        crc = _CRC_TABLE[crc ^ (self.data_id & 0xFF)]
        crc = _CRC_TABLE[crc ^ ((self.data_id >> 8) & 0xFF)]
        for k in range(1, self.dlc):
            crc = _CRC_TABLE[crc ^ data[:, k]]
        return np.asarray(data[:, 0] == (crc ^ 0xFF))

    def decode(self, payloads: bytes, count: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """`count` payloads of DLC bytes each, concatenated -> (mask of the frames used, the
        physical values of each signal for those frames)."""
        data = np.frombuffer(payloads, np.uint8, count * self.dlc).reshape(count, self.dlc)
        keep = self._crc_ok(data)
        self.crc_errors += int(count - keep.sum())
        if self._counter is not None and count:
            # the alive counter: the low nibble of byte 1 (bench.contract.e2e)
            counter = (data[:, 1] & 0x0F).astype(np.int16)
            previous = np.r_[self._last_counter, counter[:-1]]
            fresh = counter != previous
            self.repeated += int((keep & ~fresh).sum())
            keep &= fresh
            self._last_counter = int(counter[-1])
        data = data[keep]
        out = {}
        for name, lay in self.layouts.items():
            raw = np.zeros(data.shape[0], np.uint64)
            for b in range(lay.span):
                raw |= data[:, lay.first_byte + b].astype(np.uint64) << np.uint64(8 * b)
            raw = (raw >> np.uint64(lay.shift)) & np.uint64(lay.mask)
            value = raw.astype(np.int64)
            if lay.signed:
                value = np.where(value >= 1 << (lay.length - 1), value - (1 << lay.length), value)
            out[name] = value * lay.scale + lay.offset
        return keep, out
